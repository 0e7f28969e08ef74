"""``cosim export SCENARIO --ssp FILE``: the scenario's system as an SSP 1.0 archive."""

from __future__ import annotations

import sys
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "export",
        help="write a scenario's system as an SSP 1.0 archive (runs in OSP libcosim)",
        description=(
            "Write the scenario's system (plant, camera, controller, reference) as an SSP 1.0 "
            "archive: the FMUs (built first if missing or stale), their connections, parameter "
            "bindings with the scenario's values (seed and designed gains included) and the "
            "master step in the default experiment (OSP annotation; the camera's period as its "
            "step size hint). OSP libcosim runs it as it is; being a Jacobi master, it agrees "
            "with `cosim run --algorithm jacobi`. Bad input exits 2."
        ),
        epilog="Example: cosim export scenarios/regulation.yaml --ssp regulation.ssp",
    )
    parser.add_argument(
        "scenario", type=Path, help="scenario YAML file, or the name of a shipped one"
    )
    parser.add_argument(
        "--ssp", type=Path, required=True, metavar="FILE", help="the .ssp archive to write"
    )
    parser.add_argument(
        "--controller",
        metavar="ID",
        help="controller id or law file.py:Class overriding the scenario's",
    )
    parser.add_argument("--stop-time", type=float, metavar="S", help="stop time [s]")
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.scenario import ScenarioError
    from pendulum3d.cosim.ssp import export_ssp

    if args.ssp.suffix != ".ssp":
        print(
            f"cosim export: error: --ssp {args.ssp}: the file name must end in .ssp",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.ssp.is_dir():
        print(f"cosim export: error: --ssp {args.ssp}: is a folder", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        path = export_ssp(
            args.scenario, args.ssp, controller=args.controller, stop_time=args.stop_time
        )
    except ScenarioError as error:
        print(f"cosim export: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {path}")
    return 0
