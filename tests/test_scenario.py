"""Scenario loading: the shipped scenarios load, bad input is rejected with one clear line."""

from __future__ import annotations

import math

import pytest
import yaml

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.scenario import ScenarioError, load_scenario

from .conftest import SCENARIOS

SHIPPED = sorted(SCENARIOS.glob("*.yaml"))


def _document(name="regulation.yaml") -> dict:
    return yaml.safe_load((SCENARIOS / name).read_text())


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.step == 0.001
    assert scenario.output_interval <= 0.01
    assert scenario.components["camera"].start_values["period"] == pytest.approx(0.008)


def test_regulation_initial_angles_in_radians():
    scenario = load_scenario(SCENARIOS / "regulation.yaml")
    plant = scenario.components["plant"].start_values
    assert plant["psi_0"] == pytest.approx(math.radians(1.72))
    assert plant["vartheta_0"] == pytest.approx(math.radians(1.72))
    assert scenario.problem == "regulation"
    assert scenario.window_start is None


def test_overrides_replace_controller_and_stop_time():
    scenario = load_scenario(
        SCENARIOS / "circle_ramp.yaml", controller="state_feedback_tracking", stop_time=12.0
    )
    assert scenario.controller_id == "state_feedback_tracking"
    assert scenario.components["controller"].model_identifier == "StateFeedbackTracking"
    assert scenario.stop_time == 12.0
    assert scenario.document["controller"]["name"] == "state_feedback_tracking"


def _mutated(change) -> dict:
    document = _document()
    change(document)
    return document


BAD = [
    (
        "unknown top-level key",
        lambda d: d.update(stop_tme=3.0),
        "stop_tme",
        "did you mean 'stop_time'",
    ),
    ("wrong type", lambda d: d.update(stop_time="20 s"), "stop_time", "a number"),
    ("negative time", lambda d: d.update(stop_time=-1.0), "stop_time", "> 0"),
    ("infinite", lambda d: d.update(stop_time=math.inf), "stop_time", "finite"),
    ("step longer than run", lambda d: d.update(stop_time=0.0005), "step", "<= stop_time"),
    (
        "interval not a multiple",
        lambda d: d.update(output_interval=0.0025),
        "output_interval",
        "whole multiple",
    ),
    ("interval too long", lambda d: d.update(output_interval=0.05), "output_interval", "<= 0.01"),
    (
        "camera period not a multiple",
        lambda d: d["camera"].update(period=0.0085),
        "camera.period",
        "whole multiple",
    ),
    (
        "unknown camera key",
        lambda d: d["camera"].update(perod=0.008),
        "camera.perod",
        "did you mean 'period'",
    ),
    (
        "unknown controller",
        lambda d: d["controller"].update(name="lqg"),
        "controller.name",
        "state_feedback",
    ),
    (
        "unknown reference kind",
        lambda d: d["reference"].update(kind="square"),
        "reference.kind",
        "ramp_circle",
    ),
    ("plant parameter out of range", lambda d: d["plant"].update(l=-0.5), "plant.l", "["),
    (
        "degrees out of range",
        lambda d: d["plant"]["initial"].update(psi_deg=400.0),
        "plant.initial.psi_deg",
        "deg",
    ),
    (
        "unknown initial state",
        lambda d: d["plant"]["initial"].update(phi_deg=1.0),
        "plant.initial.phi_deg",
        "allowed",
    ),
    ("section not a mapping", lambda d: d.update(camera=[1, 2]), "camera", "mapping"),
    ("bool is no number", lambda d: d.update(step=True), "step", "a number"),
    (
        "unknown design option",
        lambda d: d["controller"].update(design={"Q_diagonal": [1]}),
        "controller.design.Q_diagonal",
        "allowed",
    ),
]


@pytest.mark.parametrize("label, change, key, allowed", BAD, ids=[b[0] for b in BAD])
def test_bad_values_name_key_and_what_is_allowed(label, change, key, allowed):
    with pytest.raises(ScenarioError) as raised:
        load_scenario(_mutated(change))
    message = str(raised.value)
    assert message.startswith("<scenario>: "), message
    assert f": {key}:" in message, message
    assert allowed in message, message
    assert "\n" not in message


def test_foreign_fmu_path_errors(tmp_path):
    not_zip = tmp_path / "broken.fmu"
    not_zip.write_text("not a zip")
    for path, allowed in ((tmp_path / "missing.fmu", "no such file"), (not_zip, "not a zip")):
        document = _mutated(lambda d, p=path: d["plant"].update(fmu=str(p)))
        with pytest.raises(ScenarioError, match=allowed):
            load_scenario(document)


@pytest.mark.parametrize(
    "content, allowed",
    [
        ("stop_time: [1, 2\n", "not valid YAML at line 2"),
        ("- 1\n- 2\n", "one YAML mapping of keys, not a list"),
        ("", "not an empty file"),
    ],
)
def test_cli_bad_file_exits_2_with_one_line(tmp_path, capsys, content, allowed):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    assert main(["run", str(path), "--no-plot", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1, error
    assert str(path) in error and allowed in error
    assert not (tmp_path / "out").exists()


def test_cli_bad_override_exits_2(capsys):
    code = main(["run", str(SCENARIOS / "regulation.yaml"), "--controller", "nope"])
    assert code == 2
    error = capsys.readouterr().err
    assert "--controller" in error and "'nope'" in error and "state_feedback" in error


def test_cli_bad_argument_exits_2(capsys):
    with pytest.raises(SystemExit) as raised:
        main(["run", str(SCENARIOS / "regulation.yaml"), "--algorithm", "newton"])
    assert raised.value.code == 2
    assert "newton" in capsys.readouterr().err


def test_design_options_are_designed_at_load_time():
    document = _document()
    document["controller"]["design"] = {"R_diag": [0.0038, 0.0038]}
    gains = load_scenario(document).components["controller"].start_values
    assert gains["K[1,3]"] == pytest.approx(-math.sqrt(1000 / 0.0038), rel=1e-9)  # (4.47)
    document["controller"]["K[1,3]"] = -400.0  # an explicit parameter wins over the design
    assert load_scenario(document).components["controller"].start_values["K[1,3]"] == -400.0


@pytest.mark.parametrize(
    "design, allowed",
    [
        ({"Q_diag": [1.0, 2.0]}, "options the state_feedback design accepts"),
        ({"plant": 0.5}, "unknown key"),
        ({"R_diag": [-1.0, 1.0]}, "options the state_feedback design accepts"),
    ],
)
def test_design_options_the_design_rejects_are_bad_input(design, allowed):
    document = _document()
    document["controller"]["design"] = design
    with pytest.raises(ScenarioError, match=allowed) as raised:
        load_scenario(document)
    assert "controller.design" in str(raised.value) and "\n" not in str(raised.value)
