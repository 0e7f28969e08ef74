"""``cosim run SCENARIO``: simulate a scenario and write results, metrics and plots."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT, EXIT_FAILED


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "run",
        help="simulate a scenario (results.csv, results.mat, metrics.json, plots)",
        description=(
            "Run the closed loop of a scenario file through the FMUs (built first if missing "
            "or stale) and write results.csv, results.mat (MAT-file v7.3), metrics.json, "
            "fmu.log, the resolved scenario.yaml and PNG plots into the results folder; the "
            "rows stream to the files as the run goes on. A pendulum that falls ends the run "
            "early with a warning (exit 0); an FMU error, a NaN or an FMU call beyond "
            "--call-timeout ends it with the results so far (exit 1); Ctrl-C stops it at the "
            "next safe point and a second Ctrl-C at once, also inside an FMU call (exit 130); "
            "SIGTERM (exit 143) and SIGHUP (129) stop it at once, with the results so far; "
            "bad input, or results that would not fit the disk, exit 2."
        ),
    )
    parser.add_argument(
        "scenario",
        type=Path,
        help=(
            "scenario YAML file (scenarios/circle_ramp.yaml), a shipped one's name, or an "
            "SSP 1.0 archive (FILE.ssp, docs/systems.md)"
        ),
    )
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="results folder (default: results/<scenario name>)"
    )
    parser.add_argument(
        "--controller",
        metavar="ID",
        help="controller id overriding the scenario's (see `cosim list`), or a law "
        "file.py:Class (docs/own-controller.md)",
    )
    parser.add_argument("--stop-time", type=float, metavar="S", help="simulated time [s]")
    parser.add_argument(
        "--algorithm",
        choices=("gauss-seidel", "jacobi"),
        help="coupling algorithm (default: the scenario's, gauss-seidel)",
    )
    parser.add_argument(
        "--output-interval",
        type=float,
        metavar="S",
        help="recording interval [s] of an SSP file's run, a whole multiple of its step "
        "(default: 10 ms, or the step when it is longer; a scenario sets output_interval)",
    )
    parser.add_argument(
        "--call-timeout",
        type=float,
        metavar="S",
        help="wall-clock limit of one FMI call [s]: a call that takes longer ends the run "
        "with the results so far (default: the scenario's call_timeout, none)",
    )
    parser.add_argument("--no-plot", action="store_true", help="do not draw the PNG plots")
    parser.add_argument(
        "--animate",
        action="store_true",
        help="also write animation.mp4 (animation.gif without imageio-ffmpeg), as `cosim animate`",
    )
    parser.add_argument(
        "--progress",
        action="store_true",
        help="on a stderr that is not a terminal (a log, a pipe), print the progress as plain "
        "lines 'NAME/CONTROLLER: t = T / STOP s' about once per simulated second",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="report the time per macro step inside each FMU and in the master",
    )
    paced = parser.add_argument_group(
        "real time", "pace the run by the wall clock (docs/realtime.md)"
    )
    paced.add_argument(
        "--realtime",
        type=float,
        nargs="?",
        const=1.0,
        metavar="FACTOR",
        help="macro step k starts at k h / FACTOR after the first (default FACTOR 1: real "
        "time; the scenario's realtime.factor if it has one); metrics.json gets a realtime "
        "block: lateness of the step starts, overruns, drift",
    )
    paced.add_argument(
        "--realtime-strict",
        type=int,
        metavar="N",
        help="stop a paced run after N overruns in a row (stop_reason: deadline, exit 1)",
    )
    paced.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="run the paced loop at SCHED_FIFO priority N (1-99) where permitted",
    )
    paced.add_argument("--cpu", type=int, metavar="K", help="run the paced loop on CPU K only")
    paced.add_argument(
        "--keep-gc",
        action="store_true",
        help="leave Python's garbage collector as it is in a paced run (by default it is "
        "frozen and collected at safe points), to measure its effect",
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.results import OutputError
    from pendulum3d.cosim.run import ProgressBar, run_scenario
    from pendulum3d.cosim.scenario import ScenarioError, load_scenario

    if args.scenario.suffix == ".ssp":
        return _run_ssp(args)
    if args.output_interval is not None:
        print(
            "cosim run: error: --output-interval: only for an SSP file (a scenario sets "
            "output_interval)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        scenario = load_scenario(
            args.scenario,
            controller=args.controller,
            stop_time=args.stop_time,
            algorithm=args.algorithm,
        )
        _check_call_timeout(args.call_timeout)
        realtime = realtime_options(args, scenario.realtime)
        if args.out is not None:
            from pendulum3d.cosim.results import check_destination

            check_destination(args.out)
    except (ScenarioError, OutputError) as error:
        print(f"cosim run: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    bar = ProgressBar(f"{scenario.name}/{scenario.controller_id}", lines=args.progress)
    report = _reporter(bar, animate=args.animate)
    try:
        result = run_scenario(
            scenario,
            out_dir=args.out,
            plot=not args.no_plot,
            progress=bar,
            profile=args.profile,
            call_timeout=args.call_timeout,
            report=report,
            realtime=realtime,
        )
    except (ScenarioError, OutputError) as error:
        bar.close()
        print(f"cosim run: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return report(result)


def _run_ssp(args) -> int:
    """``cosim run FILE.ssp``: the archive's system in our master (no loop metrics)."""
    from pendulum3d.cosim.results import OutputError, check_destination
    from pendulum3d.cosim.run import ProgressBar
    from pendulum3d.cosim.scenario import ScenarioError
    from pendulum3d.cosim.ssp_import import load_ssp

    if args.controller is not None:
        print("cosim run: error: --controller: not for an SSP file", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        _check_call_timeout(args.call_timeout)
        system = load_ssp(
            args.scenario, stop_time=args.stop_time, algorithm=args.algorithm,
            output_interval=args.output_interval,
        )  # fmt: skip
        realtime = realtime_options(args, None)
        if args.out is not None:
            check_destination(args.out)
    except (ScenarioError, OutputError) as error:
        print(f"cosim run: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.call_timeout is not None:
        system.scenario.call_timeout = args.call_timeout
        system.scenario.document["call_timeout"] = args.call_timeout
    bar = ProgressBar(system.scenario.name, lines=args.progress)

    report = _reporter(bar)
    with system:
        try:
            result = system.run(
                out_dir=args.out, progress=bar, profile=args.profile, report=report,
                realtime=realtime,
            )  # fmt: skip
        finally:
            bar.close()
    return report(result)


def _check_call_timeout(value: float | None) -> None:
    """ScenarioError unless ``--call-timeout`` is absent or a number > 0."""
    from pendulum3d.cosim.scenario import ScenarioError

    if value is not None and not (math.isfinite(value) and value > 0):
        raise ScenarioError("command line", "--call-timeout", value, "a number > 0")


def _reporter(bar, animate: bool = False):
    """``report(result)``: the progress bar closed, the summary printed, the animation
    written (``--animate``, after a run that completed or fell), the exit code; at the end
    of a run, or from the master's watchdog when it ends one at once."""

    def report(result) -> int:
        bar.close()
        _print_summary(result)
        code = exit_code(result)
        if animate and code == 0 and result.out_dir is not None:
            from pendulum3d.cosim.commands.animate import animate_results

            animate_results(result.out_dir)
        return code

    return report


def realtime_options(args, section: dict | None):
    """The pacing the command line and the scenario's ``realtime`` section ask for (the
    command line wins), or None; ScenarioError for a bad option."""
    from pendulum3d.cosim.realtime import RealtimeOptions
    from pendulum3d.cosim.scenario import ScenarioError

    usable = sorted(os.sched_getaffinity(0))
    cpus = ", ".join(map(str, usable))
    checks = (
        ("--realtime", args.realtime, "a number > 0", lambda v: math.isfinite(v) and v > 0),
        ("--realtime-strict", args.realtime_strict, "a whole number >= 1", lambda v: v >= 1),
        ("--rt-priority", args.rt_priority, "a whole number 1-99", lambda v: 1 <= v <= 99),
        ("--cpu", args.cpu, f"a CPU of this process ({cpus})", lambda v: v in usable),
    )
    for option, value, allowed, valid in checks:
        if value is not None and not valid(value):
            raise ScenarioError("command line", option, value, allowed)
    if args.realtime is None and section is None:
        others = [o for o, v, _, _ in checks[1:] if v is not None] + (
            ["--keep-gc"] if args.keep_gc else []
        )
        if others:
            raise ScenarioError("command line", others[0], "given", "only with --realtime")
        return None
    section = section or {}
    return RealtimeOptions(
        factor=args.realtime if args.realtime is not None else section.get("factor", 1.0),
        strict=args.realtime_strict if args.realtime_strict is not None else section.get("strict"),
        collect_garbage=not args.keep_gc,
        rt_priority=args.rt_priority,
        cpu=args.cpu,
    )


def exit_code(result) -> int:
    """0 for a complete run, one an FMU asked to end, or a fallen pendulum; 128 + the
    signal for a run a signal stopped (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), 1 for a
    failure."""
    from pendulum3d.cosim.signals import reason_exit_code

    if result.metrics["completed"] or result.metrics.get("fell"):
        return 0
    return reason_exit_code(result.stop.kind) or EXIT_FAILED


def _print_summary(result) -> None:
    m = result.metrics
    ran = "system" if m["controller"] is None else f"controller {m['controller']}"
    print(
        f"{m['scenario']}: {ran} ({m['algorithm']}), "
        f"{m['simulated_time_s']:.3f} s simulated in {m['wall_time_s']:.2f} s "
        f"({m['realtime_factor']:.1f}x real time)"
    )
    labels = result.fmus
    if m["controller"] is not None and "controller" in labels:
        print(f"  controller FMU: {labels['controller']}")
    elif m["controller"] is None:
        print("  FMUs: " + ", ".join(f"{name} {label}" for name, label in labels.items()))
    lines = result.log.lines()
    if lines:
        where = f" (all of them in {result.out_dir}/fmu.log)" if result.out_dir else ""
        print(f"cosim run: the FMUs logged{where}:", file=sys.stderr)
        for line in lines:
            print(f"  {line}", file=sys.stderr)
    if result.stop is not None and result.stop.kind == "fmu_terminated":
        print(f"cosim run: note: {result.stop.message}", file=sys.stderr)
    elif result.stop is not None:
        prefix = "warning" if m.get("fell") else "error"
        print(
            f"cosim run: {prefix}: {result.stop.message}; results up to then are kept",
            file=sys.stderr,
        )
    if result.profile is not None:
        per_step = {k: 1e6 * v / max(m["steps"], 1) for k, v in result.profile.items()}
        print("  µs per macro step: " + ", ".join(f"{k} {v:.1f}" for k, v in per_step.items()))
    if m["controller"] is None:
        _print_realtime(m)
        if result.out_dir is not None:
            print(f"  results in {result.out_dir}/")
        return
    print(
        f"  max |psi| {m['max_abs_psi_deg']:.3f} deg, "
        f"max |vartheta| {m['max_abs_vartheta_deg']:.3f} deg, "
        f"max |V_x| {m['max_abs_V_x']:.3f} V, max |V_y| {m['max_abs_V_y']:.3f} V"
    )
    if m.get("rms_tracking_error_window_m") is not None:
        print(
            f"  from t = {m['window_start_s']:g} s: RMS psi {m['rms_psi_window_deg']:.4f} deg, "
            f"RMS vartheta {m['rms_vartheta_window_deg']:.4f} deg, RMS tracking error "
            f"{1e3 * m['rms_tracking_error_window_m']:.3f} mm"
        )
    _print_realtime(m)
    if result.out_dir is not None:
        print(f"  results in {result.out_dir}/")


def _print_realtime(metrics: dict) -> None:
    """A paced run's summary line, and a warning if it did not keep up."""
    from pendulum3d.cosim.realtime import summary_line

    block = metrics.get("realtime")
    if block is None:
        return
    print(summary_line(block))
    if block["overruns"]:
        print(
            f"cosim run: warning: {block['overruns']} of {block['steps']} macro steps overran "
            f"their deadline (longest run {block['longest_overrun_run']}): this machine did not "
            f"keep up at realtime factor {block['factor']:g}",
            file=sys.stderr,
        )
