"""Run several controllers on one scenario, in parallel processes, and compare them."""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.cosim.metrics import comparison_metrics, default_window_start
from pendulum3d.cosim.scenario import Scenario, load_scenario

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
    """The controllers designed for the scenario's problem (regulation or tracking)."""
    return [cid for cid, info in CONTROLLERS.items() if info.problem == scenario.problem]


def _run_one(arguments) -> ControllerRun:
    from pendulum3d.cosim.run import run_scenario

    source, controller, fmu_dir = arguments
    result = run_scenario(source, controller=controller, write=False, fmu_dir=fmu_dir)
    scenario = result.scenario
    window = scenario.window_start
    if window is None:
        window = default_window_start(scenario.stop_time, scenario.problem)
    plant = scenario.components["plant"].start_values
    angles = plant.get("theta", 0.0), plant.get("gamma", 0.0)
    table = {"fell": result.metrics["fell"], **comparison_metrics(result.columns, window, *angles)}
    return ControllerRun(controller, result.columns, result.metrics, table)


def compare(
    scenario_path: Path | str,
    controllers: list[str] | None = None,
    workers: int | None = None,
    fmu_dir: Path | str | None = None,
) -> tuple[Scenario, list[ControllerRun]]:
    """Run each controller on the scenario, ``workers`` processes at a time (default: cores).

    Raises
    ------
    ScenarioError
        For a bad scenario or an unknown controller id.
    """
    from pendulum3d.cosim.build import default_fmu_dir

    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    scenario = load_scenario(scenario_path, fmu_dir=fmu_dir)
    ids = controllers or default_controllers(scenario)
    for cid in ids:  # validates each id with the scenario's messages, builds its FMU
        load_scenario(scenario_path, controller=cid, fmu_dir=fmu_dir)
    workers = min(len(ids), workers or os.cpu_count() or 1)
    jobs = [(str(scenario_path), cid, fmu_dir) for cid in ids]
    if workers <= 1:
        runs = [_run_one(job) for job in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            runs = list(pool.map(_run_one, jobs))
    return scenario, runs


def format_table(runs: list[ControllerRun]) -> str:
    """The comparison as an aligned text table, one row per controller."""
    headers = ["controller"] + [header for _, header, _ in TABLE]
    rows = []
    for run in runs:
        row = [run.controller]
        for key, _, fmt in TABLE:
            value = run.table.get(key)
            row.append("-" if value is None else fmt.format(value))
        rows.append(row)
    widths = [max(len(r[i]) for r in [headers, *rows]) for i in range(len(headers))]
    lines = [
        "  ".join(
            h.rjust(w) if i else h.ljust(w)
            for i, (h, w) in enumerate(zip(headers, widths, strict=True))
        )
    ]
    for row in rows:
        lines.append(
            "  ".join(
                c.rjust(w) if i else c.ljust(w)
                for i, (c, w) in enumerate(zip(row, widths, strict=True))
            )
        )
    return "\n".join(lines)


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
            [(CONTROLLERS[run.controller].title, run.columns) for run in runs],
            staging,
            title=f"{scenario.name} (comparison)",
        )
    return Path(out_dir)
