"""Studies in the test process: the study file's checks, the case table, resume, the
summary, the worker's and runner's handling of one case, and the engine on a Dask cluster
of threads in this process (no FMU run: canned replies stand in for the cases)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import pickle
import signal
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from multiprocessing.connection import Connection
from pathlib import Path
from types import SimpleNamespace

import distributed
import numpy as np
import pytest
import yaml
from distributed import Future, get_client
from distributed.scheduler import KilledWorker

from pendulum3d.cosim import signals, sweep
from pendulum3d.cosim.build import build_all
from pendulum3d.cosim.results import OutputError
from pendulum3d.cosim.scenario import ScenarioError
from pendulum3d.cosim.study import report, runner, spec, worker
from pendulum3d.cosim.study.table import CSV, JSONL, MARKER, CaseTable, cell, columns

from .test_sweep import base_scenario, read_table, write_study


def load(tmp_path, **study) -> spec.Study:
    """A study of the geometric-camera regulation scenario with ``study``'s keys."""
    return spec.load_study({"scenario": base_scenario(tmp_path), **study})


def error_of(tmp_path, **study) -> str:
    """The one-line error of a bad study given as a dict (source ``<study>``)."""
    with pytest.raises(ScenarioError) as caught:
        load(tmp_path, **study)
    return str(caught.value)


# -- the study file ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, message",
    [
        ({"name": "a/b"}, "name: 'a/b' is not allowed: a non-empty name without '/'"),
        ({"name": ".hidden"}, "name: '.hidden' is not allowed: a non-empty name without '/'"),
        ({"name": ""}, "name: '' is not allowed: a non-empty name without '/'"),
        ({"name": 3}, "name: 3 is not allowed: a non-empty name without '/'"),
        ({"description": 3}, "description: 3 is not allowed: a string"),
        ({"controllers": []}, "controllers: [] is not allowed: a non-empty list of controller ids"),
        ({"controllers": "pid"}, "controllers: 'pid' is not allowed: a non-empty list of"),
        ({"controllers": ["pid", "pid"]}, "controllers: ['pid', 'pid'] is not allowed: each "
         "controller once"),
        ({"vary": {"camera.delay": []}}, "vary.camera.delay: [] is not allowed: a non-empty "
         "list of values"),
        ({"vary": {"camera.delay": 0.008}}, "vary.camera.delay: 0.008 is not allowed: a list of "
         "values or {start, stop, step}"),
        ({"vary": {"camera.delay": {"start": 0, "stop": 0.01}}}, "vary.camera.delay: {'start': "
         "0, 'stop': 0.01} is not allowed: a list of values or {start, stop, step}"),
        ({"vary": {"camera.delay": {"start": "0", "stop": 0.01, "step": 0.005}}},
         "vary.camera.delay.start: '0' is not allowed: a number"),
        ({"vary": {"camera.delay": {"start": 0, "stop": "1", "step": 0.005}}},
         "vary.camera.delay.stop: '1' is not allowed: a number"),
        ({"vary": {"camera.delay": {"start": 0, "stop": 0.01, "step": 0}}},
         "vary.camera.delay.step: 0 is not allowed: a number > 0"),
        ({"vary": {"camera.delay": {"start": 0.01, "stop": 0.0, "step": 0.005}}},
         "vary.camera.delay.stop: 0.0 is not allowed: start + a whole number of steps (0.005)"),
        ({"vary": {"camera.delay": {"start": 0, "stop": 0.01, "step": 0.003}}},
         "vary.camera.delay.stop: 0.01 is not allowed: start + a whole number of steps (0.003)"),
        ({"vary": {"camera.delay": [0.008, 0.008]}}, "vary: {'camera.delay': 0.008} is not "
         "allowed: distinct cases (case 0 is the same)"),
        ({"vary": {"camera.delay.x": [1.0]}}, "vary.camera.delay.x: 1.0 is not allowed: a key path "
         "into mappings (camera.delay is none)"),
        ({"vary": {"camera.delay.x.y": [1.0]}}, "vary.camera.delay.x.y: 1.0 is not allowed: a key "
         "path into mappings (camera.delay is none)"),
        ({"vary": ["camera.delay"]}, "vary: ['camera.delay'] is not allowed: a mapping"),
        ({"sample": [1]}, "sample: [1] is not allowed: a mapping of keys to values"),
        ({"sample": {"plant.l": {"uniform": [0.4, 0.6]}}}, "sample.n: None is not allowed: "
         "required: a whole number of cases >= 1"),
        ({"sample": {"n": True, "plant.l": {"uniform": [0.4, 0.6]}}}, "sample.n: True is not"),
        ({"sample": {"n": 2.0, "plant.l": {"uniform": [0.4, 0.6]}}}, "sample.n: 2.0 is not"),
        ({"sample": {"n": 2, "seed": -1, "plant.l": {"uniform": [0.4, 0.6]}}},
         "sample.seed: -1 is not allowed: a whole number >= 0"),
        ({"sample": {"n": 2, "seed": True, "plant.l": {"uniform": [0.4, 0.6]}}},
         "sample.seed: True is not allowed: a whole number >= 0"),
        ({"sample": {"n": 2, "seed": 1.5, "plant.l": {"uniform": [0.4, 0.6]}}},
         "sample.seed: 1.5 is not allowed: a whole number >= 0"),
        ({"sample": {"n": 2, "seed": 3}}, "sample: {'n': 2, 'seed': 3} is not allowed: at least "
         "one key path to draw"),
        ({"vary": {"plant.l": [0.5]}, "sample": {"n": 2, "plant.l": {"uniform": [0.4, 0.6]}}},
         "sample.plant.l: {'uniform': [0.4, 0.6]} is not allowed: a key not also in vary "
         "(plant.l)"),
        ({"sample": {"n": 2, "plant.l": {"uniform": [0.4, 0.6], "normal": [0.5, 0.1]}}},
         "is not allowed: {uniform: [low, high]} or {normal: [mean, standard deviation]}"),
        ({"sample": {"n": 2, "plant.l": [0.4, 0.6]}}, "sample.plant.l: [0.4, 0.6] is not "
         "allowed: {uniform: [low, high]} or {normal: [mean, standard deviation]}"),
        ({"sample": {"n": 2, "plant.l": {"uniform": [0.4]}}}, "sample.plant.l.uniform: [0.4] is "
         "not allowed: two numbers [low, high]"),
        ({"sample": {"n": 2, "plant.l": {"uniform": (0.4, 0.6)}}}, "sample.plant.l.uniform: "
         "(0.4, 0.6) is not allowed: two numbers [low, high]"),
        ({"sample": {"n": 2, "plant.l": {"normal": [0.4, "x"]}}}, "sample.plant.l.normal: "
         "[0.4, 'x'] is not allowed: two numbers [mean, standard deviation]"),
        ({"sample": {"n": 2, "plant.l": {"uniform": [0.4, math.inf]}}},
         "sample.plant.l.uniform: inf is not allowed: a finite number"),
        ({"sample": {"n": 2, "plant.l": {"uniform": [0.6, 0.6]}}}, "sample.plant.l.uniform: "
         "[0.6, 0.6] is not allowed: low < high"),
        ({"sample": {"n": 2, "plant.l": {"normal": [0.5, -0.1]}}}, "sample.plant.l.normal: "
         "[0.5, -0.1] is not allowed: a standard deviation > 0"),
        ({"metrics": ["fell", "max_psi"]}, "metrics: 'max_psi' is not allowed: unknown key"),
        ({"metrics": []}, "metrics: [] is not allowed: a non-empty list of metrics.json names"),
        ({"metrics": "fell"}, "metrics: 'fell' is not allowed: a non-empty list of metrics.json"),
        ({"stop_time": 0}, "stop_time: 0 is not allowed: a number > 0"),
        ({"timeout_s": -1}, "timeout_s: -1 is not allowed: a number > 0"),
        ({"timeout_s": "long"}, "timeout_s: 'long' is not allowed: a number"),
    ],
)  # fmt: skip
def test_a_bad_study_is_one_line_naming_the_key_and_value(tmp_path, change, message):
    error = error_of(tmp_path, **change)
    assert error.startswith("<study>: ") and "\n" not in error
    assert message in error


@pytest.mark.parametrize("value", [None, "", 3])
def test_a_study_without_a_base_scenario_is_refused(value):
    document = {"vary": {"camera.delay": [0.008]}} | ({} if value is None else {"scenario": value})
    with pytest.raises(ScenarioError) as caught:
        spec.load_study(document)
    assert str(caught.value) == (
        f"<study>: scenario: {value!r} is not allowed: required: the path of the base scenario"
    )


def test_a_study_file_error_names_the_file(tmp_path):
    base_scenario(tmp_path)
    path = write_study(tmp_path, {"scenario": "base.yaml", "controllers": ["pid", "lqr"]})
    with pytest.raises(ScenarioError) as caught:
        spec.load_study(path)
    assert str(caught.value).startswith(f"{path}: controllers: 'lqr' is not allowed: one of pid")
    assert str(caught.value).endswith(", or a law file.py:Class")


def test_a_value_inside_a_varied_mapping_is_named_by_the_varied_key(tmp_path):
    """An error at or below a varied key path names the study's key and its value; a key
    path below an unknown key is named by the study's key too."""
    inside = error_of(tmp_path, vary={"plant.initial": [{"psi_deg": 1.0, "speed": 2}]})
    assert inside.startswith("<study>: vary.plant.initial: {'psi_deg': 1.0, 'speed': 2} is not")
    below = error_of(tmp_path, vary={"camera.lens.focal": [1.0]})
    assert below.startswith("<study>: vary.camera.lens.focal: 1.0 is not allowed: unknown key")
    drawn = error_of(tmp_path, sample={"n": 2, "plant.l": {"uniform": [30.0, 40.0]}})
    assert drawn.startswith("<study>: sample.plant.l: 3") and "a number in" in drawn


def test_a_stop_time_error_names_the_study_or_the_base(tmp_path):
    study = error_of(tmp_path, stop_time=1.0005)
    assert study.startswith("<study>: stop_time: 1.0005 is not allowed: a whole multiple of")
    base = base_scenario(tmp_path, stop_time=1.0005)
    with pytest.raises(ScenarioError) as caught:
        spec.load_study({"scenario": base})
    assert str(caught.value).startswith(f"{base}: stop_time: 1.0005 is not allowed: a whole")
    base = base_scenario(tmp_path, camera={"mode": "photo"})
    with pytest.raises(ScenarioError) as caught:
        spec.load_study({"scenario": base, "stop_time": 2.0})  # the study's stop time is fine
    assert str(caught.value).startswith(f"{base}: camera.mode: 'photo' is not allowed")


def test_a_case_id_is_the_hash_of_its_scenario_as_canonical_json():
    """SHA-256 of the document's JSON with sorted keys and no spaces, 16 hex digits (so
    that the ids of cases.jsonl can be recomputed from their scenarios)."""
    document = {"b": {"c": [1, 2]}, "a": 1.0}
    text = b'{"a":1.0,"b":{"c":[1,2]}}'
    assert spec.case_hash(document) == hashlib.sha256(text).hexdigest()[:16]


def test_the_defaults_of_a_study(tmp_path):
    """Name, controller, metrics, timeout and stop time of a study that names none."""
    study = load(tmp_path, vary={"camera.delay": [0.008, 0.016]})
    assert (study.name, study.description, study.source) == ("study", "", "<study>")
    assert study.controllers == ["state_feedback"]  # the base scenario's
    assert study.metrics == list(spec.METRICS)
    assert study.timeout_s == 30.0 + 2.0 * 1.0  # 30 s + 2 s per simulated second
    assert [c.scenario.stop_time for c in study.cases] == [1.0, 1.0]
    assert [c.index for c in study.cases] == [0, 1]
    assert [c.document["camera"]["delay"] for c in study.cases] == [0.008, 0.016]  # own copies
    assert study.n_samples == 0 and study.sampled == {}
    timed = load(tmp_path, stop_time=4.0, timeout_s=5, name="mine", description="why")
    assert (timed.timeout_s, timed.name, timed.description) == (5.0, "mine", "why")
    assert timed.cases[0].document["stop_time"] == 4.0 and len(timed.cases) == 1
    assert load(tmp_path, stop_time=4.0).timeout_s == 38.0


def test_a_study_file_is_found_beside_itself_and_names_the_study(tmp_path, monkeypatch, fmu_dir):
    """``scenario:`` relative to the study file before the working folder; the study's name
    is its file's stem."""
    (tmp_path / "here").mkdir()
    (tmp_path / "there").mkdir()
    base_scenario(tmp_path / "here", stop_time=2.0)
    base_scenario(tmp_path / "there", stop_time=3.0)
    monkeypatch.setenv("COSIM_FMU_DIR", str(fmu_dir))  # not fmus/ of the working folder
    monkeypatch.chdir(tmp_path / "there")
    path = write_study(tmp_path / "here", {"scenario": "base.yaml"}, name="margins.yaml")
    study = spec.load_study(path)
    assert (study.name, study.base, study.cases[0].scenario.stop_time) == (
        "margins",
        tmp_path / "here" / "base.yaml",
        2.0,
    )
    elsewhere = write_study(tmp_path, {"scenario": "base.yaml"}, name="other.yaml")
    assert spec.load_study(elsewhere).cases[0].scenario.stop_time == 3.0  # the working folder's
    assert spec.study_file(path) == path


def test_a_relative_fmu_of_the_base_is_found_beside_the_base(tmp_path, fmu_dir):
    """It reaches the workers as bytes, beside ours (each FMU once, by content)."""
    folder = tmp_path / "models"
    folder.mkdir()
    mine = build_all(fmu_dir, only=["Pid"])["Pid"].read_bytes()
    (folder / "Mine.fmu").write_bytes(mine)
    base_scenario(folder, controller={"fmu": "Mine.fmu", "name": "pid"})
    study = spec.load_study(
        {"scenario": str(folder / "base.yaml"), "vary": {"camera.delay": [0.0, 0.01]}}
    )
    assert study.cases[0].document["controller"]["fmu"] == str(folder / "Mine.fmu")
    plain = load(tmp_path, vary={"camera.delay": [0.0]})  # ours only
    ours, blobs, foreign = sweep.case_fmus(plain.cases)
    assert sorted(ours) == ["Camera", "Pendulum3D", "Reference", "StateFeedback"]
    assert foreign == {plain.cases[0].id: {}} and len(blobs) == 4
    ours, blobs, foreign = sweep.case_fmus(study.cases)
    assert foreign == {case.id: {"controller": worker.digest_of(mine)} for case in study.cases}
    assert sorted(ours) == ["Camera", "Pendulum3D", "Reference"]
    for identifier, digest in ours.items():
        assert blobs[digest] == (fmu_dir / f"{identifier}.fmu").read_bytes()
    assert len(blobs) == 4
    (tmp_path / "Other.fmu").write_bytes(mine)  # beside the study file
    path = write_study(
        tmp_path,
        {
            "scenario": str(folder / "base.yaml"),
            "controllers": ["pid"],  # the section's other keys kept
            "vary": {"controller.fmu": ["Other.fmu"]},
        },
    )
    varied = spec.load_study(path).cases[0].document["controller"]
    assert varied == {"name": "pid", "fmu": str(tmp_path / "Other.fmu")}  # beside the study


def test_a_law_of_the_study_is_found_beside_the_study_file(tmp_path):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "law.py").write_text("class Law:\n    pass\n")
    path = write_study(
        tmp_path / "s", {"scenario": base_scenario(tmp_path), "controllers": ["law.py:Missing"]}
    )
    with pytest.raises(ScenarioError) as caught:
        spec.load_study(path)
    assert f"'{tmp_path / 's' / 'law.py'}:Missing' is not allowed" in str(caught.value)
    assert str(caught.value).endswith("a class of law.py (it defines: Law)")


def test_the_fmus_are_built_where_the_study_says(tmp_path, monkeypatch, fmu_dir):
    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path / "elsewhere"))
    study = spec.load_study({"scenario": base_scenario(tmp_path)}, fmu_dir=fmu_dir)
    assert not (tmp_path / "elsewhere").exists() and len(study.cases) == 1


def test_a_key_path_through_an_empty_section_makes_the_section(tmp_path):
    path = Path(base_scenario(tmp_path))
    base = yaml.safe_load(path.read_text())
    base["plant"]["initial"] = None
    path.write_text(yaml.safe_dump(base))
    study = spec.load_study({"scenario": str(path), "vary": {"plant.initial.psi_deg": [2.0]}})
    assert study.cases[0].document["plant"]["initial"] == {"psi_deg": 2.0}
    assert study.cases[0].scenario.components["plant"].start_values["psi_0"] == np.radians(2.0)


def test_grid_ranges_and_samples(tmp_path):
    """A range gives its decimal values; samples without a seed are those of seed 1; the
    study's keys are the varied, then the sampled ones."""
    study = load(
        tmp_path,
        controllers=["pid", "mrac"],
        vary={"camera.delay": {"start": 0.004, "stop": 0.01, "step": 0.003}},
        sample={"n": 2, "plant.l": {"uniform": [0.4, 0.6]}},
    )
    assert study.grid == {"camera.delay": [0.004, 0.007, 0.01]}
    assert study.keys == ["camera.delay", "plant.l"]
    assert study.n_samples == 2 and study.controllers == ["pid", "mrac"]
    one = load(tmp_path, sample={"n": 1, "seed": 0, "plant.l": {"normal": [0.5, 0.01]}})
    assert len(one.cases) == 1 and one.n_samples == 1  # one random case is a study too
    drawn = spec._draw({"plant.l": ("uniform", 0.4, 0.6)}, 2, seed=1)
    assert [c.values["plant.l"] for c in study.cases[:4:2]] == [d["plant.l"] for d in drawn]
    assert [c.controller for c in study.cases[:4]] == ["pid", "mrac", "pid", "mrac"]
    assert [c.index for c in study.cases] == list(range(12))
    assert len(spec._grid_values("<s>", "k", {"start": 0, "stop": 1.0, "step": 0.1})) == 11
    many = spec._grid_values("<s>", "k", {"start": 0, "stop": 3000.0, "step": 0.1})
    assert len(many) == 30001 and many[-1] == 3000.0


# -- the table -----------------------------------------------------------------------------------
HEADER = columns(["camera.delay"], ["fell", "max_abs_psi_deg"])


def record(case_id: str, index: int, status: str = "ok", **fields) -> dict:
    """A case's record as the study writes it (a canned result)."""
    metrics = {"fell": status == "fell", "max_abs_psi_deg": 1.5 + index, "wall_time_s": 9.0}
    return {
        "case_id": case_id,
        "index": index,
        "controller": "pid",
        "values": {"camera.delay": 0.002 * index},
        "status": status,
        "message": None if status == "ok" else f"{status} at 0.5 s",
        "metrics": None if status in ("timeout", "error", "interrupted") else metrics,
        "wall_time_s": 0.25,
        "scenario": {"stop_time": 1.0},
        **fields,
    }


def test_the_columns_and_cells_of_the_table(tmp_path):
    """Key paths after the id, then controller, status, metrics, the case's wall time and
    the message; numbers exact, missing values empty, lists and mappings as JSON."""
    assert HEADER == [
        "case_id", "camera.delay", "controller", "status", "fell", "max_abs_psi_deg",
        "wall_time_s", "message",
    ]  # fmt: skip
    table = CaseTable(tmp_path / "s", HEADER, resume=False)
    table.append(record("a", 1))
    table.append(record("b", 2, "error", values={"camera.delay": [0.1, 0.2]}))
    table.close()
    with open(tmp_path / "s" / CSV, newline="") as file:
        rows = list(csv.reader(file))
    assert rows == [
        HEADER,
        ["a", "0.002", "pid", "ok", "False", "2.5", "0.25", ""],
        ["b", "[0.1, 0.2]", "pid", "error", "", "", "0.25", "error at 0.5 s"],
    ]
    records = [json.loads(line) for line in (tmp_path / "s" / JSONL).read_text().splitlines()]
    assert records == [record("a", 1), record("b", 2, "error", values={"camera.delay": [0.1, 0.2]})]
    assert (tmp_path / "s" / MARKER).is_file()
    assert (cell(None), cell({"a": 1}), cell(0.1 + 0.2)) == ("", '{"a": 1}', 0.30000000000000004)


def test_the_table_is_rewritten_in_the_study_order(tmp_path):
    table = CaseTable(tmp_path / "s", HEADER, resume=False)
    for case_id, index in (("c", 2), ("stray", 9), ("a", 0), ("b", 1)):
        table.append(record(case_id, index))
    table.finish(["a", "b", "c"])
    assert [row["case_id"] for row in read_table(tmp_path / "s" / CSV)] == ["a", "b", "c", "stray"]
    lines = (tmp_path / "s" / JSONL).read_text().splitlines()
    assert [json.loads(line)["case_id"] for line in lines] == ["a", "b", "c", "stray"]
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [MARKER, CSV, JSONL]


def test_resume_keeps_the_results_and_forgets_the_interrupted(tmp_path):
    table = CaseTable(tmp_path / "s", HEADER, resume=False)
    statuses = ["ok", "fell", "timeout", "error", "interrupted"]
    for index, status in enumerate(statuses):
        table.append(record(f"id{index}", index, status))
    table.close()
    resumed = CaseTable(tmp_path / "s", HEADER, resume=True)
    assert [resumed.finished(f"id{i}") for i in range(6)] == [True] * 4 + [False, False]
    assert resumed.records["id3"] == record("id3", 3, "error")
    resumed.close()


def test_a_case_in_one_table_only_is_run_again(tmp_path):
    """A kill between the two writes of a case: the case counts as not run."""
    table = CaseTable(tmp_path / "s", HEADER, resume=False)
    table.append(record("id0", 0))
    table.close()
    with open(tmp_path / "s" / CSV, "a", newline="") as file:
        file.write("id1,0.002,pid,ok,False,2.5,0.25,\r\n")  # its row, not its record
    with open(tmp_path / "s" / JSONL, "a") as file:
        file.write(json.dumps(record("id2", 2)) + "\n")  # its record, not its row
    resumed = CaseTable(tmp_path / "s", HEADER, resume=True)
    resumed.close()
    assert list(resumed.records) == ["id0"]
    assert [row["case_id"] for row in read_table(tmp_path / "s" / CSV)] == ["id0"]
    assert len((tmp_path / "s" / JSONL).read_text().splitlines()) == 1
    (tmp_path / "s" / JSONL).unlink()  # the records lost: every case runs again
    again = CaseTable(tmp_path / "s", HEADER, resume=True)
    again.close()
    assert again.records == {} and read_table(tmp_path / "s" / CSV) == []


def test_a_table_without_cases_is_reused_without_resume(tmp_path):
    """A study stopped before its first case: its folder holds the header only."""
    CaseTable(tmp_path / "s", HEADER, resume=False).close()
    again = CaseTable(tmp_path / "s", HEADER, resume=False)
    again.close()
    assert again.records == {} and read_table(tmp_path / "s" / CSV) == []
    (tmp_path / "empty").mkdir()
    CaseTable(tmp_path / "empty", HEADER, resume=False).close()  # an empty folder is fine
    assert (tmp_path / "empty" / CSV).read_bytes() == ",".join(HEADER).encode() + b"\r\n"


def test_an_out_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "out").write_text("x")
    with pytest.raises(OutputError) as caught:
        CaseTable(tmp_path / "out", HEADER, resume=True)
    assert (
        str(caught.value) == f"{tmp_path / 'out'}: exists and is not a folder; choose another --out"
    )


def test_the_refusals_of_a_study_folder_name_it(tmp_path):
    table = CaseTable(tmp_path / "s", HEADER, resume=False)
    table.append(record("id0", 0))
    table.close()
    folder = tmp_path / "s"
    with pytest.raises(OutputError) as caught:
        CaseTable(folder, HEADER, resume=False)
    assert str(caught.value) == (
        f"{folder}: holds a study's cases; pass --resume to run the rest or choose another --out"
    )
    with pytest.raises(OutputError) as caught:
        CaseTable(folder, columns(["plant.l"], ["fell"]), resume=True)
    assert (
        str(caught.value)
        == f"{folder / CSV}: its columns are not this study's; choose another --out"
    )
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError) as caught:
        CaseTable(tmp_path / "mine", HEADER, resume=False)
    assert str(caught.value) == (
        f"{tmp_path / 'mine'}: holds files that no study wrote; choose an empty or new --out"
    )


# -- running a study (the engine replaced by canned replies) -------------------------------------
def reply(status: str, message: str | None = None, **metrics) -> dict:
    """A worker's reply (:func:`pendulum3d.cosim.study.worker.run_case`)."""
    return {
        "status": status,
        "message": message,
        "metrics": ({"fell": status == "fell", **metrics} if status in ("ok", "fell") else None),
        "log": [],
        "run_time_s": 0.5,
        "wall_time_s": 0.75,
    }


class Engine:
    """In place of :func:`pendulum3d.cosim.sweep.execute`: the cases it was given, and a
    reply per case from ``replies`` (by the case's camera delay), or KeyboardInterrupt."""

    def __init__(self, replies: dict[float, dict], stop_after: int | None = None):
        self.replies, self.stop_after, self.ran = replies, stop_after, []

    def __call__(self, cases, on_reply, *, timeout_s, workers, scheduler):
        self.timeout_s, self.workers, self.scheduler = timeout_s, workers, scheduler
        for case in cases:
            if self.stop_after is not None and len(self.ran) == self.stop_after:
                on_reply(case, sweep._interrupted(signal.SIGTERM))
                raise KeyboardInterrupt
            self.ran.append(case.values["camera.delay"])
            on_reply(case, self.replies[case.values["camera.delay"]])


DELAYS = [0.0, 0.01, 0.02, 0.03]
REPLIES = {
    0.0: reply("ok", max_abs_psi_deg=1.0, rms_psi_window_deg=0.25),
    0.01: reply("ok", max_abs_psi_deg=3.0, rms_psi_window_deg=0.5),
    0.02: reply("fell", "the pendulum fell at t = 0.4 s", max_abs_psi_deg=30.0),
    0.03: reply("timeout", "timeout: no answer within 32 s; its process was killed"),
}


def test_resume_runs_exactly_the_cases_not_finished(tmp_path, monkeypatch):
    """Stopped after two cases (the third running then): --resume runs the third and the
    fourth only, and the table equals that of the study run straight through."""
    study = load(tmp_path, vary={"camera.delay": DELAYS}, metrics=["fell", "max_abs_psi_deg"])
    stopped = Engine(REPLIES, stop_after=2)
    monkeypatch.setattr(sweep, "execute", stopped)
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_study(study, tmp_path / "out", plot=False)
    assert stopped.ran == [0.0, 0.01] and stopped.timeout_s == 32.0
    assert (
        stream.getvalue().splitlines()[-1].split(" ETA")[0].endswith("2/4 done, 0 fell, 0 failed,")
    )
    rows = read_table(tmp_path / "out" / CSV)
    assert [row["status"] for row in rows] == ["ok", "ok", "interrupted"]
    assert rows[2]["message"] == "terminated (SIGTERM) while it ran; --resume runs it again"
    monkeypatch.setattr(sweep, "execute", Engine(REPLIES))
    with pytest.raises(OutputError, match="pass --resume"):  # not resumed unless asked
        sweep.run_study(study, tmp_path / "out", progress=False, plot=False)
    resumed = Engine(REPLIES)
    monkeypatch.setattr(sweep, "execute", resumed)
    result = sweep.run_study(study, tmp_path / "out", resume=True, progress=False, plot=False)
    assert resumed.ran == [0.02, 0.03] and result.ran == 2
    straight = Engine(REPLIES)
    monkeypatch.setattr(sweep, "execute", straight)
    sweep.run_study(study, tmp_path / "straight", workers=3, progress=False, plot=False)
    assert straight.ran == DELAYS and straight.workers == 3 and straight.scheduler is None
    assert read_table(tmp_path / "out" / CSV) == read_table(tmp_path / "straight" / CSV)
    rows = read_table(tmp_path / "out" / CSV)
    assert [(r["camera.delay"], r["status"], r["max_abs_psi_deg"]) for r in rows] == [
        ("0.0", "ok", "1.0"),
        ("0.01", "ok", "3.0"),
        ("0.02", "fell", "30.0"),
        ("0.03", "timeout", ""),
    ]
    assert rows[3]["message"] == "timeout: no answer within 32 s; its process was killed"
    import pandas

    frame = pandas.read_csv(tmp_path / "out" / CSV)  # as a user opens it (RFC 4180)
    assert list(frame.columns) == columns(["camera.delay"], ["fell", "max_abs_psi_deg"])
    assert frame["camera.delay"].tolist() == DELAYS
    assert frame["max_abs_psi_deg"].tolist()[:3] == [1.0, 3.0, 30.0]
    assert math.isnan(frame["max_abs_psi_deg"][3]) and frame["fell"].tolist()[:3] == [0, 0, 1]
    assert [r["case_id"] for r in rows] == [c.id for c in study.cases]
    assert all(r["wall_time_s"] == "0.75" and r["controller"] == "state_feedback" for r in rows)
    again = Engine(REPLIES)
    monkeypatch.setattr(sweep, "execute", again)
    assert sweep.run_study(study, tmp_path / "out", resume=True, progress=False).ran == 0
    assert again.ran == []


def test_a_study_writes_itself_its_summary_and_its_plots(tmp_path, monkeypatch):
    path = write_study(
        tmp_path, {"scenario": base_scenario(tmp_path), "vary": {"camera.delay": DELAYS}}
    )
    path.write_text(f"# the delay margin, as the user wrote it\n{path.read_text()}")
    study = spec.load_study(path)
    engine = Engine(REPLIES)
    monkeypatch.setattr(sweep, "execute", engine)
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    result = sweep.run_study(study, tmp_path / "out", scheduler="tcp://x:1")
    assert engine.scheduler == "tcp://x:1"
    assert (tmp_path / "out" / "study.yaml").read_text() == path.read_text()
    assert result.out_dir == tmp_path / "out" and len(result.records) == 4
    assert [p.name for p in (tmp_path / "out").glob("*.png")] == ["metrics_vs_camera.delay.png"]
    summary = read_table(tmp_path / "out" / "summary.csv")
    assert [(s["cases"], s["ok"], s["fell"], s["timeout"], s["error"]) for s in summary] == [
        ("4", "2", "1", "1", "0")
    ]
    assert summary[0]["balanced_%"] == "50.0"
    assert summary[0]["camera.delay balanced"] == "0..0.01"
    assert summary[0]["median max_abs_psi_deg"] == "2.0"
    assert summary[0]["median rms_psi_window_deg"] == "0.375"
    assert "state_feedback" in result.summary and "50" in result.summary
    assert "4/4 done, 1 fell, 1 failed" in stream.getvalue()
    assert stream.getvalue().startswith(f"{study.name} [")  # the study's name leads the line
    assert result.study is study and result.ran == 4
    unnamed = spec.load_study(
        {"vary": {"camera.delay": [0.0]}, "scenario": base_scenario(tmp_path)}
    )
    monkeypatch.setattr(sweep, "execute", Engine(REPLIES))
    monkeypatch.chdir(tmp_path)
    drawn = stream.getvalue()
    sweep.run_study(unnamed, progress=False, plot=False)
    assert stream.getvalue() == drawn  # no progress line
    out = tmp_path / "results" / "study-study"
    assert list(out.glob("*.png")) == []
    written = (out / "study.yaml").read_text()
    assert yaml.safe_load(written) == unnamed.document
    assert written.startswith("vary:")  # the study as given, in its order


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_estimates_the_time_left_from_the_cases_done(monkeypatch):
    clock = iter([100.0, 110.0, 120.0, 130.0])
    monkeypatch.setattr(sweep.time, "perf_counter", lambda: next(clock))
    stream = io.StringIO()
    bar = sweep.StudyProgress(5, "m", stream=stream)  # started at 100 s
    bar("ok")  # 1 of 5 in 10 s: 40 s left
    bar("ok")  # 2 of 5 in 20 s: 30 s left
    bar("ok")
    assert [line.split("ETA ")[1] for line in stream.getvalue().splitlines()] == [
        "  40 s", "  30 s", "  20 s"
    ]  # fmt: skip


def test_progress_prints_each_tenth_off_a_terminal_and_redraws_on_one():
    stream = io.StringIO()
    bar = sweep.StudyProgress(20, "margins", stream=stream)
    for i in range(20):
        bar("fell" if i == 0 else "timeout" if i == 1 else "error" if i == 2 else "ok")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert [line.split("] ")[1].split(" done")[0] for line in lines] == [
        f"{k}/20" for k in range(2, 21, 2)
    ]
    assert lines[0].startswith(
        "margins [" + "#" * 3 + "." * 27 + "] 2/20 done, 1 fell, 1 failed, ETA"
    )
    assert lines[-1].startswith("margins [" + "#" * 30 + "] 20/20 done, 1 fell, 2 failed, ETA")
    assert lines[-1].endswith("ETA    0 s")
    terminal = Terminal()
    bar = sweep.StudyProgress(3, "m", stream=terminal)
    bar("ok")
    assert terminal.getvalue().startswith("\rm [" + "#" * 10 + "." * 20 + "] 1/3 done, 0 fell")
    bar("ok")
    bar("ok")
    assert terminal.getvalue().count("\r") == 3 and "\n" not in terminal.getvalue()
    bar.close()
    assert terminal.getvalue().endswith(" s \n")
    silent = Terminal()
    sweep.StudyProgress(3, "m", stream=silent).close()  # nothing drawn, nothing to end
    assert silent.getvalue() == ""
    stream = io.StringIO()
    bar = sweep.StudyProgress(13, "m", stream=stream)
    for _ in range(13):
        bar("ok")
    # a line at the first case past each tenth: 2/13 = 0.15 passes 0.1, 5/13 = 0.38 none
    assert [int(line.split("] ")[1].split("/")[0]) for line in stream.getvalue().splitlines()] == [
        2, 3, 4, 6, 7, 8, 10, 11, 12, 13
    ]  # fmt: skip


def test_a_record_holds_the_case_and_its_reply(tmp_path):
    study = load(tmp_path, vary={"camera.delay": [0.0, 0.01]})
    case = study.cases[1]
    assert sweep.record_of(case, REPLIES[0.02]) == {
        "case_id": case.id,
        "index": 1,
        "controller": "state_feedback",
        "values": {"camera.delay": 0.01},
        "status": "fell",
        "message": "the pendulum fell at t = 0.4 s",
        "metrics": {"fell": True, "max_abs_psi_deg": 30.0},
        "wall_time_s": 0.75,
        "scenario": case.document,
    }
    assert sweep._lost("every worker that ran it died") == {
        "status": "error",
        "message": "every worker that ran it died",
        "metrics": None,
        "log": [],
        "run_time_s": None,
        "wall_time_s": None,
    }
    assert sweep._interrupted(signal.SIGINT) == {
        "status": "interrupted",
        "message": "interrupted (Ctrl-C) while it ran; --resume runs it again",
        "metrics": None,
        "log": [],
        "run_time_s": None,
        "wall_time_s": None,
    }


# -- the worker: FMU cache and one case ----------------------------------------------------------
@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """A fresh FMU cache of this test ($COSIM_SWEEP_CACHE)."""
    root = tmp_path / "cache"
    monkeypatch.setenv("COSIM_SWEEP_CACHE", str(root))
    return root


def test_the_cache_is_per_user_unless_set(monkeypatch, tmp_path):
    monkeypatch.delenv("COSIM_SWEEP_CACHE", raising=False)
    assert worker.cache_root() == Path(tempfile.gettempdir()) / f"pendulum3d-sweep-{os.getuid()}"
    monkeypatch.setenv("COSIM_SWEEP_CACHE", str(tmp_path))
    assert worker.cache_root() == tmp_path


@pytest.mark.skipif(not Path("/dev/shm").is_dir(), reason="needs a second filesystem (/dev/shm)")
def test_a_cache_on_another_filesystem_than_the_temp_folder(cache, monkeypatch):
    """A shared cache path (another filesystem than $TMPDIR): each FMU written whole."""
    temporary = Path(tempfile.mkdtemp(dir="/dev/shm"))
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    try:
        worker.FmuCache({worker.digest_of(b"fmu"): b"fmu"}).setup()
        assert (cache / "blobs" / f"{worker.digest_of(b'fmu')}.fmu").read_bytes() == b"fmu"
        assert list(temporary.iterdir()) == []
    finally:
        for path in temporary.iterdir():
            path.unlink()
        temporary.rmdir()


def test_the_fmu_cache_stores_each_fmu_once_and_links_our_set(cache):
    blobs = {worker.digest_of(data): data for data in (b"plant fmu", b"pid fmu")}
    plugin = worker.FmuCache(blobs)
    assert plugin.name == worker.FmuCache(dict(reversed(blobs.items()))).name  # the same set
    assert plugin.name != worker.FmuCache({worker.digest_of(b"x"): b"x"}).name
    assert plugin.name.startswith("pendulum3d-fmus-") and len(plugin.name) == 32
    plant, pid = blobs
    assert plant == "97235f61e80ad8914adfa91c2f16ad656166e18ea2a24c855a954874a4eb7cd2"  # SHA-256
    plugin.setup()
    stored = cache / "blobs" / f"{plant}.fmu"
    assert stored.read_bytes() == b"plant fmu"
    stored.write_bytes(b"kept")  # already there: not written again
    plugin.setup()
    assert stored.read_bytes() == b"kept" and sorted(os.listdir(cache / "blobs")) == sorted(
        f"{d}.fmu" for d in blobs
    )
    folder = worker.fmu_folder({"Plant": plant, "Pid": pid})
    assert sorted(os.listdir(folder)) == ["Pid.fmu", "Plant.fmu"]
    assert (folder / "Pid.fmu").read_bytes() == b"pid fmu"
    assert os.path.samefile(folder / "Plant.fmu", stored)  # a link, not a copy
    assert worker.fmu_folder({"Pid": pid, "Plant": plant}) == folder
    assert os.listdir(cache / "sets") == [folder.name]  # no staging left
    with pytest.raises(FileNotFoundError) as caught:
        worker.fmu_folder({"Pid": "0123456789abcdef"})
    assert str(caught.value) == (
        f"FMU 0123456789ab is not in this worker's cache ({cache}/blobs/0123456789abcdef.fmu)"
    )


#: A stand-in for the runner program (``python -m pendulum3d.cosim.study.runner``): its
#: protocol, without the package (fast to start); a case's ``do`` says what it does.
STAND_IN = """
import os, pickle, signal, sys, tempfile, time
from multiprocessing.connection import Connection

requests = Connection(int(sys.argv[-2]), writable=False)
replies = Connection(int(sys.argv[-1]), readable=False)
if os.environ.get("STAND_IN_STUCK"):  # as a runner whose imports never finish
    time.sleep(600)
replies.send_bytes(pickle.dumps({"ready": True}))
while True:
    request = pickle.loads(requests.recv_bytes())
    do = request["document"].get("do")
    if do == "hang":
        time.sleep(600)
    elif do == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    elif do.startswith("exit"):  # exit0: as an FMU that calls exit() in the middle of a case
        os._exit(int(do[4:]))
    metrics = {"fell": False, "pid": os.getpid(), "session": os.getsid(0) == os.getpid()}
    metrics["opencv_threads"] = os.environ.get("OPENCV_FOR_THREADS_NUM")
    metrics["argv"] = sys.argv[1:3]
    metrics["tmpdir"] = tempfile.gettempdir()
    metrics["stdin_is_null"] = os.path.samestat(os.fstat(0), os.stat(os.devnull))
    metrics["prints_to_stderr"] = os.path.samestat(os.fstat(1), os.fstat(2))
    reply = {"status": "ok", "message": None, "metrics": metrics, "log": [], "run_time_s": 0.0}
    replies.send_bytes(pickle.dumps({**reply, "request": request}))
"""


@pytest.fixture
def stand_in(tmp_path, monkeypatch, cache):
    """Runners started as the stand-in program; this thread's runner ended after the test."""
    program = tmp_path / "runner"
    program.write_text(f"#!{sys.executable} -S\n{STAND_IN}")
    program.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(program))
    yield program
    if getattr(worker._RUNNERS, "runner", None) is not None:
        worker._RUNNERS.runner.kill()
    worker._RUNNERS.runner = None


def payload(key: str, do: str = "run", timeout_s: float = 30.0, **fields) -> dict:
    """A case as the study sends it to a worker (no FMU of ours, none brought)."""
    return {
        "key": key,
        "document": {"do": do, "controller": {"name": "pid"}},
        "ours": {},
        "foreign": {},
        "timeout_s": timeout_s,
        "columns": False,
        **fields,
    }


def test_a_worker_runs_its_cases_in_one_runner_with_the_cached_fmus(stand_in, cache):
    fmu = b"a brought controller"
    digest = worker.digest_of(fmu)
    ours = worker.digest_of(b"our plant")
    worker.FmuCache({digest: fmu, ours: b"our plant"}).setup()
    stdin, (pipe_read, pipe_write) = os.dup(0), os.pipe()
    os.dup2(pipe_read, 0)  # this process's stdin a pipe (not /dev/null), as in a terminal
    try:
        first = worker.run_case(
            payload("k1", foreign={"controller": digest}, ours={"Plant": ours}, columns=True)
        )
    finally:
        os.dup2(stdin, 0)
        for fd in (stdin, pipe_read, pipe_write):
            os.close(fd)
    request = first.pop("request")
    assert request["document"] == {
        "do": "run",
        "controller": {"name": "pid", "fmu": str(cache / "blobs" / f"{digest}.fmu")},
    }
    assert request["columns"] is True
    assert sorted(os.listdir(request["fmu_dir"])) == ["Plant.fmu"]
    assert first["status"] == "ok" and first["wall_time_s"] > 0
    assert first["metrics"]["session"]  # the terminal's Ctrl-C is the study's, not the case's
    assert first["metrics"]["opencv_threads"] == "1"  # one case per core
    assert first["metrics"]["argv"] == ["-m", "pendulum3d.cosim.study.runner"]
    assert first["metrics"]["stdin_is_null"]  # a case never waits for the terminal
    assert first["metrics"]["prints_to_stderr"]  # an FMU's prints go to the worker's log
    second = worker.run_case(payload("k2"))
    assert second["metrics"]["pid"] == first["metrics"]["pid"]  # the same runner process
    assert worker._RUNNING == {} and worker._STOPPED == set()
    # the runner's temporary files in a folder of its own, removed at the worker's exit
    scratch = Path(first["metrics"]["tmpdir"])
    assert scratch.parent == Path(tempfile.gettempdir()) and scratch.is_dir()
    assert scratch.name.startswith("pendulum3d-runner-")
    worker._end_runners()  # atexit
    assert not scratch.exists() and worker._LIVE == set()
    with pytest.raises(ProcessLookupError):
        os.kill(first["metrics"]["pid"], 0)


@pytest.mark.parametrize(
    "do, status, message",
    [
        ("hang", "timeout", "timeout: no answer within 0.5 s; its process was killed"),
        ("die", "error", "the case's process died of signal SIGKILL"),
        ("exit3", "error", "the case's process exited with code 3"),
        ("exit0", "error", "the case's process exited with code 0"),
    ],
)
def test_a_case_that_hangs_or_dies_ends_alone(stand_in, do, status, message):
    """Its status and why; its runner gone, with its temporary folder; the next case runs
    in a new runner."""
    warm = worker.run_case(payload("k0"))["metrics"]
    before, scratch = warm["pid"], Path(warm["tmpdir"])
    assert scratch.is_dir()
    failed = worker.run_case(payload("k1", do, timeout_s=0.5))
    assert failed == {
        "status": status,
        "message": message,
        "metrics": None,
        "log": [],
        "run_time_s": None,
        "wall_time_s": failed["wall_time_s"],
    }
    with pytest.raises(ProcessLookupError):
        os.kill(before, 0)  # killed (the stand-in is the runner's only process)
    assert not scratch.exists()
    after = worker.run_case(payload("k2"))
    assert after["status"] == "ok" and after["metrics"]["pid"] != before
    assert Path(after["metrics"]["tmpdir"]).is_dir()


def test_a_runner_that_never_starts_is_a_timeout(stand_in, monkeypatch):
    monkeypatch.setenv("STAND_IN_STUCK", "1")
    monkeypatch.setattr(worker, "RUNNER_START_TIMEOUT_S", 0.5)
    replies = []  # the first case of a worker thread, which has had no runner yet
    first = threading.Thread(target=lambda: replies.append(worker.run_case(payload("k1"))))
    first.start()
    first.join(30.0)
    [stuck] = replies
    assert (stuck["status"], stuck["message"]) == (
        "timeout",
        "timeout: no answer within 0.5 s; its process was killed",
    )


def test_the_wall_time_of_a_case_is_its_time_on_the_worker(monkeypatch, cache):
    class Answering:
        def run(self, request, timeout):
            return reply("ok")

    monkeypatch.setattr(worker, "Runner", Answering)
    monkeypatch.setattr(worker._RUNNERS, "runner", None, raising=False)
    clock = iter([50.0, 53.5])
    monkeypatch.setattr(worker.time, "perf_counter", lambda: next(clock))
    assert worker.run_case(payload("k1"))["wall_time_s"] == 3.5


def test_a_stopped_study_stops_the_cases_running_on_a_worker(stand_in):
    worker.run_case(payload("warm"))  # the runner started
    replies = {}
    running = threading.Thread(
        target=lambda: replies.update(hung=worker.run_case(payload("k1", "hang")))
    )
    running.start()
    deadline = time.monotonic() + 30.0
    while worker._RUNNING.get("k1") is None and time.monotonic() < deadline:  # in its runner
        running.join(0.01)
    assert worker.stop_cases(["k0", "k1", "k2"]) == ["k1"]
    running.join(30.0)
    assert replies["hung"]["status"] == "error"
    assert replies["hung"]["message"] == "the case's process died of signal SIGKILL"
    assert worker.stop_cases(["k1"]) == []


def test_a_case_stopped_while_its_runner_starts_does_not_run(stand_in, monkeypatch):
    class Stopped(worker.Runner):
        def __init__(self):
            assert worker.stop_cases(["k1"]) == ["k1"]  # its runner not yet there
            super().__init__()

    monkeypatch.setattr(worker, "Runner", Stopped)
    stopped = worker.run_case(payload("k1"))
    assert (stopped["status"], stopped["message"]) == ("error", "stopped before it ran")
    assert worker._STOPPED == set()
    assert worker._LIVE == set()  # the runner started for it ended, its folder removed


def test_a_runner_that_cannot_take_a_case_has_died(stand_in):
    runner_ = worker.Runner()
    os.killpg(runner_.process.pid, signal.SIGKILL)
    runner_.process.wait()
    with pytest.raises(worker.RunnerDiedError, match="^the case's process died of signal SIGKILL$"):
        runner_.run({"document": {"do": "run"}}, 5.0)


# -- the runner: one case -------------------------------------------------------------------------
class Run:
    """What ``run_scenario`` returns, as far as the runner reads it."""

    def __init__(self, stop=None, fell=False):
        self.stop = None if stop is None else SimpleNamespace(message=stop)
        self.metrics = {"fell": fell, "max_abs_psi_deg": 2.5}
        self.log = [SimpleNamespace(instance="plant", text=" converged \n")]
        self.columns = {"time": np.array([0.0, 0.002]), "steps": np.array([1, 2], dtype=np.int32)}


@pytest.fixture
def scenario_runs(monkeypatch):
    """``run_scenario`` replaced: a document's ``stop`` and ``fell`` say how the run ended;
    ``raise`` makes it fail.  The calls are recorded."""
    from pendulum3d.cosim import run

    calls = []

    def run_scenario(document, fmu_dir=None, write=True):
        calls.append((document, fmu_dir, write))
        if "raise" in document:
            raise ValueError(document["raise"])
        return Run(document.get("stop"), document.get("fell", False))

    monkeypatch.setattr(run, "run_scenario", run_scenario)
    return calls


@pytest.mark.parametrize(
    "document, status, message",
    [
        ({}, "ok", None),
        ({"stop": "psi beyond 30 deg", "fell": True}, "fell", "psi beyond 30 deg"),
        ({"stop": "doStep of controller failed"}, "error", "doStep of controller failed"),
    ],
)
def test_a_run_gives_its_status(scenario_runs, document, status, message):
    reply = runner.run_request({"document": document, "fmu_dir": "/fmus", "columns": False})
    assert (reply["status"], reply["message"]) == (status, message)
    assert reply["metrics"] == {"fell": bool(document.get("fell")), "max_abs_psi_deg": 2.5}
    assert reply["log"] == ["plant: converged"] and reply["run_time_s"] >= 0
    assert "columns" not in reply
    assert scenario_runs == [(document, "/fmus", False)]


def test_the_run_time_is_that_of_the_run(scenario_runs, monkeypatch):
    clock = iter([100.0, 102.5, 200.0, 201.25])
    monkeypatch.setattr(runner.time, "perf_counter", lambda: next(clock))
    assert runner.run_request({"document": {}, "fmu_dir": None})["run_time_s"] == 2.5
    failed = runner.run_request({"document": {"raise": "x"}, "fmu_dir": None})
    assert failed["run_time_s"] == 1.25


def test_an_orphaned_runner_exits_within_a_check(monkeypatch):
    """Its worker gone (its parent process changed): it exits at the next check, each
    ``PARENT_CHECK_S`` seconds."""
    parents, slept = iter([7, 7, 1]), []
    monkeypatch.setattr(runner.os, "getppid", lambda: next(parents))
    monkeypatch.setattr(runner.time, "sleep", slept.append)

    def exit_(code):
        raise SystemExit(code)

    monkeypatch.setattr(runner.os, "_exit", exit_)
    with pytest.raises(SystemExit) as exited:
        runner._exit_when_orphaned(7)
    assert exited.value.code == 1
    assert slept == [runner.PARENT_CHECK_S] * 2 and runner.PARENT_CHECK_S == 1.0


def test_a_run_that_fails_is_an_error_with_its_reason(scenario_runs):
    reply = runner.run_request({"document": {"raise": "no FMU Plant.fmu"}, "fmu_dir": None})
    assert reply | {"run_time_s": 0} == {
        "status": "error",
        "message": "ValueError: no FMU Plant.fmu",
        "metrics": None,
        "log": [],
        "run_time_s": 0,
    }


def test_the_runner_answers_each_case_until_its_pipe_closes(scenario_runs, monkeypatch):
    """The protocol: ready, then one reply per request, with the columns if asked for."""
    from pendulum3d.cosim import signals

    died_with, watching = [], []
    monkeypatch.setattr(signals, "die_with_parent", lambda: died_with.append(True))

    def watch(parent):
        watching.append((parent, threading.current_thread().daemon))

    monkeypatch.setattr(runner, "_exit_when_orphaned", watch)
    request_read, request_write = os.pipe()
    reply_read, reply_write = os.pipe()
    requests = Connection(request_write, readable=False)
    for document in ({}, {"stop": "fell", "fell": True}):
        requests.send_bytes(pickle.dumps({"document": document, "fmu_dir": "/f", "columns": True}))
    requests.close()
    previous = signal.getsignal(signal.SIGINT)
    try:
        runner.main([str(request_read), str(reply_write)])
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # Ctrl-C is the client's
    finally:
        signal.signal(signal.SIGINT, previous)
    replies = Connection(reply_read, writable=False)
    assert pickle.loads(replies.recv_bytes()) == {"ready": True}
    first, second = (pickle.loads(replies.recv_bytes()) for _ in range(2))
    assert (first["status"], second["status"], second["message"]) == ("ok", "fell", "fell")
    assert first["columns"] == {
        "time": ("<f8", np.array([0.0, 0.002]).tobytes()),
        "steps": ("<i4", np.array([1, 2], dtype=np.int32).tobytes()),
    }
    assert died_with == [True]
    assert watching == [(os.getppid(), True)]  # a daemon thread: the runner ends with the pipe


# -- the summary and the plots -------------------------------------------------------------------
def summary_records(study: spec.Study) -> list[dict]:
    """Canned records of a study's cases: a status and max |psi| per case, by index."""
    statuses = ["ok", "fell", "ok", "timeout", "error", "ok"]
    return [
        record(c.id, c.index, statuses[c.index % 6], controller=c.controller, values=c.values)
        for c in study.cases
    ]


def test_the_summary_counts_each_status_and_takes_the_balancing_cases(tmp_path):
    study = load(
        tmp_path,
        name="margins",
        description="Camera latency",
        controllers=["pid", "mrac"],
        vary={"camera.delay": [0.0, 0.01, 0.02], "plant.initial.psi_deg": [1.0]},
        metrics=["fell", "max_abs_psi_deg", "fall_time_s"],
    )
    records = summary_records(study)[::-1]  # in any order
    text = report.write_report(tmp_path, study, records, plot=False)
    summary = read_table(tmp_path / "summary.csv")
    assert list(summary[0]) == [
        "controller", "cases", "ok", "fell", "timeout", "error", "balanced_%",
        "camera.delay balanced", "plant.initial.psi_deg balanced", "median max_abs_psi_deg",
    ]  # fmt: skip
    # pid: cases 0 (ok), 2 (ok), 4 (error); mrac: 1 (fell), 3 (timeout), 5 (ok)
    assert [list(row.values()) for row in summary] == [
        ["pid", "3", "2", "0", "0", "1", "66.66666666666667", "0..0.01", "1..1", "2.5"],
        ["mrac", "3", "1", "1", "1", "0", "33.333333333333336", "0.02..0.02", "1..1", "6.5"],
    ]
    markdown = (tmp_path / "summary.md").read_text().splitlines()
    assert markdown[:3] == ["# margins: 6 cases", "", "Camera latency"]
    assert (
        markdown[4].startswith("| controller | cases | ok |")
        and markdown[5] == "|---|" * 1 + "---|" * 9
    )
    assert markdown[6] == "| pid | 3 | 2 | 0 | 0 | 1 | 66.67 | 0..0.01 | 1..1 | 2.5 |"
    lines = text.splitlines()
    assert lines[0].startswith("controller  cases  ok  fell")
    assert lines[1].split() == "pid 3 2 0 0 1 66.67 0..0.01 1..1 2.5".split()
    assert lines[2].endswith("6.5") and len({len(line) for line in lines}) == 1
    assert not list(tmp_path.glob("*.png"))


def test_the_summary_of_a_controller_that_never_balances(tmp_path):
    study = load(tmp_path, vary={"camera.delay": [0.0, 0.01]})
    records = [record(c.id, c.index, "fell", controller=c.controller) for c in study.cases]
    report.write_report(tmp_path, study, records, plot=False)
    row = read_table(tmp_path / "summary.csv")[0]
    assert row["balanced_%"] == "0.0" and row["camera.delay balanced"] == ""
    assert row["median max_abs_psi_deg"] == "" and row["median rms_psi_window_deg"] == ""
    markdown = (tmp_path / "summary.md").read_text().splitlines()[-1]
    assert markdown == "| state_feedback | 2 | 0 | 2 | 0 | 0 | 0 | - | - | - | - |"
    report.write_report(tmp_path, study, [], plot=False)  # none run yet
    row = read_table(tmp_path / "summary.csv")[0]
    assert (row["cases"], row["ok"], row["balanced_%"]) == ("0", "0", "")


def test_the_figures_and_keys_summarised(tmp_path):
    """The named metrics without bookkeeping (the default three if none are named); the
    key paths whose values are all numbers."""
    study = load(tmp_path, vary={"camera.delay": [0.0]})
    assert report.figures_of(study) == ["max_abs_psi_deg", "rms_psi_window_deg", "max_abs_V_x"]
    named = load(tmp_path, metrics=["fell", "steps", "rms_psi_window_deg", "lost_steps"])
    assert report.figures_of(named) == ["rms_psi_window_deg", "lost_steps"]
    study.grid["controller.design.R_diag"] = [[1.0, 2.0]]
    values = [{"camera.delay": 0.0, "controller.design.R_diag": [1.0, 2.0]}]
    assert report.numeric_keys(study, [{"values": v} for v in values]) == ["camera.delay"]
    assert report.numeric_keys(study, []) == []
    assert [report._fmt(v) for v in (None, math.nan, 0.123456, 7, "x")] == [
        "-",
        "-",
        "0.1235",
        "7",
        "x",
    ]
    assert report.aligned_table(["a", "bb"], [["xyz", "1"]]) == "a    bb\nxyz   1"
    assert report._file_name("controller.design.Q[0] / 2") == "controller.design.Q_0_2"  # a PNG's


SAMPLE_L = {"n": 2, "plant.l": {"uniform": [0.4, 0.6]}}


@pytest.mark.parametrize(
    "study, plots",
    [
        ({"vary": {"camera.delay": [0.0, 0.01]}}, ["metrics_vs_camera.delay.png"]),
        ({"vary": {"camera.mode": ["geometric", "image"]}}, []),  # no number to plot against
        ({"vary": {"camera.delay": [0.0, 0.01], "plant.l": [0.4, 0.5]}}, ["balance_map.png"]),
        ({"vary": {"camera.delay": [0.0], "plant.l": [0.5], "plant.M_B": [0.5]}}, []),
        (
            {"vary": {"camera.delay": [0.0]}, "sample": SAMPLE_L},
            ["balance_map.png", "success_rate.png", "distributions.png"],
        ),
        ({"sample": SAMPLE_L}, ["success_rate.png", "distributions.png"]),
        ({"sample": SAMPLE_L, "metrics": ["fell"]}, ["success_rate.png"]),
        (
            {"sample": {**SAMPLE_L, "camera.delay": {"uniform": [0.0, 0.01]}}},
            ["balance_map.png", "success_rate.png", "distributions.png"],
        ),
    ],
)
def test_the_plots_fit_the_shape_of_the_study(tmp_path, study, plots):
    loaded = load(tmp_path, controllers=["pid", "mrac"], **study)
    records = summary_records(loaded)
    written = report.plot_study(tmp_path, loaded, records)
    assert [path.name for path in written] == plots
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(plots)


# -- the engine on a Dask cluster in this process (its workers are threads) -----------------------
@pytest.fixture(scope="module")
def threads_cluster():
    """A Dask cluster of one worker with two threads, in this process: the address."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as cluster:
        yield cluster.scheduler_address


#: Set by the case that waits to be stopped, once it runs.
WAITING = threading.Event()
#: The task keys of the runs of the case that waits for a second study to run it too.
TWICE: list[str] = []
#: The last worker of a case whose every worker died.
LAST_WORKER = SimpleNamespace(address="tcp://127.0.0.1:40001")


def canned_case(payload: dict) -> dict:
    """In place of :func:`pendulum3d.cosim.study.worker.run_case`, by the case's delay:
    0.0 and 0.01 answer with the FMUs the worker found, 0.02 raises, 0.03 waits until
    :func:`~pendulum3d.cosim.study.worker.stop_cases` stops it, 0.01 first waits for it;
    0.04 ends as a case whose every worker died, 0.05 is cancelled on the cluster meanwhile
    (as by a restart of a shared scheduler), and 0.06 waits for a second run of itself."""
    delay = payload["document"]["camera"]["delay"]
    if delay == 0.02:
        raise RuntimeError("the worker's disk is full")
    if delay == 0.03:
        worker._RUNNING[payload["key"]] = None
        WAITING.set()
        deadline = time.monotonic() + 10.0  # not stopped: the test fails, not hangs
        while payload["key"] not in worker._STOPPED and time.monotonic() < deadline:
            time.sleep(0.01)
        worker._RUNNING.pop(payload["key"], None)
        worker._STOPPED.discard(payload["key"])
        return reply("error", "stopped")
    if delay == 0.04:  # what the client sees of it (the scheduler raises this)
        raise KilledWorker(payload["key"], LAST_WORKER, 3)
    if delay == 0.05:
        get_client().cancel([Future(payload["key"])], force=True)
        return reply("ok")
    if delay == 0.06:
        TWICE.append(payload["key"])
        deadline = time.monotonic() + 10.0  # run once only: the test fails, not hangs
        while len(TWICE) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        return reply("ok", runs=len(TWICE))
    if delay == 0.01:
        WAITING.wait(30.0)
    fmus = sorted(os.listdir(worker.fmu_folder(payload["ours"])))
    brought = {
        instance: worker.digest_of(worker._blob(digest).read_bytes())
        for instance, digest in payload["foreign"].items()
    }
    return reply(
        "ok", fmus=fmus, brought=brought, timeout_s=payload["timeout_s"], columns=payload["columns"]
    )


def test_the_engine_runs_each_case_on_the_cluster_with_the_fmus(
    tmp_path, cache, monkeypatch, threads_cluster, fmu_dir
):
    """Each case with our FMUs and the one it brings, stored on the worker; a case that
    failed on the worker, whose every worker died or that was cancelled on the cluster is
    an error of its own, with the reason, and the others run."""
    mine = build_all(fmu_dir, only=["Pid"])["Pid"].read_bytes()
    (tmp_path / "Mine.fmu").write_bytes(mine)
    base = base_scenario(tmp_path, controller={"fmu": "Mine.fmu", "name": "pid"})
    study = spec.load_study({"scenario": base, "vary": {"camera.delay": [0.0, 0.02, 0.04, 0.05]}})
    monkeypatch.setattr(sweep, "run_case", canned_case)
    monkeypatch.setattr(distributed, "LocalCluster", None)  # the scheduler given: none started
    replies = {}
    sweep.execute(study.cases, lambda case, r: replies.update({case.index: r}), timeout_s=7.0,
                  scheduler=threads_cluster, columns=True)  # fmt: skip
    assert sorted(replies) == [0, 1, 2, 3]
    ok = replies[0]
    assert ok["status"] == "ok" and ok["metrics"]["timeout_s"] == 7.0 and ok["metrics"]["columns"]
    assert ok["metrics"]["fmus"] == ["Camera.fmu", "Pendulum3D.fmu", "Reference.fmu"]
    assert ok["metrics"]["brought"] == {"controller": hashlib.sha256(mine).hexdigest()}
    assert replies[1] == sweep._lost("RuntimeError: the worker's disk is full")
    assert replies[1]["status"] == "error"
    died, key = replies[2], f"case-{study.cases[2].id}-"
    assert (died["status"], died["metrics"]) == ("error", None)
    assert died["message"].startswith(
        f"every worker that ran it died (Attempted to run task '{key}"
    )
    assert "on 4 different workers" in died["message"] and LAST_WORKER.address in died["message"]
    cancelled, key = replies[3], f"case-{study.cases[3].id}-"
    assert (cancelled["status"], cancelled["metrics"]) == ("error", None)
    assert cancelled["message"].startswith(f"FutureCancelledError: {key}")
    called = []
    sweep.execute([], lambda *a: called.append(a), timeout_s=1.0, scheduler="tcp://nowhere:1")
    assert called == []


@pytest.mark.parametrize(
    "stop, said",
    [
        (KeyboardInterrupt(), "interrupted (Ctrl-C)"),
        (signals.Terminated(signal.SIGTERM), "terminated (SIGTERM)"),
    ],
)
def test_a_stopped_engine_reports_the_running_cases_as_interrupted(
    tmp_path, cache, monkeypatch, threads_cluster, stop, said
):
    """Ctrl-C or SIGTERM after the first reply: the case running then is interrupted
    (stopped on its worker), the one not started yet is not reported, and the interrupt
    goes on.  No trajectories come back unless asked."""
    study = load(tmp_path, vary={"camera.delay": [0.01, 0.03, 0.0]})
    monkeypatch.setattr(sweep, "run_case", canned_case)
    WAITING.clear()
    replies = []

    def on_reply(case, r):
        columns = None if r["metrics"] is None else r["metrics"]["columns"]
        replies.append((case.values["camera.delay"], r["status"], r["message"], columns))
        if len(replies) == 1:
            raise stop

    with pytest.raises(type(stop)):
        sweep.execute(study.cases, on_reply, timeout_s=7.0, scheduler=threads_cluster)
    assert replies == [
        (0.01, "ok", None, False),
        (0.03, "interrupted", f"{said} while it ran; --resume runs it again", None),
    ]


def test_two_studies_at_once_on_one_cluster_each_run_their_cases(
    tmp_path, cache, monkeypatch, threads_cluster
):
    """A cluster given by --scheduler serves two studies at once (two users, a sweep and a
    compare): a case that both run runs once for each."""
    study = load(tmp_path, vary={"camera.delay": [0.06]})
    monkeypatch.setattr(sweep, "run_case", canned_case)
    TWICE.clear()
    replies = []

    def run_study():
        sweep.execute(study.cases, lambda case, r: replies.append(r), timeout_s=7.0,
                      scheduler=threads_cluster)  # fmt: skip

    other = threading.Thread(target=run_study)
    other.start()
    deadline = time.monotonic() + 30.0
    while not TWICE and time.monotonic() < deadline:  # the other study's case runs
        other.join(0.01)
    run_study()
    other.join(30.0)
    assert [(r["status"], r["metrics"]["runs"]) for r in replies] == [("ok", 2), ("ok", 2)]
    assert len(set(TWICE)) == 2


def test_the_engine_runs_on_a_local_cluster_of_the_workers_asked(
    tmp_path, cache, monkeypatch, threads_cluster
):
    """``--workers`` without ``--scheduler``: the local cluster's size (a cluster in this
    process stands in for it)."""
    asked, given = [], sweep.dask_client

    @contextmanager
    def local_cluster(workers, scheduler):
        asked.append((workers, scheduler))
        with given(scheduler=threads_cluster) as client:
            yield client

    monkeypatch.setattr(sweep, "dask_client", local_cluster)
    monkeypatch.setattr(sweep, "run_case", canned_case)
    study = load(tmp_path, vary={"camera.delay": [0.0]})
    replies = []
    sweep.execute(study.cases, lambda case, r: replies.append(r), timeout_s=7.0, workers=3)
    assert asked == [(3, None)] and [r["status"] for r in replies] == ["ok"]


def test_a_scheduler_that_cannot_be_reached_is_a_command_line_error():
    with pytest.raises(ScenarioError) as caught, sweep.dask_client(scheduler="nowhere://x"):
        pass
    assert str(caught.value).startswith(
        "command line: --scheduler: 'nowhere://x' is not allowed: a running Dask scheduler ("
    )


def test_a_local_cluster_has_one_single_threaded_worker_process_per_core(monkeypatch):
    """pythonfmu FMUs share their process's interpreter: one case per process; the
    cluster and its client are closed when the study leaves them."""
    made = []

    class Closable:
        def __init__(self, *args, **options):
            self.args, self.options, self.closed = args, options, False
            made.append(self)

        def close(self):
            self.closed = True

    monkeypatch.setattr(distributed, "LocalCluster", Closable)
    monkeypatch.setattr(distributed, "Client", Closable)
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    with sweep.dask_client() as client:
        cluster = made[0]
        assert client.args == (cluster,) and not cluster.closed
    assert cluster.options["n_workers"] == 6 and cluster.options["threads_per_worker"] == 1
    assert cluster.options["processes"] is True
    assert cluster.options["dashboard_address"] == ":0"  # a free port
    assert cluster.closed and client.closed
    with sweep.dask_client(workers=3):
        assert made[-2].options["n_workers"] == 3
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    with sweep.dask_client():
        assert made[-2].options["n_workers"] == 1
    with sweep.dask_client(scheduler="tcp://cluster:8786") as client:
        assert client.args == ("tcp://cluster:8786",) and client.options == {"timeout": 30.0}
    assert client.closed


def test_stopping_asks_every_worker_and_keeps_the_study_order():
    cases = {"k1": "first", "k2": "second", "k3": "third"}
    asked = []

    def run(function, keys):  # Client.run: the function on every worker, by address
        asked.append((function, keys))
        return {"w1": ["k3"], "w2": ["k1"]}

    assert sweep._stop_running(SimpleNamespace(run=run), cases) == ["first", "third"]
    assert asked == [(worker.stop_cases, ["k1", "k2", "k3"])]

    def gone(function, keys):
        raise OSError("the worker is gone")

    assert sweep._stop_running(SimpleNamespace(run=gone), cases) == []
