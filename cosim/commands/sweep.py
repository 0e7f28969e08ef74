"""``cosim sweep STUDY``: run a study over parameters, delays and controllers on Dask."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="run a study: a scenario over a grid and random samples of parameters, per controller",
        description=(
            "Run every case of a study file (the base scenario with the varied and sampled "
            "key paths set, for each controller) on Dask: a local cluster of worker "
            "processes, or an existing cluster (--scheduler). Each finished case is appended "
            "at once to cases.csv (and cases.jsonl) in the study folder; --resume runs only "
            "the cases not yet in it. A case that hangs past its timeout or whose process "
            "dies is recorded as timeout/error and the study goes on. At the end: "
            "summary.csv/.md, printed, and the plots. Ctrl-C, SIGTERM or SIGHUP stop it with the "
            "table as it is, the running cases recorded as interrupted, and the cluster's "
            "processes ended (exit 130, 143, 129); bad input exits 2 before anything runs. "
            "See docs/studies.md."
        ),
    )
    parser.add_argument(
        "study", type=Path, help="study YAML file (studies/delay_margin.yaml) or a shipped name"
    )
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="study folder (default: results/study-<name>)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask cluster (tcp://host:8786) instead of a local one",
    )
    parser.add_argument(
        "--resume", action="store_true", help="run only the cases not yet in the folder's table"
    )
    parser.add_argument("--no-plot", action="store_true", help="do not draw the PNG plots")
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim import signals
    from pendulum3d.cosim.results import OutputError
    from pendulum3d.cosim.scenario import ScenarioError
    from pendulum3d.cosim.study.spec import load_study
    from pendulum3d.cosim.sweep import run_study

    started = time.perf_counter()
    try:
        if args.workers is not None and args.workers < 1:
            raise ScenarioError("command line", "--workers", args.workers, "a whole number >= 1")
        study = load_study(args.study)
        print(
            f"{study.name}: {len(study.cases)} cases ({len(study.controllers)} controllers), "
            f"resolved in {time.perf_counter() - started:.1f} s",
            file=sys.stderr,
        )
        result = run_study(
            study,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            plot=not args.no_plot,
        )
    except (ScenarioError, OutputError) as error:
        print(f"cosim sweep: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as stop:  # Ctrl-C, SIGTERM, SIGHUP (signals.Terminated)
        signum = signals.signal_of(stop)
        print(
            f"cosim sweep: {signals.describe(signum)}; the finished cases are in the table, "
            "the running ones recorded as interrupted, --resume runs the rest",
            file=sys.stderr,
        )
        return signals.exit_code(signum)
    print(
        f"{study.name}: {result.ran} cases run, {len(result.records)} in the table, "
        f"in {time.perf_counter() - started:.1f} s"
    )
    print(result.summary)
    print(f"results in {result.out_dir}/")
    return 0
