"""The direct-call baseline runs the same model code as the FMUs: same trajectories."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from pendulum3d.cosim.direct import run_direct
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario
from pendulum3d.cosim.system import LOOP_COLUMNS

from .conftest import SCENARIOS


@pytest.mark.parametrize(
    "scenario, controller, stop_time, camera, camera_period",
    [
        ("circle_ramp.yaml", "robust_tracking", 12.0, {}, 0.008),
        ("regulation.yaml", "state_feedback", 3.0, {}, 0.008),
        # stepped every master step: without latency a fast instance (the frame of t passes
        # on within the step), with 8 + 1 ms sampled (each frame from its 9 ms on)
        ("regulation.yaml", "state_feedback", 3.0, {"delay": 0.0}, None),
        ("regulation.yaml", "pid", 3.0, {"transfer_delay": 0.001}, 0.001),
    ],
)
def test_direct_loop_reproduces_the_fmu_run(
    fmu_dir, scenario, controller, stop_time, camera, camera_period
):
    # 12 s of circle_ramp cover the start of the ramp at 10 s (Table 4.1).
    document = yaml.safe_load((SCENARIOS / scenario).read_text())
    document["camera"].update(camera)
    loaded = load_scenario(document, controller=controller, stop_time=stop_time)
    assert loaded.components["camera"].period == camera_period
    coupled = run_scenario(loaded, fmu_dir=fmu_dir, write=False)
    direct = run_direct(loaded)
    assert coupled.stop is None and not direct.metrics["fell"]
    assert direct.metrics["steps"] == coupled.metrics["steps"] == round(stop_time / loaded.step)
    for name in LOOP_COLUMNS:
        np.testing.assert_allclose(
            direct.columns[name], coupled.columns[name], rtol=1e-12, atol=1e-15, err_msg=name
        )
    # the loop really moved: the image camera measured, the controller acted, the cart ran
    assert np.ptp(direct.columns["camera.u"]) > 1.0  # px
    assert np.max(np.abs(direct.columns["controller.V_x"])) > 1.0  # V
    assert direct.metrics["max_abs_psi_deg"] == pytest.approx(coupled.metrics["max_abs_psi_deg"])
    if scenario == "circle_ramp.yaml":
        assert direct.columns["reference.r_x"][-1] == pytest.approx(0.02)  # 0.01 (t - 10) m


def test_direct_loop_stops_when_the_pendulum_falls():
    # 25 deg from upright, far outside the linear design's range, against a 10 deg limit
    scenario = load_scenario(
        {
            "name": "fall",
            "stop_time": 5.0,
            "plant": {"initial": {"psi_deg": 25.0}},
            "reference": {"kind": "regulation"},
            "controller": {"name": "state_feedback"},
            "fall_limit_deg": 10.0,
        }
    )
    result = run_direct(scenario)
    assert result.metrics["fell"]
    assert 0.0 <= result.metrics["fall_time_s"] < 5.0
    assert abs(result.columns["plant.psi"][-1]) > np.radians(10.0)
    assert result.metrics["steps"] < 5000


def test_direct_loop_rejects_jacobi():
    scenario = load_scenario(SCENARIOS / "regulation.yaml", algorithm="jacobi", stop_time=0.1)
    with pytest.raises(ValueError, match="Gauss-Seidel"):
        run_direct(scenario)
