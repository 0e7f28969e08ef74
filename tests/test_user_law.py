"""A user's own control law (``controller.law``) and a foreign controller FMU without a name."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.fmu_archive import parameter_table, read_description
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import ScenarioError, load_scenario
from pendulum3d.cosim.scenario.overrides import apply_overrides
from pendulum3d.cosim.ssp import export_ssp
from pendulum3d.cosim.study.spec import load_study

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

#: A law whose voltages show its parameter: V_x = gain, V_y = -gain + the number of resets.
CONSTANT = """\
class Constant:
    parameters = {"gain": (2.0, "V", "the voltage"), "on": (True, "", "switched on")}

    def reset(self):
        self.resets = getattr(self, "resets", 0) + 1

    def step(self, psi, vartheta, x, y, r_x, r_y, h):
        return self.gain * self.on, -self.gain + self.resets
"""

#: A law that divides by zero at its sixth step (line 9 of the file).
FAILING = """\
class Failing:
    def reset(self):
        self.n = 0

    def step(self, psi, vartheta, x, y, r_x, r_y, h):
        self.n += 1
        if self.n < 6:
            return 0.0, 0.0
        return 1.0 / 0.0, 0.0
"""


def scenario_with(folder: Path, controller: dict, stop_time: float = 0.02) -> Path:
    """regulation.yaml (geometric camera: fast) with ``controller``, written into ``folder``."""
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=stop_time, controller=controller)
    document["camera"]["mode"] = "geometric"
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.fixture(scope="module")
def law_fmus(tmp_path_factory) -> Path:
    """The FMU folder of this module's runs (not the package's, which `cosim check` checks)."""
    return tmp_path_factory.mktemp("law-fmus")


@pytest.fixture
def in_law_fmus(law_fmus, monkeypatch) -> Path:
    """The command line builds into :func:`law_fmus`."""
    monkeypatch.setenv("COSIM_FMU_DIR", str(law_fmus))
    return law_fmus


@pytest.fixture
def constant(tmp_path) -> Path:
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "constant.py").write_text(CONSTANT)
    return scenario_with(tmp_path, {"law": "laws/constant.py:Constant"})


def test_a_law_becomes_a_controller_fmu_with_its_parameters(constant, tmp_path, law_fmus):
    fmus = law_fmus
    scenario = load_scenario(constant, fmu_dir=fmus)
    controller = scenario.components["controller"]
    assert controller.fmu.parent == fmus and controller.fmu.name.startswith("Constant-")
    assert scenario.controller_id == "Constant"
    table = parameter_table(read_description(controller.fmu))
    assert (table["gain"].kind, table["gain"].unit, table["gain"].default) == ("Real", "V", 2.0)
    assert (table["on"].kind, table["on"].default) == ("Boolean", True)
    assert "predict" not in table  # the package's delay compensation is not the user's law
    with zipfile.ZipFile(controller.fmu) as archive:
        assert archive.read("resources/user_law/constant.py").decode() == CONSTANT


def test_the_fmu_goes_to_cosim_fmu_dir_never_into_the_package(constant, tmp_path, monkeypatch):
    from pendulum3d.fmus.catalogue import FMUS_ROOT

    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path / "elsewhere"))
    path = load_scenario(constant).components["controller"].fmu
    assert path.parent == tmp_path / "elsewhere"
    assert not list(FMUS_ROOT.rglob("Constant-*.fmu"))


def test_the_scenario_sets_the_law_parameters_and_reset_runs_once(constant, tmp_path, law_fmus):
    document = yaml.safe_load(constant.read_text())
    document["controller"]["parameters"] = {"gain": 3.5}
    constant.write_text(yaml.safe_dump(document))
    run = run_scenario(constant, write=False, fmu_dir=law_fmus)
    assert run.metrics["completed"] and run.metrics["controller"] == "Constant"
    V_x, V_y = run.columns["controller.V_x"], run.columns["controller.V_y"]
    assert V_x[0] == 0.0 and np.all(V_x[1:] == 3.5)  # outputs of the first step from t = 0
    assert np.all(V_y[1:] == -3.5 + 1.0)


def test_the_fmu_is_rebuilt_when_the_file_changes_and_only_then(constant, tmp_path, law_fmus):
    fmus = law_fmus
    path = load_scenario(constant, fmu_dir=fmus).components["controller"].fmu
    built = path.stat().st_mtime_ns
    assert load_scenario(constant, fmu_dir=fmus).components["controller"].fmu == path
    assert path.stat().st_mtime_ns == built
    law = tmp_path / "laws" / "constant.py"
    law.write_text(CONSTANT.replace('(2.0, "V"', '(4.25, "V"'))
    run = run_scenario(constant, write=False, fmu_dir=fmus)
    assert path.stat().st_mtime_ns != built
    assert np.all(run.columns["controller.V_x"][1:] == 4.25)


@pytest.mark.parametrize(
    ("text", "expected", "steps"),
    [
        (
            FAILING,
            "ZeroDivisionError: float division by zero (user_law/failing.py, line 9, in step)",
            5,
        ),
        (
            "import math\n\n\nclass Failing:\n    def reset(self):\n"
            "        self.k = math.sqrt(-1.0)\n\n    def step(self, *signals):\n"
            "        return 0.0, 0.0\n",
            "ValueError: math domain error (user_law/failing.py, line 6, in reset)",
            0,  # raised while the law was made, reported by the first step
        ),
        (
            FAILING.replace("return 0.0, 0.0", "return 0.0"),
            "TypeError: Failing.step returned 0.0, not the voltages (V_x, V_y)",
            0,
        ),
    ],
)
def test_an_exception_in_the_law_is_an_fmu_error_naming_the_file_and_line(
    tmp_path, capsys, in_law_fmus, text, expected, steps
):
    (tmp_path / "failing.py").write_text(text)
    path = scenario_with(tmp_path, {"law": "failing.py:Failing"})
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stop_reason"] == "fmu_error" and metrics["steps"] == steps
    assert expected in metrics["stop_message"]
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("law", "files", "expected"),
    [
        ("nowhere.py:Law", {}, "there is no file"),
        ("law.py", {}, "path/to/file.py:ClassName"),
        ("law.py:Missing", {"law.py": "class Law:\n    pass\n"}, "(it defines: Law)"),
        ("law.py:Law", {"law.py": "class Law:\n    def reset(self): pass\n"}, "has no step"),
        (
            "law.py:Law",
            {"law.py": "class Law:\n    def reset(self): pass\n    def step(self, psi): pass\n"},
            "has another signature of step",
        ),
        ("law.py:Law", {"law.py": "import nothing_of_that_name\n"}, "ModuleNotFoundError"),
        ("law.py:Law", {"law.py": "x = 1\n\nraise ValueError('no')\n"}, "ValueError: no, line 3"),
        (
            "law.py:Law",
            {"law.py": CONSTANT.replace("Constant", "Law").replace('"V"', '"volt"')},
            "a number's unit, one of",
        ),
        (
            "law.py:Law",
            {"law.py": CONSTANT.replace("Constant", "Law").replace('"gain"', '"V_x"')},
            "a name the FMU does not use",
        ),
    ],
)
def test_a_law_that_is_not_there_is_one_line_of_bad_input(
    tmp_path, capsys, in_law_fmus, law, files, expected
):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    path = scenario_with(tmp_path, {"law": law})
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"{path}: controller.law: {law!r} is not allowed" in err and expected in err
    assert not (tmp_path / "out").exists()


def test_a_law_takes_no_other_controller_key_and_parameters_need_a_law(
    constant, tmp_path, law_fmus
):
    document = yaml.safe_load(constant.read_text())
    document["controller"]["design"] = {"Q_diag": [1.0]}
    with pytest.raises(ScenarioError, match="controller.design: .* no such key with controller.la"):
        load_scenario(document, fmu_dir=law_fmus)
    document["controller"] = {"name": "pid", "parameters": {"gain": 1.0}}
    with pytest.raises(ScenarioError, match="controller.parameters: .* parameters of a contr"):
        load_scenario(document, fmu_dir=law_fmus)
    document["controller"] = {"law": f"{tmp_path}/laws/constant.py:Constant",
                              "parameters": {"gian": 1.0}}  # fmt: skip
    with pytest.raises(ScenarioError, match="controller.parameters.gian: .* did you mean 'gain'"):
        load_scenario(document, fmu_dir=law_fmus)


def test_the_command_line_and_studies_run_a_law_or_a_built_in_instead(constant, tmp_path, law_fmus):
    document = yaml.safe_load(constant.read_text())
    assert apply_overrides(document, str(constant), "pid")["controller"] == {"name": "pid"}
    law = str(tmp_path / "laws" / "constant.py") + ":Constant"
    on_law = {**document, "controller": {"name": "pid"}}
    assert apply_overrides(on_law, str(constant), law)["controller"] == {"law": law}
    study = load_study(
        {"scenario": str(constant), "controllers": [law, "state_feedback"]},
        fmu_dir=law_fmus,
    )
    assert study.controllers == ["Constant", "state_feedback"]
    assert [case.scenario.controller_id for case in study.cases] == study.controllers
    default = load_study({"scenario": str(constant)}, fmu_dir=law_fmus)
    assert default.controllers == ["Constant"]


def test_export_ssp_carries_the_law_fmu(constant, tmp_path, law_fmus):
    ssp = export_ssp(constant, tmp_path / "law.ssp", fmu_dir=law_fmus)
    with zipfile.ZipFile(ssp) as archive:
        names = archive.namelist()
    assert any(name.startswith("resources/Constant-") for name in names), names


def test_a_foreign_controller_fmu_needs_no_name(tmp_path, fmu_dir):
    """Our StateFeedback.fmu brought as a file of its own runs as the built-in one does."""
    built = run_scenario(scenario_with(tmp_path, {"name": "state_feedback"}, 0.5), write=False)
    (tmp_path / "mine").mkdir()
    shutil.copy(fmu_dir / "StateFeedback.fmu", tmp_path / "mine" / "my.fmu")
    path = scenario_with(tmp_path / "mine", {"fmu": "my.fmu"}, 0.5)
    run = run_scenario(path, write=False)
    assert run.metrics["controller"] == "my" and run.metrics["completed"]
    for name in ("plant.psi", "plant.vartheta", "controller.V_x", "controller.V_y"):
        assert np.array_equal(run.columns[name], built.columns[name]), name
    assert np.max(np.abs(run.columns["controller.V_x"])) > 1.0  # it did control


@pytest.mark.slow
def test_the_shipped_example_law_balances_regulation(tmp_path, law_fmus):
    """docs/examples/balance.py on regulation.yaml (20 s, camera in the loop)."""
    run = run_scenario(EXAMPLES / "regulation_balance.yaml", write=False, fmu_dir=law_fmus)
    metrics = run.metrics
    assert metrics["completed"] and not metrics["fell"]
    assert metrics["max_abs_psi_deg"] == pytest.approx(1.72, abs=1e-3)  # the initial angle
    assert metrics["max_abs_V_x"] == pytest.approx(25.115, abs=1e-3)
    assert metrics["max_abs_V_y"] == pytest.approx(29.864, abs=1e-3)
    assert metrics["rms_psi_window_deg"] < 0.01 and metrics["rms_vartheta_window_deg"] < 0.01


def test_compare_runs_the_scenario_law_first_as_run_scenario_does(tmp_path, law_fmus):
    from pendulum3d.cosim.compare import compare, default_controllers

    shutil.copy(EXAMPLES / "balance.py", tmp_path / "balance.py")
    path = scenario_with(tmp_path, {"law": "balance.py:Balance"}, stop_time=1.0)
    laws = [f"{tmp_path}/balance.py:Balance", "pid"]
    scenario, runs = compare(path, laws, workers=2, fmu_dir=law_fmus)
    assert [run.controller for run in runs] == ["Balance", "pid"]
    law = f"{(tmp_path / 'balance.py').resolve()}:Balance"
    assert default_controllers(scenario) == [law, "pid", "state_feedback",
                                             "feedback_linearization", "mrac"]  # fmt: skip
    alone = run_scenario(path, write=False, fmu_dir=law_fmus)
    for name, values in alone.columns.items():
        np.testing.assert_array_equal(runs[0].columns[name], values)  # bit for bit
    assert runs[0].metrics["controller"] == "Balance" and not runs[0].metrics["fell"]
    assert runs[0].metrics["max_abs_V_x"] == alone.metrics["max_abs_V_x"] > 1.0
