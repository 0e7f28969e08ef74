"""``controller.design``: the scenario's design options, checked by running the design."""

from __future__ import annotations

import inspect
import math
from typing import Any

from pendulum3d.controllers.common import flatten_parameters
from pendulum3d.controllers.registry import ControllerInfo
from pendulum3d.cosim.scenario.schema import ScenarioError, is_number, number, unknown_key


def design_options(info: ControllerInfo) -> list[str]:
    """The numeric keyword arguments of the controller's design function (weights, rates)."""
    return [
        p.name
        for p in inspect.signature(info.design).parameters.values()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and _is_numeric_default(p.default)
    ]


def _is_numeric_default(value: Any) -> bool:
    if is_number(value):
        return True
    try:
        return len(value) > 0 and all(is_number(v) for v in value)
    except TypeError:
        return False


def designed_gains(source: str, info: ControllerInfo, design: dict) -> tuple[dict, dict]:
    """Check ``controller.design`` and run the design with it.

    The design itself runs here, so that options it rejects (a weight vector of the wrong
    length, weights without a stabilising solution) are bad input, not a failure in the
    middle of a run.

    Parameters
    ----------
    source : str
        The scenario file, for error messages.
    info : ControllerInfo
        The scenario's controller.
    design : dict
        ``controller.design`` of the scenario: option name -> number or list of numbers.

    Returns
    -------
    options : dict
        The checked options.
    gains : dict
        FMU parameter name -> designed value (``K[1,1]`` ...), to set on the controller.
    """
    if not design:
        return {}, {}
    options = design_options(info)
    checked = {}
    for name, value in design.items():
        key = f"controller.design.{name}"
        if name not in options:
            raise unknown_key(source, key, name, options)
        if is_number(value):
            checked[name] = number(source, key, value)
        elif isinstance(value, list) and value and all(is_number(v) for v in value):
            checked[name] = [number(source, f"{key}[{i}]", v) for i, v in enumerate(value)]
        else:
            raise ScenarioError(source, key, value, "a number or a list of numbers")
    try:
        gains = flatten_parameters(info.design(**checked))
    except Exception as error:  # noqa: BLE001 - any rejection by the design is bad input
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error)
        raise ScenarioError(
            source, "controller.design", design, f"options the {info.id} design accepts ({reason})"
        ) from None
    bad = sorted(name for name, value in gains.items() if not math.isfinite(value))
    if bad:
        raise ScenarioError(
            source, "controller.design", design, f"a design with finite gains ({bad[0]} is not)"
        )
    return checked, gains
