"""Env steps per second of ``pendulum3d.gym``: python -m benchmarks.gym_throughput

One environment (``Pendulum3D-ImageGuided-v0``, regulation.yaml, one step = one camera
frame of 8 ms, 8 macro steps of the master through the plant, camera and reference FMUs)
and gymnasium's AsyncVectorEnv of two of them, one process and one FMU set each.  The
policy gives no voltage: the pendulum, leaning 1.72 deg, falls after about 0.8 s, so the
episodes of ``--stop-time`` 0.5 s end at the time limit and are reset as they end; the
resets (FMU instantiation) are part of the time, as in training (the vectorised
environment resets an ended one at its next step, which counts as a step).  The steps
counted are env steps, of all environments together for the vectorised one; their ratio
to the single environment's is the speed-up of the second process (at most 2 on two free
cores).

Never a test: timings depend on the machine (docs/performance.md).
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym  # the kernels are pinned by importing benchmarks (its __init__)
import numpy as np

import pendulum3d.gym  # noqa: F401 - registers the environments

ID = "pendulum3d.gym:Pendulum3D-ImageGuided-v0"


def single(steps: int, stop_time: float) -> float:
    """Env steps per second of one environment, ``steps`` of them."""
    env = gym.make(ID, stop_time=stop_time)
    env.reset(seed=0)
    action = np.zeros(2)
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - started)
    env.close()
    return rate


def vectorised(steps: int, stop_time: float, processes: int) -> float:
    """Env steps per second (all environments) of AsyncVectorEnv over ``processes``."""

    def make():
        return gym.make(ID, stop_time=stop_time)

    envs = gym.vector.AsyncVectorEnv([make] * processes, context="spawn")
    envs.reset(seed=list(range(processes)))
    actions = np.zeros((processes, 2))
    rounds = steps // processes
    started = time.perf_counter()
    for _ in range(rounds):
        envs.step(actions)  # an ended episode resets itself at the next step
    rate = rounds * processes / (time.perf_counter() - started)
    envs.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement")
    parser.add_argument(
        "--stop-time", type=float, default=0.5, help="episode length [s] (reset after it)"
    )
    parser.add_argument("--repeat", type=int, default=3, help="best of this many")
    args = parser.parse_args()
    one = max(single(args.steps, args.stop_time) for _ in range(args.repeat))
    two = max(vectorised(args.steps, args.stop_time, 2) for _ in range(args.repeat))
    load = os.getloadavg()[0]
    print(
        f"Pendulum3D-ImageGuided-v0, episodes of {args.stop_time:g} s, "
        f"{os.cpu_count()} cpus, load {load:.2f}"
    )
    print(f"  single environment          {one:8.0f} env steps/s ({one * 0.008:5.2f} x real time)")
    print(f"  AsyncVectorEnv, 2 processes {two:8.0f} env steps/s (x {two / one:.2f} the single)")


if __name__ == "__main__":
    main()
