"""Run several controllers on one scenario, on the study engine (Dask), and compare them."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pendulum3d.controllers.registry import CONTROLLERS, controller_title
from pendulum3d.cosim.metrics import comparison_metrics, default_window_start
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.scenario.user_law import absolute_law
from pendulum3d.cosim.system import DEFAULT_FMUS

#: Columns of the printed table: (metric key, header, format).
TABLE = (
    ("fell", "fell", "{}"),
    ("max_abs_psi_deg", "max|psi| deg", "{:.3f}"),
    ("max_abs_vartheta_deg", "max|vth| deg", "{:.3f}"),
    ("overshoot_psi_deg", "os psi deg", "{:.3f}"),
    ("overshoot_vartheta_deg", "os vth deg", "{:.3f}"),
    ("settling_psi_s", "ts psi s", "{:.2f}"),
    ("settling_x_s", "ts x s", "{:.2f}"),
    ("max_abs_x_mm", "max|x| mm", "{:.2f}"),
    ("max_abs_V_x", "max|Vx| V", "{:.3f}"),
    ("max_abs_V_y", "max|Vy| V", "{:.3f}"),
    ("rms_tracking_error_mm", "RMS e mm", "{:.3f}"),
    ("rms_tracking_error_window_mm", "RMS e win mm", "{:.3f}"),
)


@dataclass
class ControllerRun:
    """One controller's run in a comparison."""

    controller: str
    columns: dict
    metrics: dict
    table: dict


def default_controllers(scenario: Scenario) -> list[str]:
    """The controllers designed for the scenario's problem (regulation or tracking) and
    for its plant (the single or the double pendulum), after the scenario's own law
    (``file.py:Class``, a law of the single pendulum) if it has one."""
    info = CONTROLLERS.get(scenario.controller_id)
    plant = info.plant if info is not None else DEFAULT_FMUS["plant"]
    ids = [
        cid
        for cid, other in CONTROLLERS.items()
        if other.problem == scenario.problem and other.plant == plant
    ]
    law = scenario.document["controller"].get("law")
    if law is not None:
        folder = Path(scenario.source).parent if scenario.source != "<scenario>" else Path.cwd()
        ids.insert(0, absolute_law(law, folder))
    return ids


def _comparison_table(scenario: Scenario, columns: dict, metrics: dict) -> dict:
    window = scenario.window_start
    if window is None:
        window = default_window_start(scenario.stop_time, scenario.problem)
    plant = scenario.components["plant"].start_values
    angles = plant.get("theta", 0.0), plant.get("gamma", 0.0)
    return {"fell": metrics["fell"], **comparison_metrics(columns, window, *angles)}


class CompareError(RuntimeError):
    """A controller's run ended without results (it hung past its timeout or crashed)."""


def compare(
    scenario_path: Path | str,
    controllers: list[str] | None = None,
    workers: int | None = None,
    fmu_dir: Path | str | None = None,
) -> tuple[Scenario, list[ControllerRun]]:
    """Run each controller on the scenario, ``workers`` processes at a time (default: cores).

    A comparison is a study over controllers: the runs go through the study engine
    (:func:`pendulum3d.cosim.sweep.execute`) on a local Dask cluster.

    Raises
    ------
    ScenarioError
        For a bad scenario or an unknown controller id.
    CompareError
        A controller's run hung past its timeout or its process died.
    """
    from pendulum3d.cosim.build import default_fmu_dir
    from pendulum3d.cosim.study.spec import load_study
    from pendulum3d.cosim.sweep import execute

    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    scenario = load_scenario(scenario_path, fmu_dir=fmu_dir)
    ids = controllers or default_controllers(scenario)
    for cid in ids:  # validates each id with the scenario's messages, builds its FMU
        load_scenario(scenario_path, controller=cid, fmu_dir=fmu_dir)
    study = load_study({"scenario": str(scenario_path), "controllers": ids}, fmu_dir=fmu_dir)
    replies = {}
    execute(
        study.cases,
        lambda case, reply: replies.__setitem__(case.controller, (case, reply)),
        timeout_s=study.timeout_s,
        workers=min(len(ids), workers or os.cpu_count() or 1),
        columns=True,
    )
    runs = []
    for label in study.controllers:  # a law's is its class name
        case, reply = replies[label]
        if reply["metrics"] is None:
            raise CompareError(f"{scenario.source}: controller {label}: {reply['message']}")
        columns = {
            name: np.frombuffer(data, dtype=np.dtype(dtype))
            for name, (dtype, data) in reply["columns"].items()
        }
        table = _comparison_table(case.scenario, columns, reply["metrics"])
        runs.append(ControllerRun(label, columns, reply["metrics"], table))
    return scenario, runs


def format_table(runs: list[ControllerRun]) -> str:
    """The comparison as an aligned text table, one row per controller."""
    from pendulum3d.cosim.study.report import aligned_table

    headers = ["controller"] + [header for _, header, _ in TABLE]
    rows = []
    for run in runs:
        row = [run.controller]
        for key, _, fmt in TABLE:
            value = run.table.get(key)
            row.append("-" if value is None else fmt.format(value))
        rows.append(row)
    return aligned_table(headers, rows)


def write_comparison(out_dir: Path, scenario: Scenario, runs: list[ControllerRun]) -> Path:
    """comparison.csv/json, each controller's trajectories and the overlaid plots."""
    from pendulum3d.cosim.plots import plot_runs
    from pendulum3d.cosim.results import atomic_folder, write_csv

    with atomic_folder(out_dir, "written by cosim compare\n") as staging:
        keys = [key for key, _, _ in TABLE]
        lines = ["controller," + ",".join(keys)]
        for run in runs:
            values = ["" if run.table.get(k) is None else str(run.table[k]) for k in keys]
            lines.append(f"{run.controller}," + ",".join(values))
        (staging / "comparison.csv").write_text("\n".join(lines) + "\n")
        payload = {run.controller: {"table": run.table, "metrics": run.metrics} for run in runs}
        (staging / "comparison.json").write_text(json.dumps(payload, indent=2) + "\n")
        for run in runs:
            write_csv(staging / f"{run.controller}.csv", run.columns)
        plot_runs(
            [(controller_title(run.controller), run.columns) for run in runs],
            staging,
            title=f"{scenario.name} (comparison)",
        )
    return Path(out_dir)
