"""``cosim compare SCENARIO``: run several controllers and overlay them as in the thesis."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT, EXIT_FAILED


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "compare",
        help="run several controllers on a scenario and compare them (table + plots)",
        description=(
            "Run the controllers (default: all designed for the scenario's problem) on the "
            "scenario, in parallel worker processes (the study engine of `cosim sweep` on a "
            "local Dask cluster), overlay them in the thesis's figure layout "
            "(angles, x, y, control signals, xy path against the reference) and print and "
            "write a table of metrics per controller: max angles, overshoot, settling time, "
            "peak voltages, RMS tracking error."
        ),
    )
    parser.add_argument(
        "scenario", type=Path, help="scenario YAML file, or the name of a shipped one"
    )
    parser.add_argument(
        "--controllers",
        metavar="A,B,...",
        help="comma-separated controller ids (see `cosim list`) or laws file.py:Class "
        "(docs/own-controller.md); default: the scenario's law, then those of its problem",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default: results/compare-<scenario name>)",
    )
    parser.add_argument(
        "--jobs", type=int, metavar="N", help="parallel processes (default: the number of cores)"
    )
    parser.add_argument(
        "--animate",
        action="store_true",
        help="also write animation.mp4 (.gif without imageio-ffmpeg): the controllers side by "
        "side on one clock",
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.compare import CompareError, compare, format_table, write_comparison
    from pendulum3d.cosim.results import OutputError, check_destination
    from pendulum3d.cosim.scenario import ScenarioError

    controllers = None
    if args.controllers:
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    started = time.perf_counter()
    try:
        if args.out is not None:
            check_destination(args.out)
        if args.jobs is not None and args.jobs < 1:
            raise ScenarioError("command line", "--jobs", args.jobs, "a whole number >= 1")
        scenario, runs = compare(args.scenario, controllers, workers=args.jobs)
        out = args.out or Path("results") / f"compare-{scenario.name}"
        write_comparison(out, scenario, runs)
    except (ScenarioError, OutputError) as error:
        print(f"cosim compare: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CompareError as error:
        print(f"cosim compare: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{scenario.name}: {len(runs)} controllers in {time.perf_counter() - started:.1f} s")
    print(format_table(runs))
    for run in runs:
        if run.metrics["stop_message"]:
            print(f"  {run.controller}: {run.metrics['stop_message']}", file=sys.stderr)
    if args.animate:
        from pendulum3d.cosim.animate import animate_comparison
        from pendulum3d.cosim.commands.animate import with_progress

        animation = with_progress(
            f"animating {out}",
            lambda progress: animate_comparison(out, scenario, runs, progress=progress),
        )
        print(f"animation in {animation}")
    print(f"results in {out}/")
    return 0
