"""Direct-call baseline: the closed loop of a scenario in one Python loop, without FMI.

The four pure models are the very objects the FMU shells run: each shell class
(``Pendulum3D``, ``Camera``, the controller's, ``Reference``) is instantiated in this
process, receives the same start values as under the master (the build's baked gains,
then the scenario's values) and initialises itself with its own
``exit_initialization_mode``.  The loop then calls the pure models directly:
``PendulumModel.step``, ``CameraModel.step``, the control law's ``step`` and
:func:`pendulum3d.controllers.reference.reference`, wired as
:data:`pendulum3d.cosim.system.CONNECTIONS` in the Gauss-Seidel order
:data:`pendulum3d.cosim.system.ORDER` with the master's multi-rate semantics
(:mod:`pendulum3d.cosim.master`): the camera steps every ``period`` with
``step(t, period, ...)`` and its outputs become visible to the controller at
``t + period`` (a camera without latency steps every master step as a fast instance
and passes them on within the step, :func:`pendulum3d.cosim.system.camera_period`); the
controller sees the measurements, cart position and reference at ``t``; the plant
integrates ``[t, t + h]`` with the new voltages; the reference moves to ``t + h`` last.

So the difference between this loop and the FMU run is exactly the FMI coupling (the
C++-to-Python bridge, the ctypes calls and the master's bookkeeping); the trajectories
agree to the last bit (``tests/test_direct.py``).
"""

from __future__ import annotations

import time as wall_clock
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path

import numpy as np

from pendulum3d.controllers.reference import reference
from pendulum3d.cosim.build import baked_parameters
from pendulum3d.cosim.master import StopInfo, timed
from pendulum3d.cosim.run import run_metrics
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.system import LOOP_COLUMNS, ORDER
from pendulum3d.fmus.catalogue import FMUS, slave_classes
from pendulum3d.fmus.glue import on_nanosecond_grid


@dataclass
class DirectResult:
    """Outcome of :func:`run_direct`.

    Attributes
    ----------
    columns : dict
        :data:`pendulum3d.cosim.system.LOOP_COLUMNS` -> 1-D array, one entry per recorded
        instant (SI units).
    metrics : dict
        The closed-loop metrics of :func:`pendulum3d.cosim.run.run_metrics` plus ``fell``,
        ``steps``, ``simulated_time_s``, ``wall_time_s`` (the loop) and ``realtime_factor``.
    profile : dict or None
        With ``profile=True``: seconds spent in each model's calls and in the loop itself
        (``master``), the same split as :class:`cosim.master.MasterResult` ``profile``.
    """

    columns: dict[str, np.ndarray]
    metrics: dict
    profile: dict[str, float] | None


def initialised_shells(scenario: Scenario, start_time: float = 0.0) -> dict:
    """The four FMU shell objects, given their start values and initialised, without FMI.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario whose components are all our own FMUs.
    start_time : float
        [s].

    Returns
    -------
    dict
        Instance name (``plant``, ``camera``, ``controller``, ``reference``) -> the shell
        after ``exit_initialization_mode``; its pure model is ``.model``, ``.law`` or
        ``.parameters``.
    """
    classes = slave_classes()
    shells = {}
    for name in ORDER:
        component = scenario.components[name]
        if component.fmu is not None:
            raise ValueError(f"{name}: the direct baseline runs only our own models")
        shells[name] = initialised_shell(
            classes[component.model_identifier], name, component.start_values, start_time,
            scenario.stop_time,
        )  # fmt: skip
    return shells


def initialised_shell(
    slave: type, name: str, start_values: dict, start_time: float, stop_time: float | None
):
    """One FMU shell of ours as an importer would set it up, without FMI: the build's baked
    gains, then ``start_values``, set; experiment set up; initialised.

    Parameters
    ----------
    slave : type
        The shell's slave class (:func:`pendulum3d.fmus.catalogue.slave_classes`).
    name : str
        Instance name.
    start_values : dict
        Parameter name -> value (SI units), over the baked ones.
    start_time, stop_time : float
        [s]; ``stop_time`` None for none.
    """
    shell = slave(instance_name=name)
    setters = {variable.name: variable.setter for variable in shell.vars.values()}
    for parameter, value in {**baked_parameters(FMUS[slave.__name__]), **start_values}.items():
        setters[parameter](value)
    shell.setup_experiment(start_time, stop_time, None)
    shell.enter_initialization_mode()
    shell.exit_initialization_mode()
    return shell


def run_direct(
    scenario: Path | str | dict | Scenario,
    *,
    controller: str | None = None,
    stop_time: float | None = None,
    profile: bool = False,
) -> DirectResult:
    """Run a scenario's closed loop by direct calls of the pure models.

    Parameters
    ----------
    scenario : path, dict or Scenario
        As for :func:`pendulum3d.cosim.run.run_scenario`; the algorithm must be
        Gauss-Seidel.
    controller, stop_time : optional
        Overrides (as ``--controller``, ``--stop-time``).
    profile : bool
        Time each model's calls separately (adds a little overhead).

    Returns
    -------
    DirectResult
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, controller=controller, stop_time=stop_time)
    if scenario.algorithm != "gauss-seidel":
        raise ValueError("the direct baseline implements the Gauss-Seidel master only")
    assert ORDER == ("camera", "controller", "plant", "reference"), "loop below hard-wires it"
    shells = initialised_shells(scenario)
    h = scenario.step
    n_steps = round(scenario.stop_time / h)
    record_every = round(scenario.output_interval / h)
    columns, wall_time, steps, fall_time, timers = _loop(
        shells, h, n_steps, scenario.components["camera"].period, record_every,
        scenario.fall_limit, profile,
    )  # fmt: skip
    stop = None
    if fall_time is not None:
        stop = StopInfo("limit", fall_time, f"the pendulum fell at t = {fall_time:.3f} s")
    profile_result = None
    if profile:
        profile_result = dict(timers)
        profile_result["master"] = wall_time - sum(timers.values())
    metrics = run_metrics(scenario, columns, stop, steps, wall_time, profile_result)
    return DirectResult(columns, metrics, profile_result)


def _loop(shells, h, n_steps, camera_period, record_every, fall_limit, profile):
    """The Gauss-Seidel multi-rate loop of the master on the pure models.

    ``camera_period`` [s] as the master takes it: a sampled camera, or None for a fast one.
    """
    plant_model, camera_model = shells["plant"].model, shells["camera"].model
    reference_parameters = shells["reference"].parameters
    plant_state = plant_model.state  # updated in place by PendulumModel.step
    # Bound once: the loop below runs 1000 times per simulated second.
    camera_step, law_step = camera_model.step, shells["controller"].law.step
    plant_step, ball_position = plant_model.step, plant_model.ball_position
    timers = {name: 0.0 for name in ORDER}
    reference_at = reference
    if profile:
        camera_step = timed(camera_step, timers, "camera")
        law_step = timed(law_step, timers, "controller")
        plant_step = timed(plant_step, timers, "plant")
        ball_position = timed(ball_position, timers, "plant")
        reference_at = timed(reference, timers, "reference")
    sampled_camera = camera_period is not None
    camera_every = round((camera_period or h) / h)  # as the master
    camera_period = on_nanosecond_grid(camera_every * h)  # the times every FMU sees
    h = on_nanosecond_grid(h)
    camera_outputs = attrgetter("psi", "vartheta", "u", "v")

    records = np.full(((n_steps // record_every) + 1, len(LOOP_COLUMNS)), np.nan)
    row = 0
    # Outputs after initialisation, valid at t = 0 (the master reads them before the loop).
    psi, psi_dot, x, x_dot, vartheta, vartheta_dot, y, y_dot = plant_state
    ball_X, ball_Y, ball_Z = ball_position()
    m_psi, m_vartheta, m_u, m_v = camera_outputs(camera_model)
    V_x = V_y = 0.0  # the controller shells' start values
    r_x, r_y = reference_at(0.0, reference_parameters)
    fall_time = None
    steps = 0
    started = wall_clock.perf_counter()
    for k in range(n_steps + 1):
        t = on_nanosecond_grid(k * h)
        camera_due = k % camera_every == 0
        if camera_due and sampled_camera:  # its previous doStep(t - H, H) is valid from t on
            m_psi, m_vartheta, m_u, m_v = camera_outputs(camera_model)
        if k % record_every == 0:
            psi, psi_dot, x, x_dot, vartheta, vartheta_dot, y, y_dot = plant_state
            records[row] = (
                t, psi, psi_dot, x, x_dot, vartheta, vartheta_dot, y, y_dot,
                ball_X, ball_Y, ball_Z,
                m_psi, m_vartheta, m_u, m_v,
                V_x, V_y, r_x, r_y,
            )  # fmt: skip
            row += 1
            if not abs(psi) <= fall_limit or not abs(vartheta) <= fall_limit:  # NaN too
                fall_time = t
                break
        if k == n_steps:
            break
        if camera_due:
            camera_step(t, camera_period, ball_X, ball_Y, ball_Z, plant_state[2], plant_state[6])
            if not sampled_camera:  # a fast instance publishes at once
                m_psi, m_vartheta, m_u, m_v = camera_outputs(camera_model)
        V_x, V_y = law_step(m_psi, m_vartheta, plant_state[2], plant_state[6], r_x, r_y, h)
        plant_step(V_x, V_y, h)
        ball_X, ball_Y, ball_Z = ball_position()
        r_x, r_y = reference_at(t + h, reference_parameters)
        steps = k + 1
    wall_time = wall_clock.perf_counter() - started
    used = records[:row]
    columns = {name: used[:, j].copy() for j, name in enumerate(LOOP_COLUMNS)}
    return columns, wall_time, steps, fall_time, timers
