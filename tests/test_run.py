"""`cosim run` end to end: the result files of docs/architecture.md."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.run import run_scenario

from .conftest import SCENARIOS

REQUIRED_COLUMNS = (
    "reference.r_x reference.r_y plant.x plant.y plant.psi plant.vartheta camera.psi "
    "camera.vartheta controller.V_x controller.V_y"
).split()
REQUIRED_METRICS = (
    "fell max_abs_psi_deg max_abs_vartheta_deg max_abs_V_x max_abs_V_y rms_tracking_error_m "
    "wall_time_s realtime_factor"
).split()


@pytest.fixture(scope="module")
def regulation_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "regulation"
    code = main(["run", str(SCENARIOS / "regulation.yaml"), "--out", str(out), "--stop-time", "3"])
    assert code == 0
    return out


def test_results_csv_has_the_contract_columns_at_10_ms(regulation_run):
    with open(regulation_run / "results.csv", newline="") as file:
        rows = list(csv.reader(file))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "time"
    assert set(REQUIRED_COLUMNS) <= set(header)
    assert len(set(header)) == len(header)
    time = data[:, 0]
    assert time[0] == 0.0 and time[-1] == pytest.approx(3.0)
    assert np.max(np.diff(time)) <= 0.01 + 1e-12
    psi = data[:, header.index("plant.psi")]
    assert psi[0] == pytest.approx(np.radians(1.72))


def test_metrics_json_and_resolved_scenario(regulation_run):
    metrics = json.loads((regulation_run / "metrics.json").read_text())
    assert set(REQUIRED_METRICS) <= set(metrics)
    assert metrics["fell"] is False and metrics["completed"] is True
    assert metrics["realtime_factor"] > 0 and metrics["wall_time_s"] > 0
    resolved = yaml.safe_load((regulation_run / "scenario.yaml").read_text())
    assert resolved["stop_time"] == 3.0 and resolved["controller"]["name"] == "state_feedback"


def test_mat_file_loads_as_structs(regulation_run):
    """results.mat is a MAT-file v7.3: mat73 (an independent reader) sees the structs."""
    mat73 = pytest.importorskip("mat73", reason="mat73 reads MAT-file v7.3 (test extra)")
    content = mat73.loadmat(str(regulation_run / "results.mat"))
    assert np.shape(content["time"]) == np.shape(content["plant"]["psi"]) == (301,)
    np.testing.assert_allclose(content["plant"]["psi"][0], np.radians(1.72))
    assert "V_x" in content["controller"]
    with open(regulation_run / "results.mat", "rb") as file:
        assert file.read(19) == b"MATLAB 7.3 MAT-file"


def test_plots_are_written_unless_no_plot(regulation_run, tmp_path):
    for name in ("angles.png", "cart.png", "voltages.png", "xy.png"):
        assert (regulation_run / name).stat().st_size > 10_000
    out = tmp_path / "quiet"
    assert (
        main(
            [
                "run",
                str(SCENARIOS / "regulation.yaml"),
                "--out",
                str(out),
                "--stop-time",
                "0.1",
                "--no-plot",
            ]
        )
        == 0
    )
    assert not list(out.glob("*.png"))


def test_same_seed_same_numbers_other_seed_other_noise():
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["stop_time"] = 1.0
    first = run_scenario(document, write=False).columns
    second = run_scenario(document, write=False).columns
    np.testing.assert_array_equal(first["camera.psi"], second["camera.psi"])
    np.testing.assert_array_equal(first["plant.x"], second["plant.x"])
    document["seed"] = 2
    other = run_scenario(document, write=False).columns
    assert not np.array_equal(first["camera.psi"], other["camera.psi"])


@pytest.mark.parametrize("transfer_delay, first_visible", [(0.0, 0.008), (0.001, 0.009)])
def test_camera_latency_through_the_master(transfer_delay, first_visible):
    """Thesis 6.2's 1 ms host-to-target delay adds exactly 1 ms to the 8 ms latency."""
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=0.05, output_interval=0.001)
    document["camera"].update(mode="geometric", transfer_delay=transfer_delay)
    columns = run_scenario(document, write=False).columns
    time, measured = columns["time"], columns["camera.psi"]
    first = time[np.flatnonzero(measured != 0.0)[0]]
    assert first == pytest.approx(first_visible)
    assert measured[time < first_visible - 1e-9].max() == 0.0
    # the frame of t = 0 sees the initial 1.72 deg
    assert np.degrees(measured[np.flatnonzero(measured)[0]]) == pytest.approx(1.72, abs=0.02)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_controller_sees_each_frame_the_camera_latency_after_its_capture(algorithm):
    """Each frame reaches the controller at its capture plus the latency, never earlier.

    Neither a delay of 0 becomes one period nor 6.2's 1 ms transfer delay nothing: the first
    voltage comes one estimator step after the frame of t = 0 is seen, so its time minus
    the latency is the same for every latency (delay + transfer_delay), whether the camera
    steps every period (a whole number of frames), every master step as a sampled instance
    (9 and 20 ms) or, without latency, as a fast one (the frame of t passes on within the
    step under Gauss-Seidel, one step later under Jacobi).
    """
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=0.04, output_interval=0.001, algorithm=algorithm)
    first_action = {}
    for delay, transfer_delay in ((0.0, 0.0), (0.008, 0.0), (0.008, 0.001), (0.016, 0.0),
                                  (0.020, 0.0)):  # fmt: skip
        document["camera"].update(delay=delay, transfer_delay=transfer_delay)
        columns = run_scenario(document, write=False).columns
        voltage = columns["controller.V_x"]
        first_action[delay + transfer_delay] = columns["time"][np.flatnonzero(voltage)[0]]
    for latency, time in first_action.items():
        # seen at the latency, acted on over the step after it
        late = 0.001 if algorithm == "jacobi" and latency == 0.0 else 0.0
        assert time == pytest.approx(latency + 0.002 + late, abs=1e-9), latency


def test_tilted_scenario_reports_angles_from_gravity():
    """(3.19): psi' = psi - theta with theta = 1.0 deg, gamma = -0.9 deg of tilted.yaml."""
    result = run_scenario(SCENARIOS / "tilted.yaml", stop_time=2.0, write=False)
    psi, vartheta = (np.degrees(result.columns[f"plant.{a}"]) for a in ("psi", "vartheta"))
    assert psi[0] == pytest.approx(2.72) and vartheta[0] == pytest.approx(0.82)
    # from gravity the pendulum starts at 1.72 deg on both axes (4.2.1.5)
    assert result.metrics["max_abs_psi_deg"] == pytest.approx(np.abs(psi - 1.0).max())
    assert result.metrics["max_abs_vartheta_deg"] == pytest.approx(np.abs(vartheta + 0.9).max())
    assert result.metrics["max_abs_psi_deg"] != pytest.approx(np.abs(psi).max())
    plant = result.scenario.components["plant"].start_values
    assert result.scenario.components["camera"].start_values["alpha"] == plant["alpha"]
