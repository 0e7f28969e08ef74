"""The tracking table of docs/thesis-reproduction.md: every tracker, with and without
``predict``, on both circle scenarios.

RMS of the cart's distance from the reference over the hold at (R, 0) (20-30 s) and after
60 s, camera in the loop.  Run from the source root (not imported by the package)::

    python docs/scripts/tracking_table.py [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from pendulum3d.controllers.registry import CONTROLLERS

OUTPUT = Path(__file__).with_suffix(".json")
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
WINDOWS = {"hold_20_30": (20.0, 30.0), "after_60": (60.0, 120.0)}


def _case(arguments: tuple[str, str, bool]) -> dict:
    from pendulum3d.cosim.run import run_scenario
    from pendulum3d.cosim.scenario import load_scenario, read_document

    scenario, controller, predict = arguments
    document = read_document(SCENARIOS / f"{scenario}.yaml")
    document["controller"] = {"name": controller, **({"predict": True} if predict else {})}
    result = run_scenario(load_scenario(document), write=False)
    c = result.columns
    error = np.hypot(c["plant.x"] - c["reference.r_x"], c["plant.y"] - c["reference.r_y"])
    row = {"scenario": scenario, "controller": controller, "predict": predict}
    for name, (start, stop) in WINDOWS.items():
        inside = (c["time"] >= start) & (c["time"] <= stop)
        row[f"rms_{name}_mm"] = 1e3 * float(np.sqrt(np.mean(error[inside] ** 2)))
    row["fell"] = result.metrics["fell"]
    row["max_abs_V"] = max(result.metrics["max_abs_V_x"], result.metrics["max_abs_V_y"])
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    trackers = [c for c, info in CONTROLLERS.items() if info.problem == "tracking"]
    cases = [
        (scenario, controller, predict)
        for scenario in ("circle_ramp", "circle_ramp_varying")
        for controller in trackers
        for predict in ((False, True) if controller != "mpc" else (False,))
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(_case, cases))
    OUTPUT.write_text(json.dumps(rows, indent=1) + "\n")
    for row in rows:
        print(row)


if __name__ == "__main__":
    main()
