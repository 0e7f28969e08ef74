"""The nonlinear plant (3.34)/(3.35) with (3.37)/(3.38), its stepper and Pendulum3D.fmu."""

from __future__ import annotations

import math
import random
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from pendulum3d.controllers.linear_model import plant_matrices
from pendulum3d.plant.model import (
    STATE_NAMES,
    PendulumModel,
    PendulumParameters,
    ball_position,
    derivatives,
    energy,
    linearize,
)

TILTED = PendulumParameters(alpha=0.05, beta=-0.08, theta=0.03, gamma=-0.04)


def simulate(model: PendulumModel, V_x: float, V_y: float, h: float, steps: int) -> np.ndarray:
    """States after each of ``steps`` steps of ``h`` with constant voltages, shape (steps, 8)."""
    states = np.empty((steps, 8))
    for k in range(steps):
        model.step(V_x, V_y, h)
        states[k] = model.state
    return states


# -- linearisation ---------------------------------------------------------------------------


def test_linearization_upright_reproduces_4_42():
    A, B = linearize(PendulumParameters())
    A_thesis, B_thesis, _ = plant_matrices()
    np.testing.assert_allclose(A, A_thesis, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(B, B_thesis, rtol=1e-8, atol=1e-12)


def test_linearization_sees_the_table_inclination():
    """With alpha != 0 the cart acceleration tips psi by cos(alpha), (3.34) at psi = 0."""
    A, B = linearize(PendulumParameters(alpha=0.1))
    _, B_level, _ = plant_matrices()
    assert B[1, 0] == pytest.approx(B_level[1, 0] * math.cos(0.1), rel=1e-7)


def test_linearization_about_the_hanging_pendulum_flips_the_gravity_terms():
    """About psi = pi (hanging in the x-z plane) gravity restores instead of tipping:
    the g/l entry of (4.42) changes sign, the input's effect on psi too."""
    A_up, B_up = linearize(PendulumParameters())
    A_down, B_down = linearize(PendulumParameters(), state=[math.pi] + [0.0] * 7)
    assert A_down[1, 0] == pytest.approx(-A_up[1, 0], rel=1e-6)
    assert B_down[1, 0] == pytest.approx(-B_up[1, 0], rel=1e-6)


def test_linearize_rejects_a_wrong_state_length():
    with pytest.raises(ValueError, match="8 elements"):
        linearize(PendulumParameters(), state=[0.0] * 7)


# -- the printed equations, coded independently from the thesis text --------------------------


def printed_residuals(state, accelerations, p: PendulumParameters) -> tuple[float, float]:
    """Left-hand sides of (3.34) and (3.35) as printed, \\dot\\varphi read as \\dot\\psi."""
    psi, psi_dot, _, _, vt, vt_dot, _, _ = state
    psi_ddot, x_ddot, vt_ddot, y_ddot = accelerations
    M_B, l, g = p.M_B, p.l, p.g
    sa, ca, sb, cb = math.sin(p.alpha), math.cos(p.alpha), math.sin(p.beta), math.cos(p.beta)
    sp, cp = math.sin(psi - p.theta), math.cos(psi - p.theta)
    sv, cv = math.sin(vt - p.gamma), math.cos(vt - p.gamma)
    r_334 = (
        M_B * l**2 * cv**2 * psi_ddot
        - 2 * M_B * l**2 * cv * sv * psi_dot * vt_dot
        + M_B * l * (ca * cp * cv + cv * sa * sp) * x_ddot
        + M_B * l * (cp * cv * sa * sb - ca * cv * sb * sp) * y_ddot
        - M_B * g * l * cv * sp
    )
    r_335 = (
        M_B * l**2 * vt_ddot
        + M_B * l**2 * cv * sv * psi_dot**2
        - M_B * g * l * cp * sv
        + M_B * l * (cp * sa * sv - ca * sp * sv) * x_ddot
        + M_B * l * (cb * cv - ca * cp * sb * sv - sa * sb * sp * sv) * y_ddot
    )
    return r_334, r_335


def test_derivatives_satisfy_printed_3_34_3_35_and_3_37_3_38():
    rng = random.Random(7)
    for _ in range(200):
        p = PendulumParameters(
            **{name: rng.uniform(-0.2, 0.2) for name in ("alpha", "beta", "theta", "gamma")},
            l=rng.uniform(0.2, 1.0),
        )
        state = [rng.uniform(-1.2, 1.2) for _ in STATE_NAMES]
        V_x, V_y = rng.uniform(-10, 10), rng.uniform(-10, 10)
        d = derivatives(state, V_x, V_y, p)
        assert d[0::2] == (state[1], state[3], state[5], state[7])
        assert d[3] == pytest.approx(-state[3] / p.tau_x + p.K_x / p.tau_x * V_x, abs=1e-14)
        assert d[7] == pytest.approx(-state[7] / p.tau_y + p.K_y / p.tau_y * V_y, abs=1e-14)
        residuals = printed_residuals(state, (d[1], d[3], d[5], d[7]), p)
        scale = p.M_B * p.l**2 * (1.0 + abs(d[1]) + abs(d[5]))
        assert max(map(abs, residuals)) < 1e-12 * scale


# -- ball position (3.20) and energy ---------------------------------------------------------


def test_ball_position_level_table_matches_the_camera_relations():
    """Chapter 2: Y_B - y = l sin(vartheta), X_B - x = l cos(vartheta) sin(psi)."""
    p = PendulumParameters()
    state = [0.3, 0.0, 0.1, 0.0, -0.2, 0.0, -0.05, 0.0]
    X_B, Y_B, Z_B = ball_position(state, p)
    assert X_B - 0.1 == pytest.approx(p.l * math.cos(-0.2) * math.sin(0.3), abs=1e-15)
    assert Y_B + 0.05 == pytest.approx(p.l * math.sin(-0.2), abs=1e-15)
    assert Z_B == pytest.approx(p.l * math.cos(-0.2) * math.cos(0.3), abs=1e-15)


def test_ball_stays_at_rod_length_from_the_tilted_cart():
    """The cart sits at 01R (x, y, 0) with 01R = Rotate(Y_0, alpha) Rotate(X_1, beta), (3.17)."""
    a, b = TILTED.alpha, TILTED.beta
    rotate_y = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    rotate_x = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    cart = rotate_y @ rotate_x @ np.array([0.2, -0.1, 0.0])
    ball = ball_position([0.4, 0.0, 0.2, 0.0, 0.3, 0.0, -0.1, 0.0], TILTED)
    assert math.dist(cart, ball) == pytest.approx(TILTED.l, rel=1e-14)


def test_kinetic_energy_is_that_of_the_ball_velocity_by_central_differences():
    """T of (3.21) with the cart and both angles moving on the tilted table: M_B / 2 times
    the squared velocity of the ball position (3.20), by central differences along the
    state's velocities (the chain rule of :func:`energy` checked term by term)."""
    state = [0.3, -0.7, 0.1, 0.45, -0.2, 0.9, -0.05, -0.35]
    rates = np.array([state[1], 0.0, state[3], 0.0, state[5], 0.0, state[7], 0.0])
    eps = 1e-6
    ahead = np.array(ball_position(list(np.array(state) + eps * rates), TILTED))
    behind = np.array(ball_position(list(np.array(state) - eps * rates), TILTED))
    velocity = (ahead - behind) / (2.0 * eps)
    kinetic = 0.5 * TILTED.M_B * float(velocity @ velocity)
    potential = TILTED.M_B * TILTED.g * ball_position(state, TILTED)[2]
    assert energy(state, TILTED) - potential == pytest.approx(kinetic, rel=1e-9)


def test_model_ball_position_is_that_of_its_state():
    model = PendulumModel(TILTED, [0.3, 0.0, 0.1, 0.0, -0.2, 0.0, -0.05, 0.0])
    model.step(1.0, -2.0, 0.05)
    assert model.ball_position() == pytest.approx(ball_position(model.state, TILTED), abs=1e-15)


def test_energy_of_the_upright_ball_at_rest_is_its_potential():
    p = PendulumParameters()
    assert energy([0.0] * 8, p) == pytest.approx(p.M_B * p.g * p.l, rel=1e-15)


@pytest.mark.parametrize("p", [PendulumParameters(), TILTED], ids=["level", "tilted"])
def test_free_swing_about_hanging_conserves_energy(p):
    """Cart at rest, V = 0: a spherical pendulum about a fixed pivot; 10 s of 1 ms RK4."""
    start = [math.pi - 0.4, 0.5, 0.12, 0.0, 0.3, -0.8, -0.07, 0.0]
    model = PendulumModel(p, start)
    states = simulate(model, 0.0, 0.0, 0.001, 10_000)
    energies = np.array([energy(s, p) for s in states[::10]])
    lowest = energy([math.pi + p.theta, 0.0, 0.12, 0.0, p.gamma, 0.0, -0.07, 0.0], p)
    E_0 = energy(start, p)
    # Relative to the swing energy above the lowest point, which is stricter than to |E|.
    assert np.max(np.abs(energies - E_0)) < 1e-9 * (E_0 - lowest)  # measured 2e-12
    assert np.all(states[:, [2, 3, 6, 7]] == [0.12, 0.0, -0.07, 0.0])  # the cart stays still
    assert np.ptp(states[:, 0]) > 0.5 and np.ptp(states[:, 4]) > 0.5  # it really swings


# -- the stepper -----------------------------------------------------------------------------


def test_two_second_fall_matches_solve_ivp():
    """Rod 2 degrees off upright in both psi and vartheta, tilted table and camera, V held.

    The rod falls diagonally (the angles relative to the camera offsets start equal), so
    vartheta - gamma stays near 45 degrees, away from the coordinate singularity
    cos(vartheta - gamma) = 0 of (3.34), while psi swings through a full turn.
    """
    p = TILTED
    two_degrees = math.radians(2.0)
    start = [p.theta + two_degrees, 0.0, 0.0, 0.0, p.gamma + two_degrees, 0.0, 0.0, 0.0]
    V_x, V_y = 0.3, -0.2
    states = simulate(PendulumModel(p, start), V_x, V_y, 0.001, 2000)
    times = 0.001 * np.arange(1, 2001)
    reference = solve_ivp(
        lambda t, s: derivatives(s, V_x, V_y, p),
        (0.0, 2.0),
        start,
        method="DOP853",
        t_eval=times,
        rtol=1e-10,
        atol=1e-13,
    )
    assert reference.success
    angles = states[:, [0, 4]]
    assert np.max(np.abs(angles - reference.y[[0, 4]].T)) < 1e-7  # measured 2e-9
    assert np.max(np.abs(states[:, [2, 6]] - reference.y[[2, 6]].T)) < 1e-9
    assert np.max(np.abs(angles[:, 0])) > math.pi  # it has fallen over and swung round


def test_one_8ms_step_equals_eight_1ms_steps():
    start = [0.05, 0.2, 0.01, 0.0, -0.03, 0.1, 0.0, 0.02]
    one = PendulumModel(TILTED, start)
    one.step(2.0, -1.0, 0.008)
    eight = PendulumModel(TILTED, start)
    simulate(eight, 2.0, -1.0, 0.001, 8)
    np.testing.assert_allclose(one.state, eight.state, rtol=1e-13, atol=1e-15)


def test_substeps_make_a_long_step_accurate():
    """One 8 ms step: eight 1 ms RK4 substeps err about 8^4 times less than one 8 ms substep."""
    start = [0.05, 0.2, 0.01, 0.0, -0.03, 0.1, 0.0, 0.02]
    exact = solve_ivp(
        lambda t, s: derivatives(s, 2.0, -1.0, TILTED),
        (0.0, 0.008),
        start,
        method="DOP853",
        rtol=1e-13,
        atol=1e-15,
    ).y[:, -1]
    errors = []
    for max_substep in (0.001, 0.008):
        model = PendulumModel(
            PendulumParameters(**{**vars(TILTED), "max_substep": max_substep}), start
        )
        model.step(2.0, -1.0, 0.008)
        errors.append(np.max(np.abs(model.state - exact)))
    fine, coarse = errors
    assert coarse < 1e-6
    assert fine < coarse / 1000.0


def test_uneven_step_uses_equal_substeps():
    """h = 2.5 ms with 1 ms substeps is three RK4 steps of h / 3."""
    start = [0.05, 0.2, 0.01, 0.0, -0.03, 0.1, 0.0, 0.02]
    uneven = PendulumModel(TILTED, start)
    uneven.step(1.0, 1.0, 0.0025)
    thirds = PendulumModel(TILTED, start)
    simulate(thirds, 1.0, 1.0, 0.0025 / 3, 3)
    np.testing.assert_allclose(uneven.state, thirds.state, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("V_limit", [2.0, 0.5])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_voltage_limit_saturates(V_limit, sign):
    start = [0.0] * 8
    limited = PendulumModel(PendulumParameters(V_limit=V_limit), start)
    limited.step(sign * 10.0, -sign * 10.0, 0.01)
    at_limit = PendulumModel(PendulumParameters(), start)
    at_limit.step(sign * V_limit, -sign * V_limit, 0.01)
    assert limited.state == at_limit.state
    assert sign * limited.state[3] > 0.0 > sign * limited.state[7]


def test_zero_step_keeps_the_state_and_negative_step_is_an_error():
    model = PendulumModel(PendulumParameters(), [0.1] * 8)
    model.step(1.0, 1.0, 0.0)
    assert model.state == [0.1] * 8
    with pytest.raises(ValueError, match="step size"):
        model.step(1.0, 1.0, -0.001)


def test_bad_parameters_and_state_are_rejected():
    with pytest.raises(ValueError, match="l must be positive"):
        PendulumParameters(l=0.0)
    with pytest.raises(ValueError, match="tau_x must be positive"):
        PendulumParameters(tau_x=-0.1)
    with pytest.raises(ValueError, match="V_limit"):
        PendulumParameters(V_limit=-1.0)
    with pytest.raises(ValueError, match="8 elements"):
        PendulumModel(PendulumParameters(), [0.0] * 4)


# -- the FMU ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pendulum_fmu(tmp_path_factory):
    from pendulum3d.cosim.build import build_fmu

    return str(build_fmu("Pendulum3D", tmp_path_factory.mktemp("fmu")))


def test_fmu_is_valid(pendulum_fmu):
    assert validate_fmu(pendulum_fmu) == []


def test_fmu_matches_the_model_for_one_second(pendulum_fmu):
    start = dict(psi_0=0.03, vartheta_0=-0.02, x_0=0.01, y_dot_0=0.05)
    parameters = dict(alpha=0.05, beta=-0.08, theta=0.03, gamma=-0.04, l=0.6)
    V_x, V_y = 1.0, -0.5
    signal = np.array(
        [(0.0, V_x, V_y), (1.0, V_x, V_y)],
        dtype=[("time", float), ("V_x", float), ("V_y", float)],
    )
    result = fmpy.simulate_fmu(
        pendulum_fmu,
        stop_time=1.0,
        step_size=0.001,
        output_interval=0.001,
        start_values={**start, **parameters},
        input=signal,
    )
    p = PendulumParameters(**parameters)
    initial = [start.get(f"{name}_0", 0.0) for name in STATE_NAMES]
    model = PendulumModel(p, initial)
    expected = np.vstack([initial, simulate(model, V_x, V_y, 0.001, 1000)])
    for k, name in enumerate(STATE_NAMES):
        np.testing.assert_allclose(result[name], expected[:, k], rtol=1e-12, atol=1e-14)
    balls = np.array([ball_position(state, p) for state in expected])
    for k, name in enumerate(("ball_X", "ball_Y", "ball_Z")):
        np.testing.assert_allclose(result[name], balls[:, k], rtol=1e-12, atol=1e-14)
    assert result["time"][-1] == pytest.approx(1.0)


FRESH_PROCESS_RUN = """
import sys
import fmpy
start = {"psi_0": 0.03}
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.5, step_size=0.001, start_values=start)
print(result["psi"][-1], result["ball_Z"][-1])
# imported by the FMU under its own package's name, not by this script
print(*(m.__file__ for n, m in sys.modules.items() if n.endswith(".plant.model")))
"""


def test_fmu_runs_its_bundled_model_in_a_fresh_process(pendulum_fmu, tmp_path):
    """The FMU runs the copy it carries, in its build's package (resources/pendulum3d_...)."""
    completed = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS_RUN, pendulum_fmu],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=True,
    )
    values, module_file = completed.stdout.strip().splitlines()[-2:]
    psi, ball_Z = map(float, values.split())
    model = PendulumModel(PendulumParameters(), [0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    simulate(model, 0.0, 0.0, 0.001, 500)
    assert psi == pytest.approx(model.state[0], rel=1e-12)
    assert ball_Z == pytest.approx(model.ball_position()[2], rel=1e-12)
    parts = Path(module_file).parts
    assert "resources" in parts and parts[parts.index("resources") + 1].startswith("pendulum3d_")
