"""What each key of a study file does to its cases, and the one-line refusals of bad ones.

Only :func:`load_study` on study files written to ``tmp_path``: no case runs, no Dask (the
runs themselves are in tests/test_sweep.py)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.scenario import ScenarioError
from pendulum3d.cosim.scenario.schema import SHIPPED_SCENARIOS
from pendulum3d.cosim.study import spec

from .test_sweep import base_scenario, write_study

#: A law that holds the cart: ``file.py:Class`` in a study's ``controllers``.
HOLD = """\
class Hold:
    def reset(self):
        pass

    def step(self, psi, vartheta, x, y, r_x, r_y, h):
        return 0.0, 0.0
"""


@pytest.fixture(scope="module")
def law_fmu_dir(tmp_path_factory) -> Path:
    """Where the studies of laws build their FMUs: a law's FMU is named by its file's path
    (a new temporary one each run), so the package's fmus/ would gain one per run."""
    return tmp_path_factory.mktemp("fmus")


def written_base(folder: Path, drop=("name",), **sections) -> tuple[Path, dict]:
    """The fast base scenario of tests/test_sweep.py without the keys ``drop`` and with
    ``sections`` in place of its own, written into ``folder``; and its document."""
    path = Path(base_scenario(folder))
    document = yaml.safe_load(path.read_text())
    document = {key: value for key, value in document.items() if key not in drop} | sections
    path.write_text(yaml.safe_dump(document))
    return path, document


def refusal(study, **options) -> str:
    with pytest.raises(ScenarioError) as caught:
        spec.load_study(study, **options)
    message = str(caught.value)
    assert "\n" not in message
    return message


# -- the cases -----------------------------------------------------------------------------------
def test_the_cases_are_each_grid_point_with_each_draw_with_each_controller(tmp_path):
    """In that order (the order of the table): the grid's last key varies fastest, then
    the draws, then the controllers; each case's document is the base with its values."""
    base, document = written_base(tmp_path)
    study = spec.load_study(
        {
            "scenario": str(base),
            "controllers": ["pid", "state_feedback"],
            "vary": {"camera.delay": [0.016, 0.008], "plant.initial.psi_deg": [1.0, 2.0]},
            "sample": {"n": 2, "seed": 7, "plant.l": {"uniform": [0.4, 0.6]}},
        }
    )
    lengths = np.random.default_rng(7).uniform(0.4, 0.6, size=2).tolist()
    expected = [
        ({"camera.delay": delay, "plant.initial.psi_deg": psi, "plant.l": length}, controller)
        for delay, psi, length, controller in itertools.product(
            [0.016, 0.008], [1.0, 2.0], lengths, ["pid", "state_feedback"]
        )
    ]
    assert [(case.values, case.controller) for case in study.cases] == expected
    assert [case.index for case in study.cases] == list(range(16))
    assert study.keys == ["camera.delay", "plant.initial.psi_deg", "plant.l"]
    assert study.grid == {"camera.delay": [0.016, 0.008], "plant.initial.psi_deg": [1.0, 2.0]}
    assert study.sampled == {"plant.l": ("uniform", 0.4, 0.6)} and study.n_samples == 2
    assert study.controllers == ["pid", "state_feedback"]
    for case, (values, controller) in zip(study.cases, expected, strict=True):
        plant = {
            **document["plant"],
            "l": values["plant.l"],
            "initial": {**document["plant"]["initial"], "psi_deg": values["plant.initial.psi_deg"]},
        }
        camera = {**document["camera"], "delay": values["camera.delay"]}
        assert case.document == {
            **document,
            "name": "base",  # the base scenario's stem: it has no name
            "plant": plant,
            "camera": camera,
            "controller": {"name": controller},
        }
        assert case.id == spec.case_hash(case.document)
        assert case.scenario.components["plant"].start_values["psi_0"] == np.radians(
            values["plant.initial.psi_deg"]
        )
    assert len({case.id for case in study.cases}) == 16


def test_a_study_of_the_base_alone_is_its_one_case(tmp_path):
    """``vary: null`` is no grid; without ``controllers`` the base's controller runs."""
    base = base_scenario(tmp_path)
    document = yaml.safe_load(Path(base).read_text())
    study = spec.load_study({"scenario": base, "vary": None, "description": "the base"})
    [case] = study.cases
    assert (case.values, case.controller, case.document) == ({}, "state_feedback", document)
    assert (study.grid, study.keys, study.description) == ({}, [], "the base")
    assert case.scenario.stop_time == 1.0


def test_the_study_stop_time_replaces_the_bases_in_every_case(tmp_path):
    study = spec.load_study(
        {"scenario": base_scenario(tmp_path), "stop_time": 2, "controllers": ["pid", "mrac"]}
    )
    assert [case.document["stop_time"] for case in study.cases] == [2.0, 2.0]
    assert [case.scenario.stop_time for case in study.cases] == [2.0, 2.0]
    assert study.timeout_s == 30.0 + 2.0 * 2.0


def test_the_default_timeout_allows_for_the_longest_case(tmp_path):
    """30 s plus 2 s per simulated second of the longest case (a varied stop time); a
    ``timeout_s`` of the study is taken as it is."""
    study = spec.load_study({"scenario": base_scenario(tmp_path), "vary": {"stop_time": [3, 1]}})
    assert [case.scenario.stop_time for case in study.cases] == [3.0, 1.0]
    assert study.timeout_s == 36.0
    given = spec.load_study({"scenario": base_scenario(tmp_path), "timeout_s": 5})
    assert given.timeout_s == 5.0 and isinstance(given.timeout_s, float)


def test_the_same_case_twice_names_the_first(tmp_path):
    """The fifth case (0.008 with pid) is the third."""
    message = refusal(
        {
            "scenario": base_scenario(tmp_path),
            "controllers": ["pid", "mrac"],
            "vary": {"camera.delay": [0.016, 0.008, 0.008]},
        }
    )
    assert message == (
        "<study>: vary: {'camera.delay': 0.008} is not allowed: distinct cases (case 2 is the same)"
    )


def test_a_mapping_value_replaces_its_section(tmp_path):
    """As the shipped drives_tracking study varies ``reference``."""
    circles = [{"kind": "ramp_circle", "radius": 0.05, "omega": w} for w in (2.0, 0.5)]
    study = spec.load_study(
        {"scenario": base_scenario(tmp_path), "vary": {"reference": circles}},
    )
    assert [case.document["reference"] for case in study.cases] == circles
    assert [case.values for case in study.cases] == [{"reference": c} for c in circles]


def test_a_key_path_makes_the_mappings_it_needs(tmp_path):
    """``metrics.window_start`` in a base without ``metrics``; a key below a value is
    refused naming the deepest key that is no mapping."""
    study = spec.load_study(
        {"scenario": base_scenario(tmp_path), "vary": {"metrics.window_start": [0.5]}}
    )
    assert study.cases[0].document["metrics"] == {"window_start": 0.5}
    message = refusal(
        {"scenario": base_scenario(tmp_path), "vary": {"plant.initial.psi_deg.x": [1.0]}}
    )
    assert message == (
        "<study>: vary.plant.initial.psi_deg.x: 1.0 is not allowed: a key path into mappings "
        "(plant.initial.psi_deg is none)"
    )


# -- ranges --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "range_, values",
    [
        ({"start": 0.01, "stop": 0.01, "step": 0.005}, [0.01]),
        ({"start": -1, "stop": 1, "step": 0.5}, [-1.0, -0.5, 0.0, 0.5, 1.0]),
        ({"start": 0.0, "stop": 0.9, "step": 0.3}, [0.0, 0.3, 0.6, 0.9]),  # 0.9 / 0.3 < 3
        ({"start": 0.1, "stop": 0.7, "step": 0.1}, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
    ],
)
def test_a_range_gives_start_to_stop_in_decimal_steps(tmp_path, range_, values):
    study = spec.load_study(
        {"scenario": base_scenario(tmp_path), "vary": {"plant.initial.psi_deg": range_}}
    )
    assert study.grid == {"plant.initial.psi_deg": values}
    assert [case.document["plant"]["initial"]["psi_deg"] for case in study.cases] == values


@pytest.mark.parametrize(
    "range_, message",
    [
        ({"start": 0.0, "stop": 0.02, "step": 0.015}, "0.02 is not allowed: start + a whole "
         "number of steps (0.015)"),
        ({"start": 1.0, "stop": 3.5, "step": 1.0}, "3.5 is not allowed: start + a whole "
         "number of steps (1)"),
        ({"start": 2, "stop": 1, "step": 1}, "1 is not allowed: start + a whole number of "
         "steps (1)"),
        ({"start": 0, "stop": 1, "step": -0.5}, "vary.plant.l.step: -0.5 is not allowed: a "
         "number > 0"),
        ({"start": 0, "stop": 1, "step": 0.5, "num": 3}, "vary.plant.l: {'start': 0, 'stop': 1, "
         "'step': 0.5, 'num': 3} is not allowed: a list of values or {start, stop, step}"),
    ],
)  # fmt: skip
def test_a_range_that_misses_its_stop_is_refused(tmp_path, range_, message):
    error = refusal({"scenario": base_scenario(tmp_path), "vary": {"plant.l": range_}})
    assert error.startswith("<study>: vary.plant.l") and error.endswith(message)


def test_a_long_range_is_not_refused_for_the_rounding_of_its_steps():
    """2.8 / 0.001 is 2799.9999999999995 in floating point: still 2801 values."""
    values = spec._grid_values("<s>", "k", {"start": 0, "stop": 2.8, "step": 0.001})
    assert len(values) == 2801 and values[1234] == 1.234 and values[-1] == 2.8


# -- the base scenario ---------------------------------------------------------------------------
def test_a_dict_study_finds_its_base_in_base_dir_else_the_working_folder(
    tmp_path, monkeypatch, law_fmu_dir
):
    monkeypatch.setenv("COSIM_FMU_DIR", str(law_fmu_dir))  # not fmus/ of the working folder
    (tmp_path / "given").mkdir()
    (tmp_path / "cwd").mkdir()
    base_scenario(tmp_path / "given", stop_time=2.0)
    base_scenario(tmp_path / "cwd", stop_time=3.0)
    monkeypatch.chdir(tmp_path / "cwd")
    given = spec.load_study({"scenario": "base.yaml"}, base_dir=tmp_path / "given")
    assert given.base == tmp_path / "given" / "base.yaml"
    assert given.cases[0].scenario.stop_time == 2.0
    here = spec.load_study({"scenario": "base.yaml"})
    assert here.base == Path("base.yaml") and here.cases[0].scenario.stop_time == 3.0
    absolute = spec.load_study({"scenario": str(tmp_path / "given" / "base.yaml")})
    assert absolute.base == tmp_path / "given" / "base.yaml"
    for folder in ("given", "cwd"):  # a law of the study: from the same folder
        (tmp_path / folder / "hold.py").write_text(HOLD)
    law = {"scenario": "base.yaml", "controllers": ["hold.py:Hold"]}
    for study, folder in [(spec.load_study(law, base_dir=tmp_path / "given"), "given"),
                          (spec.load_study(law), "cwd")]:  # fmt: skip
        assert study.cases[0].document["controller"] == {"law": f"{tmp_path / folder}/hold.py:Hold"}


def test_a_shipped_scenario_is_found_by_its_name(tmp_path, monkeypatch, fmu_dir):
    monkeypatch.setenv("COSIM_FMU_DIR", str(fmu_dir))
    monkeypatch.chdir(tmp_path)
    study = spec.load_study({"scenario": "regulation", "stop_time": 0.5})
    assert study.base == SHIPPED_SCENARIOS / "regulation.yaml"  # scenarios/ of the package
    shipped = yaml.safe_load(study.base.read_text())
    assert study.cases[0].document == {**shipped, "stop_time": 0.5}
    path = write_study(tmp_path, {"scenario": "nowhere.yaml"})
    assert refusal(path) == "nowhere.yaml: no such file"


def test_the_fmus_and_law_of_the_base_are_found_beside_the_base(
    tmp_path, monkeypatch, fmu_dir, law_fmu_dir
):
    """A relative ``fmu`` or ``law`` of the base scenario is relative to the base's folder
    (whichever folder the study is in); an absolute one is kept; the cases' documents hold
    them absolute, so that ``cosim run`` on one runs the same."""
    monkeypatch.setenv("COSIM_FMU_DIR", str(law_fmu_dir))
    models = tmp_path / "models"
    (models / "laws").mkdir(parents=True)
    (models / "laws" / "hold.py").write_text(HOLD)
    pid = build_all(fmu_dir, only=["Pid"])["Pid"]
    (models / "Mine.fmu").write_bytes(pid.read_bytes())
    base = base_scenario(models, controller={"fmu": "../models/Mine.fmu", "name": "pid"})
    study = spec.load_study({"scenario": base})
    assert study.cases[0].document["controller"] == {"fmu": str(models / "Mine.fmu"), "name": "pid"}
    kept = base_scenario(models, controller={"fmu": str(pid), "name": "pid"})
    assert spec.load_study({"scenario": kept}).cases[0].document["controller"]["fmu"] == str(pid)
    written_base(models, controller={"law": "laws/hold.py:Hold"})
    study = spec.load_study(write_study(tmp_path, {"scenario": "models/base.yaml"}))
    assert study.cases[0].document["controller"] == {"law": f"{models / 'laws' / 'hold.py'}:Hold"}
    assert study.controllers == ["Hold"] and study.cases[0].controller == "Hold"


# -- the controllers -----------------------------------------------------------------------------
def test_a_law_among_the_controllers_is_found_beside_the_study(tmp_path, monkeypatch, law_fmu_dir):
    """It replaces the base's controller section; a built-in id keeps the section's keys
    (a base without a controller section gets one)."""
    monkeypatch.setenv("COSIM_FMU_DIR", str(law_fmu_dir))
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "hold.py").write_text(HOLD)
    (tmp_path / "models").mkdir()
    softer = {"R_diag": [0.04, 0.04]}
    base, _ = written_base(tmp_path / "models", controller={"name": "pid", "design": softer})
    path = write_study(
        tmp_path,
        {"scenario": "models/base.yaml", "controllers": ["laws/hold.py:Hold", "state_feedback"]},
    )
    study = spec.load_study(path)
    assert study.controllers == ["Hold", "state_feedback"]
    assert [case.controller for case in study.cases] == ["Hold", "state_feedback"]
    assert [case.document["controller"] for case in study.cases] == [
        {"law": f"{tmp_path / 'laws' / 'hold.py'}:Hold"},
        {"name": "state_feedback", "design": softer},
    ]
    written_base(tmp_path / "models", controller=None)
    assert spec.load_study(path).cases[1].document["controller"] == {"name": "state_feedback"}


def test_an_unknown_controller_names_every_allowed_one(tmp_path):
    from pendulum3d.controllers.registry import CONTROLLERS

    message = refusal({"scenario": base_scenario(tmp_path), "controllers": ["pid", "lqg"]})
    assert message == (
        f"<study>: controllers: 'lqg' is not allowed: one of {', '.join(CONTROLLERS)}, or a law "
        "file.py:Class"
    )
    assert {"pid", "state_feedback", "mrac", "mpc"} <= set(CONTROLLERS)


def test_a_base_without_a_controller_is_named_by_the_base(tmp_path):
    base, _ = written_base(tmp_path, drop=("name", "controller"))
    assert refusal({"scenario": str(base)}).startswith(
        f"{base}: controller.name: None is not allowed: one of pid, "
    )
    study = spec.load_study({"scenario": str(base), "controllers": ["pid"]})
    assert study.cases[0].document["controller"] == {"name": "pid"}


def test_without_controllers_the_bases_controller_runs_as_it_stands(tmp_path):
    """A base that ``cosim run`` refuses (a built-in id with a law's keys) is refused
    naming the base, not run as the built-in without them; ``controllers`` replaces it."""
    (tmp_path / "hold.py").write_text(HOLD)
    for section, refused in [
        ({"name": "pid", "law": "hold.py:Hold"}, "controller.name: 'pid' is not allowed: no "
         "such key with controller.law (allowed: law, parameters)"),
        ({"name": "pid", "parameters": {"gain": 1.0}}, "controller.parameters: {'gain': 1.0} is "
         "not allowed: parameters of a controller.law"),
    ]:  # fmt: skip
        base, _ = written_base(tmp_path, controller=section)
        assert refusal({"scenario": str(base)}).startswith(f"{base}: {refused}")
        replaced = spec.load_study({"scenario": str(base), "controllers": ["pid"]})
        assert replaced.cases[0].document["controller"] == {"name": "pid"}


# -- the study file ------------------------------------------------------------------------------
def test_an_unknown_key_of_a_study_file_names_the_file_and_the_keys_allowed(tmp_path, capsys):
    base_scenario(tmp_path)
    path = write_study(tmp_path, {"scenario": "base.yaml", "contollers": ["pid"]})
    message = (
        f"{path}: contollers: 'contollers' is not allowed: unknown key; did you mean "
        "'controllers'? allowed: controllers, description, metrics, name, sample, scenario, "
        "stop_time, timeout_s, vary"
    )
    assert refusal(path) == message
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"cosim sweep: error: {message}\n"
    assert not (tmp_path / "out").exists()


def test_a_study_file_names_the_study_and_keeps_its_document(tmp_path):
    base_scenario(tmp_path)
    document = {"scenario": "base.yaml", "metrics": ["fell"], "vary": {"plant.l": [0.4]}}
    study = spec.load_study(write_study(tmp_path, document, name="lengths.yaml"))
    assert (study.name, study.source, study.base) == (
        "lengths",
        str(tmp_path / "lengths.yaml"),
        tmp_path / "base.yaml",
    )
    assert study.document == document and study.metrics == ["fell"]
    named = spec.load_study(write_study(tmp_path, {**document, "name": "mine"}, name="x.yaml"))
    assert named.name == "mine"
