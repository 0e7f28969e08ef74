"""Helpers shared by the controller designs and FMU shells."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def as_matrix(value) -> np.ndarray:
    """Return ``value`` as a 2-D float array (a scalar becomes 1x1, a vector a row)."""
    matrix = np.atleast_2d(np.asarray(value, dtype=float))
    if matrix.ndim != 2:
        raise ValueError(f"expected a scalar, vector or matrix, got shape {matrix.shape}")
    return matrix


def flatten_parameters(named: Mapping[str, object]) -> dict[str, float]:
    """FMU parameter values ``{"K[1,1]": ..., "gamma": ...}`` from named design results.

    Matrices and vectors become their elements with 1-based ``[row,column]`` indices
    (FMI structured naming); plain floats keep their name.
    """
    flat: dict[str, float] = {}
    for name, value in named.items():
        if np.isscalar(value):
            flat[name] = float(value)
            continue
        matrix = as_matrix(value)
        for (i, j), element in np.ndenumerate(matrix):
            flat[f"{name}[{i + 1},{j + 1}]"] = float(element)
    return flat
