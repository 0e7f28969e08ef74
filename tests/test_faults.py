"""Faults during a run and FMUs from elsewhere: clear answers, nothing computed lost."""

from __future__ import annotations

import csv
import json
import shutil
import signal
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import yaml

from pendulum3d.cosim import master as master_module
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.master import Connection, InstanceSpec, Master
from pendulum3d.cosim.results import MARKER
from pendulum3d.cosim.scenario import ScenarioError, load_scenario

from .conftest import SCENARIOS

SHORT = {"stop_time": 0.5}


def _regulation(**changes) -> dict:
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(changes)
    document["camera"]["mode"] = "geometric"
    return document


def _write(tmp_path, document, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document))
    return path


# -- FMUs that fail ----------------------------------------------------------------------------
def _hold_system(test_fmus, **hold):
    return Master(
        [
            InstanceSpec("source", test_fmus["RampSource"]),
            InstanceSpec("hold", test_fmus["SampleHold"], hold),
        ],
        [Connection("source.y", "hold.u")],
        step=0.001,
        output_interval=0.001,
    )


def test_slave_that_raises_stops_with_its_message(test_fmus):
    result = _hold_system(test_fmus, raise_at=0.005).run(0.02)
    assert result.stop.kind == "fmu_error"
    assert result.stop.time == pytest.approx(0.005)
    # the binary reports the exception as fmi2Error, with the line of the FMU's file
    assert "fmi2DoStep returned fmi2Error at t = 0.005 s" in result.stop.message
    assert "RuntimeError: sample-and-hold broke" in result.stop.message
    assert "(sample_hold_fmu_" in result.stop.message  # the shell, named after its build
    assert ".py, line 28, in do_step)" in result.stop.message
    assert result.columns["time"][-1] == pytest.approx(0.005)  # kept up to the fault


def test_discard_is_a_failure(test_fmus, monkeypatch):
    """fmi2Discard ends the run like fmi2Error."""
    original = master_module.FmuInstance

    class Discarding(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            if self.name == "hold":
                real = self.do_step_function
                self.do_step_function = lambda c, t, h, flag: (
                    2 if t >= 0.0075 else real(c, t, h, flag)
                )

    monkeypatch.setattr(master_module, "FmuInstance", Discarding)
    result = _hold_system(test_fmus).run(0.02)
    assert result.stop.kind == "fmu_error"
    assert "fmi2DoStep returned fmi2Discard at t = 0.008" in result.stop.message


# -- a fallen pendulum is a result ----------------------------------------------------------
def test_fallen_pendulum_exit_0_with_warning_and_results(tmp_path, capsys):
    document = _regulation(stop_time=5.0, fall_limit_deg=10.0)
    document["controller"]["name"] = "state_feedback"
    document["plant"]["initial"] = {"psi_deg": 8.0}
    document["plant"]["V_limit"] = 0.5  # far too little voltage to catch 8 deg
    out = tmp_path / "out"
    assert main(["run", str(_write(tmp_path, document)), "--out", str(out), "--no-plot"]) == 0
    error = capsys.readouterr().err
    assert "warning: the pendulum fell at t = " in error
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fell"] is True and 0.0 < metrics["fall_time_s"] < 5.0
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    assert table[-1, 0] == pytest.approx(metrics["fall_time_s"])
    assert abs(np.degrees(table[-1, 1])) > 10.0  # plant.psi past the limit


# -- Ctrl-C, SIGTERM, SIGHUP -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("signum", "code", "reason", "text"),
    [
        (signal.SIGINT, 130, "interrupted", "interrupted (Ctrl-C) at t = "),  # the next safe point
        (signal.SIGTERM, 143, "terminated", "terminated (SIGTERM): "),  # at once
        (signal.SIGHUP, 129, "hangup", "hangup (SIGHUP): "),
    ],
)
def test_a_signal_keeps_the_results_and_exits_128_plus_it(
    tmp_path, processes, hangup_by_default, signum, code, reason, text
):
    """The signal once the loop runs (its first ``--progress`` line): the rows so far in
    the swapped-in folder, one line on stderr, 128 + the signal, no process left."""
    path = _write(tmp_path, _regulation(stop_time=1200.0))  # minutes of wall time
    out = tmp_path / "out"
    command = [sys.executable, "-m", "pendulum3d.cosim", "run", str(path), "--out", str(out)]
    process = subprocess.Popen(
        [*command, "--no-plot", "--progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen = []
    for line in process.stderr:  # the first progress line: one simulated second recorded
        seen.append(line)
        if line.startswith("regulation/state_feedback: t = "):
            break
    assert seen and seen[-1].startswith("regulation/state_feedback: t = "), "".join(seen)
    process.send_signal(signum)
    _, error = process.communicate(timeout=120)
    assert process.returncode == code, error
    said = [line for line in error.splitlines() if not line.startswith("regulation/")]
    assert len(said) == 1 and said[0].startswith(f"cosim run: error: {text}"), error
    assert said[0].endswith("; results up to then are kept")
    metrics = json.loads((out / "metrics.json").read_text())
    assert not metrics["completed"] and metrics["stop_reason"] == reason
    assert 0.0 < metrics["simulated_time_s"] < 1200.0
    assert metrics["stop_message"] in said[0]
    with open(out / "results.csv", newline="") as file:
        rows = list(csv.reader(file))
    assert len(rows) > 2 and all(len(row) == len(rows[0]) for row in rows)  # none truncated
    assert float(rows[-1][0]) <= metrics["simulated_time_s"] + 1e-9
    # every 10 ms up to then: the last row at most one interval (and the rounding of
    # simulated_time_s, steps x 1 ms) before the instant the signal stopped the loop
    assert float(rows[-1][0]) >= metrics["simulated_time_s"] - 0.01 - 1e-9
    assert (out / MARKER).is_file() and not list(tmp_path.glob(".out.*"))  # swapped in
    assert processes.wait_until_gone(10.0) == []


# -- output folders ----------------------------------------------------------------------------
def test_rerun_replaces_a_previous_run(tmp_path):
    path = _write(tmp_path, _regulation(**SHORT))
    out = tmp_path / "out"
    for _ in range(2):
        assert main(["run", str(path), "--out", str(out), "--no-plot"]) == 0
    assert (out / MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "scenario.yaml"]


def test_refuses_a_folder_with_foreign_files(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.docx").write_text("precious")
    path = _write(tmp_path, _regulation(**SHORT))
    assert main(["run", str(path), "--out", str(out), "--no-plot"]) == 2
    assert "holds files that no cosim run wrote" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["thesis.docx"]


# -- FMUs from elsewhere --------------------------------------------------------------------------
def _with_fmu(tmp_path, fmu) -> dict:
    document = _regulation(**SHORT)
    document["controller"]["fmu"] = str(fmu)
    return document


def _zip(path, members: dict[str, str]):
    with zipfile.ZipFile(path, "w") as archive:
        for name, text in members.items():
            archive.writestr(name, text)
    return path


@pytest.mark.parametrize(
    "members, allowed",
    [
        ({"readme.txt": "hello"}, "no modelDescription.xml"),
        ({"modelDescription.xml": "<fmiModelDescription"}, "malformed modelDescription.xml"),
        ({"modelDescription.xml": "<a/>", "../../evil.sh": "rm -rf"}, "escapes the FMU"),
        ({"modelDescription.xml": "<a/>", "/etc/passwd": "x"}, "escapes the FMU"),
    ],
)
def test_bad_fmu_archives_are_rejected_before_extraction(tmp_path, members, allowed):
    fmu = _zip(tmp_path / "Other.fmu", members)
    with pytest.raises(ScenarioError, match=allowed) as raised:
        load_scenario(_with_fmu(tmp_path, fmu))
    assert "controller.fmu" in str(raised.value)
    assert not (tmp_path.parent / "evil.sh").exists()


def test_fmu_without_the_controller_interface_is_rejected(tmp_path, fmu_dir):
    from pendulum3d.cosim.build import build_fmu

    reference = build_fmu("Reference", fmu_dir)
    foreign = shutil.copy(reference, tmp_path / "NotAController.fmu")
    with pytest.raises(ScenarioError, match="a Real input 'psi'"):
        load_scenario(_with_fmu(tmp_path, foreign))


def test_foreign_fmu_with_our_interface_runs(tmp_path, fmu_dir):
    from pendulum3d.cosim.build import build_fmu
    from pendulum3d.cosim.run import run_scenario

    ours = build_fmu("StateFeedback", fmu_dir)
    foreign = shutil.copy(ours, tmp_path / "Copied.fmu")
    document = _with_fmu(tmp_path, foreign)
    result = run_scenario(document, write=False)
    assert result.stop is None and result.metrics["max_abs_psi_deg"] < 5.0
    # an override reaches the foreign FMU: without its psi gain the pendulum falls
    document["controller"]["K[1,1]"] = 0.0  # validated against the FMU's own description
    document["fall_limit_deg"] = 5.0
    result = run_scenario(document, write=False)
    assert result.scenario.components["controller"].start_values["K[1,1]"] == 0.0
    assert result.metrics["fell"] is True
    document["controller"]["K[9,9]"] = 1.0
    with pytest.raises(ScenarioError, match=r"controller.K\[9,9\].*unknown key"):
        load_scenario(document)


def test_regulator_on_a_circle_warns(capsys):
    document = yaml.safe_load((SCENARIOS / "circle_ramp.yaml").read_text())
    document.update(stop_time=0.2)
    document["camera"]["mode"] = "geometric"
    from pendulum3d.cosim.run import run_scenario

    run_scenario(document, controller="state_feedback", write=False)
    assert "'state_feedback' is a regulation controller but the reference is a tracking" in (
        capsys.readouterr().err
    )


def test_errors_reach_a_process_pool_intact(fmu_dir):
    """Bad input and an FMU that refuses its parameters raise in a worker process (a process
    pool, or Dask, which pickle what a task raised) as they would in this one."""
    from concurrent.futures import ProcessPoolExecutor

    from pendulum3d.cosim.fmi import FmuError
    from pendulum3d.cosim.run import run_scenario

    bad = _regulation(stop_time=-1.0)
    refused = _regulation(stop_time=0.1)  # mpc predicts over its own camera delay only
    refused["camera"]["delay"] = 0.024
    refused["controller"] = {"name": "mpc", "predict": True}
    with ProcessPoolExecutor(1) as pool:
        for document, error, text in (
            (bad, ScenarioError, "stop_time: -1.0 is not allowed"),
            (refused, FmuError, "controller: fmi2ExitInitializationMode returned fmi2Error"),
        ):
            with pytest.raises(error, match=text) as here:
                run_scenario(document, fmu_dir=fmu_dir, write=False)
            with pytest.raises(error, match=text) as there:
                pool.submit(run_scenario, document, fmu_dir=fmu_dir, write=False).result()
            assert vars(there.value) == vars(here.value)  # key, value, ...; call, status, ...
