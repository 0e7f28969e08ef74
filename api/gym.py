"""Gymnasium environments of the image-guided pendulum (docs/python-api.md).

One environment step is one camera frame (8 ms in the shipped scenarios) of the real
co-simulation: the plant, camera and reference FMUs under the master, advanced by
:meth:`pendulum3d.cosim.master.Session.advance_to`, with the controller taken out of the
loop and the policy in its place.

* **Observation** (float64, shape (6,)): what a controller of the package sees, in the
  order of its ``step``: the camera's measured angles ``psi``, ``vartheta`` [rad]
  (sampled, delayed and noisy as the scenario's camera makes them), the cart position
  ``x``, ``y`` [m] (the stepper-motor count) and the reference ``r_x``, ``r_y`` [m], at
  the frame's instant.
* **Action** (float64, shape (2,)): the motor voltages ``V_x``, ``V_y`` [V], held over
  the frame from the observation's instant on (zero-order hold, no computation time);
  the Box is +-``V_limit`` of the scenario's plant, or +-10 V without one (the largest
  step of [Bro06]'s identification, thesis chapter 2); actions outside it are clipped.
* **Reward** of a frame, from the plant's true state at its end, with the fall limit
  ``phi_f`` (``fall_limit_deg``, 30 deg by default; the true angles are also in
  ``info["psi"]``, ``info["vartheta"]``):

  - regulation (``Pendulum3D-ImageGuided-v0``, regulation.yaml):
    ``1 - (psi^2 + vartheta^2) / phi_f^2``: one per frame upright, less the more it leans;
  - tracking (``Pendulum3D-ImageGuidedTracking-v0``, circle_ramp.yaml): that, less
    ``((x - r_x)^2 + (y - r_y)^2) / R^2`` with ``R`` = 0.05 m, the radius of the
    reference circle (4.2.2.5): an error of a radius costs a frame's survival.

* **Termination** when the pendulum falls (``|psi|`` or ``|vartheta|`` beyond the fall
  limit, checked at each recorded instant as in ``cosim run``) or the run fails (NaN, an
  FMU error: ``info["stop_reason"]``); **truncation** at the scenario's stop time.
* ``reset(seed=s)`` runs the scenario with ``seed: s`` (the camera's noise), so an episode
  is ``cosim run`` of that scenario and seed; ``reset()`` draws the next seed from the
  environment's generator.

A controller FMU sampled at the frame in the master acts one frame later than an action
here (a sampled instance's outputs are valid from the end of its step): a policy that
holds its output one frame reproduces such a run to the last bit (tests/test_gym.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pendulum3d.simulation import load, loop_session

__all__ = ["OBSERVATION", "ImageGuidedPendulumEnv"]

#: The observation's entries: the ports of the co-simulation they are read from.
OBSERVATION = (
    "camera.psi",
    "camera.vartheta",
    "plant.x",
    "plant.y",
    "reference.r_x",
    "reference.r_y",
)
#: The plant's inputs an action sets.
ACTION = ("plant.V_x", "plant.V_y")
#: The plant's true angles, read for the reward.
TRUE_ANGLES = ("plant.psi", "plant.vartheta")
#: Voltage bound without a plant ``V_limit`` [V]: the largest step of [Bro06]'s motor
#: identification (thesis chapter 2, "1-10 Voltage").
DEFAULT_VOLTAGE = 10.0
#: Tracking error that costs a frame's survival [m]: the radius of circle_ramp's
#: reference circle, R = 0.05 m (4.2.2.5).
TRACKING_SCALE = 0.05
#: The seeds ``reset()`` draws: those a scenario's ``seed`` takes.
SEEDS = 2**31 - 1


class _Discarded:
    """A row sink that keeps nothing: the episode's memory stays bounded."""

    def open(self, names: list[str], rows: int) -> None:
        pass

    def write(self, block: np.ndarray) -> None:
        pass


class ImageGuidedPendulumEnv(gym.Env):
    """The image-guided 3D inverted pendulum as a Gymnasium environment.

    Parameters
    ----------
    scenario : str, path or dict
        The scenario whose loop runs (its controller taken out), as for
        :func:`pendulum3d.simulate`.
    record : bool
        Keep the episode's recorded rows (:meth:`trajectory`); otherwise they are
        discarded as they come.
    fmu_dir : path, optional
        Where our FMUs are built.
    **keys
        Keys of the scenario to replace (``stop_time=5.0``, ``camera={"delay": 0.016}``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Path | dict = "regulation",
        record: bool = False,
        fmu_dir: str | Path | None = None,
        **keys: Any,
    ):
        from pendulum3d.cosim.run import our_fmus

        self.scenario = load(scenario, fmu_dir, **keys)
        self.record = record
        self._fmus = our_fmus(self.scenario, fmu_dir)  # built once, not checked at each reset
        camera = self.scenario.components["camera"]
        period = camera.start_values.get("period")
        self.frame = float(period if period is not None else _default(camera, self._fmus))
        self.tracking = self.scenario.problem == "tracking"
        plant = self.scenario.components["plant"].start_values
        limit = plant.get("V_limit", 0.0) or DEFAULT_VOLTAGE
        self.action_space = spaces.Box(-limit, limit, shape=(2,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
        self.fall_limit = self.scenario.fall_limit
        self._session = None
        self._frames = 0

    # -- the Gymnasium interface -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(SEEDS))
        for component in self.scenario.components.values():
            if "seed" in component.start_values:
                kind = type(component.start_values["seed"])
                component.start_values["seed"] = kind(episode_seed)
        self.close()
        self._session = loop_session(
            self.scenario,
            self._fmus,
            without=("controller",),
            external=ACTION + OBSERVATION + TRUE_ANGLES,
            sink=None if self.record else _Discarded(),
        )
        slots = [self._session.slot(name) for name in ACTION + OBSERVATION + TRUE_ANGLES]
        self._action_slots, self._observed = slots[:2], slots[2:8]
        self._angles = slots[8:]
        self._frames = 0
        self._session.advance_to(self._session.start_time)  # what is valid at t0
        return self._observation(), self._info(episode_seed)

    def step(self, action):
        if self._session is None:
            raise RuntimeError("step() before reset()")
        voltages = np.clip(np.asarray(action, dtype=np.float64), -self._limit, self._limit)
        for (array, index), value in zip(self._action_slots, voltages.tolist(), strict=True):
            array[index] = value
        self._frames += 1
        run = self._session
        t = min(run.start_time + self._frames * self.frame, run.stop_time)
        stop = run.advance_to(t)
        terminated = stop is not None
        truncated = run.done and not terminated
        return self._observation(), self._reward(), terminated, truncated, self._info()

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    # -- beyond it ---------------------------------------------------------------------------
    def trajectory(self) -> dict[str, np.ndarray]:
        """The episode's recorded columns so far (``record=True``), as ``cosim run``
        records them: ``time`` and ``instance.variable`` of plant, camera and reference."""
        if not self.record or self._session is None:
            raise RuntimeError("trajectory(): make the environment with record=True, reset it")
        return self._session.result().columns

    @property
    def _limit(self) -> float:
        return float(self.action_space.high[0])

    def _observation(self) -> np.ndarray:
        return np.array([array[index] for array, index in self._observed], dtype=np.float64)

    def _reward(self) -> float:
        psi, vartheta = (array[index] for array, index in self._angles)
        reward = 1.0 - (psi * psi + vartheta * vartheta) / (self.fall_limit * self.fall_limit)
        if self.tracking:
            x, y, r_x, r_y = (array[index] for array, index in self._observed[2:])
            reward -= ((x - r_x) ** 2 + (y - r_y) ** 2) / (TRACKING_SCALE * TRACKING_SCALE)
        return reward

    def _info(self, seed: int | None = None) -> dict:
        run = self._session
        psi, vartheta = (array[index] for array, index in self._angles)
        info = {
            "time": run.time,
            "stop_reason": None if run.stop is None else run.stop.kind,
            "psi": psi,  # the plant's true angles [rad], those of the reward
            "vartheta": vartheta,
        }
        if seed is not None:
            info["seed"] = seed
        return info


def _default(camera, fmus: dict) -> float:
    """The frame period of the camera's FMU by default [s]."""
    from pendulum3d.cosim.fmu_archive import parameter_table, read_description

    path = camera.fmu or fmus[camera.model_identifier]
    return parameter_table(read_description(path))["period"].default


gym.register(
    id="Pendulum3D-ImageGuided-v0",
    entry_point=ImageGuidedPendulumEnv,
    kwargs={"scenario": "regulation"},
)
gym.register(
    id="Pendulum3D-ImageGuidedTracking-v0",
    entry_point=ImageGuidedPendulumEnv,
    kwargs={"scenario": "circle_ramp"},
)
