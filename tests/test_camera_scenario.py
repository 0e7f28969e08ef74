"""Closed loop through the FMUs with the camera: scenarios/tilted.yaml."""

from __future__ import annotations

import math

import numpy as np

from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario
from tests.conftest import SCENARIOS

DEG = math.pi / 180.0


def test_tilted_table_and_camera_balance_upright_wrt_gravity(fmu_dir):
    scenario = load_scenario(SCENARIOS / "tilted.yaml")
    plant = scenario.components["plant"].start_values
    camera = scenario.components["camera"].start_values
    for name in ("alpha", "beta", "theta", "gamma"):  # the camera is set up for this plant
        assert camera[name] == plant[name] and 0.5 * DEG <= abs(plant[name]) <= 1.5 * DEG
    assert camera.get("mode", "image") == "image"
    result = run_scenario(scenario, fmu_dir=fmu_dir, write=False)
    columns = result.columns
    assert not result.metrics["fell"]
    last = columns["time"] >= columns["time"][-1] - 5.0
    # (3.19): psi' = psi - theta, vartheta' = vartheta - gamma are the angles from gravity.
    psi_prime = columns["plant.psi"][last] - plant["theta"]
    vartheta_prime = columns["plant.vartheta"][last] - plant["gamma"]
    assert np.max(np.abs(psi_prime)) < 0.05 * DEG
    assert np.max(np.abs(vartheta_prime)) < 0.05 * DEG
    assert np.max(np.hypot(columns["plant.x"], columns["plant.y"])[last]) < 0.005
    assert columns["camera.frames_lost"][-1] == 0.0
    # The camera measures the angles from gravity, not the plant's psi, vartheta.
    assert abs(np.mean(columns["camera.psi"][last])) < 0.02 * DEG


def test_without_the_translation_5_6_the_cart_settles_off_centre(fmu_dir):
    """[Bro06]'s calibration on the inclined table: zero is perpendicular to the table."""
    scenario = load_scenario(SCENARIOS / "tilted.yaml")
    document = dict(scenario.document)
    document["camera"] = {**document["camera"], "translate": 0}
    document["stop_time"] = 10.0
    columns = run_scenario(document, fmu_dir=fmu_dir, write=False).columns
    last = columns["time"] >= 5.0
    assert np.min(np.hypot(columns["plant.x"], columns["plant.y"])[last]) > 0.02
