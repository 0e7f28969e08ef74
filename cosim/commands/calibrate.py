"""``cosim calibrate [--json] [--plot FILE]``: the camera calibration of thesis 5.1.

Renders the 7x7 circle pattern with the camera model, detects the circle centres with
OpenCV, applies the translation (5.6)/(5.7) and fits the 8 unknowns of (5.3)/(5.4) by
``scipy.optimize.least_squares``, cross-checked against ``cv2.findHomography`` (the fit
the Camera FMU runs at initialisation). Prints a table like Table 5.1 and the MSEs.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosim.cli import EXIT_BAD_INPUT

#: Table 5.1's mean square errors [m^2] (5.1).
THESIS_MSE = (5.53e-8, 6.77e-8)
_MAX_INCLINATION_DEG = math.degrees(0.2)  # as the FMUs' inclination parameters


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

    from camera.config import CameraParameters
    from cosim.scenario import load_scenario

    start_values = load_scenario(path).components["camera"].start_values
    return {  # the FMU holds seed, sizes and translate as Reals
        field.name: type(field.default)(start_values[field.name])
        for field in fields(CameraParameters)
        if field.name in start_values
    }


def _parameters(args):
    from camera.config import CameraParameters

    changes = _scenario_camera(args.scenario) if args.scenario else {}
    if args.seed is not None:
        changes["seed"] = args.seed
    for name in ("alpha", "beta", "theta", "gamma"):
        degrees = getattr(args, f"{name}_deg")
        if degrees is None:
            continue
        if not abs(degrees) <= _MAX_INCLINATION_DEG:
            raise ValueError(f"--{name}-deg {degrees} is not allowed: |DEG| <= 11.46")
        changes[name] = math.radians(degrees)
    if args.pattern_error is not None:
        if not args.pattern_error >= 0.0:
            raise ValueError(f"--pattern-error {args.pattern_error} is not allowed: >= 0")
        changes["pattern_error"] = args.pattern_error
    if args.k1 is not None:
        changes["k1"] = args.k1
    return replace(CameraParameters(), **changes)


def report(parameters):
    """Calibrate with ``parameters`` (CameraParameters).

    Returns
    -------
    result : dict
        JSON-ready: ``n_points``, ``mse_x_m2``, ``mse_y_m2``, ``parameters`` (the scipy
        fit of (5.3)/(5.4)), ``parameters_opencv``, the translation and the 49 points.
    calibration : camera.calibration.Calibration
    """
    from camera.config import build_camera
    from camera.fit import fit_inverse_mapping
    from camera.geometry import InverseMapping

    _, calibration = build_camera(parameters)
    fitted = fit_inverse_mapping(
        calibration.U, calibration.V, calibration.X, calibration.Y, calibration.mapping
    )
    X_hat, Y_hat = calibration.estimates(fitted)
    X_cv, Y_cv = calibration.estimates()
    mse_x, mse_y = calibration.mse(fitted)
    points = [
        {"no": i + 1, "X": X, "X_hat": Xh, "dX": Xh - X, "Y": Y, "Y_hat": Yh, "dY": Yh - Y}
        for i, (X, Xh, Y, Yh) in enumerate(
            zip(calibration.X, X_hat, calibration.Y, Y_hat, strict=True)
        )
    ]
    result = {
        "n_points": len(points),
        "mse_x_m2": mse_x,
        "mse_y_m2": mse_y,
        "thesis_mse_m2": list(THESIS_MSE),
        "parameters": dict(zip(InverseMapping.NAMES, fitted.parameters, strict=True)),
        "parameters_opencv": dict(
            zip(InverseMapping.NAMES, calibration.mapping.parameters, strict=True)
        ),
        "max_abs_difference_scipy_opencv_m": float(
            max(np.max(np.abs(X_hat - X_cv)), np.max(np.abs(Y_hat - Y_cv)))
        ),
        "translation_px": {
            "u_p": calibration.u_p,
            "v_p": calibration.v_p,
            "u_b": calibration.u_b,
            "v_b": calibration.v_b,
        },
        "camera": {
            name: getattr(parameters, name)
            for name in (
                "width",
                "height",
                "focal_px",
                "camera_height",
                "k1",
                "pattern_error",
                "noise_grey",
                "blur_px",
                "theta",
                "gamma",
                "alpha",
                "beta",
                "seed",
            )
        },
        "points": [{key: float(value) for key, value in row.items()} for row in points],
    }
    return result, calibration


def _print_table(result: dict) -> None:
    print("Camera calibration (thesis 5.1): measured and estimated pattern coordinates")
    header = ("No.", "X [m]", "X-hat [m]", "X-hat - X", "Y [m]", "Y-hat [m]", "Y-hat - Y")
    print("{:>4} {:>9} {:>10} {:>10} {:>9} {:>10} {:>10}".format(*header))
    for row in result["points"]:
        print(
            f"{row['no']:4.0f} {row['X']:9.3f} {row['X_hat']:10.6f} {row['dX']:10.6f} "
            f"{row['Y']:9.3f} {row['Y_hat']:10.6f} {row['dY']:10.6f}"
        )
    thesis_x, thesis_y = result["thesis_mse_m2"]
    print(
        f"MSE X = {result['mse_x_m2']:.3g} m^2 (Table 5.1: {thesis_x:.3g}), "
        f"MSE Y = {result['mse_y_m2']:.3g} m^2 (Table 5.1: {thesis_y:.3g})"
    )
    names = ", ".join(f"{name} = {value:.6g}" for name, value in result["parameters"].items())
    print(f"(5.3)/(5.4): {names}")
    print(
        "scipy.optimize.least_squares vs cv2.findHomography: max difference "
        f"{result['max_abs_difference_scipy_opencv_m']:.2g} m"
    )


def _plot(result: dict, calibration, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = result["points"]
    X = np.array([row["X"] for row in points])
    Y = np.array([row["Y"] for row in points])
    dX = np.array([row["dX"] for row in points])
    dY = np.array([row["dY"] for row in points])
    u, v = calibration.u, calibration.v
    figure, (image_axes, error_axes) = plt.subplots(1, 2, figsize=(11, 5))
    image_axes.plot(u, v, "o", markersize=4)
    image_axes.set(title="detected circle centres", xlabel="u [px]", ylabel="v [px]")
    image_axes.invert_yaxis()
    image_axes.set_aspect("equal")
    magnification = 20.0
    error_axes.plot(X * 100, Y * 100, "k+", label="measured X, Y (pattern)")
    error_axes.quiver(
        X * 100,
        Y * 100,
        dX * 100 * magnification,
        dY * 100 * magnification,
        angles="xy",
        scale_units="xy",
        scale=1.0,
        color="tab:red",
        label=f"estimated - measured, x{magnification:g}",
    )
    error_axes.set(
        title=f"MSE X {result['mse_x_m2']:.3g}, Y {result['mse_y_m2']:.3g} m$^2$",
        xlabel="X [cm]",
        ylabel="Y [cm]",
    )
    error_axes.set(xlim=(-10.0, 10.0), ylim=(-10.0, 11.5))
    error_axes.set_aspect("equal")
    error_axes.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main(args) -> int:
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
        _plot(result, calibration, plot_path)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
    else:
        _print_table(result)
        if plot_path is not None:
            print(f"plot: {plot_path}")
    return 0
