"""``cosim build``: build every FMU into fmus/ (skipping those that are up to date)."""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "build",
        help="build the FMUs into fmus/ (only missing or stale ones)",
        description=(
            "Build every FMU (plant, camera, reference, the eight controllers) with pythonfmu. "
            "An FMU whose sources have not changed since its build is skipped."
        ),
    )
    parser.add_argument("--force", action="store_true", help="rebuild every FMU")
    parser.add_argument("--out", type=Path, metavar="DIR", help="destination (default: fmus/)")
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.cosim.build import build_all

    def report(identifier: str, path: Path, rebuilt: bool) -> None:
        print(f"{'built  ' if rebuilt else 'current'} {path}")

    paths = build_all(args.out, force=args.force, report=report)
    print(f"{len(paths)} FMUs in {next(iter(paths.values())).parent}")
    return 0
