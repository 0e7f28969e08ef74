"""`cosim export --ssp`: the SSP 1.0 archive, and its run in OSP libcosim against our master."""

from __future__ import annotations

import math
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import read_document
from pendulum3d.cosim.ssp import SSD_FILE, export_ssp, run_ssp_in_subprocess
from pendulum3d.cosim.system import CONNECTIONS, ORDER

from .conftest import SCENARIOS
from .test_riccati import STATE_FEEDBACK_Q, STATE_FEEDBACK_R, printed_4_42, riccati_gain

pytest.importorskip("libcosimpy")

SSD_NAMESPACE = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
STOP_TIME = 20.0  # the agreement window of docs/interop.md


@pytest.fixture(scope="module")
def regulation_ssp(tmp_path_factory, fmu_dir):
    path = tmp_path_factory.mktemp("ssp") / "regulation.ssp"
    export_ssp(SCENARIOS / "regulation.yaml", path, fmu_dir=fmu_dir)
    return path


def _parameters(root: ElementTree.Element, component: str) -> dict[str, str]:
    element = root.find(f".//ssd:Component[@name='{component}']", SSD_NAMESPACE)
    values = {}
    for parameter in element.iterfind(".//ssv:Parameter", SSD_NAMESPACE):
        typed = parameter[0]
        values[parameter.get("name")] = typed.get("value")
    return values


def test_ssd_is_valid_ssp_1_0_and_holds_the_scenarios_system(regulation_ssp):
    system = read_ssd(str(regulation_ssp), validate=True)  # the SSP 1.0 XSD shipped by fmpy
    assert [element.name for element in system.system.elements] == list(ORDER)
    assert {
        (c.startElement, c.startConnector, c.endElement, c.endConnector)
        for c in system.system.connections
    } == {tuple(c.split()) for c in CONNECTIONS}
    with zipfile.ZipFile(regulation_ssp) as archive:
        names = set(archive.namelist())
        root = ElementTree.fromstring(archive.read(SSD_FILE))
    assert {
        "resources/Pendulum3D.fmu",
        "resources/Camera.fmu",
        "resources/Reference.fmu",
        "resources/StateFeedback.fmu",
    } <= names
    plant = _parameters(root, "plant")
    assert math.isclose(float(plant["psi_0"]), math.radians(1.72), rel_tol=1e-15)
    assert math.isclose(float(plant["vartheta_0"]), math.radians(1.72), rel_tol=1e-15)
    camera = _parameters(root, "camera")
    assert float(camera["period"]) == 0.008 and float(camera["seed"]) == 1.0
    step = root.find(".//osp:FixedStepAlgorithm", SSD_NAMESPACE)
    assert float(step.get("baseStepSize")) == 0.001
    hint = root.find(".//ssd:Component[@name='camera']//osp:StepSizeHint", SSD_NAMESPACE)
    assert float(hint.get("value")) == 0.008
    experiment = root.find("ssd:DefaultExperiment", SSD_NAMESPACE)
    assert float(experiment.get("stopTime")) == 20.0


def test_designed_gains_of_the_scenario_are_bound(tmp_path, fmu_dir):
    scenario = {
        "name": "redesigned",
        "stop_time": 1.0,
        "plant": {"initial": {"psi_deg": 1.0}},
        "reference": {"kind": "regulation"},
        "controller": {"name": "state_feedback", "design": {"R_diag": [0.01, 0.01]}},
    }
    path = export_ssp(scenario, tmp_path / "redesigned.ssp", fmu_dir=fmu_dir)
    with zipfile.ZipFile(path) as archive:
        root = ElementTree.fromstring(archive.read(SSD_FILE))
    gains = _parameters(root, "controller")
    # the gains of the scenario's weights, solved independently (scipy's Riccati solver)
    A, B, _ = printed_4_42()
    expected = riccati_gain(A, B, STATE_FEEDBACK_Q, (0.01, 0.01))
    bound = np.array([[float(gains[f"K[{i},{j}]"]) for j in range(1, 9)] for i in (1, 2)])
    np.testing.assert_allclose(bound, expected, rtol=1e-6, atol=1e-9)
    default = riccati_gain(A, B, STATE_FEEDBACK_Q, STATE_FEEDBACK_R)
    assert np.abs(bound - default).max() > 100.0  # not the default design's gains


def test_libcosim_runs_the_ssp_and_agrees_with_the_jacobi_master(tmp_path, fmu_dir):
    # the shipped scenario as it is (image camera): libcosim's integer-nanosecond clock
    # passes times off by ~1e-15 s, which the glue puts back on the nanosecond grid
    scenario = read_document(SCENARIOS / "regulation.yaml")
    ssp = export_ssp(scenario, tmp_path / "regulation.ssp", fmu_dir=fmu_dir)
    ours = run_scenario(scenario, stop_time=STOP_TIME, algorithm="jacobi", write=False)
    assert ours.stop is None
    theirs, _ = run_ssp_in_subprocess(ssp, STOP_TIME, 0.01)
    time = np.asarray(theirs["time"])
    np.testing.assert_allclose(time, ours.columns["time"][1:], atol=1e-12)  # no t = 0 there
    ours = {name: values[1:] for name, values in ours.columns.items()}
    # the parameter bindings were applied: after 10 ms psi is still near 1.72 deg, not 0
    assert theirs["plant.psi"][0] == pytest.approx(math.radians(1.72), rel=0.05)
    moved = max(np.max(np.abs(ours["plant.x"])), np.max(np.abs(ours["plant.y"])))
    assert moved > 1e-3  # a trajectory worth comparing (the cart moves by millimetres)
    for column in ("plant.x", "plant.y"):
        difference = np.max(np.abs(np.asarray(theirs[column]) - ours[column]))
        assert difference < 1e-4, f"{column}: libcosim and our master differ by {difference} m"
    # the same algorithm on the same doubles: the trajectories are identical, not just close
    np.testing.assert_allclose(theirs["plant.x"], ours["plant.x"], atol=1e-12)
    np.testing.assert_allclose(theirs["plant.y"], ours["plant.y"], atol=1e-12)


def test_export_cli_writes_the_archive_and_rejects_bad_input(tmp_path, capsys):
    target = tmp_path / "out.ssp"
    assert main(["export", str(SCENARIOS / "regulation.yaml"), "--ssp", str(target)]) == 0
    assert zipfile.is_zipfile(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.ssp"]  # no temporary left

    assert main(["export", str(tmp_path / "missing.yaml"), "--ssp", str(tmp_path / "a.ssp")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    assert (
        main(["export", str(SCENARIOS / "regulation.yaml"), "--ssp", str(tmp_path / "a.zip")]) == 2
    )
    assert ".ssp" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nstop_time: 1.0\ncontroller: {name: pid}\nplant: {lenght: 0.5}\n")
    assert main(["export", str(bad), "--ssp", str(tmp_path / "b.ssp")]) == 2
    assert "plant.lenght" in capsys.readouterr().err
    assert not (tmp_path / "a.ssp").exists() and not (tmp_path / "b.ssp").exists()
