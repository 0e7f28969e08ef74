"""Run a scenario: build what is missing, couple the four FMUs, simulate, write results."""

from __future__ import annotations

import math
import sys
import time as wall_clock
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.registry import CONTROLLERS
from cosim.build import build_all, default_fmu_dir
from cosim.master import InstanceSpec, Limit, Master, MasterResult, StopInfo
from cosim.metrics import compute_metrics, default_window_start
from cosim.scenario import Scenario, load_scenario, parameter_table
from cosim.system import CONNECTIONS, ORDER


@dataclass
class RunResult:
    """Outcome of :func:`run_scenario`.

    Attributes
    ----------
    scenario : Scenario
    columns : dict
        ``time`` and ``instance.variable`` -> 1-D array (SI units).
    metrics : dict
        What metrics.json holds.
    stop : StopInfo or None
        Why the run ended early (None if it reached the stop time).
    out_dir : Path or None
        Where the files were written.
    profile : dict or None
        Seconds inside each instance's FMI calls and in the master (``profile=True``).
    """

    scenario: Scenario
    columns: dict[str, np.ndarray]
    metrics: dict
    stop: StopInfo | None
    out_dir: Path | None
    profile: dict | None
    log: list


def system_instances(scenario: Scenario, fmu_paths: dict[str, Path]) -> list[InstanceSpec]:
    """The four instances in Gauss-Seidel order with the scenario's start values."""
    instances = []
    for name in ORDER:
        component = scenario.components[name]
        path = component.fmu or fmu_paths[component.model_identifier]
        values = dict(component.start_values)
        period = camera_period(component) if name == "camera" else None
        instances.append(InstanceSpec(name, Path(path), values, period))
    return instances


def camera_period(component) -> float | None:
    """The camera's communication period: its frame period, or the master step (None) when
    its latency is not a whole number of frames (e.g. with 6.2's 1 ms transfer delay), so
    that each measurement is published when it becomes visible; the values at the frame
    instants are the same either way."""
    values = dict(component.start_values)
    if component.fmu is None:
        table = parameter_table(component.model_identifier)
        for name in ("period", "delay", "transfer_delay"):
            if name in table:
                values.setdefault(name, table[name].default)
    period = values.get("period")
    if period is None:
        return None
    latency = values.get("delay", 0.0) + values.get("transfer_delay", 0.0)
    frames = latency / period
    return period if abs(frames - round(frames)) < 1e-9 else None


def run_scenario(
    scenario: Path | str | dict | Scenario,
    *,
    controller: str | None = None,
    stop_time: float | None = None,
    algorithm: str | None = None,
    out_dir: Path | str | None = None,
    plot: bool = False,
    fmu_dir: Path | str | None = None,
    progress: Callable[[float, float], None] | None = None,
    profile: bool = False,
    write: bool = True,
) -> RunResult:
    """Run a scenario through the FMUs and (optionally) write its result files.

    Parameters
    ----------
    scenario : path, dict or Scenario
        Scenario file, its content, or an already loaded scenario.
    controller, stop_time, algorithm : optional
        Overrides (as ``--controller``, ``--stop-time``, ``--algorithm``).
    out_dir : path, optional
        Results folder (default ``results/<scenario name>``).
    plot : bool
        Draw the PNG plots.
    fmu_dir : path, optional
        Where the FMUs are (built if missing or stale); default ``fmus/``.
    progress : callable, optional
        ``progress(simulated_time, stop_time)``.
    profile : bool
        Measure the time inside each FMU's calls and in the master.
    write : bool
        Write the result files (False for in-memory studies and tests).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(
            scenario, controller=controller, stop_time=stop_time, algorithm=algorithm
        )
    info = CONTROLLERS[scenario.controller_id]
    if info.problem != scenario.problem:
        print(
            f"warning: {scenario.source}: controller {info.id!r} is a {info.problem} "
            f"controller but the reference is a {scenario.problem} problem",
            file=sys.stderr,
        )
    ours = [c.model_identifier for c in scenario.components.values() if c.fmu is None]
    fmu_paths = build_all(fmu_dir if fmu_dir is not None else default_fmu_dir(), only=ours)
    limits = [
        Limit(f"plant.{angle}", scenario.fall_limit, "the pendulum fell")
        for angle in ("psi", "vartheta")
    ]
    master = Master(
        system_instances(scenario, fmu_paths),
        CONNECTIONS,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        limits=limits,
    )
    callback = None if progress is None else (lambda t: progress(t, scenario.stop_time))
    result = master.run(scenario.stop_time, progress=callback, profile=profile)
    result.columns = {  # plant, camera, controller, reference: the order of DESIGN.md
        name: values
        for group in ("time", "plant.", "camera.", "controller.", "reference.")
        for name, values in result.columns.items()
        if name == group or name.startswith(group)
    }
    metrics = run_metrics(scenario, result)
    destination = None
    if write:
        destination = Path(out_dir) if out_dir is not None else Path("results") / scenario.name
        from cosim.results import write_run

        plotter = None
        if plot:
            from cosim.plots import plot_runs

            def plotter(folder):
                plot_runs([(info.title, result.columns)], folder, title=scenario.name)

        write_run(destination, result.columns, metrics, scenario.document, plotter)
    return RunResult(
        scenario, result.columns, metrics, result.stop, destination, result.profile, result.log
    )


def run_metrics(scenario: Scenario, result: MasterResult) -> dict:
    """metrics.json of a run: the stop, the closed-loop metrics and the speed."""
    window_start = scenario.window_start
    if window_start is None:
        window_start = default_window_start(scenario.stop_time, scenario.problem)
    fell = result.stop is not None and result.stop.kind == "limit"
    plant = scenario.components["plant"].start_values
    theta, gamma = plant.get("theta", 0.0), plant.get("gamma", 0.0)
    metrics = {
        "scenario": scenario.name,
        "controller": scenario.controller_id,
        "algorithm": scenario.algorithm,
        "fell": fell,
        "fall_time_s": result.stop.time if fell else None,
        "completed": result.stop is None,
        "stop_reason": None if result.stop is None else result.stop.message,
        "simulated_time_s": result.simulated_time_s,
        "steps": result.steps,
        **compute_metrics(result.columns, window_start, theta, gamma),
        "wall_time_s": result.wall_time_s,
        "realtime_factor": (
            result.simulated_time_s / result.wall_time_s if result.wall_time_s > 0 else math.inf
        ),
    }
    if result.profile is not None:
        metrics["profile_us_per_step"] = {
            name: 1e6 * seconds / max(result.steps, 1) for name, seconds in result.profile.items()
        }
    return metrics


class ProgressBar:
    """A one-line progress bar on stderr, shown once a run has taken ``delay`` seconds."""

    def __init__(self, label: str, delay: float = 2.0, stream=sys.stderr):
        self.label, self.delay, self.stream = label, delay, stream
        self.started = wall_clock.perf_counter()
        self.shown = False

    def __call__(self, simulated: float, total: float) -> None:
        elapsed = wall_clock.perf_counter() - self.started
        if elapsed < self.delay or not self.stream.isatty():
            return
        self.shown = True
        fraction = min(1.0, simulated / total)
        width = 30
        filled = int(width * fraction)
        remaining = elapsed * (1.0 - fraction) / fraction if fraction > 0 else math.inf
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
            f"{100 * fraction:5.1f}%  t = {simulated:7.2f} / {total:g} s  "
            f"ETA {remaining:4.0f} s "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
