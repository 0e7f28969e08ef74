"""Delay compensation (thesis 6.2): exact prediction, identity when off, closed-loop gain."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from pendulum3d.controllers.estimator import AXIS_C
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices
from pendulum3d.controllers.prediction import (
    ESTIMATOR_WEIGHTS,
    DelayCompensatedEstimator,
    SampledKalmanEstimator,
    delay_compensated_estimators,
    delay_steps,
    sampled_kalman_gain,
    sampled_noise,
    zero_order_hold,
)
from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.controllers.state_feedback import lqr_gain
from pendulum3d.cosim.build import baked_parameters, build_fmu
from pendulum3d.cosim.fmu_archive import parameter_table, read_description
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import ScenarioError, load_scenario
from pendulum3d.fmus.catalogue import FMUS, slave_classes

H = 0.001  # [s], the master step (4.2.1.5)
PLANT = NominalPlant()


def _augmented_step(A: np.ndarray, B: np.ndarray, h: float) -> np.ndarray:
    """``exp([[A, B], [0, 0]] h)`` with SciPy: the exact step of state and held input."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    return scipy.linalg.expm(M * h)


def _x_weights() -> tuple[np.ndarray, np.ndarray]:
    """The (4.48) noise intensities of the x axis: (psi, psi', x, x') and (psi, x)."""
    Q = np.diag(np.asarray(ESTIMATOR_WEIGHTS["Q_diag"], dtype=float)[:4])
    return Q, np.diag(np.asarray(ESTIMATOR_WEIGHTS["R_diag"], dtype=float)[:2])


def _x_axis(period: float = 0.008):
    A, B = axis_matrices(PLANT.tau_x, PLANT.K_x, PLANT.l, PLANT.g)
    return A, B, sampled_kalman_gain(A, *_x_weights(), period)


def _delayed_state(estimator: DelayCompensatedEstimator) -> np.ndarray:
    d = estimator.delayed
    return np.array([d.angle, d.angle_rate, d.position, d.velocity])


def _predicted_state(estimator: DelayCompensatedEstimator) -> np.ndarray:
    e = estimator
    return np.array([e.angle, e.angle_rate, e.position, e.velocity])


def test_zero_order_hold_is_the_matrix_exponential():
    rng = np.random.default_rng(3)
    F, G = rng.normal(size=(5, 5)) * 40.0, rng.normal(size=(5, 2))  # norm >> 1: squarings
    Phi, Gamma = zero_order_hold(F, G, 0.05)
    exact = _augmented_step(F, G, 0.05)
    np.testing.assert_allclose(Phi, exact[:5, :5], rtol=1e-11, atol=1e-11 * np.abs(Phi).max())
    np.testing.assert_allclose(Gamma, exact[:5, 5:], rtol=1e-11, atol=1e-11 * np.abs(Gamma).max())
    Phi, Gamma = zero_order_hold(F, G, 0.0)
    assert np.array_equal(Phi, np.eye(5)) and not Gamma.any()
    with pytest.raises(ValueError) as error:
        zero_order_hold(F, G, -0.001)
    assert str(error.value) == "step must be >= 0, got -0.001"


def test_delay_must_be_whole_steps():
    assert delay_steps(0.008, H) == 8 and delay_steps(0.0, H) == 0
    # relative tolerance: 0.008 / 1e-6 is 8000 less 9e-13 in floating point
    assert delay_steps(0.008, 1e-6) == 8000
    with pytest.raises(ValueError, match="whole multiple"):
        delay_steps(0.0085, H)
    # below one step the tolerance is 1e-9 of one step: rounding, not a part of a step
    for whole in (0, 1):
        assert delay_steps((whole + 0.5e-9) * H, H) == whole
        with pytest.raises(ValueError, match="whole multiple"):
            delay_steps((whole + 1.5e-9) * H, H)
    for delay, h in ((-0.001, H), (0.008, 0.0)):
        with pytest.raises(ValueError) as error:
            delay_steps(delay, h)
        assert str(error.value) == f"need camera_delay >= 0 and step > 0, got {delay} and {h}"
    with pytest.raises(ValueError) as error:
        DelayCompensatedEstimator(*_x_axis(), delay=0.008, period=0.0)
    assert str(error.value) == "camera period must be > 0, got 0.0"
    estimator = DelayCompensatedEstimator(*_x_axis(), delay=0.008, period=0.008)
    estimator.update(0.0, 0.0, 0.0, H)
    with pytest.raises(ValueError) as error:
        estimator.update(0.0, 0.0, 0.0, 2 * H)
    assert str(error.value) == "the prediction needs a constant step, got 0.002 after 0.001"
    estimator = DelayCompensatedEstimator(*_x_axis(), delay=0.0085, period=0.008)
    with pytest.raises(ValueError) as error:  # names the controller's parameter
        estimator.update(0.0, 0.0, 0.0, H)
    assert str(error.value) == (
        "the prediction needs camera_delay = 0.0085 s to be a whole multiple of the step 0.001 s"
    )
    with pytest.raises(ValueError, match=">= 0"):
        DelayCompensatedEstimator(*_x_axis(), delay=-0.001, period=0.008)
    estimator = DelayCompensatedEstimator(*_x_axis(), delay=0.008, period=0.0085)
    with pytest.raises(ValueError, match="camera_period = 0.0085 s"):
        estimator.update(0.0, 0.0, 0.0, H)


def test_sampled_noise_is_the_integral_of_the_continuous_noise():
    """Van Loan's ``Q_T`` against the integral of ``exp(A s) Q exp(A s)^T`` (SciPy)."""
    A, _, _ = _x_axis()
    Q, _ = _x_weights()
    Phi, Q_T = sampled_noise(A, Q, 0.008)
    integral, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(A * s) @ Q @ scipy.linalg.expm(A * s).T, 0.0, 0.008
    )
    np.testing.assert_allclose(Phi, scipy.linalg.expm(A * 0.008), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Q_T, integral, rtol=1e-9, atol=1e-12 * np.abs(integral).max())


@pytest.mark.parametrize("period", [0.001, 0.008, 0.04])
def test_frame_gain_is_the_steady_state_kalman_gain(period):
    """The Riccati iteration against SciPy's solution of the discrete Riccati equation,
    and the filter it gives is stable (the error ``Phi (I - K C)`` contracts)."""
    A, _, K = _x_axis(period)
    Q, R = _x_weights()
    Phi, Q_T = sampled_noise(A, Q, period)
    P = scipy.linalg.solve_discrete_are(Phi.T, AXIS_C.T, Q_T, R / period)
    expected = P @ AXIS_C.T @ np.linalg.inv(AXIS_C @ P @ AXIS_C.T + R / period)
    np.testing.assert_allclose(K, expected, rtol=1e-9, atol=1e-12)
    assert max(abs(np.linalg.eigvals(Phi @ (np.eye(4) - K @ AXIS_C)))) < 1.0


def test_frame_gain_weighs_the_noises_by_their_ratio_only():
    """Both intensities 1e6 times smaller: the same gain; no process noise: the model is
    trusted, the gain is 0."""
    A, _, K = _x_axis()
    Q, R = _x_weights()
    np.testing.assert_allclose(sampled_kalman_gain(A, Q * 1e-6, R * 1e-6, 0.008), K, rtol=1e-9)
    assert not sampled_kalman_gain(A, np.zeros((4, 4)), R, 0.008).any()


def test_a_riccati_iteration_that_does_not_settle_names_the_period(monkeypatch):
    """The frame gain iterates the discrete Riccati equation until it settles: within
    the iterations allowed, or a ValueError that names the period (here 3 iterations
    where the 8 ms axis needs more)."""
    import pendulum3d.controllers.prediction as prediction

    A, _, _ = _x_axis()
    monkeypatch.setattr(prediction, "_RICCATI_ITERATIONS", 3)
    with pytest.raises(ValueError) as raised:
        sampled_kalman_gain(A, *_x_weights(), 0.008)
    assert str(raised.value) == "the sampled Riccati equation did not converge for period 0.008 s"


def test_kalman_filter_advances_exactly_over_any_step():
    """From the frame (0.01 rad, 0 m) over one step of 1 s with 0.5 V held: the exact
    solution of (4.42) (SciPy's matrix exponential)."""
    A, B, K = _x_axis()
    kalman = SampledKalmanEstimator(A, B, K)
    kalman.start(0.01, 0.0)
    kalman.update(0.5, 1.0)
    expected = (_augmented_step(A, B, 1.0) @ [0.01, 0.0, 0.0, 0.0, 0.5])[:4]
    estimate = [kalman.angle, kalman.angle_rate, kalman.position, kalman.velocity]
    np.testing.assert_allclose(estimate, expected, rtol=1e-12, atol=1e-12 * max(abs(expected)))


def test_before_the_first_frame_the_measurement_is_brought_forward_from_upright():
    """No frame captured yet at the delayed instant: the measured angle is brought to the
    present from the upright estimate, ``angle + angle_hat(t) - 0``, also after a reset."""
    estimator = DelayCompensatedEstimator(*_x_axis(), delay=0.008, period=0.008)
    for _ in range(2):
        estimator.update(2.0, 0.0, 0.0, H)
        assert estimator.angle != 0.0
        assert estimator.present_measurement(0.01) == 0.01 + estimator.angle
        estimator.reset()


def test_kalman_filter_error_follows_the_sampled_error_dynamics():
    """Linear axis (4.42), frames every 8 ms without noise, a random input: the filter
    takes the first frame's angle and cart position as they are, and from then on its
    error after each frame is ``((I - K C) exp(A T))^j e_0`` (SciPy), whatever the input."""
    A, B, K = _x_axis()
    plant_step = _augmented_step(A, B, H)
    x = np.array([math.radians(1.72), 0.1, 0.02, 0.0])
    kalman = SampledKalmanEstimator(A, B, K)
    kalman.start(x[0], x[2])
    assert (kalman.angle, kalman.position) == (x[0], x[2]) and kalman.angle_rate == 0.0
    error = np.array([0.0, 0.1, 0.0, 0.0])
    frame = (np.eye(4) - K @ AXIS_C) @ scipy.linalg.expm(A * 0.008)
    rng = np.random.default_rng(5)
    for k in range(1, 321):
        u = float(rng.normal(0.0, 2.0))
        kalman.update(u, H)
        x = (plant_step @ np.append(x, u))[:4]
        if k % 8 == 0:
            kalman.correct(x[0], x[2])
            error = frame @ error
            estimate = [kalman.angle, kalman.angle_rate, kalman.position, kalman.velocity]
            np.testing.assert_allclose(x - estimate, error, rtol=0, atol=1e-11)


@pytest.mark.parametrize("delay", [0.0, 0.001, 0.008, 0.04])
def test_prediction_is_the_exact_propagation_of_the_delayed_estimate(delay):
    """After every step: prediction = expm steps of the delayed estimate with the inputs
    applied since its instant."""
    A, B, L = _x_axis()
    estimator = DelayCompensatedEstimator(A, B, L, delay, 0.008)
    step = _augmented_step(A, B, H)
    n = round(delay / H)
    rng = np.random.default_rng(7)
    inputs = [0.0] * n  # none before t = 0
    for k in range(300):
        u = float(rng.normal(0.0, 5.0))
        angle = 0.02 * math.sin(3.0 * (k // 8) * 0.008)  # held for 8 steps, like the camera
        estimator.update(u, angle, 0.01 * math.sin(0.7 * k * H), H)
        inputs.append(u)
        state = _delayed_state(estimator)
        for applied in inputs[len(inputs) - n :]:  # u(t - delay + h) .. u(t)
            state = (step @ np.append(state, applied))[:4]
        scale = max(1.0, float(np.abs(state).max()))
        np.testing.assert_allclose(_predicted_state(estimator), state, rtol=0, atol=1e-12 * scale)


def test_the_two_axes_predict_with_their_own_model_and_frame_gain():
    """``delay_compensated_estimators`` of a plant 0.6 m long under 9.80665 m/s^2: by
    default the 6.2 camera (8 ms delay and period), each axis with (4.42) of its own motor
    and the gain of :func:`sampled_kalman_gain` for its part of the (4.48) weights: the
    same outputs, bit for bit, as the predictor built from those by hand."""
    plant = NominalPlant(l=0.6, g=9.80665)
    Q = np.diag(np.asarray(ESTIMATOR_WEIGHTS["Q_diag"], dtype=float))
    R = np.diag(np.asarray(ESTIMATOR_WEIGHTS["R_diag"], dtype=float))
    rng = np.random.default_rng(13)
    for axis, (estimator, tau, K_motor) in enumerate(
        zip(
            delay_compensated_estimators(plant),
            (plant.tau_x, plant.tau_y),
            (plant.K_x, plant.K_y),
            strict=True,
        )
    ):
        assert (estimator.delay, estimator.period) == (0.008, 0.008)
        A, B = axis_matrices(tau, K_motor, plant.l, plant.g)
        states, outputs = slice(4 * axis, 4 * axis + 4), slice(2 * axis, 2 * axis + 2)
        gain = sampled_kalman_gain(A, Q[states, states], R[outputs, outputs], 0.008)
        by_hand = DelayCompensatedEstimator(A, B, gain, 0.008, 0.008)
        for k in range(40):
            values = (float(rng.normal(0.0, 2.0)), 0.01 * (k // 8 + 1), 0.001 * k, H)
            estimator.update(*values)
            by_hand.update(*values)
            assert _predicted_state(estimator).tolist() == _predicted_state(by_hand).tolist()
    with pytest.raises(ValueError) as error:
        delay_compensated_estimators(period=0.0)
    assert str(error.value) == "camera period must be > 0, got 0.0"


class _PerfectEstimator:
    """Stands in for the estimator (4.48) at the capture instant: at every update it
    takes the true state of the plant at that instant from the plant's history."""

    def __init__(self, history: list[np.ndarray], delay_steps: int):
        self.history, self.lag = history, delay_steps
        self.angle, self.angle_rate, self.position, self.velocity = history[0]  # t = -delay

    def start(self, angle: float, position: float) -> None:
        pass  # the state is known

    correct = start

    def update(self, u: float, h: float) -> None:
        # called at step t before the plant steps: the state at t - delay + h
        state = self.history[len(self.history) - self.lag]
        self.angle, self.angle_rate, self.position, self.velocity = (float(v) for v in state)


def test_prediction_of_a_delayed_linear_plant_is_its_true_present_state():
    """Linear axis (4.42) with a camera of 8 ms period and 40 ms delay, under LQR on the
    prediction: given the plant's true state at the capture instant (a converged
    estimator), the prediction is the true present state, the measured angle brought to
    the present is the true present angle, and the loop balances as without delay
    (finite-spectrum assignment)."""
    A, B, L = _x_axis()
    K = lqr_gain(PLANT)[0, :4]  # the x-axis part of (4.47)
    delay, period = 0.04, 0.008
    n, every = round(delay / H), round(period / H)
    plant_step = _augmented_step(A, B, H)
    x = np.array([math.radians(1.72), 0.0, 0.0, 0.0])  # 4.2.1.5, at t = -delay
    history = [x]
    for _ in range(n):  # no input before t = 0, as the predictor assumes
        x = (plant_step @ np.append(x, 0.0))[:4]
        history.append(x)
    estimator = DelayCompensatedEstimator(A, B, L, delay, period)
    estimator.delayed = _PerfectEstimator(history, n)
    estimator.captured_angle = estimator.delayed.angle  # -delay is a capture instant
    for k in range(1, 2001):  # k: the step after this one, t = k h
        u = -float(K @ _predicted_state(estimator))
        estimator.update(u, 0.0, 0.0, H)
        x = (plant_step @ np.append(x, u))[:4]
        history.append(x)
        np.testing.assert_allclose(_predicted_state(estimator), x, rtol=0, atol=1e-12)
        captured = ((k - n) // every) * every  # capture step of the frame visible at t
        measured = history[captured + n][0]  # history[i] is the state at (i - n) h
        assert estimator.present_measurement(measured) == pytest.approx(x[0], abs=1e-12)
    assert abs(x[0]) < 0.01 * math.radians(1.72)  # balanced: within 1 % after 2 s


def _shell(controller: str, **values):
    """A controller FMU shell with its baked gains and ``values``, initialised."""
    identifier = CONTROLLERS[controller].model_identifier
    shell = slave_classes()[identifier](instance_name="controller")
    setters = {variable.name: variable.setter for variable in shell.vars.values()}
    for name, value in {**baked_parameters(FMUS[identifier]), **values}.items():
        setters[name](value)
    shell.setup_experiment(0.0, None, None)
    shell.enter_initialization_mode()
    shell.exit_initialization_mode()
    return shell


def _recorded_inputs(steps: int = 1500) -> list[tuple[float, ...]]:
    """Camera angles held over 8 ms, cart positions and a reference moving in 1 ms steps."""
    rng = np.random.default_rng(11)
    held = np.repeat(rng.normal(0.0, 0.01, size=(steps // 8 + 1, 2)), 8, axis=0)
    t = np.arange(steps) * H
    return [
        (held[k, 0], held[k, 1], 0.01 * math.sin(t[k]), -0.01 * math.sin(2 * t[k]),
         0.02 * t[k], 0.0)
        for k in range(steps)
    ]  # fmt: skip


def _outputs(shell, inputs) -> list[tuple[float, float]]:
    outputs = []
    for k, (psi, vartheta, x, y, r_x, r_y) in enumerate(inputs):
        shell.psi, shell.vartheta, shell.x, shell.y, shell.r_x, shell.r_y = (
            psi, vartheta, x, y, r_x, r_y
        )  # fmt: skip
        assert shell.do_step(k * H, H)
        outputs.append((shell.V_x, shell.V_y))
    return outputs


#: The single pendulum's laws whose state comes from the estimators (4.48): all but the MPC,
#: whose model holds the camera's delay itself.
ESTIMATED = [
    controller
    for controller, info in CONTROLLERS.items()
    if controller != "mpc" and info.plant == "Pendulum3D"
]


@pytest.mark.parametrize("controller", ESTIMATED)
def test_without_prediction_the_law_is_unchanged(controller):
    inputs = _recorded_inputs()
    shell = _shell(controller)
    assert shell.predict is False and not shell.law.delay_compensated
    law = _shell(controller).make_law()  # the law as the shell builds it, stepped directly
    expected = [law.step(*values, H) for values in inputs]
    assert _outputs(shell, inputs) == expected  # bit-identical
    assert np.ptp(np.array(expected)) > 1.0  # [V]: the law acted
    delayed = _outputs(_shell(controller, predict=True), inputs)
    assert np.max(np.abs(np.array(delayed) - np.array(expected))) > 1e-3  # [V]


def test_boolean_parameter_in_model_description_and_scenarios():
    shell = _shell("state_feedback")
    root = shell.to_xml()
    node = next(v for v in root.iter("ScalarVariable") if v.get("name") == "predict")
    assert node.get("causality") == "parameter" and node.find("Boolean").get("start") == "false"
    ElementTree.tostring(root)  # serialisable
    reference = int(node.get("valueReference"))
    shell.set_boolean([reference], [True])
    assert shell.get_boolean([reference]) == [True]
    table = parameter_table(read_description(build_fmu("StateFeedback")))
    assert table["predict"].kind == "Boolean" and table["camera_delay"].unit == "s"
    document = {
        "name": "b",
        "stop_time": 1.0,
        "reference": {"kind": "regulation"},
        "controller": {"name": "pid", "predict": True, "camera_delay": 0.016},
    }
    values = load_scenario(document).components["controller"].start_values
    assert values["predict"] is True and values["camera_delay"] == 0.016
    document["controller"]["predict"] = "yes"
    with pytest.raises(ScenarioError, match="true or false"):
        load_scenario(document)


def test_prediction_balances_a_delay_the_plain_estimator_cannot(fmu_dir):
    """state_feedback on regulation.yaml with 48 ms camera delay: the pendulum falls
    without prediction and is balanced with it."""
    document = {
        "name": "delayed",
        "stop_time": 10.0,
        "plant": {"initial": {"psi_deg": 1.72, "vartheta_deg": 1.72}},
        "camera": {"period": 0.008, "delay": 0.048},
        "reference": {"kind": "regulation"},
        "controller": {"name": "state_feedback"},
    }
    plain = run_scenario(document, fmu_dir=fmu_dir, write=False)
    assert plain.metrics["fell"]
    document["controller"].update(predict=True, camera_delay=0.048, camera_period=0.008)
    predicted = run_scenario(document, fmu_dir=fmu_dir, write=False)
    assert not predicted.metrics["fell"]
    late = predicted.columns["time"] >= 5.0
    for angle in ("plant.psi", "plant.vartheta"):
        assert np.max(np.abs(predicted.columns[angle][late])) < math.radians(0.05)


def test_the_mpc_predicts_by_its_model_and_refuses_another_camera():
    """``predict`` leaves the MPC as it is for the camera its model holds (8 ms + 8 ms)."""
    inputs = _recorded_inputs(400)
    expected = _outputs(_shell("mpc"), inputs)
    assert _outputs(_shell("mpc", predict=True), inputs) == expected
    with pytest.raises(ValueError, match="predicts over a camera of period 0.008 s"):
        _shell("mpc", predict=True, camera_delay=0.016)
