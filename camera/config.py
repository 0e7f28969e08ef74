"""All camera parameters in one place, and the calibrated camera built from them.

The defaults are the camera documented in docs/camera.md: 640 x 480 px, 1200 px focal
length, 0.6 m above the ball plane, so one pixel is 0.5 mm there and the image covers
+-0.16 m x +-0.12 m (the pattern of +-7.5 cm stays in view with table and camera inclined
by 1.5 deg each); a ball of 15 mm diameter (15 px radius).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from pendulum3d.camera.calibration import Calibration, calibrate
from pendulum3d.camera.geometry import CameraGeometry
from pendulum3d.camera.model import CameraModel
from pendulum3d.camera.vision import ImageSensor


@dataclass(frozen=True)
class CameraParameters:
    """Parameters of Camera.fmu (SI units, angles in rad; names as in the FMU).

    Attributes
    ----------
    period, delay, transfer_delay : float
        Sampling period 8 ms, frame latency 8 ms (thesis 6.2: about 8 ms), host-to-target
        delay (6.2: about 1 ms when enabled) [s].
    mode : {"image", "geometric"}
    noise_px : float
        Centre noise in geometric mode [px].
    noise_grey : float
        Sensor noise in image mode [grey levels of 255].
    blur_px : float
        Gaussian blur in image mode [px].
    seed : int
    theta, gamma : float
        Camera inclinations [rad] (3.2.2).
    alpha, beta : float
        Table inclinations [rad] (3.17), needed to place the calibration pattern.
    l : float
        Pendulum length [m].
    focal_px, width, height, camera_height, k1 : float
        See :class:`camera.geometry.CameraGeometry`.
    ball_radius : float
        [m].
    pattern_error : float
        Print error of the calibration pattern, std of each coordinate [m].
    roi_size : int
        Side of the region of interest [px].
    translate : bool
        Apply the translation (5.6)/(5.7) in the calibration (thesis 5.1; off only to show
        what it is for).
    """

    period: float = 0.008
    delay: float = 0.008
    transfer_delay: float = 0.0
    mode: str = "image"
    noise_px: float = 0.02
    noise_grey: float = 2.0
    blur_px: float = 1.0
    seed: int = 1
    theta: float = 0.0
    gamma: float = 0.0
    alpha: float = 0.0
    beta: float = 0.0
    l: float = 0.5
    focal_px: float = 1200.0
    width: int = 640
    height: int = 480
    camera_height: float = 0.6
    k1: float = -0.1
    ball_radius: float = 0.0075
    pattern_error: float = 0.00025
    roi_size: int = 64
    translate: bool = True

    def geometry(self) -> CameraGeometry:
        """The true camera."""
        return CameraGeometry(
            self.width,
            self.height,
            self.focal_px,
            self.camera_height,
            self.l,
            self.theta,
            self.gamma,
            self.k1,
        )

    def sensor(self) -> ImageSensor:
        """The renderer and detector."""
        return ImageSensor(
            self.width, self.height, self.noise_grey, self.blur_px, self.roi_size, self.seed
        )


def parameters_from_values(values: dict) -> CameraParameters:
    """The camera's parameters from the FMU's variable values (all Reals; defaults for
    those missing): ``seed``, ``width``, ``height``, ``roi_size`` rounded, ``translate``
    true from 0.5 on.

    Parameters
    ----------
    values : dict
        Parameter name -> value, as Camera.fmu holds them (SI units).
    """
    names = {field.name for field in fields(CameraParameters)}
    chosen = {name: value for name, value in values.items() if name in names}
    for name in ("seed", "width", "height", "roi_size"):
        if name in chosen:
            chosen[name] = round(chosen[name])
    if "translate" in chosen:
        chosen["translate"] = chosen["translate"] >= 0.5
    return CameraParameters(**chosen)


def build_camera(
    parameters: CameraParameters,
    start_time: float = 0.0,
    geometry: CameraGeometry | None = None,
    measure=None,
) -> tuple[CameraModel, Calibration]:
    """Calibrate the camera (5.1) and return the model measuring through that calibration.

    Parameters
    ----------
    parameters : CameraParameters
    start_time : float
        Time of the first step [s].
    geometry : CameraGeometry, optional
        The true camera in place of ``parameters.geometry()`` (one placed aside).
    measure : callable, optional
        The model's measurement in place of its mode's (:class:`CameraModel`).

    Returns
    -------
    model : CameraModel
    calibration : Calibration
    """
    geometry = parameters.geometry() if geometry is None else geometry
    sensor = parameters.sensor()
    calibration = calibrate(
        geometry,
        sensor,
        alpha=parameters.alpha,
        beta=parameters.beta,
        ball_radius=parameters.ball_radius,
        pattern_error=parameters.pattern_error,
        seed=parameters.seed,
        translate=parameters.translate,
    )
    model = CameraModel(
        geometry,
        calibration.mapping,
        sensor,
        mode=parameters.mode,
        period=parameters.period,
        delay=parameters.delay,
        transfer_delay=parameters.transfer_delay,
        ball_radius=parameters.ball_radius,
        noise_px=parameters.noise_px,
        seed=parameters.seed,
        start_time=start_time,
        measure=measure,
    )
    return model, calibration
