"""The calibration report of thesis 5.1: the table of Table 5.1, its numbers and a plot.

Renders the 7x7 circle pattern with the camera model, detects the circle centres with
OpenCV, applies the translation (5.6)/(5.7) and fits the 8 unknowns of (5.3)/(5.4) by
``scipy.optimize.least_squares``, cross-checked against ``cv2.findHomography`` (the fit
the Camera FMU runs at initialisation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pendulum3d.camera.config import CameraParameters, build_camera
from pendulum3d.camera.fit import fit_inverse_mapping
from pendulum3d.camera.geometry import InverseMapping

#: Table 5.1's mean square errors [m^2] (5.1).
THESIS_MSE = (5.53e-8, 6.77e-8)


def report(parameters: CameraParameters) -> tuple[dict, object]:
    """Calibrate with ``parameters`` (CameraParameters).

    Returns
    -------
    result : dict
        JSON-ready: ``n_points``, ``mse_x_m2``, ``mse_y_m2``, ``parameters`` (the scipy
        fit of (5.3)/(5.4)), ``parameters_opencv``, the translation and the 49 points.
    calibration : pendulum3d.camera.calibration.Calibration
    """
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


def print_table(result: dict) -> None:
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


def plot_calibration(result: dict, calibration, path: Path) -> None:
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
