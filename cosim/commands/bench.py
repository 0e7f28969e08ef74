"""``cosim bench``: the master against OSP libcosim and a direct-call baseline."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    from pendulum3d.cosim.bench import add_arguments

    parser = subparsers.add_parser(
        "bench",
        help="benchmark our master against OSP libcosim and a direct-call baseline",
        description=(
            "Time circle_ramp (120 s, image camera, robust tracker) under our master (a), in "
            "OSP libcosim through the SSP export (b) and as direct calls without FMI (c); "
            "print wall times, real-time factors, their ratios and the cost per macro step "
            "per FMU and for the master, and write them as JSON."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.bench import run_from_arguments

    return run_from_arguments(args)
