"""The model-predictive controller of thesis 6.2: QP, Kalman filter, reference model, loops."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import yaml

from pendulum3d.controllers.estimator import rk4_transition
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices, plant_matrices
from pendulum3d.controllers.mpc import (
    OMEGA_RESOLUTION,
    PERIOD,
    MpcAxis,
    MpcLaw,
    ReferenceExtrapolation,
    ReferenceGains,
    augmented_axis_model,
    design_mpc,
    exosystem_transition,
    solve_box_qp,
)
from pendulum3d.controllers.reference import ReferenceParameters, reference
from pendulum3d.controllers.state_feedback import (
    ESTIMATOR_Q_DIAG,
    ESTIMATOR_R_DIAG,
    Q_DIAG,
    R_DIAG_STATED,
)
from pendulum3d.cosim.direct import run_direct
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario
from pendulum3d.cosim.system import LOOP_COLUMNS
from tests.conftest import SCENARIOS

DESIGN = design_mpc()
PLANT = NominalPlant()
Q_X = np.diag(DESIGN["Q_diag"][:4])
R_X = float(DESIGN["R_diag"][0])


def make_law(design: dict = DESIGN, **options) -> MpcLaw:
    """The law of ``design`` (:func:`design_mpc`), its arguments replaced by ``options``."""
    names = ("P_x", "P_y", "L_x", "L_y", "Q_diag", "R_diag", "horizon", "period")
    return MpcLaw(**{**{name: design[name] for name in names}, **options})


def x_axis_model() -> tuple[np.ndarray, np.ndarray]:
    return rk4_transition(*axis_matrices(PLANT.tau_x, PLANT.K_x, PLANT.l, PLANT.g), PERIOD)


def stacked_least_squares(Phi, Gamma, z0, zr, ur):
    """``A U - b`` whose squared norm is the MPC cost, built by simulating unit inputs."""
    N = ur.size
    P = DESIGN["P_x"]
    rows, rhs = [], []
    free = [z0]
    for _ in range(N):
        free.append(Phi @ free[-1])
    responses = np.zeros((N + 1, N, 4))  # responses[j, i]: z_j for a unit u_i
    for i in range(N):
        z = Gamma[:, 0].copy()
        for j in range(i + 1, N + 1):
            responses[j, i] = z
            z = Phi @ z
    for j in range(1, N + 1):
        root = scipy.linalg.cholesky(P) if j == N else np.sqrt(Q_X)  # Q is diagonal
        rows.append(root @ responses[j].T)
        rhs.append(root @ (zr[j] - free[j]))
    rows.append(math.sqrt(R_X) * np.eye(N))
    rhs.append(math.sqrt(R_X) * ur)
    return np.vstack(rows), np.concatenate(rhs)


def circle_reference(omega: float, phase: float, N: int, radius: float = 0.05):
    """``e = (r, v, a)`` of the circle's x component at ``phase``, and the law's reference.

    The reference states ``zr_0 .. zr_N`` start at ``Pi e`` and are simulated through the
    sampled model with the voltages ``ur_j = Psi E^j e`` of the regulator equations.
    """
    e0 = radius * np.array(
        [math.cos(phase), -omega * math.sin(phase), -(omega**2) * math.cos(phase)]
    )
    Phi, Gamma = x_axis_model()
    Pi, Psi = ReferenceGains(Phi, Gamma)(exosystem_transition(omega, [PERIOD])[0])
    ur = np.array([Psi @ E @ e0 for E in exosystem_transition(omega, PERIOD * np.arange(N))])
    zr = [Pi @ e0]
    for u in ur:
        zr.append(Phi @ zr[-1] + Gamma[:, 0] * u)
    return e0, np.array(zr), ur


# -- reference model ------------------------------------------------------------------------


def test_reference_gains_move_the_cart_exactly_along_the_circle():
    omega, phase, N = 2.0, 0.7, 25
    _, zr, _ = circle_reference(omega, phase, N)
    times = PERIOD * np.arange(N + 1)
    np.testing.assert_allclose(zr[:, 2], 0.05 * np.cos(phase + omega * times), rtol=0, atol=1e-12)
    # The lean of the continuous sinusoidal steady state of (4.40), psi = x'' / (g + l
    # omega^2), to 6e-5 of its amplitude at the samples (not x'' / g: 17 % more).
    lean = -(omega**2) * zr[:, 2] / (PLANT.g + PLANT.l * omega**2)
    np.testing.assert_allclose(zr[:, 0], lean, rtol=0, atol=2e-5 * 0.05)


def test_reference_model_at_rest_and_on_the_ramp_is_the_parabola():
    """omega = 0: (r, v, a)(t) = (r + v t + a t^2 / 2, v + a t, a), at 0.1 s and -0.2 s."""
    e = np.array([0.01, 0.02, 0.3])
    for t in (0.1, -0.2):
        expected = (e[0] + e[1] * t + e[2] * t**2 / 2, e[1] + e[2] * t, e[2])
        np.testing.assert_allclose(exosystem_transition(0.0, [t])[0] @ e, expected, rtol=1e-15)
    # and at 0.8 rad/s the circle: v = (0, w, 0), a = (0, 0, -w^2) rotate by w t
    w, t = 0.8, 0.3
    circle = np.array([0.0, w, 0.0]), np.array([0.0, 0.0, -(w**2)])
    for state, expected in zip(
        circle,
        (
            [math.sin(w * t), w * math.cos(w * t), -(w**2) * math.sin(w * t)],
            [math.cos(w * t) - 1, -w * math.sin(w * t), -(w**2) * math.cos(w * t)],
        ),
        strict=True,
    ):
        np.testing.assert_allclose(exosystem_transition(w, [t])[0] @ state, expected, atol=1e-15)


def test_reference_extrapolation_recovers_rest_ramp_and_circle():
    T = PERIOD
    extrapolation = ReferenceExtrapolation(T)
    for _ in range(5):
        omega, e_x, e_y = extrapolation.update(0.0, 0.0)
    assert (omega, e_x, e_y) == (0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for k in range(5):
        omega, e_x, e_y = extrapolation.update(0.01 * k * T, 0.0)
    assert omega == 0.0
    assert e_x == pytest.approx((0.01 * 4 * T, 0.01, 0.0), abs=1e-12)
    omega_true, radius = 1.2345, 0.05
    for k in range(5):
        phi = 0.3 + omega_true * k * T
        omega, e_x, e_y = extrapolation.update(radius * math.cos(phi), radius * math.sin(phi))
    assert omega == pytest.approx(omega_true, abs=OMEGA_RESOLUTION / 2 + 1e-9)
    s, c = math.sin(phi), math.cos(phi)
    w = omega_true
    assert e_x == pytest.approx((radius * c, -radius * w * s, -radius * w * w * c), abs=2e-5)
    assert e_y == pytest.approx((radius * s, radius * w * c, -radius * w * w * s), abs=2e-5)


# -- the QP ---------------------------------------------------------------------------------


def test_unconstrained_solution_is_the_condensed_least_squares():
    law = make_law(V_max=1e6)
    axis = law._axes[0]
    omega, N = 2.0, round(DESIGN["horizon"])
    e0, zr, ur = circle_reference(omega, 0.4, N)
    axis.set_reference_model(exosystem_transition(omega, PERIOD * np.arange(N + 1)))
    z0 = np.array([0.01, -0.05, 0.03, 0.02])
    U = axis.optimal_inputs(np.concatenate((z0, e0))).copy()
    A, b = stacked_least_squares(*x_axis_model(), z0, zr, ur)
    expected = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(U, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_unconstrained_first_voltage_is_the_infinite_horizon_lqr():
    Phi, Gamma = x_axis_model()
    P = scipy.linalg.solve_discrete_are(Phi, Gamma, Q_X, np.array([[R_X]]))
    K = np.linalg.solve(R_X + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)
    for horizon in (25.0, 1.0):  # the terminal weight makes any horizon the LQR's
        axis = make_law(V_max=1e6, horizon=horizon)._axes[0]
        axis.set_reference_model(exosystem_transition(0.0, PERIOD * np.arange(horizon + 1)))
        for z0 in np.eye(4) * np.array([0.01, 0.1, 0.01, 0.1]):
            u0 = axis.optimal_inputs(np.concatenate((z0, np.zeros(3))))[0]
            assert u0 == pytest.approx(-(K @ z0)[0], rel=1e-9)


def test_constrained_solution_is_the_bounded_least_squares_and_satisfies_kkt():
    V_max = 4.0
    law = make_law(V_max=V_max)
    axis = law._axes[0]
    omega, N = 2.0, round(DESIGN["horizon"])
    e0, zr, ur = circle_reference(omega, 1.1, N)
    axis.set_reference_model(exosystem_transition(omega, PERIOD * np.arange(N + 1)))
    z0 = np.array([0.04, 0.1, -0.01, 0.0])
    U = axis.optimal_inputs(np.concatenate((z0, e0))).copy()
    A, b = stacked_least_squares(*x_axis_model(), z0, zr, ur)
    unconstrained = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.abs(unconstrained).max() > 2 * V_max  # the limits are active
    bounded = scipy.optimize.lsq_linear(A, b, bounds=(-V_max, V_max), method="bvls", tol=1e-14)
    np.testing.assert_allclose(U, bounded.x, rtol=0, atol=1e-7 * V_max)
    assert_kkt(A.T @ A, -A.T @ b, V_max, U)


def assert_kkt(H, f, bound, U):
    """Feasible, stationary on the free entries, multipliers of the active bounds >= 0."""
    gradient = H @ U + f
    scale = 1e-8 * (np.abs(f).max() + np.abs(H).max() * bound)
    assert np.abs(U).max() <= bound
    upper, lower = U >= bound, U <= -bound
    free = ~(upper | lower)
    assert upper.any() or lower.any()
    assert np.abs(gradient[free]).max(initial=0.0) < scale
    assert (gradient[upper] <= scale).all() and (gradient[lower] >= -scale).all()


@pytest.mark.parametrize("seed", range(6))
def test_box_qp_is_the_bounded_least_squares_on_random_instances(seed):
    rng = np.random.default_rng(seed)
    n = 12
    M = rng.standard_normal((n + 3, n))
    H = M.T @ M + 0.1 * np.eye(n)
    f = 3.0 * rng.standard_normal(n)
    bound = 1.0
    # 1/2 U'HU + f'U = |A U - b|^2 / 2 + const with H = A'A.
    A = scipy.linalg.cholesky(H)
    b = -scipy.linalg.solve_triangular(A, f, trans="T")
    exact = scipy.optimize.lsq_linear(A, b, bounds=(-bound, bound), method="bvls", tol=1e-14).x
    for start in (None, rng.uniform(-bound, bound, n), np.sign(rng.standard_normal(n))):
        U = solve_box_qp(H, f, bound, start)
        np.testing.assert_allclose(U, exact, rtol=0, atol=1e-9)
        assert_kkt(H, f, bound, U)


def test_a_box_qp_cut_short_is_feasible_and_no_worse_than_its_start():
    """Each iterate of the active-set method lies in the box and costs no more than the one
    before, and the last one is the minimiser: what a real-time budget of iterations
    relies on. Zero iterations give the start: the one given, else the unconstrained
    minimiser clipped to the box."""
    rng = np.random.default_rng(6)
    n = 12
    M = rng.standard_normal((n + 3, n))
    H = M.T @ M + 0.1 * np.eye(n)
    f = 30.0 * rng.standard_normal(n)  # 7 of 12 bounds active at the minimiser
    bound = 1.0

    def cost(U):
        return 0.5 * U @ H @ U + f @ U

    exact = solve_box_qp(H, f, bound)
    clipped = np.clip(np.linalg.solve(H, -f), -bound, bound)
    counts = []
    for start, first in ((np.zeros(n), np.zeros(n)), (None, clipped)):  # inside; the default
        np.testing.assert_array_equal(solve_box_qp(H, f, bound, start, iterations=0), first)
        costs = [cost(first)]
        for k in range(1, 10 * n):
            U = solve_box_qp(H, f, bound, start, iterations=k)
            assert np.abs(U).max() <= bound, k
            costs.append(cost(U))
            if np.array_equal(U, exact):
                break
        assert np.array_equal(U, exact)
        assert np.all(np.diff(costs) <= 1e-12 * np.abs(costs).max()), costs
        assert costs[-1] < costs[0] - 1.0  # the steps lower the cost by more than round-off
        counts.append(k)
    assert counts[0] >= 8  # from inside the box: 7 steps to a bound (here 2 releases too)


# -- closed loops ---------------------------------------------------------------------------


@pytest.mark.parametrize("delay_frames", [1, 3])
def test_unconstrained_closed_loop_with_delay_is_stable_and_is_what_the_law_does(delay_frames):
    """Sampled x axis with the camera angle D frames old, Kalman filter, u = -K xhat."""
    Phi, Gamma = x_axis_model()
    P = scipy.linalg.solve_discrete_are(Phi, Gamma, Q_X, np.array([[R_X]]))
    K = np.linalg.solve(R_X + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)
    design = DESIGN if delay_frames == 1 else design_mpc(delay_frames=delay_frames)
    L = design["L_x"]
    # Plant xi = (z, angles 1..D frames ago), measured (the oldest angle, position now).
    n = 4 + delay_frames
    Phi_a = np.zeros((n, n))
    Phi_a[:4, :4], Phi_a[4, 0] = Phi, 1.0
    for i in range(5, n):
        Phi_a[i, i - 1] = 1.0
    Gamma_a = np.vstack((Gamma, np.zeros((delay_frames, 1))))
    C_a = np.zeros((2, n))
    C_a[0, n - 1] = C_a[1, 2] = 1.0
    # Closed-loop state s = (plant xi, filter prior); the filter's posterior from s:
    posterior = np.hstack((L @ C_a, np.eye(n) - L @ C_a))
    feedback = -np.hstack((K, np.zeros((1, delay_frames)))) @ posterior
    closed = np.vstack((np.hstack((Phi_a, np.zeros((n, n)))), Phi_a @ posterior))
    closed += np.vstack((Gamma_a, Gamma_a)) @ feedback
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0
    # The law, fed the same measurements (one call per frame), applies the same voltages.
    law = make_law(design, V_max=1e6)
    s = np.zeros(2 * n)
    s[0] = 0.02
    applied, expected = [], []
    for _ in range(100):
        applied.append(law.step(s[n - 1], 0.0, s[2], 0.0, 0.0, 0.0, PERIOD)[0])
        expected.append((feedback @ s)[0])
        s = closed @ s
        np.testing.assert_allclose(law._axes[0].estimate, s[n:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(applied, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def simulate_linear(law, seconds: float, kind: str) -> dict[str, np.ndarray]:
    """The law on the linear model (4.42) every 1 ms, the camera angles 8 ms old."""
    A, B, _ = plant_matrices()
    Phi, Gamma = rk4_transition(A, B, 0.001)
    X = np.zeros(8)
    X[0] = X[4] = math.radians(1.72)  # 4.2.1.5
    parameters = ReferenceParameters(kind=kind)
    measured, captured = (0.0, 0.0), None
    n = round(seconds / 0.001)
    log = {name: np.zeros(n) for name in ("t", "V_x", "V_y", "e", "psi", "vartheta")}
    for k in range(n):
        t = k * 0.001
        if k % 8 == 0:
            measured, captured = (captured or measured), (X[0], X[4])
        r_x, r_y = reference(t, parameters)
        V = law.step(*measured, X[2], X[6], r_x, r_y, 0.001)
        log["t"][k], log["V_x"][k], log["V_y"][k] = t, *V
        log["e"][k] = math.hypot(X[2] - r_x, X[6] - r_y)
        log["psi"][k], log["vartheta"][k] = X[0], X[4]
        X = Phi @ X + Gamma @ np.asarray(V)
    return log


def test_voltages_stay_within_the_limit_and_the_pendulum_is_balanced():
    V_max = 5.0  # saturated for the first 2.4 s
    log = simulate_linear(make_law(V_max=V_max), 6.0, "regulation")
    assert max(np.abs(log["V_x"]).max(), np.abs(log["V_y"]).max()) == pytest.approx(V_max)
    assert np.abs(log["V_x"]).max() <= V_max and np.abs(log["V_y"]).max() <= V_max
    last = log["t"] > 5.0
    assert np.abs(log["psi"][last]).max() < math.radians(0.01)
    assert np.abs(log["vartheta"][last]).max() < math.radians(0.01)


class ClippedLaw:
    """A law whose voltages are clipped to +-V_max afterwards."""

    def __init__(self, law: MpcLaw, V_max: float):
        self.law, self.V_max = law, V_max

    def step(self, *args: float) -> tuple[float, float]:
        V_x, V_y = self.law.step(*args)
        return tuple(min(max(V, -self.V_max), self.V_max) for V in (V_x, V_y))


def test_the_limit_in_the_qp_catches_the_pendulum_that_clipping_loses():
    # Without the limit in the QP the law is the discrete LQR; clipped to 5 V it falls.
    log = simulate_linear(ClippedLaw(make_law(V_max=1e6), 5.0), 3.0, "regulation")
    assert np.abs(log["psi"]).max() > math.radians(30.0)


def test_the_cart_follows_the_circle_exactly_on_the_linear_model():
    law = make_law()
    log = simulate_linear(law, 40.0, "ramp_circle")
    on_circle = log["t"] > 35.0
    assert log["e"][on_circle].max() < 1e-6


# -- design and FMU -------------------------------------------------------------------------


def test_design_rejects_bad_options():
    with pytest.raises(ValueError, match="Q_diag"):
        design_mpc(Q_diag=(1.0, 2.0))
    with pytest.raises(ValueError, match="horizon"):
        design_mpc(horizon=0)
    with pytest.raises(ValueError, match="positive"):
        design_mpc(R_diag=(0.0, 1.0))
    assert design_mpc(delay_frames=2)["L_x"].shape == (6, 2)


def test_mpc_fmu_balances_within_its_voltage_limit():
    scenario = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    scenario["controller"] = {"name": "mpc", "V_max": 6.0}
    result = run_scenario(scenario, write=False)
    metrics = result.metrics
    assert not metrics["fell"]
    assert max(metrics["max_abs_V_x"], metrics["max_abs_V_y"]) == pytest.approx(6.0)
    assert metrics["rms_psi_window_deg"] < 0.1 and metrics["rms_vartheta_window_deg"] < 0.1
    assert metrics["max_cart_offset_window_m"] < 2e-3


def test_direct_loop_reproduces_the_mpc_fmu_run(fmu_dir):
    # 11 s of circle_ramp: the saturated start and the start of the ramp at 10 s.
    loaded = load_scenario(SCENARIOS / "circle_ramp.yaml", controller="mpc", stop_time=11.0)
    coupled = run_scenario(loaded, fmu_dir=fmu_dir, write=False)
    direct = run_direct(loaded)
    for name in LOOP_COLUMNS:
        np.testing.assert_allclose(
            direct.columns[name], coupled.columns[name], rtol=1e-12, atol=1e-15, err_msg=name
        )
    assert direct.metrics["max_abs_V_x"] == pytest.approx(10.0)  # V_MAX, active at the start


# -- the voltage limit, case by case --------------------------------------------------------


#: A small QP of three voltages: 1/2 U'HU + f'U, whose unconstrained minimiser
#: H^-1 (-f) = (4, -0.5, -3) lies outside the box |U_j| <= 2 in its first and last entry.
SMALL_H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.25], [0.0, 0.25, 1.5]])
SMALL_F = -SMALL_H @ np.array([4.0, -0.5, -3.0])


def independent_box_qp(H: np.ndarray, f: np.ndarray, bound: float) -> np.ndarray:
    """``argmin 1/2 U'HU + f'U`` on ``|U_j| <= bound`` by SciPy's L-BFGS-B."""
    solution = scipy.optimize.minimize(
        lambda U: 0.5 * U @ H @ U + f @ U,
        np.zeros(f.size),
        jac=lambda U: H @ U + f,
        method="L-BFGS-B",
        bounds=scipy.optimize.Bounds(-bound, bound),
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000},
    )
    assert solution.success
    return solution.x


def test_small_box_qp_is_scipys_and_hits_the_bounds_the_optimum_lies_beyond():
    U = solve_box_qp(SMALL_H, SMALL_F, 2.0)
    np.testing.assert_allclose(U, independent_box_qp(SMALL_H, SMALL_F, 2.0), atol=1e-6)
    # Both entries beyond the box sit exactly on their bound, the middle one is free:
    # its gradient H U + f vanishes with U_0, U_2 held at +2 and -2.
    assert (U[0], U[2]) == (2.0, -2.0)
    middle = -(SMALL_F[1] + SMALL_H[1, 0] * 2.0 + SMALL_H[1, 2] * -2.0) / SMALL_H[1, 1]
    assert U[1] == pytest.approx(middle, abs=1e-14)
    assert middle == pytest.approx(0.25)
    # From every start, inside the box, on its corners and outside it, also whole numbers.
    for start in ([0.0, 0.0, 0.0], [-2.0, 2.0, 2.0], [9.0, -9.0, 9.0], [2, -2, -2], [0, 1, 0]):
        np.testing.assert_allclose(solve_box_qp(SMALL_H, SMALL_F, 2.0, np.array(start)), U)


def test_box_qp_inside_the_box_is_the_unconstrained_minimiser():
    U = solve_box_qp(SMALL_H, SMALL_F, 5.0, np.array([5.0, 5.0, -5.0]))
    np.testing.assert_allclose(U, [4.0, -0.5, -3.0], rtol=0, atol=1e-14)
    assert np.abs(U).max() < 5.0  # no bound active


def test_box_qp_releases_a_bound_the_optimum_leaves():
    """Started with every entry on a bound: the multipliers release the wrong ones."""
    U = solve_box_qp(SMALL_H, SMALL_F, 2.0, np.array([-2.0, -2.0, 2.0]))
    np.testing.assert_allclose(U, [2.0, 0.25, -2.0], rtol=0, atol=1e-14)


def test_qp_voltages_stay_within_the_limit_and_reach_it_when_the_optimum_lies_beyond():
    """The axis's N voltages: the unconstrained ones where they fit, else the box QP's."""
    law = make_law(V_max=2.0)
    axis = law._axes[0]
    axis.set_reference_model(exosystem_transition(0.0, PERIOD * np.arange(26)))
    unconstrained = make_law(V_max=1e6)._axes[0]
    unconstrained.set_reference_model(exosystem_transition(0.0, PERIOD * np.arange(26)))
    small, large = np.array([0.001, 0, 0, 0, 0, 0, 0.0]), np.array([0.03, 0, 0, 0, 0, 0, 0.0])
    free = unconstrained.optimal_inputs(small).copy()
    assert np.abs(free).max() < 2.0
    np.testing.assert_array_equal(axis.optimal_inputs(small), free)
    beyond = unconstrained.optimal_inputs(large).copy()
    assert np.abs(beyond).max() > 2.0
    U = axis.optimal_inputs(large).copy()
    assert np.abs(U).max() == 2.0  # on the limit, exactly
    f = axis.G @ large[:4]  # at rest, the reference at the centre
    np.testing.assert_allclose(U, independent_box_qp(axis.H, f, 2.0), atol=1e-5)
    # The next frame, warm started from this solution, gives the same QP's solution.
    np.testing.assert_array_equal(axis.optimal_inputs(large), U)
    # Without a reference model the axis regulates to the centre: the rest model's QP.
    fresh = make_law(V_max=2.0)._axes[0]
    np.testing.assert_allclose(fresh.optimal_inputs(large), U, rtol=0, atol=1e-12)


def test_qp_on_the_circle_reference_with_free_and_bounded_voltages_is_scipys():
    """On the circle the QP's gradient carries the reference's voltages Ur: the bounded
    least squares of the stacked cost, with some voltages on the limit and some free."""
    V_max, omega, N = 1.5, 2.0, round(DESIGN["horizon"])
    axis = make_law(V_max=V_max)._axes[0]
    e0, zr, ur = circle_reference(omega, 0.3, N)
    axis.set_reference_model(exosystem_transition(omega, PERIOD * np.arange(N + 1)))
    z0 = np.array([0.001, 0.0, 0.0, 0.0])  # 20 of the 25 voltages on the limit
    U = axis.optimal_inputs(np.concatenate((z0, e0))).copy()
    A, b = stacked_least_squares(*x_axis_model(), z0, zr, ur)
    bounded = scipy.optimize.lsq_linear(A, b, bounds=(-V_max, V_max), method="bvls", tol=1e-14)
    np.testing.assert_allclose(U, bounded.x, rtol=0, atol=1e-7 * V_max)
    on_limit = np.abs(U) == V_max
    assert 0 < on_limit.sum() < N  # both kinds


# -- the reference extrapolation's bounds ------------------------------------------------------


def circle_frames(extrapolation, omega: float, frames: int = 5, radius: float = 0.05):
    """``update`` on ``frames`` frames of a circle at ``omega``; the last return value."""
    for k in range(frames):
        phi = omega * k * PERIOD
        result = extrapolation.update(radius * math.cos(phi), radius * math.sin(phi))
    return result


def test_extrapolated_angular_velocity_is_bounded_by_omega_max():
    assert circle_frames(ReferenceExtrapolation(PERIOD), 20.0)[0] == 10.0  # OMEGA_MAX
    assert circle_frames(ReferenceExtrapolation(PERIOD, omega_max=3.0), 20.0)[0] == 3.0
    assert circle_frames(ReferenceExtrapolation(PERIOD, omega_max=3.0), 2.0)[0] == 2.0
    assert circle_frames(ReferenceExtrapolation(PERIOD, omega_max=0.5), 2.0)[0] == 0.5
    assert circle_frames(ReferenceExtrapolation(PERIOD, omega_max=0.0), 2.0)[0] == 0.0  # a ramp
    # A bound beyond the frames' Nyquist rate pi / T bounds nothing the frames can show:
    # 300 rad/s turns the circle by 2.4 rad per frame.
    omega = circle_frames(ReferenceExtrapolation(PERIOD, omega_max=1e3), 300.0)[0]
    assert omega == pytest.approx(300.0, abs=OMEGA_RESOLUTION)


def test_extrapolation_is_exact_on_a_slow_circle_and_on_a_parabola():
    """The reference model's own paths, omega on the rounding grid: a circle at 0.8 rad/s
    (omega T < 1 rad/s) and the parabola r = a t^2 / 2 (omega = 0, the start of a ramp)."""
    T, radius, omega = PERIOD, 0.05, 0.8
    fitted, e_x, e_y = circle_frames(ReferenceExtrapolation(T), omega)
    phi = omega * 4 * T
    assert fitted == pytest.approx(omega, abs=1e-12)
    s, c, w = math.sin(phi), math.cos(phi), omega
    assert e_x == pytest.approx((radius * c, -radius * w * s, -radius * w * w * c), abs=1e-11)
    assert e_y == pytest.approx((radius * s, radius * w * c, -radius * w * w * s), abs=1e-11)
    extrapolation, a = ReferenceExtrapolation(T), 0.2
    for k in range(5):
        fitted, e_x, _ = extrapolation.update(0.01 + a * (k * T) ** 2 / 2, 0.0)
    assert fitted == 0.0
    t = 4 * T
    assert e_x == pytest.approx((0.01 + a * t**2 / 2, a * t, a), rel=1e-9)


def test_extrapolated_acceleration_is_bounded_and_the_velocity_matches_the_last_step():
    """A 1 mm jump from rest: the parabola through the frames has 1 mm / T^2 = 15.6 m/s^2,
    bounded to acceleration_max; v then makes r - r_{-1} = v T - a T^2 / 2."""
    T = PERIOD
    for a_max, jump in ((0.5, 1e-3), (0.5, -1e-3), (0.0, 1e-3), (20.0, 1e-3)):
        extrapolation = ReferenceExtrapolation(T, acceleration_max=a_max)
        extrapolation.update(0.0, 0.0)
        omega, e_x, e_y = extrapolation.update(jump, 0.0)
        a = max(-a_max, min(a_max, jump / T**2))
        assert omega == 0.0
        assert e_x == pytest.approx((jump, (jump + a * T**2 / 2) / T, a), rel=1e-12)
        assert e_y == (0.0, 0.0, 0.0)
    extrapolation.reset()  # the next reference is at rest again
    assert extrapolation.update(0.02, -0.01) == (0.0, (0.02, 0.0, 0.0), (-0.01, 0.0, 0.0))


def test_reference_extrapolation_rejects_bad_bounds():
    for options in ({"period": 0.0}, {"omega_max": -1.0}, {"acceleration_max": math.nan}):
        with pytest.raises(
            ValueError, match="^period must be > 0, omega_max and acceleration_max >= 0$"
        ):
            ReferenceExtrapolation(**{"period": PERIOD, **options})


# -- the delay model, the design and the law's checks ----------------------------------------


def test_augmented_model_measures_the_angle_of_d_frames_ago():
    Phi, Gamma = x_axis_model()
    for D in (1, 2, 3):
        Phi_a, Gamma_a, C_a = augmented_axis_model(Phi, Gamma, D)
        z, xi = np.array([0.02, 0.0, 0.0, 0.0]), np.zeros(4 + D)
        xi[:4] = z
        angles = [z[0]]
        for m, u in enumerate([1.0, -2.0, 0.5, 3.0, 0.0]):
            z = Phi @ z + Gamma[:, 0] * u
            xi = Phi_a @ xi + Gamma_a @ [u]  # one input: Gamma_a has one column
            angles.append(z[0])
            # before frame D the older angles are the zeros the model starts from
            delayed = angles[m + 1 - D] if m + 1 >= D else 0.0
            np.testing.assert_allclose(C_a @ xi, [delayed, z[2]], rtol=1e-13, atol=1e-16)
            np.testing.assert_allclose(xi[:4], z, rtol=1e-13, atol=1e-16)
    for D in (0, 1.5):
        with pytest.raises(ValueError, match="delay_frames must be a whole number >= 1"):
            augmented_axis_model(Phi, Gamma, D)


#: Weights that differ between the axes, for a design of another plant.
OTHER_WEIGHTS = {
    "plant": NominalPlant(l=0.4, g=9.0, tau_x=0.06, K_x=0.025, tau_y=0.05, K_y=0.022),
    "Q_diag": (30.0, 0.0, 1000.0, 0.0, 60.0, 1.0, 400.0, 2.0),
    "R_diag": (0.0038, 0.01),
    "estimator_Q_diag": (10.0, 10.0, 1000.0, 10.0, 20.0, 5.0, 300.0, 30.0),
    "estimator_R_diag": (0.01, 0.01, 0.02, 0.005),
}


@pytest.mark.parametrize(
    "D, horizon, options", [(1, 25, {}), (2, 1, OTHER_WEIGHTS)], ids=["default", "other"]
)
def test_design_is_the_riccati_solutions_of_both_axes_for_any_delay(D, horizon, options):
    """Terminal weights: the discrete Riccati equation of each sampled axis holds.  Kalman
    gains: iterating the filter's Riccati recursion with W = Q_e T_s, V = R_e / T_s (4.48)
    converges to the design's gain.  A delay of one and of two frames; the default
    weights and plant, and others that differ between the axes."""
    design = design_mpc(horizon=horizon, delay_frames=D, **options)
    plant = options.get("plant", PLANT)
    Q_diag = options.get("Q_diag", Q_DIAG)
    R_diag = options.get("R_diag", R_DIAG_STATED)
    estimator_Q = options.get("estimator_Q_diag", ESTIMATOR_Q_DIAG)
    estimator_R = options.get("estimator_R_diag", ESTIMATOR_R_DIAG)
    assert (design["horizon"], design["period"]) == (float(horizon), PERIOD)
    np.testing.assert_array_equal(design["Q_diag"], Q_diag)
    np.testing.assert_array_equal(design["R_diag"], R_diag)
    for axis, name in enumerate("xy"):
        tau, K = (plant.tau_x, plant.K_x) if axis == 0 else (plant.tau_y, plant.K_y)
        Phi, Gamma = rk4_transition(*axis_matrices(tau, K, plant.l, plant.g), PERIOD)
        Q, R = np.diag(Q_diag[4 * axis : 4 * axis + 4]), R_diag[axis]
        P = design[f"P_{name}"]
        gain = np.linalg.solve(R + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)
        residual = Phi.T @ P @ Phi - Phi.T @ P @ Gamma @ gain + Q - P
        assert np.abs(residual).max() < 1e-9 * np.abs(P).max()
        Phi_a, _, C_a = augmented_axis_model(Phi, Gamma, D)
        W = np.zeros((4 + D, 4 + D))
        W[:4, :4] = np.diag(estimator_Q[4 * axis : 4 * axis + 4]) * PERIOD
        V = np.diag(estimator_R[2 * axis : 2 * axis + 2]) / PERIOD
        prior = np.eye(4 + D)
        for _ in range(1000):  # converged to 1e-12 after 800
            L = prior @ C_a.T @ np.linalg.inv(C_a @ prior @ C_a.T + V)
            prior = Phi_a @ (prior - L @ C_a @ prior) @ Phi_a.T + W
        np.testing.assert_allclose(design[f"L_{name}"], L, rtol=1e-6, atol=1e-12)
        # the filter's error xi_{m+1} = Phi_a (1 - L C_a) xi_m decays
        assert np.abs(np.linalg.eigvals(Phi_a @ (np.eye(4 + D) - L @ C_a))).max() < 1.0


def test_design_and_law_reject_bad_options():
    with pytest.raises(
        ValueError, match="^estimator_Q_diag needs 8 and estimator_R_diag 4 entries$"
    ):
        design_mpc(estimator_Q_diag=(1.0,) * 7)
    with pytest.raises(ValueError, match="^R_diag and estimator_R_diag must be positive$"):
        design_mpc(estimator_R_diag=(1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="horizon must be a whole number"):
        design_mpc(horizon=2.5)
    with pytest.raises(ValueError, match="period must be positive"):
        design_mpc(period=0.0)
    with pytest.raises(ValueError, match="Q_diag must have 8 and R_diag 2 entries, got 4, 2"):
        make_law(Q_diag=np.ones(4))
    for horizon in (0.0, 2.5):
        with pytest.raises(ValueError, match="horizon must be a whole number >= 1"):
            make_law(horizon=horizon)
    A, B = axis_matrices(PLANT.tau_x, PLANT.K_x)
    arguments = (A, B, DESIGN["Q_diag"][:4], R_X, DESIGN["P_x"])
    for shape in ((4, 2), (5, 3), (10,)):
        message = r"L must have shape \(4 \+ D, 2\) with D >= 1, got " + re.escape(str(shape))
        with pytest.raises(ValueError, match=message):
            MpcAxis(*arguments, np.zeros(shape), 5, PERIOD, 10.0)
    half_a_volt = MpcAxis(*arguments, DESIGN["L_x"], 5, PERIOD, 0.5)
    assert abs(half_a_volt.frame(0.1, 0.0, (0.0, 0.0, 0.0))) == 0.5  # on its limit
    with pytest.raises(ValueError, match="V_max must be positive, got 0.0"):
        MpcAxis(*arguments, DESIGN["L_x"], 5, PERIOD, 0.0)


def test_law_accepts_only_the_camera_it_predicts_over():
    law = make_law()
    law.compensate_delay(0.008, 0.008)  # one frame of 8 ms: the model's
    for delay, period in ((0.016, 0.008), (0.008, 0.010), (0.0, 0.008)):
        message = (
            rf"period 0.008 s and delay 0.008 s, not {period:g} s and {delay:g} s "
            r"\(set controller.period and controller.design.delay_frames\)$"
        )
        with pytest.raises(ValueError, match=message):
            law.compensate_delay(delay, period)
    make_law(design_mpc(delay_frames=2)).compensate_delay(0.016, 0.008)


def test_the_law_gives_each_axis_its_weight_and_the_plants_gravity_and_bounds():
    """R_diag[0] weighs the x axis's voltage and R_diag[1] the y axis's, the plant's g is
    in both axes' models, acceleration_max bounds the reference extrapolation: each option
    changes the voltages of what it names, and only those."""
    rng = np.random.default_rng(5)
    inputs = rng.uniform(-1e-3, 1e-3, (12, 6))  # the reference jumps: its acceleration bound acts

    def voltages(**options) -> np.ndarray:
        law = make_law(**options)
        return np.array([law.step(*row, PERIOD) for row in inputs])  # one frame per call

    R_x, R_y = DESIGN["R_diag"]
    mixed, same_x, same_y = (voltages(R_diag=R) for R in ([R_x, 4 * R_y], [R_x] * 2, [4 * R_y] * 2))
    np.testing.assert_array_equal(mixed[:, 0], same_x[:, 0])
    np.testing.assert_array_equal(mixed[:, 1], same_y[:, 1])
    assert not np.array_equal(same_x[:, 0], same_y[:, 0])  # the weight matters
    default = voltages()
    for options in ({"plant": NominalPlant(g=9.0)}, {"acceleration_max": 0.0}):
        changed = voltages(**options)
        assert not np.array_equal(changed[:, 0], default[:, 0]), options
        assert not np.array_equal(changed[:, 1], default[:, 1]), options


def test_voltage_is_optimised_once_per_frame_and_held_between_frames():
    """Called every 1 ms, the law takes the measurements of every 8th call only; stepped at
    4 ms or at 8 ms it gives the same voltages at the frames."""
    rng = np.random.default_rng(3)
    inputs = rng.uniform(-1e-4, 1e-4, (48, 6))  # within the voltage limit
    every_ms = make_law()
    voltages = np.array([every_ms.step(*row, 0.001) for row in inputs])
    held = voltages.reshape(6, 8, 2)
    assert (held == held[:, :1]).all()  # constant over each frame
    assert len(np.unique(held[:, 0, 0])) == 6  # and new at each
    for h, stride in ((0.004, 4), (0.008, 8)):
        law = make_law()
        at_frames = np.array([law.step(*row, h) for row in inputs[::stride]])
        np.testing.assert_array_equal(at_frames[:: 8 // stride], held[:, 0])
    with pytest.raises(ValueError, match="period 0.008 s is no multiple of the step 0.003 s"):
        make_law().step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.003)
    with pytest.raises(ValueError, match="no multiple of the step 0.016 s"):
        make_law().step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.016)
    law = make_law()
    law.step(*inputs[0], 0.001)
    law.reset()  # a frame is due again, the filters start over
    assert law.step(*inputs[5], 0.001) == tuple(make_law().step(*inputs[5], 0.001))
