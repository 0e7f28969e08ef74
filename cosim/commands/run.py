"""``cosim run SCENARIO``: simulate a scenario and write results, metrics and plots."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED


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
        help="controller id overriding the scenario's (see `cosim list`)",
    )
    parser.add_argument("--stop-time", type=float, metavar="S", help="simulated time [s]")
    parser.add_argument(
        "--algorithm",
        choices=("gauss-seidel", "jacobi"),
        help="coupling algorithm (default: the scenario's, gauss-seidel)",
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
    try:
        scenario = load_scenario(
            args.scenario,
            controller=args.controller,
            stop_time=args.stop_time,
            algorithm=args.algorithm,
        )
        if args.call_timeout is not None and not (
            math.isfinite(args.call_timeout) and args.call_timeout > 0
        ):
            raise ScenarioError("command line", "--call-timeout", args.call_timeout, "a number > 0")
        realtime = realtime_options(args, scenario.realtime)
        if args.out is not None:
            from pendulum3d.cosim.results import check_destination

            check_destination(args.out)
    except (ScenarioError, OutputError) as error:
        print(f"cosim run: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    bar = ProgressBar(f"{scenario.name}/{scenario.controller_id}", lines=args.progress)

    def report(result) -> int:
        bar.close()
        _print_summary(result)
        return exit_code(result)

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
        system = load_ssp(args.scenario, stop_time=args.stop_time, algorithm=args.algorithm)
        realtime = realtime_options(args, None)
        if args.out is not None:
            check_destination(args.out)
    except (ScenarioError, OutputError) as error:
        print(f"cosim run: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    bar = ProgressBar(system.scenario.name)
    with system:
        try:
            result = system.run(
                out_dir=args.out, progress=bar, profile=args.profile, realtime=realtime
            )
        finally:
            bar.close()
    _print_summary(result)
    return exit_code(result)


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
    """0 for a complete run or a fallen pendulum, 130 for Ctrl-C, 1 for a failure."""
    if result.stop is None or result.metrics.get("fell"):
        return 0
    return EXIT_INTERRUPTED if result.stop.kind in ("interrupted", "aborted") else EXIT_FAILED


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
    if result.stop is not None:
        prefix = "warning" if m.get("fell") else "error"
        print(
            f"cosim run: {prefix}: {result.stop.message}; results up to then are kept",
            file=sys.stderr,
        )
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
    if result.profile is not None:
        parts = ", ".join(f"{k} {v:.1f}" for k, v in m["profile_us_per_step"].items())
        print(f"  µs per macro step: {parts}")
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
