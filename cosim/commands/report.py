"""``cosim report RESULTS_DIR``: one self-contained report.html of a results folder."""

from __future__ import annotations

import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write report.html of a run, comparison or study folder (self-contained)",
        description=(
            "Write one HTML page of a results folder that opens offline in any browser: for "
            "a run the scenario, how it ended, the metrics, the thesis's figure views, the "
            "animation if the folder has one (`cosim animate`) and the FMUs used (model "
            "identifier, version, SHA-256); for a comparison or a study the summary table "
            "and the plots. Images and video are embedded; nothing is fetched."
        ),
    )
    parser.add_argument(
        "results", type=Path, metavar="RESULTS_DIR", help="a folder of cosim run/compare/sweep"
    )
    parser.add_argument(
        "--out", type=Path, metavar="FILE", help="the page (default RESULTS_DIR/report.html)"
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.report import ReportError, write_report

    try:
        out = write_report(args.results, args.out)
    except ReportError as error:
        print(f"cosim report: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"report in {out}")
    return 0
