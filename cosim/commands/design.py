"""``cosim design [ID] [--json]``: the designed matrices of each controller."""

from __future__ import annotations

import json
import sys

import numpy as np

from pendulum3d.cosim.commands import EXIT_BAD_INPUT


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "design",
        help="print the designed gains (K, L, K_r, K_eta, P, ...) of the controllers",
        description=(
            "Run each controller's design from the thesis's stated weights (python-control / "
            "SciPy) and print every designed matrix under its name, as baked into the FMU's "
            "parameters. With --json: one JSON object keyed by controller id."
        ),
    )
    parser.add_argument(
        "controller", nargs="?", metavar="ID", help="controller id (default: all; see `cosim list`)"
    )
    parser.add_argument("--json", action="store_true", help="emit one JSON object")
    parser.set_defaults(main=main)


def designs(ids) -> dict[str, dict]:
    """Controller id -> {name: matrix or float} from its design function."""
    from pendulum3d.controllers.registry import CONTROLLERS

    return {controller_id: CONTROLLERS[controller_id].design() for controller_id in ids}


def _jsonable(value):
    if np.isscalar(value):
        return float(value) if not isinstance(value, str) else value
    return np.asarray(value, dtype=float).tolist()


def main(args) -> int:
    from pendulum3d.controllers.registry import CONTROLLERS

    if args.controller is not None and args.controller not in CONTROLLERS:
        print(
            f"cosim design: error: controller {args.controller!r} is not allowed: "
            f"one of {', '.join(CONTROLLERS)}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    ids = [args.controller] if args.controller else list(CONTROLLERS)
    results = designs(ids)
    if args.json:
        payload = {
            cid: {name: _jsonable(value) for name, value in named.items()}
            for cid, named in results.items()
        }
        json.dump(payload, sys.stdout, indent=1)
        print()
        return 0
    with np.printoptions(precision=5, suppress=True, linewidth=110):
        for cid, named in results.items():
            info = CONTROLLERS[cid]
            print(f"== {cid} ({info.title}, thesis {info.section}) ==")
            for name, value in named.items():
                if np.isscalar(value):
                    print(f"{name} = {value:.6g}")
                else:
                    matrix = np.atleast_2d(np.asarray(value, dtype=float))
                    print(f"{name} {matrix.shape[0]}x{matrix.shape[1]} =")
                    print(matrix)
            print()
    return 0
