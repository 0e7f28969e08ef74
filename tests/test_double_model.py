"""The double 3D inverted pendulum: Lagrange re-derivation, energy, linearisation, reduction."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from pendulum3d.controllers.double_linear_model import DoubleNominalPlant, double_plant_matrices
from pendulum3d.plant.double_model import (
    STATE_NAMES,
    DoublePendulumModel,
    DoublePendulumParameters,
    ball_positions,
    derivatives,
    energy,
    linearize,
)
from pendulum3d.plant.model import PendulumModel, PendulumParameters


def lagrange_accelerations():
    """The four angular accelerations from d/dt dL/dq' - dL/dq + dD/dq' = 0 (sympy).

    ``L = T - V`` with ``T = sum M_k/2 |P_k'|^2`` and ``V = g sum M_k Z_k`` of the balls
    ``P_1 = C + l_1 u_1``, ``P_2 = P_1 + l_2 u_2`` ((3.20) per link), the cart ``x, y``
    prescribed; ``D`` is Rayleigh's function of the pivot and of the joint's relative rates.

    Returns
    -------
    callable
        ``angular(q, q_dot, (x'', y''), parameters)`` -> ``(psi_1'', vartheta_1'', psi_2'',
        vartheta_2'')`` with ``q = (psi_1, vartheta_1, psi_2, vartheta_2, x, y)`` and
        ``parameters = (M_1, M_2, l_1, l_2, g, alpha, beta, theta, gamma, b_psi,
        b_vartheta, b_psi_2, b_vartheta_2)``.
    """
    sp = pytest.importorskip("sympy")
    q = sp.symbols("psi_1 vartheta_1 psi_2 vartheta_2 x y")
    q_dot = sp.symbols("psi_1_dot vartheta_1_dot psi_2_dot vartheta_2_dot x_dot y_dot")
    q_ddot = sp.symbols("psi_1_ddot vartheta_1_ddot psi_2_ddot vartheta_2_ddot x_ddot y_ddot")
    parameters = sp.symbols(
        "M_1 M_2 l_1 l_2 g alpha beta theta gamma b_psi b_vartheta b_psi_2 b_vartheta_2"
    )
    M_1, M_2, l_1, l_2, g, alpha, beta, theta, gamma = parameters[:9]
    b_psi, b_vartheta, b_psi_2, b_vartheta_2 = parameters[9:]
    psi_1, vt_1, psi_2, vt_2, x, y = q

    def rod(psi, vt, l):
        return l * sp.Matrix(
            [sp.cos(vt - gamma) * sp.sin(psi - theta), sp.sin(vt - gamma),
             sp.cos(vt - gamma) * sp.cos(psi - theta)]
        )  # (3.20)  # fmt: skip

    cart = sp.Matrix(
        [x * sp.cos(alpha) + y * sp.sin(alpha) * sp.sin(beta), y * sp.cos(beta),
         -x * sp.sin(alpha) + y * sp.cos(alpha) * sp.sin(beta)]
    )  # (3.20)  # fmt: skip
    P_1 = cart + rod(psi_1, vt_1, l_1)
    P_2 = P_1 + rod(psi_2, vt_2, l_2)

    def velocity(P):
        return sp.Matrix([sum(sp.diff(c, a) * d for a, d in zip(q, q_dot, strict=True)) for c in P])

    v_1, v_2 = velocity(P_1), velocity(P_2)
    L = M_1 / 2 * v_1.dot(v_1) + M_2 / 2 * v_2.dot(v_2) - g * (M_1 * P_1[2] + M_2 * P_2[2])
    D = (
        b_psi * q_dot[0] ** 2 + b_vartheta * q_dot[1] ** 2
        + b_psi_2 * (q_dot[2] - q_dot[0]) ** 2 + b_vartheta_2 * (q_dot[3] - q_dot[1]) ** 2
    ) / 2  # fmt: skip

    def lagrange_equation(i):
        momentum = sp.diff(L, q_dot[i])
        d_dt = sum(
            sp.diff(momentum, a) * a_dot
            for a, a_dot in zip((*q, *q_dot), (*q_dot, *q_ddot), strict=True)
        )
        return d_dt - sp.diff(L, q[i]) + sp.diff(D, q_dot[i])

    mass, force = sp.linear_eq_to_matrix([lagrange_equation(i) for i in range(4)], q_ddot[:4])
    arguments = (q, q_dot, q_ddot[4:], parameters)
    mass_of, force_of = sp.lambdify(arguments, mass), sp.lambdify(arguments, force)

    def angular(q_value, q_dot_value, cart_ddot, parameter_values):
        values = (q_value, q_dot_value, cart_ddot, parameter_values)
        return np.linalg.solve(mass_of(*values), force_of(*values)).ravel()

    return angular


def random_parameters(rng: random.Random) -> DoublePendulumParameters:
    return DoublePendulumParameters(
        M_1=rng.uniform(0.05, 0.3), M_2=rng.uniform(0.02, 0.3),
        l_1=rng.uniform(0.2, 0.8), l_2=rng.uniform(0.1, 0.8),
        alpha=rng.uniform(-0.2, 0.2), beta=rng.uniform(-0.2, 0.2),
        theta=rng.uniform(-0.2, 0.2), gamma=rng.uniform(-0.2, 0.2),
        b_x=rng.uniform(0.0, 5.0), b_y=rng.uniform(0.0, 5.0),
        b_psi=rng.uniform(0.0, 0.05), b_vartheta=rng.uniform(0.0, 0.05),
        b_psi_2=rng.uniform(0.0, 0.05), b_vartheta_2=rng.uniform(0.0, 0.05),
    )  # fmt: skip


def random_state(rng: random.Random) -> list[float]:
    return [rng.uniform(-0.6, 0.6) if i % 2 == 0 else rng.uniform(-2.0, 2.0) for i in range(12)]


def test_equations_are_those_lagrange_gives():
    angular = lagrange_accelerations()
    rng = random.Random(5)
    for _ in range(20):
        p, state = random_parameters(rng), random_state(rng)
        V_x, V_y = rng.uniform(-5, 5), rng.uniform(-5, 5)
        d = derivatives(state, V_x, V_y, p)
        q = [state[i] for i in (0, 4, 8, 10, 2, 6)]
        q_dot = [state[i] for i in (1, 5, 9, 11, 3, 7)]
        expected = angular(q, q_dot, (d[3], d[7]), (
            p.M_1, p.M_2, p.l_1, p.l_2, p.g, p.alpha, p.beta, p.theta, p.gamma,
            p.b_psi, p.b_vartheta, p.b_psi_2, p.b_vartheta_2,
        ))  # fmt: skip
        model = [d[1], d[5], d[9], d[11]]
        np.testing.assert_allclose(model, expected, rtol=1e-10, atol=1e-10)
        # and the carts follow (3.37)/(3.38) with the ball-screw friction
        assert d[3] == pytest.approx(p.K_x / p.tau_x * V_x - (1 / p.tau_x + p.b_x) * state[3])


def test_energy_is_conserved_without_friction_input_and_cart_motion():
    p = DoublePendulumParameters(alpha=0.05, beta=-0.03, theta=0.02, gamma=-0.04)
    state = [0.3, 0.5, 0.0, 0.0, -0.2, -0.4, 0.0, 0.0, -0.4, 1.0, 0.3, -0.7]
    model = DoublePendulumModel(p, state)
    start = energy(model.state, p)
    worst = 0.0
    for _ in range(500):  # 0.5 s of a swing through tens of degrees
        model.step(0.0, 0.0, 0.001)
        worst = max(worst, abs(energy(model.state, p) - start) / abs(start))
    assert worst < 1e-8
    assert abs(model.state[8] - state[8]) > 0.05  # it did swing


def test_linearisation_matches_finite_differences_and_the_exact_upright_model():
    p = DoublePendulumParameters()
    A, B = linearize(p)
    A_exact, B_exact = double_plant_matrices(DoubleNominalPlant())
    np.testing.assert_allclose(A, A_exact, atol=1e-6)
    np.testing.assert_allclose(B, B_exact, atol=1e-8)
    # finite differences at a tilted, moving point of an inclined table, step 1e-4
    rng = random.Random(3)
    q = random_parameters(rng)
    point = np.array(random_state(rng)) * 0.3
    A_1, B_1 = linearize(q, point, eps=1e-5)
    A_2, B_2 = linearize(q, point, eps=1e-3)
    np.testing.assert_allclose(A_1, A_2, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(B_1, B_2, rtol=1e-4, atol=1e-7)
    # the upright eigenvalues: per axis two unstable and two stable angle modes
    eigenvalues = np.sort(np.linalg.eigvals(A_exact).real)
    unstable = eigenvalues[eigenvalues > 1e-9]
    np.testing.assert_allclose(unstable, [3.5268, 3.5268, 6.8133, 6.8133], rtol=1e-4)


def test_without_upper_mass_the_lower_link_is_the_single_pendulum():
    common = dict(alpha=0.05, beta=-0.04, theta=0.03, gamma=-0.02, b_x=2.0, b_y=1.0,
                  b_psi=0.002, b_vartheta=0.003)  # fmt: skip
    single = PendulumModel(PendulumParameters(M_B=0.1, l=0.5, **common), [0.02, 0.1, 0.0,
                           0.0, -0.03, 0.05, 0.01, 0.0])  # fmt: skip
    double = DoublePendulumModel(
        DoublePendulumParameters(M_1=0.1, l_1=0.5, M_2=0.0, **common),
        [*single.state, 0.2, -0.5, 0.1, 0.3],
    )
    worst = 0.0
    for k in range(1000):
        V_x, V_y = 3.0 * math.sin(7.0 * k * 1e-3), -2.0 * math.cos(5.0 * k * 1e-3)
        single.step(V_x, V_y, 0.001)
        double.step(V_x, V_y, 0.001)
        worst = max(
            worst, max(abs(a - b) for a, b in zip(single.state, double.state[:8], strict=True))
        )
    assert worst < 1e-9
    assert abs(single.state[0]) > 0.05  # the pendulum moved away from its start
    ball = single.ball_position()
    np.testing.assert_allclose(double.ball_positions()[:3], ball, atol=1e-9)


def test_ball_positions_follow_the_rods():
    p = DoublePendulumParameters()
    state = [0.0] * 12
    state[2], state[6] = 0.1, -0.05
    assert ball_positions(state, p) == pytest.approx((0.1, -0.05, 0.5, 0.1, -0.05, 1.0))
    state[8] = math.pi / 2  # upper rod along +X
    assert ball_positions(state, p)[3:] == pytest.approx((0.6, -0.05, 0.5))


@pytest.mark.parametrize("name", ["M_1", "l_1", "l_2"])
def test_non_positive_sizes_are_refused(name):
    with pytest.raises(ValueError, match=name):
        DoublePendulumParameters(**{name: 0.0})
    with pytest.raises(ValueError, match="M_2"):
        DoublePendulumParameters(M_2=-0.1)


def test_state_names():
    assert STATE_NAMES[8:] == ("psi_2", "psi_2_dot", "vartheta_2", "vartheta_2_dot")
