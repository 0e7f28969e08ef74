"""The carts' drives (plant/drives.py): identified, stepping motor, servo motor (thesis 6.2)."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from pendulum3d.cosim.scenario import ScenarioError, load_scenario
from pendulum3d.plant.drives import (
    DriveParameters,
    ServoPendulum,
    StepperPendulum,
    make_plant,
    prescribed_cart,
)
from pendulum3d.plant.model import STATE_NAMES, PendulumModel, PendulumParameters, derivatives

from .test_plant import TILTED, printed_residuals

P = PendulumParameters()
D = DriveParameters()
#: The stepper against solve_ivp: largest error of the angles [rad], of the carts [m].
ANGLE_TOLERANCE = 3e-8
POSITION_TOLERANCE = 1e-15
START = [0.01, 0.0, 0.0, 0.0, -0.005, 0.0, 0.0, 0.0]


def identified_cart(p: PendulumParameters, V: float, t: float, axis: str = "x"):
    """Position [m] and velocity [m/s] of (3.37)/(3.38) from rest under a constant V."""
    K, tau = (p.K_x, p.tau_x) if axis == "x" else (p.K_y, p.tau_y)
    v_inf = K * V
    return v_inf * (t - tau * (1.0 - math.exp(-t / tau))), v_inf * (1.0 - math.exp(-t / tau))


def run(model, V_x: float, V_y: float, steps: int, h: float = 0.001) -> np.ndarray:
    """The states after each of ``steps`` steps, shape (steps, 8)."""
    rows = np.empty((steps, 8))
    for k in range(steps):
        model.step(V_x, V_y, h)
        rows[k] = model.state
    return rows


# -- the identified drive ----------------------------------------------------------------------


def test_identified_is_the_plant_model_itself():
    model = make_plant(P, DriveParameters(), START)
    assert type(model) is PendulumModel
    reference = PendulumModel(P, START)
    assert run(model, 0.7, -0.4, 300).tobytes() == run(reference, 0.7, -0.4, 300).tobytes()


def test_prescribed_cart_is_the_pendulum_of_3_34_3_35():
    rng = random.Random(3)
    for _ in range(100):
        state = [rng.uniform(-0.3, 0.3) for _ in STATE_NAMES]
        V_x, V_y = rng.uniform(-10, 10), rng.uniform(-10, 10)
        psi_dd, x_dd, vt_dd, y_dd = derivatives(state, V_x, V_y, TILTED)[1::2]
        psi, psi_dot, _, _, vt, vt_dot, _, _ = state
        got = prescribed_cart(TILTED)(psi, psi_dot, 0.0, vt, vt_dot, 0.0, x_dd, y_dd)
        assert got[1] == x_dd and got[3] == y_dd  # passed through exactly
        np.testing.assert_allclose(got, (psi_dd, x_dd, vt_dd, y_dd), rtol=1e-13, atol=1e-12)


# -- the stepper -------------------------------------------------------------------------------


@pytest.mark.parametrize(("V_x", "V_y"), [(0.05, -0.02), (3.0, -5.0)])
def test_stepper_counts_the_identified_motion_within_half_a_step(V_x, V_y):
    model = StepperPendulum(P, D, [0.0] * 8)
    d = D.step_length
    for k in range(1, 501):
        model.step(V_x, V_y, 0.001)
        t = k * 0.001
        x_id, _ = identified_cart(P, V_x, t, "x")
        y_id, _ = identified_cart(P, V_y, t, "y")
        x_motor, y_motor = model.counted_position()
        assert abs(x_motor - x_id) <= 0.5 * d * (1 + 1e-9)
        assert abs(y_motor - y_id) <= 0.5 * d * (1 + 1e-9)
    assert model.lost_steps == 0
    # the mean velocity over the 0.5 s: the identified one within one step over 0.5 s
    x_id = identified_cart(P, V_x, 0.5, "x")[0]
    assert abs(model.state[2] / 0.5 - x_id / 0.5) <= d / 0.5
    assert abs(x_id) > 10 * d  # many steps were taken


def test_stepper_is_jerky_at_low_speed():
    """At 0.48 mm/s (10 steps/s) the cart stops, jumps, rings back and stops again."""
    model = StepperPendulum(P, D, [0.0] * 8)
    mean = 0.02 * P.K_x  # [m/s]
    velocities = run(model, 0.02, 0.0, 2000, h=0.0005)[400:, 3]  # after 10 tau_x
    assert np.mean(np.abs(velocities) < 0.1 * mean) > 0.2  # it stands still between steps
    assert velocities.max() > 50 * mean  # it jumps far faster in them
    assert velocities.min() < -10 * mean  # and swings back


def test_one_step_is_the_second_order_closed_form():
    """A 1 ms pulse whose command comes to rest at 0.9 d: exactly one step is issued."""
    d, p = D.step_length, P
    tau, K, T = p.tau_x, p.K_x, 1e-3
    V = 0.9 * d / (K * T)  # the command travels K * integral V dt = 0.9 d in all (3.37)
    model = StepperPendulum(p, D, [0.0] * 8)
    model.step(V, 0.0, T)
    p_T, v_T = identified_cart(p, V, T)

    def command(t):  # [m] past half a step; after the pulse the velocity decays (3.37)
        if t <= T:
            return identified_cart(p, V, t)[0] - 0.5 * d
        return p_T + v_T * tau * -math.expm1(-(t - T) / tau) - 0.5 * d

    t_step = brentq(command, 0.0, 0.1, xtol=1e-18, rtol=1e-15)
    omega = 2 * math.pi * D.f_step
    sigma, omega_d = D.zeta_step * omega, omega * math.sqrt(1 - D.zeta_step**2)

    def closed_form(t):
        if t < t_step:
            return 0.0
        s = t - t_step
        ringing = math.cos(omega_d * s) + sigma / omega_d * math.sin(omega_d * s)
        return d * (1 - math.exp(-sigma * s) * ringing)

    for k in range(2, 150):
        model.step(0.0, 0.0, 0.001)
        assert model.counted_position()[0] == (d if k * 1e-3 >= t_step else 0.0)
        # the step's instant is known to ~1e-15 s (the command's rounding): 1e-11 d
        assert model.state[2] == pytest.approx(closed_form(k * 1e-3), rel=0, abs=1e-11 * d)
    assert 0.001 < t_step < 0.1
    assert abs(model.state[2] - d) < 1e-3 * d  # settled on the step


def test_steps_are_lost_above_the_pull_out_rate():
    slow = DriveParameters(pullout_rate=2000.0)  # 0.1 m/s with 10 mm lead, 200 steps
    d = slow.step_length
    v_pullout = slow.pullout_rate * d
    below = StepperPendulum(P, slow, [0.0] * 8)
    run(below, 0.9 * v_pullout / P.K_x, 0.0, 500)  # 90 % of the pull-out velocity
    assert below.lost_steps == 0
    above = StepperPendulum(P, slow, [0.0] * 8)
    V = 1.5 * v_pullout / P.K_x
    run(above, V, 0.0, 500)
    x_id = identified_cart(P, V, 0.5)[0]
    counted = above.counted_position()[0]
    assert abs(counted - x_id) <= 0.5 * d  # the driver issued them all
    # every step issued above the pull-out rate was lost: the cart stopped where the
    # command reached the pull-out rate, and the motor's count is off by the lost steps
    t_pullout = -P.tau_x * math.log(1 - v_pullout / (P.K_x * V))
    stalled = identified_cart(P, V, t_pullout)[0]
    assert above.lost_steps == pytest.approx((x_id - stalled) / d, abs=1.0)
    assert above.state[2] == pytest.approx(counted - above.lost_steps * d, abs=0.01 * d)


def _reference_stepper(p, d, state, V_x, V_y, t_end):
    """The stepper by solve_ivp (DOP853, rtol 1e-12), restarted at every step.

    Independent of plant/drives.py: the angles from the printed (3.34)/(3.35), the command
    (3.37)/(3.38) integrated as an ODE, the steps located by solve_ivp's events.
    """
    length = d.step_length
    omega = 2 * math.pi * d.f_step
    gains = ((p.K_x / p.tau_x, 1 / p.tau_x), (p.K_y / p.tau_y, 1 / p.tau_y))
    counts = [0, 0]
    origin = [state[2], state[6]]

    def cart_acceleration(axis, position, velocity):
        equilibrium = origin[axis] + counts[axis] * length
        return -(omega**2) * (position - equilibrium) - 2 * d.zeta_step * omega * velocity

    def rhs(t, z):
        psi, psi_dot, x, x_dot, vt, vt_dot, y, y_dot, _, c_x, _, c_y = z
        x_dd = cart_acceleration(0, x, x_dot)
        y_dd = cart_acceleration(1, y, y_dot)
        point = (psi, psi_dot, x, x_dot, vt, vt_dot, y, y_dot)
        r0 = printed_residuals(point, (0.0, x_dd, 0.0, y_dd), p)
        r1 = printed_residuals(point, (1.0, x_dd, 1.0, y_dd), p)
        psi_dd, vt_dd = -r0[0] / (r1[0] - r0[0]), -r0[1] / (r1[1] - r0[1])
        return [
            psi_dot, psi_dd, x_dot, x_dd, vt_dot, vt_dd, y_dot, y_dd,
            c_x, gains[0][0] * V_x - gains[0][1] * c_x,
            c_y, gains[1][0] * V_y - gains[1][1] * c_y,
        ]  # fmt: skip

    def level(axis, offset):
        def event(t, z):
            return z[8 + 2 * axis] - (counts[axis] + offset) * length

        event.terminal = True
        event.direction = 1.0 if offset > 0 else -1.0  # up through the next, down the last
        return event

    events = [level(0, 0.5), level(0, -0.5), level(1, 0.5), level(1, -0.5)]
    z = [*state, 0.0, state[3], 0.0, state[7]]
    t = 0.0
    while t < t_end:
        solution = solve_ivp(
            rhs, (t, t_end), z, method="DOP853", rtol=1e-12, atol=1e-15, events=events
        )
        z, t = list(solution.y[:, -1]), solution.t[-1]
        for k, hits in enumerate(solution.t_events):
            if hits.size and solution.status == 1:
                counts[k // 2] += 1 if k % 2 == 0 else -1
    return np.array(z[:8]), counts


@pytest.mark.parametrize(
    ("V_x", "V_y", "t_end", "steps"),
    [(0.05, -0.03, 0.4, 5), (4.0, -6.0, 0.1, 200)],
    ids=["slow", "fast"],
)
def test_stepper_matches_a_fine_reference_solution(V_x, V_y, t_end, steps):
    start = [0.02, -0.1, 0.0, 0.0, -0.01, 0.05, 0.0, 0.0]
    expected, counts = _reference_stepper(TILTED, D, start, V_x, V_y, t_end)
    assert abs(counts[0]) + abs(counts[1]) >= steps
    errors = []
    for substep in (D.drive_substep, 0.5 * D.drive_substep):
        model = StepperPendulum(TILTED, replace(D, drive_substep=substep), start)
        run(model, V_x, V_y, round(t_end / 0.001))
        assert [round(c / D.step_length) for c in model.counted_position()] == counts
        error = np.abs(np.array(model.state) - expected)
        assert max(error[2], error[6]) < POSITION_TOLERANCE  # the carts' closed form
        errors.append(max(error[0], error[4]))
    assert errors[0] < ANGLE_TOLERANCE
    assert 10 < errors[0] / errors[1] < 22  # RK4's fourth order: 16 for half the substep


# -- the servo ---------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", ["x", "y"])
def test_servo_velocity_step_response_is_K_and_tau(axis):
    model = ServoPendulum(P, D, [0.0] * 8)
    V = 2.0
    K, tau = (P.K_x, P.tau_x) if axis == "x" else (P.K_y, P.tau_y)
    column = 3 if axis == "x" else 7
    velocities = run(model, V if axis == "x" else 0.0, V if axis == "y" else 0.0, 1000)[:, column]
    t = np.arange(1, 1001) * 0.001
    assert velocities[-1] == pytest.approx(K * V, rel=1e-6)  # DC gain K
    crossing = np.interp(1 - math.exp(-1), velocities / (K * V), t)
    assert crossing == pytest.approx(tau, rel=0.02)  # time constant tau
    first_order = K * V * (1 - np.exp(-t / tau))
    assert np.max(np.abs(velocities - first_order)) < 0.015 * K * V


def test_servo_current_limit_slows_the_response():
    limited = DriveParameters(drive="servo", I_max=0.2)
    model = ServoPendulum(P, limited, [0.0] * 8)
    velocities = run(model, 10.0, 0.0, 300)[:, 3]
    currents = model.currents()
    assert abs(currents[0]) <= 0.2 + 1e-9
    # the acceleration is at most k I_max / J (in cart units r k I_max / J)
    r = limited.lead / (2 * math.pi)
    a_max = r * limited.k_motor * limited.I_max / limited.J_drive
    assert np.max(np.diff(velocities)) / 0.001 <= a_max * (1 + 1e-3)
    free = run(ServoPendulum(P, D, [0.0] * 8), 10.0, 0.0, 300)[:, 3]
    assert velocities[50] < 0.8 * free[50]


# -- parameters --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("steps_per_revolution", 0),
        ("microsteps", -2),
        ("lead", 0.0),
        ("f_step", -50.0),
        ("pullout_rate", 0.0),
        ("I_max", 0.0),
        ("U_max", -1.0),
        ("drive", "hydraulic"),
    ],
)
def test_bad_drive_parameters_name_the_key(key, value):
    with pytest.raises(ScenarioError, match=f"plant.{key}"):
        load_scenario(
            {
                "name": "bad",
                "stop_time": 1.0,
                "plant": {"drive": "stepper", key: value},
                "reference": {"kind": "regulation"},
                "controller": {"name": "pid"},
            }
        )
    if key != "drive":
        with pytest.raises(ValueError, match=key):
            DriveParameters(**{key: value})


# -- the study's metrics: the angles above 10 Hz, the cart's jerk ------------------------------


def _columns(n: int, interval: float, psi, x) -> dict:
    time = np.arange(n) * interval
    zero = np.zeros(n)
    return {
        "time": time,
        "plant.psi": psi(time),
        "plant.vartheta": zero,
        "plant.x": x(time),
        "plant.y": zero,
        "reference.r_x": zero,
        "reference.r_y": zero,
        "controller.V_x": zero,
        "controller.V_y": zero,
        "plant.lost_steps": np.minimum(time * 10.0, 7.0),
    }


def test_high_frequency_part_and_jerk_of_known_signals():
    from pendulum3d.cosim.metrics import HIGH_PASS_CUTOFF, compute_metrics

    interval, n = 0.001, 20_001
    amplitude = 1e-3  # [rad]

    def slow(t):
        return amplitude * np.sin(2 * np.pi * 0.2 * HIGH_PASS_CUTOFF * t)

    def fast(t):
        return amplitude * np.sin(2 * np.pi * 5.0 * HIGH_PASS_CUTOFF * t)

    def cubic(t):
        return 0.5 * t**3  # jerk 3 m/s^3

    rms = amplitude / math.sqrt(2) * 180 / math.pi  # [deg]
    low = compute_metrics(_columns(n, interval, slow, cubic), 15.0, interval=interval)
    high = compute_metrics(_columns(n, interval, fast, cubic), 15.0, interval=interval)
    assert low["rms_psi_above_10Hz_window_deg"] < 0.01 * rms  # 2 Hz: 4th order, 1/625
    assert high["rms_psi_above_10Hz_window_deg"] == pytest.approx(rms, rel=1e-3)
    assert high["rms_cart_jerk_window_m_s3"] == pytest.approx(3.0, rel=1e-6)
    assert high["lost_steps"] == 7.0
    # without the rows' spacing, or rows too sparse for 10 Hz, there is no such number
    assert (
        compute_metrics(_columns(n, interval, fast, cubic), 15.0)["rms_cart_jerk_window_m_s3"]
        is None
    )
    sparse = compute_metrics(_columns(401, 0.05, fast, cubic), 15.0, interval=0.05)
    assert sparse["rms_psi_above_10Hz_window_deg"] is None
    # a run that stops within its first three rows has no jerk (and no error)
    for rows in (1, 2, 3, 4):
        short = compute_metrics(_columns(rows, interval, fast, cubic), 0.0, interval=interval)
        assert (short["rms_cart_jerk_window_m_s3"] is None) == (rows <= 3)


def test_the_high_pass_is_scipys_butterworth():
    from scipy.signal import butter, sosfilt

    from pendulum3d.cosim.metrics import ButterworthHighPass

    signal = np.random.default_rng(2).normal(size=5000)
    for interval in (0.001, 0.01):
        expected = sosfilt(butter(4, 10.0, "highpass", fs=1 / interval, output="sos"), signal)
        got = ButterworthHighPass(10.0, interval)(signal)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_high_frequency_part_and_jerk_stream_bit_identically():
    from pendulum3d.cosim.metrics import RunMetrics, compute_metrics

    interval, n = 0.001, 3_001
    rng = np.random.default_rng(5)
    noise = rng.normal(size=n)
    columns = _columns(n, interval, lambda t: 1e-3 * noise, lambda t: 1e-4 * np.cumsum(noise))
    whole = compute_metrics(columns, 2.0, interval=interval)
    for block in (1, 2, 777, 5000):
        streamed = RunMetrics(n, 2.0, has_camera=False, interval=interval)
        for start in range(0, n, block):
            streamed.add({k: v[start : start + block] for k, v in columns.items()})
        assert streamed.result() == {k: v for k, v in whole.items() if "measurement" not in k}


# -- the FMU in the loop: warnings, the studies ------------------------------------------------


def _regulation(drive: str, stop_time: float, **plant) -> dict:
    return {
        "name": f"regulation_{drive}",
        "stop_time": stop_time,
        "output_interval": 0.001,
        "plant": {"initial": {"psi_deg": 1.72, "vartheta_deg": 1.72}, "drive": drive, **plant},
        "camera": {"period": 0.008, "delay": 0.008},
        "reference": {"kind": "regulation"},
        "controller": {"name": "state_feedback"},
    }


def test_lost_steps_are_a_warning_with_their_number():
    from pendulum3d.cosim.run import run_scenario

    result = run_scenario(
        load_scenario(_regulation("stepper", 0.3, pullout_rate=500.0)), write=False
    )
    lost = result.columns["plant.lost_steps"][-1]
    assert lost > 100 and result.metrics["lost_steps"] == lost
    messages = [m.text for m in result.log.last.values() if m.instance == "plant"]
    assert any(f"the stepper lost {lost:.0f} steps" in text for text in messages), messages
    # the motor's count runs ahead of the cart by the lost steps (both axes together)
    counted = np.abs(result.columns["plant.x_motor"] - result.columns["plant.x"])
    counted += np.abs(result.columns["plant.y_motor"] - result.columns["plant.y"])
    assert counted[-1] > 0.5 * lost * D.step_length


def test_a_stepper_run_is_reproducible_and_the_identified_drive_the_default():
    from pendulum3d.cosim.run import run_scenario

    first = run_scenario(load_scenario(_regulation("stepper", 1.0)), write=False)
    second = run_scenario(load_scenario(_regulation("stepper", 1.0)), write=False)
    assert first.metrics["rms_cart_jerk_window_m_s3"] > 100.0  # the steps
    for name, values in first.columns.items():
        assert values.tobytes() == second.columns[name].tobytes(), name
    named = run_scenario(load_scenario(_regulation("identified", 1.0)), write=False)
    default = _regulation("identified", 1.0)
    del default["plant"]["drive"]
    unnamed = run_scenario(load_scenario(default), write=False)
    for name, values in named.columns.items():
        assert values.tobytes() == unnamed.columns[name].tobytes(), name
    assert np.all(named.columns["plant.x_motor"] == named.columns["plant.x"])
    assert not np.any(named.columns["plant.i_x"]) and not np.any(named.columns["plant.lost_steps"])


def test_the_drive_studies_resolve():
    from pendulum3d.cosim.study.spec import load_study

    regulation = load_study("drives")
    assert len(regulation.cases) == 12
    tracking = load_study("drives_tracking")
    assert len(tracking.cases) == 54
    for study in (regulation, tracking):
        drives = {case.values["plant.drive"] for case in study.cases}
        assert drives == {"identified", "stepper", "servo"}
        assert all(case.scenario.output_interval == 0.001 for case in study.cases)
    assert {c.controller for c in tracking.cases} >= {"mpc", "universal_tracking"}


def test_the_drive_study_table_is_reproducible(tmp_path):
    """studies/drives.yaml at 1 s with two regulators, run twice by `cosim sweep` (each in
    its own process, as the study engine runs): the same table (but the wall times), and
    the drives' jerks where the docs say."""
    import csv
    import subprocess
    import sys

    from pendulum3d.cosim.study.spec import study_file

    document = yaml.safe_load(study_file("drives").read_text())
    document.update(stop_time=1.0, controllers=["state_feedback", "mrac"])
    document["scenario"] = str((study_file("drives").parent / document["scenario"]).resolve())
    path = tmp_path / "drives.yaml"
    path.write_text(yaml.safe_dump(document))
    tables = []
    for run in ("first", "second"):
        command = [sys.executable, "-m", "pendulum3d.cosim", "sweep", str(path)]
        command += ["--out", str(tmp_path / run), "--workers", "2", "--no-plot"]
        completed = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert completed.returncode == 0, completed.stderr
        with open(tmp_path / run / "cases.csv", newline="") as file:
            rows = [
                {k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(file)
            ]
        tables.append(rows)
    assert tables[0] == tables[1] and len(tables[0]) == 6
    jerk = {
        (r["controller"], r["plant.drive"]): float(r["rms_cart_jerk_window_m_s3"])
        for r in tables[0]
    }
    for controller in ("state_feedback", "mrac"):
        assert jerk[controller, "stepper"] > 100 * jerk[controller, "identified"]
        assert jerk[controller, "servo"] < 10 * jerk[controller, "identified"]
