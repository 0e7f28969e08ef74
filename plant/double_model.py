"""Nonlinear double 3D inverted pendulum on the xy-table (thesis 6.2), Lagrange's equations.

Two point masses on massless rods in series on the cart of Pendulum3D: the lower ball
``M_1`` at ``l_1`` from the pivot on the cart, the upper ball ``M_2`` at ``l_2`` from the
lower ball.  Each rod has its own angle pair in the convention of 3.2.2: its direction in
frame 0 is that of (3.20) with its own angles,
``u_i = (cos(vartheta_i - gamma) sin(psi_i - theta), sin(vartheta_i - gamma),
cos(vartheta_i - gamma) cos(psi_i - theta))``, so the balls are at
``P_1 = C + l_1 u_1`` and ``P_2 = P_1 + l_2 u_2`` with ``C`` the cart's pivot of (3.20).
The lower link's angles are called ``psi``, ``vartheta`` (``psi_1``, ``vartheta_1``): with
``M_2 = 0`` they are the single pendulum's.

Lagrange's equations for the four angles with the cart's motion given by the motor/cart
models (3.37)/(3.38) (as (3.34)/(3.35) for the single pendulum) are, per ball ``k`` with
the Jacobian ``J_k = dP_k/dq`` of ``q = (psi_1, vartheta_1, psi_2, vartheta_2)``,
``sum_k M_k J_k^T (P_k'' + g e_Z) = Q`` with ``Q`` the friction torques; this module
evaluates them in that form on plain floats, and :mod:`plant.double_derivation` derives
them with sympy from ``L = T - V`` and checks the two agree (tests/test_double_model.py).
The lower rows are divided by ``(M_1 + M_2) l_1^2``, the upper ones by ``M_2 l_2^2``, so
the ball masses enter only as ``mu = M_2 / (M_1 + M_2)`` and ``M_2 = 0`` leaves the
lower link's equations exactly those of Pendulum3D (the upper ball then follows as a
massless pendulum on the lower ball).

Friction as in Pendulum3D (Rayleigh's dissipation function, docs/plant.md): ball screws
``b_x``, ``b_y``; the pivot on the cart ``b_psi``, ``b_vartheta`` on the lower angles; the
joint between the links ``b_psi_2``, ``b_vartheta_2`` on the relative rates
``psi_2' - psi_1'``, ``vartheta_2' - vartheta_1'`` (exact for the small relative angles of
the balanced pendulum; a joint's true relative rotation differs at second order).

State order: the single pendulum's (4.42) followed by the upper link:
``psi, psi_dot, x, x_dot, vartheta, vartheta_dot, y, y_dot, psi_2, psi_2_dot, vartheta_2,
vartheta_2_dot``; SI units, voltages in V.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pendulum3d.plant.model import STATE_NAMES as SINGLE_STATE_NAMES
from pendulum3d.plant.model import central_differences, held_substeps

#: State order: the single pendulum's (4.42), then the upper link's angles and rates.
STATE_NAMES = (*SINGLE_STATE_NAMES, "psi_2", "psi_2_dot", "vartheta_2", "vartheta_2_dot")
#: Indices of the four angles and their rates in :data:`STATE_NAMES`.
ANGLE_INDICES = (0, 4, 8, 10)
RATE_INDICES = (1, 5, 9, 11)


@dataclass(frozen=True)
class DoublePendulumParameters:
    """Physical parameters of the double pendulum, table, camera and motors.

    Attributes
    ----------
    M_1, l_1 : float
        Lower ball mass [kg] and rod length [m]: the single pendulum's (4.2.1.5).
    M_2, l_2 : float
        Upper ball mass [kg] and rod length [m].  Not from the thesis (6.2 names the
        system, not its sizes): ``l_2 = l_1`` and ``M_2 = M_1 / 2`` make the faster
        unstable pole ``6.81 1/s`` per axis (docs/double-pendulum.md), whose doubling
        time ``ln 2 / 6.81 = 102 ms`` is 6.4 times the camera's 16 ms (6.2: 8 ms period
        plus 8 ms latency); ``l_2 = l_1 / 2`` would give 8.50 1/s, a heavier upper ball
        faster still.
        ``M_2 = 0`` is allowed (the reduction to Pendulum3D) only without joint friction.
    g : float
        Gravity [m/s^2].
    alpha, beta, theta, gamma : float
        Table (3.17) and camera (3.19) inclinations [rad], as in Pendulum3D.
    tau_x, K_x, tau_y, K_y : float
        Motor/cart models (3.37)/(3.38), [Bro06].
    b_x, b_y, b_psi, b_vartheta : float
        Ball-screw [1/s] and pivot [N m s/rad] friction as in Pendulum3D (thesis 6.2).
    b_psi_2, b_vartheta_2 : float
        Viscous friction of the joint between the links on the relative rates
        [N m s/rad].  0 by default.
    V_limit : float
        Saturation ``|V| <= V_limit`` [V]; 0 means none.
    max_substep : float
        Largest internal RK4 step [s].
    """

    M_1: float = 0.1  # 4.2.1.5
    l_1: float = 0.5  # 4.2.1.5
    M_2: float = 0.05
    l_2: float = 0.5
    g: float = 9.81
    alpha: float = 0.0
    beta: float = 0.0
    theta: float = 0.0
    gamma: float = 0.0
    tau_x: float = 0.0714  # (3.37)
    K_x: float = 0.0241  # (3.37)
    tau_y: float = 0.04  # (3.38)
    K_y: float = 0.0239  # (3.38)
    b_x: float = 0.0
    b_y: float = 0.0
    b_psi: float = 0.0
    b_vartheta: float = 0.0
    b_psi_2: float = 0.0
    b_vartheta_2: float = 0.0
    V_limit: float = 0.0
    max_substep: float = 0.001

    def __post_init__(self) -> None:
        for name in ("M_1", "l_1", "l_2", "tau_x", "tau_y", "max_substep"):
            if not getattr(self, name) > 0.0:  # also rejects NaN
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("M_2", "g", "V_limit", "b_x", "b_y", "b_psi", "b_vartheta"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("b_psi_2", "b_vartheta_2"):
            value = getattr(self, name)
            if not value >= 0.0 or (value > 0.0 and self.M_2 == 0.0):
                raise ValueError(f"{name} must be >= 0 (and 0 when M_2 = 0), got {value!r}")


def _direction(s_psi: float, c_psi: float, s_vt: float, c_vt: float):
    """Rod direction ``u`` of (3.20), its partial derivatives and its centripetal terms.

    Returns ``(u, e_psi, e_vt, u_psipsi, u_psivt)`` as 3-tuples in frame 0, with
    ``e_psi = du/dpsi``, ``e_vt = du/dvartheta``, ``u_psipsi = d2u/dpsi2`` and
    ``u_psivt = d2u/dpsi dvartheta``; ``d2u/dvartheta2 = -u``.
    """
    return (
        (c_vt * s_psi, s_vt, c_vt * c_psi),
        (c_vt * c_psi, 0.0, -c_vt * s_psi),
        (-s_vt * s_psi, c_vt, -s_vt * c_psi),
        (-c_vt * s_psi, 0.0, -c_vt * c_psi),
        (-s_vt * c_psi, 0.0, s_vt * s_psi),
    )


Accelerations = Callable[..., tuple[float, float, float, float, float, float]]


@lru_cache(maxsize=32)
def make_accelerations(p: DoublePendulumParameters) -> Accelerations:
    """Build the acceleration function with the constants of ``p`` folded in.

    Returns
    -------
    callable
        ``accelerations(psi, psi_dot, x_dot, vartheta, vartheta_dot, y_dot, psi_2,
        psi_2_dot, vartheta_2, vartheta_2_dot, V_x, V_y)`` returning ``(psi_ddot, x_ddot,
        vartheta_ddot, y_ddot, psi_2_ddot, vartheta_2_ddot)`` as floats [rad/s^2, m/s^2].
    """
    sin_alpha, cos_alpha = math.sin(p.alpha), math.cos(p.alpha)
    sin_beta, cos_beta = math.sin(p.beta), math.cos(p.beta)
    theta, gamma, g = p.theta, p.gamma, p.g
    l_1, l_2 = p.l_1, p.l_2
    mu = p.M_2 / (p.M_1 + p.M_2)
    ratio = l_2 / l_1
    damping_x, gain_x = 1.0 / p.tau_x + p.b_x, p.K_x / p.tau_x  # (3.37) with friction
    damping_y, gain_y = 1.0 / p.tau_y + p.b_y, p.K_y / p.tau_y  # (3.38) with friction
    # Friction torques divided by the rows' scales (M_1 + M_2) l_1^2 and M_2 l_2^2.
    lower = (p.M_1 + p.M_2) * l_1 * l_1
    k_psi, k_vt = p.b_psi / lower, p.b_vartheta / lower
    k_psi_21, k_vt_21 = p.b_psi_2 / lower, p.b_vartheta_2 / lower
    upper = p.M_2 * l_2 * l_2
    k_psi_22 = p.b_psi_2 / upper if upper > 0.0 else 0.0
    k_vt_22 = p.b_vartheta_2 / upper if upper > 0.0 else 0.0
    sin, cos = math.sin, math.cos

    def accelerations(
        psi, psi_dot, x_dot, vt, vt_dot, y_dot, psi2, psi2_dot, vt2, vt2_dot, V_x, V_y
    ):
        x_ddot = gain_x * V_x - damping_x * x_dot  # (3.37)
        y_ddot = gain_y * V_y - damping_y * y_dot  # (3.38)
        # Cart acceleration in frame 0 ((3.20) twice differentiated) plus gravity, per l_1.
        w_X = (x_ddot * cos_alpha + y_ddot * sin_alpha * sin_beta) / l_1
        w_Y = y_ddot * cos_beta / l_1
        w_Z = (-x_ddot * sin_alpha + y_ddot * cos_alpha * sin_beta + g) / l_1
        s1, c1 = sin(psi - theta), cos(psi - theta)
        t1, d1 = sin(vt - gamma), cos(vt - gamma)
        s2, c2 = sin(psi2 - theta), cos(psi2 - theta)
        t2, d2 = sin(vt2 - gamma), cos(vt2 - gamma)
        u1, ep1, ev1, upp1, upv1 = _direction(s1, c1, t1, d1)
        u2, ep2, ev2, upp2, upv2 = _direction(s2, c2, t2, d2)
        # Centripetal accelerations of the two rods per unit length.
        pp1, pv1, vv1 = psi_dot * psi_dot, 2.0 * psi_dot * vt_dot, vt_dot * vt_dot
        pp2, pv2, vv2 = psi2_dot * psi2_dot, 2.0 * psi2_dot * vt2_dot, vt2_dot * vt2_dot
        a1 = tuple(upp1[i] * pp1 + upv1[i] * pv1 - u1[i] * vv1 for i in range(3))
        a2 = tuple(upp2[i] * pp2 + upv2[i] * pv2 - u2[i] * vv2 for i in range(3))
        # Known part of the upper ball's acceleration per l_1 (cart, gravity, both rods).
        k_X = w_X + a1[0] + ratio * a2[0]
        k_Y = w_Y + a1[1] + ratio * a2[1]
        k_Z = w_Z + a1[2] + ratio * a2[2]
        # Lower rows, /(M_1 + M_2) l_1^2: e_1 . (w + a1 + mu ratio a2 + A_1 + mu ratio A_2).
        mr = mu * ratio
        m_X = w_X + a1[0] + mr * a2[0]
        m_Y = w_Y + a1[1] + mr * a2[1]
        m_Z = w_Z + a1[2] + mr * a2[2]
        r_psi = -(ep1[0] * m_X + ep1[2] * m_Z) - k_psi * psi_dot + k_psi_21 * (psi2_dot - psi_dot)
        r_vt = -(ev1[0] * m_X + ev1[1] * m_Y + ev1[2] * m_Z) - k_vt * vt_dot
        r_vt += k_vt_21 * (vt2_dot - vt_dot)
        # Upper rows, /(M_2 l_2^2) times l_2 / l_1: e_2 . (k + A_1 + ratio A_2).
        q_psi = -(ep2[0] * k_X + ep2[2] * k_Z) - k_psi_22 * ratio * (psi2_dot - psi_dot)
        q_vt = -(ev2[0] * k_X + ev2[1] * k_Y + ev2[2] * k_Z) - k_vt_22 * ratio * (vt2_dot - vt_dot)
        # Mass matrix: lower diag(d1^2, 1), upper ratio diag(d2^2, 1) (e_psi . e_vt = 0),
        # coupling C_rs = e_r1 . e_s2 (lower rows times mu ratio, upper rows times 1).
        c_pp = ep1[0] * ep2[0] + ep1[2] * ep2[2]
        c_pv = ep1[0] * ev2[0] + ep1[2] * ev2[2]
        c_vp = ev1[0] * ep2[0] + ev1[2] * ep2[2]
        c_vv = ev1[0] * ev2[0] + ev1[1] * ev2[1] + ev1[2] * ev2[2]
        inv_11 = 1.0 / (d1 * d1)
        # Schur complement on the upper accelerations b = (psi_2'', vartheta_2''):
        # (D_2 - mu ratio C^T D_1^-1 C) b = q - C^T D_1^-1 r, a = D_1^-1 (r - mu ratio C b).
        f_p, f_v = r_psi * inv_11, r_vt
        h_p = q_psi - (c_pp * f_p + c_vp * f_v)
        h_v = q_vt - (c_pv * f_p + c_vv * f_v)
        s_pp = ratio * d2 * d2 - mr * (c_pp * c_pp * inv_11 + c_vp * c_vp)
        s_pv = -mr * (c_pp * c_pv * inv_11 + c_vp * c_vv)
        s_vv = ratio - mr * (c_pv * c_pv * inv_11 + c_vv * c_vv)
        det = s_pp * s_vv - s_pv * s_pv
        psi2_ddot = (s_vv * h_p - s_pv * h_v) / det
        vt2_ddot = (s_pp * h_v - s_pv * h_p) / det
        if mr == 0.0:
            psi_ddot, vt_ddot = f_p, f_v
        else:
            psi_ddot = (r_psi - mr * (c_pp * psi2_ddot + c_pv * vt2_ddot)) * inv_11
            vt_ddot = r_vt - mr * (c_vp * psi2_ddot + c_vv * vt2_ddot)
        return psi_ddot, x_ddot, vt_ddot, y_ddot, psi2_ddot, vt2_ddot

    return accelerations


def derivatives(
    state: Sequence[float], V_x: float, V_y: float, p: DoublePendulumParameters
) -> tuple[float, ...]:
    """Time derivative of the state (Lagrange's equations with (3.37)/(3.38)).

    Parameters
    ----------
    state : sequence of float, length 12
        In :data:`STATE_NAMES` order.
    V_x, V_y : float
        Motor voltages [V] (not saturated here).
    p : DoublePendulumParameters

    Returns
    -------
    tuple of float, length 12
        The derivative in :data:`STATE_NAMES` order.
    """
    psi, psi_dot, _x, x_dot, vt, vt_dot, _y, y_dot, psi2, psi2_dot, vt2, vt2_dot = state
    psi_ddot, x_ddot, vt_ddot, y_ddot, psi2_ddot, vt2_ddot = make_accelerations(p)(
        psi, psi_dot, x_dot, vt, vt_dot, y_dot, psi2, psi2_dot, vt2, vt2_dot, V_x, V_y
    )
    return (
        psi_dot, psi_ddot, x_dot, x_ddot, vt_dot, vt_ddot, y_dot, y_ddot,
        psi2_dot, psi2_ddot, vt2_dot, vt2_ddot,
    )  # fmt: skip


@lru_cache(maxsize=32)
def make_ball_positions(p: DoublePendulumParameters) -> Callable[..., tuple[float, ...]]:
    """Build the function of both balls' positions in frame 0, (3.20) per link.

    Returns
    -------
    callable
        ``positions(psi, x, vartheta, y, psi_2, vartheta_2)`` [rad, m] returning
        ``(X_1, Y_1, Z_1, X_2, Y_2, Z_2)`` [m].
    """
    sin_alpha, cos_alpha = math.sin(p.alpha), math.cos(p.alpha)
    cos_beta = math.cos(p.beta)
    sin_alpha_sin_beta = sin_alpha * math.sin(p.beta)
    cos_alpha_sin_beta = cos_alpha * math.sin(p.beta)
    theta, gamma, l_1, l_2 = p.theta, p.gamma, p.l_1, p.l_2
    sin, cos = math.sin, math.cos

    def positions(psi, x, vartheta, y, psi_2, vartheta_2):
        rod_1 = l_1 * cos(vartheta - gamma)
        rod_2 = l_2 * cos(vartheta_2 - gamma)
        X_1 = x * cos_alpha + y * sin_alpha_sin_beta + rod_1 * sin(psi - theta)
        Y_1 = y * cos_beta + l_1 * sin(vartheta - gamma)
        Z_1 = -x * sin_alpha + y * cos_alpha_sin_beta + rod_1 * cos(psi - theta)
        return (
            X_1, Y_1, Z_1,
            X_1 + rod_2 * sin(psi_2 - theta),
            Y_1 + l_2 * sin(vartheta_2 - gamma),
            Z_1 + rod_2 * cos(psi_2 - theta),
        )  # fmt: skip

    return positions


def ball_positions(state: Sequence[float], p: DoublePendulumParameters) -> tuple[float, ...]:
    """Both balls' positions ``(X_1, Y_1, Z_1, X_2, Y_2, Z_2)`` in frame 0 [m], (3.20)."""
    return make_ball_positions(p)(state[0], state[2], state[4], state[6], state[8], state[10])


def energy(state: Sequence[float], p: DoublePendulumParameters) -> float:
    """Kinetic plus potential energy of both balls [J] ((3.21), (3.23) per ball).

    Parameters
    ----------
    state : sequence of float, length 12
        In :data:`STATE_NAMES` order.
    p : DoublePendulumParameters

    Returns
    -------
    float
        Energy [J].
    """
    psi, psi_dot, _, x_dot, vt, vt_dot, _, y_dot, psi2, psi2_dot, vt2, vt2_dot = state
    sa, ca, sb, cb = math.sin(p.alpha), math.cos(p.alpha), math.sin(p.beta), math.cos(p.beta)
    cart = (x_dot * ca + y_dot * sa * sb, y_dot * cb, -x_dot * sa + y_dot * ca * sb)
    rates = []
    for angle_psi, angle_vt, rate_psi, rate_vt, l in (
        (psi, vt, psi_dot, vt_dot, p.l_1),
        (psi2, vt2, psi2_dot, vt2_dot, p.l_2),
    ):
        _, e_psi, e_vt, _, _ = _direction(
            math.sin(angle_psi - p.theta), math.cos(angle_psi - p.theta),
            math.sin(angle_vt - p.gamma), math.cos(angle_vt - p.gamma),
        )  # fmt: skip
        rates.append([l * (e_psi[i] * rate_psi + e_vt[i] * rate_vt) for i in range(3)])
    v_1 = [cart[i] + rates[0][i] for i in range(3)]
    v_2 = [v_1[i] + rates[1][i] for i in range(3)]
    kinetic = 0.5 * (p.M_1 * sum(v * v for v in v_1) + p.M_2 * sum(v * v for v in v_2))
    positions = ball_positions(state, p)
    return kinetic + p.g * (p.M_1 * positions[2] + p.M_2 * positions[5])


def linearize(
    p: DoublePendulumParameters, state: Sequence[float] | None = None, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`derivatives` by central differences.

    Parameters
    ----------
    p : DoublePendulumParameters
    state : sequence of float, length 12, optional
        Operating point; the upright equilibrium (zeros) by default, voltages zero.
    eps : float
        Finite-difference step (state units and V).

    Returns
    -------
    A : ndarray, shape (12, 12)
    B : ndarray, shape (12, 2)
        Inputs ``(V_x, V_y)`` [V].
    """
    return central_differences(derivatives, p, 12, state, eps)


def _rk4_step(acc: Accelerations, q: list[float], v: list[float], V_x, V_y, dt: float) -> None:
    """One classical RK4 step of ``q' = v``, ``v' = acc(q, v)`` in place (six coordinates
    ``psi, x, vartheta, y, psi_2, vartheta_2``; ``x``, ``y`` do not enter ``acc``)."""
    half, sixth = 0.5 * dt, dt / 6.0

    def evaluate(qq, vv):
        return acc(qq[0], vv[0], vv[1], qq[2], vv[2], vv[3], qq[4], vv[4], qq[5], vv[5], V_x, V_y)

    k1 = evaluate(q, v)
    q2 = [q[i] + half * v[i] for i in range(6)]
    v2 = [v[i] + half * k1[i] for i in range(6)]
    k2 = evaluate(q2, v2)
    q3 = [q[i] + half * v2[i] for i in range(6)]
    v3 = [v[i] + half * k2[i] for i in range(6)]
    k3 = evaluate(q3, v3)
    q4 = [q[i] + dt * v3[i] for i in range(6)]
    v4 = [v[i] + dt * k3[i] for i in range(6)]
    k4 = evaluate(q4, v4)
    for i in range(6):
        q[i] += sixth * (v[i] + 2.0 * (v2[i] + v3[i]) + v4[i])
        v[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


#: Coordinates in :data:`STATE_NAMES`: ``psi, x, vartheta, y, psi_2, vartheta_2``.
_COORDINATES = (0, 2, 4, 6, 8, 10)


class DoublePendulumModel:
    """The double pendulum as a stepper: RK4 with the voltages held over each step.

    Parameters
    ----------
    p : DoublePendulumParameters
    state : sequence of float, length 12
        Initial state in :data:`STATE_NAMES` order.

    Attributes
    ----------
    state : list of float, length 12
        Current state, updated in place by :meth:`step`.
    """

    def __init__(self, p: DoublePendulumParameters, state: Sequence[float]):
        if len(state) != 12:
            raise ValueError(f"state must have 12 elements {STATE_NAMES}, got {len(state)}")
        self.p = p
        self.state: list[float] = [float(value) for value in state]
        self._accelerations = make_accelerations(p)
        self._positions = make_ball_positions(p)
        self._q = [self.state[i] for i in _COORDINATES]
        self._v = [self.state[i + 1] for i in _COORDINATES]

    def step(self, V_x: float, V_y: float, h: float) -> None:
        """Advance the state by ``h`` [s] with the voltages [V] held (zero-order hold).

        RK4 in ``n = ceil(h / max_substep)`` equal substeps, ``V`` saturated to
        ``+-V_limit`` first when ``V_limit > 0`` (as :class:`plant.model.PendulumModel`).
        """
        V_x, V_y, n, dt = held_substeps(V_x, V_y, h, self.p.V_limit, self.p.max_substep)
        q, v, acc = self._q, self._v, self._accelerations
        for _ in range(n):
            _rk4_step(acc, q, v, V_x, V_y, dt)
        state = self.state
        for k, i in enumerate(_COORDINATES):
            state[i], state[i + 1] = q[k], v[k]

    def ball_positions(self) -> tuple[float, ...]:
        """``(X_1, Y_1, Z_1, X_2, Y_2, Z_2)`` in frame 0 [m] of the current state."""
        s = self.state
        return self._positions(s[0], s[2], s[4], s[6], s[8], s[10])
