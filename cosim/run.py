"""Run a scenario: build what is missing, couple the four FMUs, simulate, write results."""

from __future__ import annotations

import math
import sys
import time as wall_clock
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.master import Master, StopInfo
from pendulum3d.cosim.metrics import compute_metrics, default_window_start
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.system import (
    CONNECTIONS,
    column_order,
    fall_limits,
    instances_in_order,
)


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
            scenario,
            controller=controller,
            stop_time=stop_time,
            algorithm=algorithm,
            fmu_dir=fmu_dir,
        )
    info = CONTROLLERS[scenario.controller_id]
    if info.problem != scenario.problem:
        print(
            f"warning: {scenario.source}: controller {info.id!r} is a {info.problem} "
            f"controller but the reference is a {scenario.problem} problem",
            file=sys.stderr,
        )
    master = Master(
        instances_in_order(scenario.components, our_fmus(scenario, fmu_dir)),
        CONNECTIONS,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        limits=fall_limits(scenario.fall_limit),
    )
    callback = None if progress is None else (lambda t: progress(t, scenario.stop_time))
    result = master.run(scenario.stop_time, progress=callback, profile=profile)
    columns = column_order(result.columns)
    metrics = run_metrics(
        scenario, columns, result.stop, result.steps, result.wall_time_s, result.profile
    )
    destination = None
    if write:
        destination = Path(out_dir) if out_dir is not None else Path("results") / scenario.name
        from pendulum3d.cosim.results import write_run

        plotter = None
        if plot:
            from pendulum3d.cosim.plots import plot_runs

            def plotter(folder):
                plot_runs([(info.title, columns)], folder, title=scenario.name)

        write_run(destination, columns, metrics, scenario.document, plotter)
    return RunResult(
        scenario, columns, metrics, result.stop, destination, result.profile, result.log
    )


def our_fmus(scenario: Scenario, fmu_dir: Path | str | None = None) -> dict[str, Path]:
    """Our FMUs the scenario uses, built into ``fmu_dir`` if missing or stale."""
    ours = [c.model_identifier for c in scenario.components.values() if c.fmu is None]
    return build_all(fmu_dir, only=ours)


def run_metrics(
    scenario: Scenario,
    columns: dict[str, np.ndarray],
    stop: StopInfo | None,
    steps: int,
    wall_time: float,
    profile: dict[str, float] | None = None,
) -> dict:
    """metrics.json of a run: the stop, the closed-loop metrics and the speed.

    Parameters
    ----------
    scenario : Scenario
    columns : dict
        ``time`` and ``instance.variable`` -> 1-D array, as recorded.
    stop : StopInfo or None
        Why the run ended early.
    steps : int
        Macro steps taken.
    wall_time : float
        Wall time of the simulation loop [s].
    profile : dict, optional
        Seconds inside each instance's calls and in the master.
    """
    window_start = scenario.window_start
    if window_start is None:
        window_start = default_window_start(scenario.stop_time, scenario.problem)
    fell = stop is not None and stop.kind == "limit"
    plant = scenario.components["plant"].start_values
    theta, gamma = plant.get("theta", 0.0), plant.get("gamma", 0.0)
    simulated = steps * scenario.step
    metrics = {
        "scenario": scenario.name,
        "controller": scenario.controller_id,
        "algorithm": scenario.algorithm,
        "fell": fell,
        "fall_time_s": stop.time if fell else None,
        "completed": stop is None,
        "stop_reason": None if stop is None else stop.message,
        "simulated_time_s": simulated,
        "steps": steps,
        **compute_metrics(columns, window_start, theta, gamma),
        "wall_time_s": wall_time,
        "realtime_factor": simulated / wall_time if wall_time > 0 else math.inf,
    }
    if profile is not None:
        metrics["profile_us_per_step"] = {
            name: 1e6 * seconds / max(steps, 1) for name, seconds in profile.items()
        }
    return metrics


class ProgressBar:
    """A one-line progress bar on stderr, shown once a run has taken ``delay`` seconds.

    On a stream that is not a terminal nothing is drawn unless ``lines`` is set
    (``cosim run --progress``): then every report, about once per simulated second, is
    written as a plain line ``label: t = <simulated> / <total> s``, from the first one on,
    for logs and for a supervising process that waits for the loop to run.
    """

    def __init__(self, label: str, delay: float = 2.0, stream=sys.stderr, lines: bool = False):
        self.label, self.delay, self.stream = label, delay, stream
        self.lines = lines and not stream.isatty()
        self.started = wall_clock.perf_counter()
        self.shown = False

    def __call__(self, simulated: float, total: float) -> None:
        if self.lines:
            self.stream.write(f"{self.label}: t = {simulated:.2f} / {total:g} s\n")
            self.stream.flush()
            return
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
