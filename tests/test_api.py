"""The Python API (``import pendulum3d as p3d``): the numbers of the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

import pendulum3d as p3d
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.kernels import KERNELS, applies
from pendulum3d.cosim.results import mat_blocks, matlab_name
from pendulum3d.cosim.scenario import ScenarioError

from .conftest import SCENARIOS
from .test_session import assert_bit_identical

#: metrics.json entries that are timings, not results.
TIMINGS = ("wall_time_s", "realtime_factor")


def cosim_run(tmp_path, document: dict, *options: str) -> tuple[dict, dict]:
    """``cosim run`` of ``document``: its results.mat columns (by our names) and metrics."""
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plot", *options]) == 0
    columns = next(mat_blocks(out / "results.mat", None, None))
    return columns, json.loads((out / "metrics.json").read_text())


def results(run) -> tuple[dict, dict]:
    columns = {  # results.mat's struct fields: instance.variable with a MATLAB name
        ".".join([*name.split(".", 1)[:-1], matlab_name(name.split(".", 1)[-1])]): values
        for name, values in run.columns.items()
    }
    return columns, {k: v for k, v in run.metrics.items() if k not in TIMINGS}


def test_import_pendulum3d_is_light_and_pins_the_kernels_first():
    code = (
        "import os, sys; import pendulum3d as p3d; "
        "print(sorted(m for m in ('numpy', 'pendulum3d.cosim.master', 'fmpy', 'gymnasium') "
        "if m in sys.modules), os.environ.get('OPENBLAS_CORETYPE'), p3d.__all__)"
    )
    environment = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS")}
    shown = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=environment
    ).stdout.split(" ", 2)
    assert shown[0] == "[]"
    assert shown[1] == (KERNELS if applies() else "None")
    assert shown[2].strip() == "['Run', 'design', 'session', 'simulate', 'sweep']"


def test_simulate_with_keys_equals_cosim_run_of_that_scenario_to_the_last_bit(tmp_path):
    """The issue's example, 2 s: a shipped name, an id, the stop time and a section's key."""
    run = p3d.simulate("circle_ramp", controller="mpc", stop_time=2.0, camera={"delay": 0.016})
    document = yaml.safe_load((SCENARIOS / "circle_ramp.yaml").read_text())
    document["camera"]["delay"] = 0.016
    columns, metrics = cosim_run(tmp_path, document, "--controller", "mpc", "--stop-time", "2")
    ours, our_metrics = results(run)
    assert_bit_identical(columns, ours)
    assert our_metrics == {k: v for k, v in metrics.items() if k not in TIMINGS}
    assert run.metrics["controller"] == "mpc" and run.metrics["completed"]
    assert run.scenario.components["camera"].start_values["delay"] == 0.016
    assert run.columns["time"][-1] == pytest.approx(2.0) and run.columns["time"].size == 201


def test_a_name_a_path_and_a_dict_give_the_same_run():
    by_name = p3d.simulate("regulation", stop_time=0.5, plant={"initial": {"psi_deg": 1.0}})
    by_path = p3d.simulate(
        SCENARIOS / "regulation.yaml", stop_time=0.5, plant={"initial": {"psi_deg": 1.0}}
    )
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["plant"]["initial"] = {"psi_deg": 1.0}
    by_dict = p3d.simulate(document, stop_time=0.5)
    assert_bit_identical(by_name.columns, by_path.columns)
    assert_bit_identical(by_name.columns, by_dict.columns)
    assert by_name.columns["plant.psi"][0] == pytest.approx(np.radians(1.0))
    assert by_name.columns["plant.vartheta"][0] == 0.0  # the section was replaced's key


@pytest.mark.parametrize(
    "scenario, keys, message",
    [
        ("regulation", {"camera": {"dleay": 0.016}}, "camera.dleay"),
        ("regulation", {"controller": "lqr"}, "--controller: 'lqr' is not allowed"),
        ("regulation", {"stop_time": -1.0}, "--stop-time"),
        ("no_such_scenario", {}, "no_such_scenario"),
    ],
)
def test_bad_keys_raise_one_scenario_error_naming_them(scenario, keys, message):
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(")) as raised:
        p3d.simulate(scenario, **keys)
    assert "\n" not in str(raised.value)


def test_the_result_as_dataframe_figure_and_files(tmp_path):
    run = p3d.simulate("regulation", stop_time=0.3)
    frame = run.to_dataframe()
    assert frame.index.name == "time" and frame.shape == (31, len(run.columns) - 1)
    assert frame["plant.psi"].to_numpy().tobytes() == run.columns["plant.psi"].tobytes()
    figure = run.plot()
    assert len(figure.axes) == 3 and len(figure.axes[0].lines) == 4
    out = run.save(tmp_path / "saved")
    written = sorted(p.name for p in out.iterdir())
    assert {"results.csv", "results.mat", "metrics.json", "scenario.yaml"} <= set(written)
    assert any(name.endswith(".png") for name in written)
    assert json.loads((out / "metrics.json").read_text())["steps"] == 300
    saved = next(mat_blocks(out / "results.mat", None, None))
    assert_bit_identical(saved, results(run)[0])
    assert repr(run).startswith("<Run regulation/state_feedback: 0.3 s completed")


def test_design_returns_the_gains_of_cosim_design_and_takes_weights(capsys):
    assert main(["design", "robust_tracking", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)["robust_tracking"]
    gains = p3d.design("robust_tracking")
    assert sorted(gains) == sorted(printed)
    for name, value in gains.items():
        assert np.asarray(value, dtype=float).tolist() == printed[name], name
    heavier = p3d.design("robust_tracking", R_diag=(0.04, 0.04))
    assert np.abs(heavier["K_x"]).max() < np.abs(gains["K_x"]).max()  # dearer voltage: lower gain
    assert heavier["L"].tobytes() == gains["L"].tobytes()  # the estimator is not weighted by R
    with pytest.raises(ValueError, match="controller 'lqr': one of pid, state_feedback"):
        p3d.design("lqr")


def test_sweep_returns_the_cases_table_of_cosim_sweep(tmp_path):
    study = {
        "scenario": str(SCENARIOS / "regulation.yaml"),
        "controllers": ["state_feedback", "pid"],
        "stop_time": 0.5,
        "vary": {"camera.delay": [0.008, 0.016]},
        "metrics": ["fell", "max_abs_psi_deg", "rms_psi_window_deg"],
    }
    rows = p3d.sweep(study, tmp_path / "api", workers=1)
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "cli"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--no-plot"]) == 0
    lines = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    assert [row["case_id"] for row in rows] == [line["case_id"] for line in lines]
    assert len(rows) == 4 and list(rows[0])[:3] == ["case_id", "camera.delay", "controller"]
    for row, line in zip(rows, lines, strict=True):
        assert row["camera.delay"] == line["values"]["camera.delay"]
        for name in study["metrics"]:
            assert row[name] == line["metrics"][name], name
    assert {row["status"] for row in rows} <= {"ok", "fell"}
