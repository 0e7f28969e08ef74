"""``pendulum3d.gym``: the co-simulation one camera frame per step, as Gymnasium wants it."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

gym = pytest.importorskip("gymnasium", reason="the environment needs the gym extra")

import pendulum3d as p3d  # noqa: E402 - after the skip without gymnasium
from pendulum3d.controllers.state_feedback import StateFeedbackLaw  # noqa: E402
from pendulum3d.cosim.scenario import ScenarioError  # noqa: E402
from pendulum3d.gym import OBSERVATION, ImageGuidedPendulumEnv  # noqa: E402

from .conftest import SCENARIOS  # noqa: E402
from .test_api import cosim_run  # noqa: E402
from .test_session import assert_bit_identical  # noqa: E402

FRAME = 0.008
#: Voltages beyond the Box's default 10 V: the state feedback sampled at the frame, one
#: frame late, needs up to 24 V from regulation.yaml's 1.72 deg.
V_LIMIT = 25.0


def _episode(env, policy, seed=1):
    """Observations, rewards and the last step's flags and info of one episode."""
    observation, _ = env.reset(seed=seed)
    observations, rewards = [observation], []
    while True:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            return np.array(observations), np.array(rewards), (terminated, truncated), info


def test_the_checker_of_gymnasium_passes():
    from gymnasium.utils.env_checker import check_env

    env = ImageGuidedPendulumEnv("regulation", stop_time=0.2)
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (6,) and env.action_space.shape == (2,)
    assert env.action_space.high.tolist() == [10.0, 10.0]  # no V_limit: [Bro06]'s 10 V
    env.close()


def test_lqr_as_a_policy_reproduces_cosim_run_to_the_last_bit(tmp_path):
    """regulation.yaml for 3 s; in cosim run the state feedback, sampled at the camera's
    frame, takes the default controller's place at the plant; here the same law is the
    policy, fed from the observation, its output held one frame as the sampled FMU's is."""
    stop = 3.0
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["stop_time"] = stop
    document["plant"]["V_limit"] = V_LIMIT
    measured = ("camera.psi", "camera.vartheta", "plant.x", "plant.y")
    document["system"] = {
        "instances": {"sampled": {"fmu": "StateFeedback", "period": FRAME}},
        "connections": [
            *({"source": s, "target": f"sampled.{s.split('.')[1]}"} for s in measured),
            {"source": "reference.r_x", "target": "sampled.r_x"},
            {"source": "reference.r_y", "target": "sampled.r_y"},
            {"source": "sampled.V_x", "target": "plant.V_x"},
            {"source": "sampled.V_y", "target": "plant.V_y"},
        ],
    }
    columns, metrics = cosim_run(tmp_path, document)

    env = ImageGuidedPendulumEnv(
        "regulation", record=True, stop_time=stop, plant={"V_limit": V_LIMIT}
    )
    law = StateFeedbackLaw(**p3d.design("state_feedback"))
    held = [np.zeros(2)]

    def lqr(observation):
        action, held[0] = held[0], np.array(law.step(*observation.tolist(), FRAME))
        return action

    observations, rewards, flags, info = _episode(env, lqr, seed=document["seed"])
    assert flags == (False, True) and info["time"] == pytest.approx(stop)
    assert len(observations) == 376  # 375 frames of 8 ms
    ours = env.trajectory()
    env.close()
    common = {name: columns[name] for name in ours if name in columns}
    assert len(common) == 26 and {n.split(".")[0] for n in common} == {
        "time",
        "plant",
        "camera",
        "reference",
    }
    assert_bit_identical(common, {name: ours[name] for name in common})
    assert not metrics["fell"] and np.degrees(np.abs(ours["plant.psi"]).max()) < 4.0
    assert (
        0.95 < rewards.min() and rewards.max() < 1.0
    )  # upright: 1 - (psi^2 + vartheta^2) / phi_f^2
    # every fifth frame (40 ms) is a recorded instant: the observation is what was recorded
    for j, name in enumerate(OBSERVATION):
        assert observations[::5, j].tolist() == ours[name][::4].tolist(), name


def test_episodes_end_at_the_fall_and_at_the_time_limit_and_repeat_with_their_seed():
    env = gym.make("Pendulum3D-ImageGuided-v0", stop_time=2.0)
    zero = lambda observation: np.zeros(2)  # noqa: E731
    observations, rewards, flags, info = _episode(env, zero, seed=7)
    assert flags == (True, False) and info["stop_reason"] == "limit"
    assert 0.5 < info["time"] < 1.5 and rewards[-1] < rewards[0]
    again, _, _, _ = _episode(env, zero, seed=7)
    other, _, _, _ = _episode(env, zero, seed=8)
    assert again.tobytes() == observations.tobytes()
    assert other.shape == observations.shape and other.tobytes() != observations.tobytes()
    clipped, _, _, _ = _episode(env, lambda o: np.array([100.0, -100.0]), seed=7)
    bound, _, _, _ = _episode(env, lambda o: np.array([10.0, -10.0]), seed=7)
    assert clipped.tobytes() == bound.tobytes()  # the Box's 10 V
    env.close()


def test_the_tracking_variant_rewards_following_the_reference():
    env = gym.make("Pendulum3D-ImageGuidedTracking-v0", stop_time=0.2)
    observation, info = env.reset(seed=1)
    assert info["seed"] == 1 and observation.tolist() == [0.0] * 6
    observation, reward, _, _, info = env.step(np.array([10.0, 0.0]))
    psi, vartheta, x, y, r_x, r_y = observation.tolist()
    assert x > 1e-4 and r_x < x  # pushed ahead of the ramp
    phi_f = np.radians(30.0)
    angles = (info["psi"] ** 2 + info["vartheta"] ** 2) / phi_f**2
    assert reward == 1.0 - angles - ((x - r_x) ** 2 + (y - r_y) ** 2) / 0.05**2
    assert 0.0 < angles < 1e-2  # circle_ramp starts leaning
    env.close()


def test_bad_input_to_the_environment():
    with pytest.raises(ScenarioError, match="camera.dleay"):
        ImageGuidedPendulumEnv("regulation", camera={"dleay": 0.016})
    env = ImageGuidedPendulumEnv("regulation", stop_time=0.1)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        env.step(np.zeros(2))
    with pytest.raises(RuntimeError, match="record=True"):
        env.trajectory()


def test_two_processes_of_async_vector_env_each_run_their_own_fmus():
    def make():  # "module:id" imports the module that registers the id, in each process
        return gym.make("pendulum3d.gym:Pendulum3D-ImageGuided-v0", stop_time=0.5)

    envs = gym.vector.AsyncVectorEnv([make, make], context="spawn")
    try:
        observations, _ = envs.reset(seed=[3, 4])
        stacked = [observations]
        for _ in range(20):
            observations, rewards, terminated, truncated, _ = envs.step(np.zeros((2, 2)))
            stacked.append(observations)
        assert observations.shape == (2, 6) and rewards.shape == (2,)
    finally:
        envs.close()
    single = gym.make("Pendulum3D-ImageGuided-v0", stop_time=0.5)
    alone = [single.reset(seed=3)[0]] + [single.step(np.zeros(2))[0] for _ in range(20)]
    single.close()
    assert np.array(stacked)[:, 0].tobytes() == np.array(alone).tobytes()
    assert np.array(stacked)[:, 1].tobytes() != np.array(alone).tobytes()  # its own seed
