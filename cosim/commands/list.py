"""``cosim list``: the controllers, the FMUs and the shipped scenarios."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "list",
        help="list the controllers (ids for --controller) and the FMUs",
        description="List the controller ids, their thesis sections and problems, and the FMUs.",
    )
    parser.set_defaults(main=main)


def main(args) -> int:
    from pendulum3d.controllers.registry import CONTROLLERS
    from pendulum3d.cosim.build import default_fmu_dir
    from pendulum3d.fmus.catalogue import FMUS

    print("controllers (id, thesis section, problem, FMU):")
    for info in CONTROLLERS.values():
        print(f"  {info.id:28s} {info.section:8s} {info.problem:10s} {info.model_identifier}.fmu")
    print(f"FMUs (in {default_fmu_dir()}):")
    for identifier, source in FMUS.items():
        print(f"  {identifier + '.fmu':32s} from fmus/{identifier}/{source.shell}")
    return 0
