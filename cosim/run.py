"""Run a scenario: build what is missing, couple the four FMUs, simulate, write results.

With ``write=True`` the recorded rows stream into the result files of a staging folder
(:class:`RunOutput`) while the run goes on; the metrics accumulate from the same stream
(:class:`pendulum3d.cosim.metrics.RunMetrics`) and the plots come from a bounded,
evenly decimated copy, so memory does not grow with the stop time.  The staging folder
is swapped in when the run ends, however it ends: complete, stopped early, or aborted
inside an FMU call by the master's watchdog (a second Ctrl-C, SIGTERM, SIGHUP, a call
beyond ``call_timeout``).
"""

from __future__ import annotations

import math
import sys
import time as wall_clock
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulum3d.controllers.registry import CONTROLLERS, controller_title
from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.kernels import warn_if_unpinned
from pendulum3d.cosim.master import CHUNK_ROWS, Master, MasterResult, StopInfo, output_names
from pendulum3d.cosim.metrics import (
    IncompleteRowsError,
    RunMetrics,
    compute_metrics,
    default_window_start,
    metrics_of_blocks,
)
from pendulum3d.cosim.realtime import Pacer, RealtimeOptions, realtime_settings
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.signals import deferred, reason_exit_code
from pendulum3d.cosim.system import assemble, column_order, fall_limits, remote_limits
from pendulum3d.cosim.watchdog import EXIT_TIMEOUT

#: The columns the metrics read.
METRIC_COLUMNS = (
    "time", "plant.psi", "plant.vartheta", "plant.x", "plant.y", "reference.r_x",
    "reference.r_y", "controller.V_x", "controller.V_y", "camera.psi", "camera.vartheta",
    "plant.lost_steps", "plant.psi_2", "plant.vartheta_2",
)  # fmt: skip


@dataclass
class RunResult:
    """Outcome of :func:`run_scenario`.

    Attributes
    ----------
    scenario : Scenario
    columns : dict
        ``time`` and ``instance.variable`` -> 1-D array (SI units): every recorded row
        with ``write=False``; with ``write=True`` the rows the plots were drawn from (every
        ``decimation``-th row, at most :data:`pendulum3d.cosim.results.PLOT_ROWS`).
    metrics : dict
        What metrics.json holds.
    stop : StopInfo or None
        Why the run ended early (None if it reached the stop time).
    out_dir : Path or None
        Where the files were written.
    profile : dict or None
        Seconds inside each instance's FMI calls and in the master (``profile=True``).
    log : LogSummary
        What the FMUs logged (all of it is in ``fmu.log`` when written) and the master's
        reports.
    decimation : int
        Row stride of ``columns`` (1: every recorded row).
    fmus : dict
        Instance -> the FMU that ran it, ``ModelIdentifier (file)``.
    """

    scenario: Scenario
    columns: dict[str, np.ndarray]
    metrics: dict
    stop: StopInfo | None
    out_dir: Path | None
    profile: dict | None
    log: object
    decimation: int = 1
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
    chunk_rows: int = CHUNK_ROWS,
    call_timeout: float | None = None,
    report: Callable[[RunResult], int] | None = None,
    realtime: RealtimeOptions | None = None,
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
        Write the result files, streaming (False: keep every row in memory instead, for
        studies and tests).
    chunk_rows : int
        Rows the master buffers before they go to the files.
    call_timeout : float, optional
        Wall-clock limit of one FMI call [s] (as ``--call-timeout``; overrides the
        scenario's ``call_timeout``).
    report : callable, optional
        If the run is ended at once by the master's watchdog (second Ctrl-C, SIGTERM,
        SIGHUP, ``call_timeout``), also inside an FMU call, the results so far are
        written and ``report(result)`` is called from the master's watchdog thread; it
        returns the exit code of the process, which then ends.
    realtime : RealtimeOptions, optional
        Pace the run by the wall clock (as ``--realtime``; default: the scenario's
        ``realtime`` section, else not paced); metrics.json gets a ``realtime`` block.

    Raises
    ------
    OutputError
        The results folder cannot be used, or the results would not fit its disk.
    """
    warn_if_unpinned()
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(
            scenario,
            controller=controller,
            stop_time=stop_time,
            algorithm=algorithm,
            fmu_dir=fmu_dir,
        )
    if call_timeout is not None:
        scenario.call_timeout = call_timeout
        scenario.document["call_timeout"] = call_timeout
    if realtime is None and scenario.realtime is not None:
        realtime = RealtimeOptions(**scenario.realtime)
    if not scenario.default_loop:
        return run_system(
            scenario, out_dir=out_dir, fmu_dir=fmu_dir, progress=progress, profile=profile,
            write=write, report=report, realtime=realtime,
        )  # fmt: skip
    info = CONTROLLERS.get(scenario.controller_id)  # None: a law or FMU of the user's
    if info is not None and info.problem != scenario.problem:
        print(
            f"warning: {scenario.source}: controller {info.id!r} is a {info.problem} "
            f"controller but the reference is a {scenario.problem} problem",
            file=sys.stderr,
        )
    specs, connections = assemble(scenario.components, our_fmus(scenario, fmu_dir), scenario.system)
    labels = fmu_labels(specs)

    def master(log=None) -> Master:
        return loop_master(scenario, specs, connections, log, chunk_rows)

    callback = None if progress is None else (lambda t: progress(t, scenario.stop_time))
    if not write:
        with paced(scenario, realtime) as pacer:
            result = master().run(
                scenario.stop_time, progress=callback, profile=profile, pace=pacer
            )
        columns = column_order(result.columns)
        metrics = run_metrics(
            scenario, columns, result.stop, result.steps, result.wall_time_s, result.profile
        )
        if pacer is not None:
            metrics["realtime"] = pacer.stats.report()
        return RunResult(
            scenario, columns, metrics, result.stop, None, result.profile, result.log, 1, labels
        )

    from pendulum3d.cosim.results import StagedFolder, check_free_space

    destination = Path(out_dir) if out_dir is not None else Path("results") / scenario.name
    rows = round(scenario.stop_time / scenario.output_interval) + 1
    check_free_space(destination, rows, len(output_names(specs)))
    staged = StagedFolder(destination, "written by cosim run\n")
    title = controller_title(scenario.controller_id) if plot else None
    output = RunOutput(staged.path, scenario, chunk_rows, title)

    def aborted(result: MasterResult) -> int:
        """From the watchdog: write what was recorded, swap it in, report."""
        run = output.finish(result, plot=False)
        run.out_dir = staged.commit()
        return _reported(run, report)

    try:
        with paced(scenario, realtime) as output.pacer:
            result = master(output.log).run(
                scenario.stop_time, progress=callback, profile=profile, sink=output,
                on_abort=aborted, pace=output.pacer,
            )  # fmt: skip
        with deferred():
            run = output.finish(result)
            run.out_dir = staged.commit()
        run.fmus = labels
    except BaseException:
        output.close()
        staged.discard()
        raise
    return run


def loop_master(
    scenario: Scenario,
    specs: list,
    connections: list,
    log: Callable | None = None,
    chunk_rows: int = CHUNK_ROWS,
    external: tuple[str, ...] = (),
) -> Master:
    """The master of a scenario's loop: its step, algorithm, recording interval, fall and
    remote limits, loop policy and call timeout, over ``specs`` and ``connections``
    (:func:`pendulum3d.cosim.system.assemble`); ``log`` and ``external`` as for
    :class:`pendulum3d.cosim.master.Master`."""
    return Master(
        specs,
        connections,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        limits=fall_limits(scenario.fall_limit, scenario.components)
        + remote_limits(scenario.components),
        log=log,
        algebraic_loops="delay" if scenario.system is None else scenario.system.algebraic_loops,
        chunk_rows=chunk_rows,
        call_timeout=scenario.call_timeout,
        external=external,
    )


class RunOutput:
    """The sink of a written run (:class:`pendulum3d.cosim.master.RowSink`): rows go to
    results.csv, results.mat, the streaming metrics and the plots' decimated copy; the
    FMUs' messages to fmu.log.

    Parameters
    ----------
    folder : Path
        The staging folder.
    scenario : Scenario
    chunk_rows : int
        HDF5 chunk length of results.mat.
    plot_title : str, optional
        Label of the run in the plots (None: no plots).
    """

    def __init__(self, folder: Path, scenario: Scenario, chunk_rows: int, plot_title=None):
        from pendulum3d.cosim.results import CsvWriter, Decimated, LogFile, MatWriter

        self.folder, self.scenario, self.plot_title = folder, scenario, plot_title
        self.csv = CsvWriter(folder / "results.csv")
        self.mat = MatWriter(folder / "results.mat", chunk_rows)
        self.plot = Decimated()
        self.log = LogFile(folder / "fmu.log")
        self.metrics: RunMetrics | None = None
        self.pacer: Pacer | None = None  # a paced run's: its block goes into metrics.json
        self.order = np.empty(0, dtype=np.intp)
        self.metric_index: dict[str, int] = {}

    def open(self, names: list[str], rows: int) -> None:
        ordered = list(column_order(dict.fromkeys(names)))
        position = {name: j for j, name in enumerate(names)}
        self.order = np.array([position[name] for name in ordered], dtype=np.intp)
        for writer in (self.csv, self.mat, self.plot):
            writer.open(ordered, rows)
        self.metric_index = {n: j for j, n in enumerate(ordered) if n in METRIC_COLUMNS}
        self.metrics = RunMetrics(
            rows,
            *metric_settings(self.scenario),
            "camera.psi" in names,
            self.scenario.output_interval,
        )

    def write(self, block: np.ndarray) -> None:
        block = block[:, self.order]  # one copy per block, in the order of the files
        self.csv.write(block)
        self.mat.write(block)
        self.plot.write(block)
        self.metrics.add({name: block[:, j] for name, j in self.metric_index.items()})

    def close(self) -> None:
        for writer in (self.csv, self.mat, self.log):
            writer.close()

    def finish(self, result: MasterResult, plot: bool = True) -> RunResult:
        """Close the files, write metrics.json and scenario.yaml, draw the plots."""
        from pendulum3d.cosim.results import mat_blocks, write_metadata

        self.close()
        try:
            measured = self.metrics.result()
        except IncompleteRowsError:  # stopped early: numpy's sums follow the actual count
            blocks = mat_blocks(self.folder / "results.mat", list(self.metric_index))
            measured = metrics_of_blocks(
                blocks,
                result.rows,
                *metric_settings(self.scenario),
                "camera.psi" in self.metric_index,
                self.scenario.output_interval,
            )
        metrics = metrics_json(
            self.scenario, measured, result.stop, result.steps, result.wall_time_s,
            result.profile,
        )  # fmt: skip
        if self.pacer is not None:
            metrics["realtime"] = self.pacer.stats.report()
        write_metadata(self.folder, metrics, self.scenario.document)
        columns = self.plot.columns()
        if plot and self.plot_title is not None and columns["time"].size:
            from pendulum3d.cosim.plots import plot_runs

            plot_runs([(self.plot_title, columns)], self.folder, title=self.scenario.name)
        return RunResult(
            self.scenario, columns, metrics, result.stop, None, result.profile, result.log,
            self.plot.stride,
        )  # fmt: skip


@contextmanager
def paced(scenario: Scenario, options: RealtimeOptions | None, start_time: float = 0.0):
    """The :class:`pendulum3d.cosim.realtime.Pacer` of a run (None: not paced), with the
    real-time settings applied and the garbage collector kept out while the block runs.

    A setting that is not permitted is reported on one line and the run goes on.
    """
    if options is None:
        yield None
        return
    n_steps = round((scenario.stop_time - start_time) / scenario.step)
    pacer = Pacer(scenario.step, n_steps, options)
    with realtime_settings(options) as (applied, refused), pacer.garbage_kept_out():
        if refused:
            print(
                f"cosim run: warning: real-time settings not applied: {'; '.join(refused)}; "
                "the run goes on",
                file=sys.stderr,
            )
        pacer.stats.settings = {**applied, "not_applied": refused}
        yield pacer


def our_fmus(scenario: Scenario, fmu_dir: Path | str | None = None) -> dict[str, Path]:
    """Our FMUs the scenario uses, built into ``fmu_dir`` if missing or stale."""
    components = list(scenario.components.values())
    if scenario.system is not None:
        components += scenario.system.components.values()
    ours = [c.model_identifier for c in components if c.fmu is None]
    return build_all(fmu_dir, only=ours)


def fmu_labels(instances) -> dict[str, str]:
    """Instance -> the FMU that ran it: ``ModelIdentifier (file)``."""
    from pendulum3d.cosim.fmu_archive import model_description

    return {
        spec.name: f"{model_description(spec.path).coSimulation.modelIdentifier} ({spec.path.name})"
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
    report: Callable[[RunResult], int] | None = None,
    realtime: RealtimeOptions | None = None,
) -> RunResult:
    """Run a system that is not the loop (``system.loop: none``, an SSP file), from the
    scenario's start time to its stop time.

    No closed-loop metrics and no plots: the metrics are the run's (stop, speed) and the
    FMUs that ran.  ``instances`` and ``connections`` default to the scenario's system.
    Written: results.csv and results.mat (String outputs included), metrics.json,
    scenario.yaml and fmu.log (empty when no FMU logged), also when the master's watchdog
    ends the run (a signal, ``call_timeout``; ``report`` as for :func:`run_scenario`).
    """
    from pendulum3d.cosim.results import LogFile, StagedFolder, write_csv, write_mat, write_metadata

    if instances is None:
        instances, connections = assemble({}, our_fmus(scenario, fmu_dir), scenario.system)
    labels = fmu_labels(instances)
    staged = log = None
    if write:
        destination = Path(out_dir) if out_dir is not None else Path("results") / scenario.name
        staged = StagedFolder(destination, "written by cosim run\n")
        log = LogFile(staged.path / "fmu.log")
    master = Master(
        instances,
        connections,
        step=scenario.step,
        algorithm=scenario.algorithm,
        output_interval=scenario.output_interval,
        algebraic_loops=scenario.system.algebraic_loops,
        log=log,
        call_timeout=scenario.call_timeout,
    )

    def finish(result: MasterResult) -> RunResult:
        """metrics.json and the files of ``result``, swapped in."""
        stop, wall_time = result.stop, result.wall_time_s
        simulated = result.steps * scenario.step
        if stop is not None and stop.kind == "fmu_terminated":
            simulated = stop.time - scenario.start_time
        metrics = {
            "scenario": scenario.name,
            "controller": None,
            "algorithm": scenario.algorithm,
            "fmus": labels,
            "completed": ended_as_meant(stop),
            "stop_reason": None if stop is None else stop.kind,
            "stop_message": None if stop is None else stop.message,
            "start_time_s": scenario.start_time,
            "simulated_time_s": simulated,
            "steps": result.steps,
            "wall_time_s": wall_time,
            "realtime_factor": simulated / wall_time if wall_time > 0 else math.inf,
        }
        if pacer is not None:
            metrics["realtime"] = pacer.stats.report()
        destination = None
        if staged is not None:
            log.close()
            write_csv(staged.path / "results.csv", result.columns)
            write_mat(staged.path / "results.mat", result.columns)
            write_metadata(staged.path, metrics, scenario.document)
            destination = staged.commit()
        return RunResult(
            scenario, result.columns, metrics, stop, destination, result.profile, result.log,
            1, labels,
        )  # fmt: skip

    def aborted(result: MasterResult) -> int:
        """From the watchdog: write what was recorded, swap it in, report."""
        return _reported(finish(result), report)

    callback = None if progress is None else (lambda t: progress(t, scenario.stop_time))
    pacer = None
    try:
        with paced(scenario, realtime, scenario.start_time) as pacer:
            result = master.run(
                scenario.stop_time, start_time=scenario.start_time, progress=callback,
                profile=profile, on_abort=aborted, pace=pacer,
            )  # fmt: skip
        return finish(result)
    except BaseException:
        if staged is not None:
            log.close()
            staged.discard()
        raise


def _reported(run: RunResult, report: Callable[[RunResult], int] | None) -> int:
    """The exit code of a run the master's watchdog ended, written: ``report``'s, or that
    of its stop (128 + the signal, or 1 for an FMI call beyond ``call_timeout``)."""
    if report is not None:
        return report(run)
    return reason_exit_code(run.stop.kind) or EXIT_TIMEOUT


def ended_as_meant(stop: StopInfo | None) -> bool:
    """Whether a run ended as its FMUs meant it: at the stop time, or where an FMU asked
    to end (``fmu_terminated``)."""
    return stop is None or stop.kind == "fmu_terminated"


def metric_settings(scenario: Scenario) -> tuple[float, float, float]:
    """``(window_start, theta, gamma)`` of the scenario's metrics."""
    window_start = scenario.window_start
    if window_start is None:
        window_start = default_window_start(scenario.stop_time, scenario.problem)
    plant = scenario.components["plant"].start_values
    return window_start, plant.get("theta", 0.0), plant.get("gamma", 0.0)


def run_metrics(
    scenario: Scenario,
    columns: dict[str, np.ndarray],
    stop: StopInfo | None,
    steps: int,
    wall_time: float,
    profile: dict[str, float] | None = None,
) -> dict:
    """metrics.json of a run from its recorded columns (:func:`metrics_json`).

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
    measured = compute_metrics(
        columns, *metric_settings(scenario), interval=scenario.output_interval
    )
    return metrics_json(scenario, measured, stop, steps, wall_time, profile)


def metrics_json(
    scenario: Scenario,
    measured: dict,
    stop: StopInfo | None,
    steps: int,
    wall_time: float,
    profile: dict[str, float] | None = None,
) -> dict:
    """metrics.json of a run: the stop, the closed-loop metrics ``measured`` (of
    :func:`pendulum3d.cosim.metrics.compute_metrics`) and the speed.

    ``stop_reason`` is the kind of stop (``limit``, ``nan``, ``fmu_error``,
    ``fmu_terminated`` (an FMU asked to end: a complete run), ``interrupted``,
    ``aborted``, ``terminated``, ``hangup``, ``fmu_timeout``, ``output_error``,
    ``deadline`` (a paced run's overruns), ``remote_lost``; None for a complete run) and
    ``stop_message`` says what happened.
    """
    fell = stop is not None and stop.kind == "limit"
    simulated = steps * scenario.step
    metrics = {
        "scenario": scenario.name,
        "controller": scenario.controller_id,
        "algorithm": scenario.algorithm,
        "fell": fell,
        "fall_time_s": stop.time if fell else None,
        "completed": ended_as_meant(stop),
        "stop_reason": None if stop is None else stop.kind,
        "stop_message": None if stop is None else stop.message,
        "simulated_time_s": simulated,
        "steps": steps,
        **measured,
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

    def __init__(self, label: str, delay: float = 2.0, stream=None, lines: bool = False):
        # sys.stderr when the bar is made, not when this module was imported
        stream = sys.stderr if stream is None else stream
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
        """End the bar's line (once)."""
        if self.shown:
            self.shown = False
            self.stream.write("\n")
            self.stream.flush()
