"""``cosim calibrate [--json] [--plot FILE]``: the camera calibration of thesis 5.1.

Prints a table like Table 5.1 and the MSEs (:mod:`pendulum3d.camera.report`).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from pendulum3d.cosim.commands import EXIT_BAD_INPUT
from pendulum3d.plant.model import MAX_INCLINATION


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="run the camera calibration of thesis 5.1 and print a table like Table 5.1",
        description=(
            "Calibrate the simulated camera as in thesis 5.1: render the 7x7 circle pattern "
            "(+-7.5 cm, 2.5 cm pitch) at ball level, detect the circle centres, translate "
            "them by (5.6)/(5.7) and fit the 8 unknowns of (5.3)/(5.4) by non-linear least "
            "squares (scipy), cross-checked against cv2.findHomography. Prints No., X, "
            "X-hat, diff, Y, Y-hat, diff for the 49 points and the MSEs (Table 5.1: "
            "5.53e-8 and 6.77e-8 m^2). Camera defaults: docs/camera.md."
        ),
    )
    parser.add_argument("--json", action="store_true", help="emit one JSON object")
    parser.add_argument("--plot", metavar="FILE", help="save a PNG of the pattern and errors")
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        help="take the camera (and seed) of this scenario, e.g. scenarios/tilted.yaml",
    )
    parser.add_argument("--seed", type=int, help="noise and print-error seed (default 1)")
    for name, what in (
        ("alpha", "table inclination about Y_0"),
        ("beta", "table inclination about X_1"),
        ("theta", "camera inclination about Y_0"),
        ("gamma", "camera inclination about X"),
    ):
        parser.add_argument(
            f"--{name}-deg", type=float, metavar="DEG", help=f"{what} [deg] (default 0)"
        )
    parser.add_argument(
        "--pattern-error", type=float, metavar="M", help="print error std of the pattern [m]"
    )
    parser.add_argument("--k1", type=float, help="radial lens distortion coefficient")
    parser.set_defaults(main=main)


def _error(message: str) -> int:
    print(f"cosim calibrate: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _scenario_camera(path: str) -> dict:
    """Camera parameters set by a scenario file (FMU names are CameraParameters fields)."""
    from dataclasses import fields

    from pendulum3d.camera.config import CameraParameters
    from pendulum3d.cosim.scenario import load_scenario

    start_values = load_scenario(path).components["camera"].start_values
    return {  # the FMU holds seed, sizes and translate as Reals
        field.name: type(field.default)(start_values[field.name])
        for field in fields(CameraParameters)
        if field.name in start_values
    }


def _parameters(args):
    from pendulum3d.camera.config import CameraParameters

    changes = _scenario_camera(args.scenario) if args.scenario else {}
    if args.seed is not None:
        changes["seed"] = args.seed
    for name in ("alpha", "beta", "theta", "gamma"):
        degrees = getattr(args, f"{name}_deg")
        if degrees is None:
            continue
        if not abs(degrees) <= math.degrees(MAX_INCLINATION):
            raise ValueError(
                f"--{name}-deg {degrees} is not allowed: |DEG| <= "
                f"{math.degrees(MAX_INCLINATION):.2f}"
            )
        changes[name] = math.radians(degrees)
    if args.pattern_error is not None:
        if not args.pattern_error >= 0.0:
            raise ValueError(f"--pattern-error {args.pattern_error} is not allowed: >= 0")
        changes["pattern_error"] = args.pattern_error
    if args.k1 is not None:
        changes["k1"] = args.k1
    return replace(CameraParameters(), **changes)


def main(args) -> int:
    from pendulum3d.camera.report import plot_calibration, print_table, report

    try:
        parameters = _parameters(args)
    except (ValueError, OSError) as error:  # ScenarioError is a ValueError
        return _error(str(error))
    plot_path = Path(args.plot) if args.plot else None
    if plot_path is not None and not plot_path.parent.is_dir():
        return _error(f"--plot {args.plot}: folder {plot_path.parent} does not exist")
    try:
        result, calibration = report(parameters)
    except ValueError as error:
        return _error(f"calibration failed: {error}")
    if plot_path is not None:
        plot_calibration(result, calibration, plot_path)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
    else:
        print_table(result)
        if plot_path is not None:
            print(f"plot: {plot_path}")
    return 0
