"""Result files of a run: CSV and MAT trajectories, metrics JSON, the resolved scenario.

A run is written into a fresh folder beside the destination and swapped in when complete,
so a results folder never holds a mix of two runs or a truncated file.  A destination that
holds files no run wrote is refused.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import yaml

MARKER = ".cosim-run"
RUN_FILES = ("results.csv", "results.mat", "metrics.json", "scenario.yaml")


class OutputError(OSError):
    """The results folder cannot be used (one line for the user)."""


def check_destination(out_dir: Path) -> None:
    """Refuse a destination that exists and holds files a run did not create."""
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder; choose another --out")
    entries = list(out_dir.iterdir())
    if entries and not (out_dir / MARKER).is_file():
        raise OutputError(
            f"{out_dir}: holds files that no cosim run wrote; choose an empty or new --out"
        )


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """CSV with a header line, one row per recorded instant (loads in pandas and MATLAB).

    Names with a comma (structured FMI names such as ``camera.calibration[1,2]``) are
    quoted in the header.
    """
    names = list(columns)
    header = io.StringIO()
    csv.writer(header, lineterminator="").writerow(names)
    table = np.column_stack([columns[name] for name in names]) if names else np.empty((0, 0))
    np.savetxt(path, table, delimiter=",", header=header.getvalue(), comments="", fmt="%.10g")


def matlab_name(name: str) -> str:
    """A valid MATLAB identifier for an FMI variable name (``K[1,2]`` -> ``K_1_2``)."""
    cleaned = re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_")
    return cleaned if cleaned[:1].isalpha() else f"v_{cleaned}"


def write_mat(path: Path, columns: dict[str, np.ndarray]) -> None:
    """MATLAB file: ``time`` and one struct per instance (``plant.psi`` -> plant.psi).

    Field names are made valid MATLAB identifiers with :func:`matlab_name`.
    """
    from scipy.io import savemat

    structs: dict[str, dict[str, np.ndarray]] = {}
    content: dict[str, object] = {}
    for name, values in columns.items():
        if "." in name:
            instance, variable = name.split(".", 1)
            structs.setdefault(matlab_name(instance), {})[matlab_name(variable)] = values.reshape(
                -1, 1
            )
        else:
            content[matlab_name(name)] = values.reshape(-1, 1)
    content.update(structs)
    savemat(path, content, long_field_names=True, do_compression=True)


@contextmanager
def atomic_folder(out_dir: Path, marker_text: str = "written by cosim\n"):
    """Yield a fresh staging folder beside ``out_dir``; swap it in when the block succeeds.

    On any exception (Ctrl-C included) the staging folder is removed and ``out_dir`` is
    left as it was.
    """
    out_dir = Path(out_dir)
    check_destination(out_dir)
    parent = out_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=parent))
    try:
        (staging / MARKER).write_text(marker_text)
        yield staging
        _swap_in(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def write_run(
    out_dir: Path,
    columns: dict[str, np.ndarray],
    metrics: dict,
    scenario_document: dict,
    plotter=None,
) -> Path:
    """Write every file of a run into ``out_dir`` atomically.

    Parameters
    ----------
    plotter : callable, optional
        ``plotter(folder)`` draws the PNG plots into the new folder before the swap.
    """
    with atomic_folder(out_dir, "written by cosim run\n") as staging:
        write_csv(staging / "results.csv", columns)
        write_mat(staging / "results.mat", columns)
        (staging / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        (staging / "scenario.yaml").write_text(
            yaml.safe_dump(scenario_document, sort_keys=False, default_flow_style=None)
        )
        if plotter is not None:
            plotter(staging)
    return Path(out_dir)


def _swap_in(staging: Path, out_dir: Path) -> None:
    if out_dir.exists():
        old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}")
        os.replace(out_dir, old)
        os.replace(staging, out_dir)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, out_dir)
