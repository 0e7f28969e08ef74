"""Tracking errors of the tracking controllers with and without delay compensation.

Runs ``circle_ramp.yaml`` and ``circle_ramp_varying.yaml`` (120 s) for every tracking
controller with ``predict`` off and on, and splits robust_tracking's error on
``circle_ramp.yaml`` by the measurement it gets:

* ``image``: the camera as shipped (rendering, detection, calibration (5.3)/(5.4));
* ``geometric``: the ball centre projected without noise, then the same calibration;
* ``true``: the plant's true angles, sampled every 8 ms and visible 8 ms later (no
  calibration), in a loop of the pure models like ``cosim.direct`` without the camera.

Writes ``docs/scripts/tracking.json`` and the trajectories the figures need
(``/tmp/delay-compensation/*.npz``).  Run from the source root (not imported by the
package)::

    COSIM_FMU_DIR=/tmp/fmus python docs/scripts/tracking.py [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from pendulum3d.controllers.registry import CONTROLLERS  # noqa: E402

OUTPUT = Path(__file__).with_suffix(".json")
TRAJECTORIES = Path("/tmp/delay-compensation")
SCENARIOS = ("circle_ramp", "circle_ramp_varying")
WINDOW_START = 60.0  # [s], the second half of the 120 s runs
PERIOD = DELAY = 0.008  # the camera of 6.2 [s]


def document(scenario: str, controller: str, predict: bool, camera: str = "image") -> dict:
    """The scenario's content with the controller and its prediction switched."""
    content = yaml.safe_load((ROOT / "scenarios" / f"{scenario}.yaml").read_text())
    content["controller"] = {"name": controller}
    if predict:
        content["controller"].update(predict=True, camera_delay=DELAY, camera_period=PERIOD)
    if camera == "geometric":
        content["camera"] = {**content["camera"], "mode": "geometric", "noise_px": 0.0}
    return content


def true_angle_run(content: dict) -> dict[str, np.ndarray]:
    """The closed loop with the plant's true angles as measurement (8 ms sampling and
    8 ms delay as the camera's, no calibration): the loop of ``cosim.direct`` with the
    camera replaced by a sample-and-hold of the plant's angles."""
    from pendulum3d.controllers.reference import reference
    from pendulum3d.cosim.direct import initialised_shells
    from pendulum3d.cosim.scenario import load_scenario
    from pendulum3d.fmus.glue import on_nanosecond_grid

    scenario = load_scenario(content)
    shells = initialised_shells(scenario)
    plant, law = shells["plant"].model, shells["controller"].law
    parameters = shells["reference"].parameters
    h = scenario.step
    n_steps = round(scenario.stop_time / h)
    every, delay = round(PERIOD / h), round(DELAY / h)
    record = round(scenario.output_interval / h)
    samples: list[tuple[float, float]] = []
    measured = (0.0, 0.0)
    r_x, r_y = reference(0.0, parameters)
    rows = []
    for k in range(n_steps + 1):
        state = plant.state
        if k % every == 0:
            samples.append((state[0], state[4]))
        if k >= delay and (k - delay) % every == 0:
            measured = samples[(k - delay) // every]
        if k % record == 0:
            rows.append((k * h, state[0], state[2], state[4], state[6], r_x, r_y))
        if k == n_steps:
            break
        V_x, V_y = law.step(measured[0], measured[1], state[2], state[6], r_x, r_y, h)
        plant.step(V_x, V_y, h)
        r_x, r_y = reference(on_nanosecond_grid((k + 1) * h), parameters)
    names = ("time", "plant.psi", "plant.x", "plant.vartheta", "plant.y")
    names += ("reference.r_x", "reference.r_y")
    table = np.array(rows)
    return {name: table[:, j] for j, name in enumerate(names)}


def run(arguments: tuple[str, str, bool, str]) -> dict:
    """Tracking errors of one run (in a worker process)."""
    from pendulum3d.cosim.run import run_scenario

    scenario, controller, predict, camera = arguments
    content = document(scenario, controller, predict, camera)
    if camera == "true":
        columns = true_angle_run(content)
        fell = False
    else:
        result = run_scenario(content, write=False)
        columns, fell = result.columns, result.metrics["fell"]
    error = np.hypot(
        columns["plant.x"] - columns["reference.r_x"], columns["plant.y"] - columns["reference.r_y"]
    )
    window = columns["time"] >= WINDOW_START - 1e-9
    TRAJECTORIES.mkdir(parents=True, exist_ok=True)
    name = f"{scenario}-{controller}-{'predict' if predict else 'plain'}-{camera}"
    np.savez(TRAJECTORIES / f"{name}.npz", **{k.replace(".", "_"): v for k, v in columns.items()})
    return {
        "scenario": scenario,
        "controller": controller,
        "predict": predict,
        "camera": camera,
        "fell": bool(fell),
        "rms_tracking_error_window_m": float(np.sqrt(np.mean(error[window] ** 2))),
        "max_tracking_error_window_m": float(np.max(error[window])),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    arguments = parser.parse_args(argv)
    trackers = [cid for cid, info in CONTROLLERS.items() if info.problem == "tracking"]
    cases = [(s, c, p, "image") for s in SCENARIOS for c in trackers for p in (False, True)]
    cases += [
        ("circle_ramp", "robust_tracking", p, m)
        for m in ("geometric", "true")
        for p in (False, True)
    ]
    with ProcessPoolExecutor(arguments.jobs) as pool:
        results = list(pool.map(run, cases))
    OUTPUT.write_text(json.dumps(results, indent=1) + "\n")
    for entry in results:
        print(
            f"{entry['scenario']:20s} {entry['controller']:28s} {entry['camera']:9s} "
            f"predict={str(entry['predict']):5s} fell={str(entry['fell']):5s} RMS e (t >= 60 s) "
            f"{1e3 * entry['rms_tracking_error_window_m']:.3f} mm"
        )


if __name__ == "__main__":
    main()
