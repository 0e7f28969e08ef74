"""Reference.fmu against Table 4.1's closed form, at constant and at varying omega.

The expected path is written here from the thesis (Table 4.1, 4.2.2.5), with the circle's
phase the numerical integral of omega(t) (scipy), never from the reference.* columns the
code writes nor from controllers.reference.
"""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
import scipy.integrate

from pendulum3d.cosim.build import build_fmu
from pendulum3d.cosim.scenario import load_scenario

from .conftest import SCENARIOS

STEP = 0.001
#: Table 4.1: rest until 10 s, a ramp of 0.01 m/s along x up to R, the circle from 30 s.
RAMP_START, RAMP_RATE, CIRCLE_START = 10.0, 0.01, 30.0


def table_4_1(time: np.ndarray, radius: float, omega_0: float, omega_rate: float):
    """(r_x, r_y) [m] of Table 4.1, the phase integrated numerically from omega(t)."""
    fine = np.linspace(CIRCLE_START, max(time.max(), CIRCLE_START), 400_001)
    phase = scipy.integrate.cumulative_trapezoid(
        omega_0 + omega_rate * (fine - CIRCLE_START), fine, initial=0.0
    )  # exact for a linear omega up to rounding
    phi = np.interp(time, fine, phase)
    r_x = np.where(time <= RAMP_START, 0.0, np.minimum(RAMP_RATE * (time - RAMP_START), radius))
    r_y = np.zeros_like(time)
    circle = time > CIRCLE_START
    r_x[circle] = radius * np.cos(phi[circle])
    r_y[circle] = radius * np.sin(phi[circle])
    return r_x, r_y


@pytest.fixture(scope="module")
def reference_fmu(fmu_dir):
    return build_fmu("Reference", fmu_dir)


@pytest.mark.parametrize(
    "name, radius, omega_0, omega_rate",
    [("circle_ramp", 0.05, 2.0, 0.0), ("circle_ramp_varying", 0.05, 0.5, 0.01)],
)
def test_reference_fmu_follows_table_4_1_with_the_scenarios_omega(
    reference_fmu, name, radius, omega_0, omega_rate
):
    """The scenario's reference section as the run gives it to Reference.fmu, over 120 s."""
    values = load_scenario(SCENARIOS / f"{name}.yaml").components["reference"].start_values
    result = fmpy.simulate_fmu(
        reference_fmu,
        stop_time=120.0,
        step_size=STEP,
        output_interval=0.01,
        start_values=values,
    )
    time = result["time"]
    r_x, r_y = table_4_1(time, radius, omega_0, omega_rate)
    np.testing.assert_allclose(result["r_x"], r_x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result["r_y"], r_y, rtol=0, atol=1e-9)
    # Over the last second the varying circle turns at 0.5 + 0.01 * 89.5 = 1.395 rad/s
    # (median), the constant one at 2 rad/s: the speed on the circle is R omega.
    late = time > 119.0
    speed = np.hypot(np.gradient(result["r_x"]), np.gradient(result["r_y"]))[late] / 0.01
    expected_omega = omega_0 + omega_rate * (np.median(time[late]) - CIRCLE_START)
    assert np.median(speed) == pytest.approx(radius * expected_omega, rel=1e-4)


def test_regulation_reference_is_zero(reference_fmu):
    result = fmpy.simulate_fmu(
        reference_fmu, stop_time=40.0, step_size=STEP, start_values={"kind": "regulation"}
    )
    assert not np.any(result["r_x"]) and not np.any(result["r_y"])


def test_reference_moves_to_the_end_of_each_step(reference_fmu):
    """After doStep(t, h) the outputs are r(t + h): exactly on the ramp's breakpoints."""
    result = fmpy.simulate_fmu(
        reference_fmu,
        stop_time=31.0,
        step_size=0.5,
        start_values={"omega": 1.0},
    )
    time = result["time"]
    expected_x, expected_y = table_4_1(time, 0.05, 1.0, 0.0)
    np.testing.assert_allclose(result["r_x"], expected_x, atol=1e-12)
    np.testing.assert_allclose(result["r_y"], expected_y, atol=1e-12)
    assert result["r_x"][time == 15.0] == pytest.approx(0.05)  # the ramp reaches R at 15 s


# -- the adaptive trackers on the varying circle, end to end ----------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(
    "controller, bound_mm",
    [
        # docs/thesis-reproduction.md (4.2.2.5): 12.93 mm, the best on the varying circle (6.1);
        # 15 mm keeps it below every other tracker there (30.3 mm and more)
        ("feedback_linearization_mrac", 15.0),
        # 30.34 mm documented; 35 mm keeps it well below the robust tracker's 60.6 mm
        ("mrac_tracking", 35.0),
    ],
)
def test_adaptive_trackers_follow_the_varying_circle(controller, bound_mm):
    """circle_ramp_varying.yaml as shipped (image camera), 120 s: the cart's RMS distance
    from Table 4.1's path (closed form, not the reference.* columns) for t > 60 s."""
    from pendulum3d.cosim.run import run_scenario

    result = run_scenario(
        SCENARIOS / "circle_ramp_varying.yaml", controller=controller, write=False
    )
    assert result.stop is None and not result.metrics["fell"]
    columns = result.columns
    time = columns["time"]
    assert time[-1] == pytest.approx(120.0)
    r_x, r_y = table_4_1(time, 0.05, 0.5, 0.01)
    error = np.hypot(columns["plant.x"] - r_x, columns["plant.y"] - r_y)[time > 60.0]
    rms_mm = 1e3 * np.sqrt(np.mean(error**2))
    assert rms_mm < bound_mm
    # the cart moves along the circle: it is not sitting at the centre (error = R = 50 mm)
    assert 1e3 * np.hypot(columns["plant.x"], columns["plant.y"])[time > 60.0].min() > 30.0
