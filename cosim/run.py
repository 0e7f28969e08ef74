"""Run a scenario: build what is missing, couple the four FMUs, simulate, write results."""

from __future__ import annotations

import math
import sys
import time as wall_clock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.master import Master, StopInfo
from pendulum3d.cosim.metrics import compute_metrics, default_window_start
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.system import assemble, column_order, fall_limits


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
    log : list of LogMessage
        The FMUs' warnings and errors and the master's reports.
    fmus : dict
        Instance -> the FMU that ran it, ``ModelIdentifier (file)``.
    """

    scenario: Scenario
    columns: dict[str, np.ndarray]
    metrics: dict
    stop: StopInfo | None
    out_dir: Path | None
    profile: dict | None
    log: list
    fmus: dict = field(default_factory=dict)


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
    if not scenario.default_loop:
        return run_system(
            scenario, out_dir=out_dir, fmu_dir=fmu_dir, progress=progress, profile=profile,
            write=write,
        )  # fmt: skip
    info = CONTROLLERS[scenario.controller_id]
    if info.problem != scenario.problem:
        print(
            f"warning: {scenario.source}: controller {info.id!r} is a {info.problem} "
            f"controller but the reference is a {scenario.problem} problem",
            file=sys.stderr,
        )
    instances, connections = assemble(
        scenario.components, our_fmus(scenario, fmu_dir), scenario.system
    )
    master = Master(
        instances,
        connections,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        limits=fall_limits(scenario.fall_limit),
        algebraic_loops="delay" if scenario.system is None else scenario.system.algebraic_loops,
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
        scenario, columns, metrics, result.stop, destination, result.profile, result.log,
        fmu_labels(instances),
    )  # fmt: skip


def our_fmus(scenario: Scenario, fmu_dir: Path | str | None = None) -> dict[str, Path]:
    """Our FMUs the scenario uses, built into ``fmu_dir`` if missing or stale."""
    components = list(scenario.components.values())
    if scenario.system is not None:
        components += scenario.system.components.values()
    ours = [c.model_identifier for c in components if c.fmu is None]
    return build_all(fmu_dir, only=ours)


def fmu_labels(instances) -> dict[str, str]:
    """Instance -> the FMU that ran it: ``ModelIdentifier (file)``."""
    import fmpy

    return {
        spec.name: f"{fmpy.read_model_description(str(spec.path)).coSimulation.modelIdentifier}"
        f" ({spec.path.name})"
        for spec in instances
    }


def run_system(
    scenario: Scenario,
    *,
    out_dir: Path | str | None = None,
    fmu_dir: Path | str | None = None,
    progress: Callable[[float, float], None] | None = None,
    profile: bool = False,
    write: bool = True,
    instances=None,
    connections=None,
    start_time: float = 0.0,
) -> RunResult:
    """Run a system that is not the loop (``system.loop: none``, an SSP file).

    No closed-loop metrics and no plots: the metrics are the run's (stop, speed) and the
    FMUs that ran.  ``instances`` and ``connections`` default to the scenario's system.
    """
    if instances is None:
        instances, connections = assemble({}, our_fmus(scenario, fmu_dir), scenario.system)
    master = Master(
        instances,
        connections,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        algebraic_loops=scenario.system.algebraic_loops,
    )
    callback = None if progress is None else (lambda t: progress(t, scenario.stop_time))
    result = master.run(
        scenario.stop_time, start_time=start_time, progress=callback, profile=profile
    )
    stop, wall_time = result.stop, result.wall_time_s
    simulated = result.steps * scenario.step
    metrics = {
        "scenario": scenario.name,
        "controller": None,
        "algorithm": scenario.algorithm,
        "fmus": fmu_labels(instances),
        "completed": stop is None,
        "stop_reason": None if stop is None else stop.message,
        "simulated_time_s": simulated,
        "steps": result.steps,
        "wall_time_s": wall_time,
        "realtime_factor": simulated / wall_time if wall_time > 0 else math.inf,
    }
    destination = None
    if write:
        destination = Path(out_dir) if out_dir is not None else Path("results") / scenario.name
        from pendulum3d.cosim.results import write_run

        write_run(destination, result.columns, metrics, scenario.document)
    return RunResult(
        scenario, result.columns, metrics, stop, destination, result.profile, result.log,
        metrics["fmus"],
    )  # fmt: skip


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
