"""Time per camera sample (pure model) in image and geometric mode.

Run: ``python benchmarks/bench_camera.py [--samples N]``. Target: 120 s of
simulated time at 8 ms frames is 15000 image-mode samples; aim <= 40 us per sample.
The trajectory is regulation-like (angles of a few degrees, cart within 2 cm), so the ROI
tracker stays on the ball as in a balanced run. Best of three repetitions.
"""

from __future__ import annotations

import argparse
import math
import time

from pendulum3d.camera.config import CameraParameters, build_camera

L = 0.5


def trajectory(samples: int, period: float) -> list[tuple[float, ...]]:
    """Inputs ``(ball_X, ball_Y, ball_Z, x, y)`` at each sample instant."""
    rows = []
    for k in range(samples):
        t = k * period
        psi = math.radians(1.7 * math.exp(-0.2 * t) * math.cos(9.0 * t) + 0.3 * math.sin(t))
        vartheta = math.radians(-1.7 * math.exp(-0.2 * t) * math.cos(7.0 * t))
        x, y = 0.02 * math.sin(0.5 * t), -0.015 * math.sin(0.3 * t)
        rows.append(
            (
                x + L * math.cos(vartheta) * math.sin(psi),
                y + L * math.sin(vartheta),
                L * math.cos(vartheta) * math.cos(psi),
                x,
                y,
            )
        )
    return rows


def time_per_sample(mode: str, samples: int) -> float:
    """Best-of-three seconds per sample of ``CameraModel.step`` over one period."""
    period = CameraParameters().period
    inputs = trajectory(samples, period)
    best = math.inf
    for _ in range(3):
        model, _ = build_camera(CameraParameters(mode=mode))
        step = model.step
        start = time.perf_counter()
        for k, row in enumerate(inputs):
            step(k * period, period, *row)
        best = min(best, (time.perf_counter() - start) / samples)
    assert model.frames_lost == 0
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=15000)
    args = parser.parse_args()
    for mode in ("image", "geometric"):
        print(f"{mode:9s}: {1e6 * time_per_sample(mode, args.samples):6.1f} us per sample")


if __name__ == "__main__":
    main()
