"""``cosim sweep``: study files, their cases, the table, timeouts, Ctrl-C and --resume."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import yaml
from scipy import stats

from pendulum3d.cosim.cli import main
from pendulum3d.cosim.results import OutputError
from pendulum3d.cosim.study import spec
from pendulum3d.cosim.study.table import CSV, JSONL, CaseTable, columns

from .conftest import SCENARIOS

#: Columns that are timings, not results.
TIMINGS = ("wall_time_s",)


def base_scenario(tmp_path, stop_time=1.0, **sections) -> str:
    """regulation.yaml with the geometric camera (fast), written into ``tmp_path``."""
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["stop_time"] = stop_time
    document["camera"]["mode"] = "geometric"
    for name, values in sections.items():
        document[name] = {**document.get(name, {}), **values}
    path = tmp_path / "base.yaml"
    path.write_text(yaml.safe_dump(document))
    return str(path)


def write_study(tmp_path, document, name="study.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def read_table(path) -> list[dict]:
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


def cosim_run_metrics(document: dict, folder) -> dict:
    """metrics.json of ``cosim run`` on a case's scenario document."""
    folder.mkdir(parents=True)
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(document))
    code = main(["run", str(path), "--out", str(folder / "out"), "--no-plot"])
    assert code == 0
    return json.loads((folder / "out" / "metrics.json").read_text())


def assert_rows_equal_cosim_run(out, tmp_path, metrics):
    """Every run's metrics are those of ``cosim run`` on its scenario, to the last bit."""
    rows = {row["case_id"]: row for row in read_table(out / CSV)}
    records = [json.loads(line) for line in (out / JSONL).read_text().splitlines()]
    assert len(rows) == len(records)
    for record in records:
        if record["metrics"] is None:  # a case that hung: no run to compare
            continue
        expected = cosim_run_metrics(record["scenario"], tmp_path / f"run-{record['case_id']}")
        row = rows[record["case_id"]]
        for name in metrics:
            value = expected[name]
            assert row[name] == ("" if value is None else str(value)), (name, record["values"])
        assert record["metrics"] | {"wall_time_s": 0, "realtime_factor": 0} == expected | {
            "wall_time_s": 0,
            "realtime_factor": 0,
        }


# -- study files -------------------------------------------------------------------------------
def test_range_and_grid_make_the_product_of_the_lists(tmp_path):
    study = spec.load_study(
        {
            "scenario": base_scenario(tmp_path),
            "controllers": ["pid", "state_feedback"],
            "vary": {
                "camera.delay": {"start": 0.0, "stop": 0.048, "step": 0.002},
                "plant.initial.psi_deg": [1.0, 2.0],
            },
        }
    )
    delays = study.grid["camera.delay"]
    assert len(delays) == 25 and delays[3] == 0.006 and delays[-1] == 0.048  # decimal values
    assert len(study.cases) == 25 * 2 * 2
    case = study.cases[-1]
    assert case.document["camera"]["delay"] == 0.048
    assert case.document["plant"]["initial"]["psi_deg"] == 2.0
    assert case.scenario.components["plant"].start_values["psi_0"] == np.radians(2.0)
    assert case.document["controller"]["name"] == case.controller == "state_feedback"
    assert len({c.id for c in study.cases}) == len(study.cases)


def test_case_ids_hash_the_resolved_scenario():
    document = {"a": 1.0, "b": {"c": [1, 2]}}
    assert spec.case_hash(document) == spec.case_hash({"b": {"c": [1, 2]}, "a": 1.0})
    assert spec.case_hash(document) != spec.case_hash({"a": 1.0 + 1e-15, "b": {"c": [1, 2]}})


def test_random_samples_follow_their_distributions():
    sampled = {"plant.l": ("uniform", 0.35, 0.65), "plant.M_B": ("normal", 0.1, 0.01)}
    draws = spec._draw(sampled, 4000, seed=1)
    lengths = np.array([d["plant.l"] for d in draws])
    masses = np.array([d["plant.M_B"] for d in draws])
    assert stats.kstest(lengths, stats.uniform(0.35, 0.30).cdf).pvalue > 1e-3
    assert stats.kstest(masses, stats.norm(0.1, 0.01).cdf).pvalue > 1e-3
    assert abs(np.corrcoef(lengths, masses)[0, 1]) < 4.0 / np.sqrt(4000)  # independent
    assert spec._draw(sampled, 5, seed=1) == draws[:5]  # the seed fixes them, whatever n
    assert spec._draw(sampled, 5, seed=2) != draws[:5]


def test_samples_combine_with_the_grid(tmp_path):
    study = spec.load_study(
        {
            "scenario": base_scenario(tmp_path),
            "vary": {"camera.delay": [0.008, 0.016]},
            "sample": {"n": 3, "seed": 4, "plant.l": {"uniform": [0.4, 0.6]}},
        }
    )
    assert [c.controller for c in study.cases] == ["state_feedback"] * 6  # the base's
    pairs = [(c.values["camera.delay"], c.values["plant.l"]) for c in study.cases]
    lengths = sorted({length for _, length in pairs})
    assert len(lengths) == 3 and all(0.4 <= v <= 0.6 for v in lengths)
    assert sorted(pairs) == sorted((d, v) for d in (0.008, 0.016) for v in lengths)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"vary": {"plant.l": [0.5, 20.0]}}, "vary.plant.l: 20.0 is not allowed: a number in"),
        ({"vary": {"plant.lenght": [0.5]}}, "vary.plant.lenght: 0.5 is not allowed: unknown key"),
        ({"vary": {"camera.delay": {"start": 0, "stop": 0.01, "step": 0.003}}}, "vary.camera."),
        ({"sample": {"n": 2, "plant.l": {"normal": [0.5, 0.0]}}}, "a standard deviation > 0"),
        ({"sample": {"n": 2, "plant.l": {"gauss": [0.5, 0.1]}}}, "{uniform: [low, high]}"),
        ({"sample": {"n": 0, "plant.l": {"uniform": [0.4, 0.6]}}}, "sample.n: 0 is not allowed"),
        ({"controllers": ["pid", "lqr"]}, "controllers: 'lqr' is not allowed: one of pid"),
        ({"metrics": ["fell", "max_psi"]}, "metrics: 'max_psi' is not allowed: unknown key"),
        ({"varry": {}}, "varry: 'varry' is not allowed: unknown key; did you mean 'vary'?"),
        ({"scenario": "nowhere.yaml"}, "nowhere.yaml: no such file"),
        ({"stop_time": 1.0005}, "stop_time: 1.0005 is not allowed: a whole multiple of step"),
    ],
)
def test_bad_studies_exit_2_with_one_line_before_anything_runs(tmp_path, capsys, change, message):
    document = {"scenario": base_scenario(tmp_path), "vary": {"camera.delay": [0.008]}}
    path = write_study(tmp_path, {**document, **change})
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("cosim sweep: error: ") and "\n" not in error
    assert message in error
    assert not out.exists()


def test_an_error_of_the_base_scenario_names_the_base_file(tmp_path, capsys):
    base = base_scenario(tmp_path, camera={"mode": "photo"})
    path = write_study(tmp_path, {"scenario": "base.yaml", "vary": {"camera.delay": [0.008]}})
    assert main(["sweep", str(path)]) == 2
    assert f"{base}: camera.mode: 'photo' is not allowed: one of" in capsys.readouterr().err


# -- the table ---------------------------------------------------------------------------------
def _record(case_id, index, delay):
    return {
        "case_id": case_id,
        "index": index,
        "controller": "pid",
        "values": {"camera.delay": delay},
        "status": "ok",
        "message": None,
        "metrics": {"fell": False, "max_abs_psi_deg": 1.5 + index},
        "wall_time_s": 0.25,
        "scenario": {},
    }


def test_a_row_cut_short_is_dropped_and_the_rest_kept(tmp_path):
    header = columns(["camera.delay"], ["fell", "max_abs_psi_deg"])
    table = CaseTable(tmp_path / "s", header, resume=False)
    for i in range(3):
        table.append(_record(f"id{i}", i, 0.002 * i))
    table.close()
    with open(tmp_path / "s" / CSV, "a") as file:  # a kill in the middle of a row
        file.write("id3,0.006,pid,o")
    with open(tmp_path / "s" / JSONL, "a") as file:
        file.write('{"case_id": "id3", "ind')
    with pytest.raises(OutputError, match="pass --resume"):
        CaseTable(tmp_path / "s", header, resume=False)
    resumed = CaseTable(tmp_path / "s", header, resume=True)
    assert list(resumed.records) == ["id0", "id1", "id2"]
    resumed.close()
    rows = read_table(tmp_path / "s" / CSV)
    assert [row["max_abs_psi_deg"] for row in rows] == ["1.5", "2.5", "3.5"]
    assert rows[1]["camera.delay"] == "0.002" and rows[1]["message"] == ""
    with pytest.raises(OutputError, match="not this study's"):
        CaseTable(tmp_path / "s", columns(["plant.l"], ["fell"]), resume=True)


def _held_open(folder: Path) -> list[str]:
    """The names of the files in ``folder`` that this process holds open."""
    held = psutil.Process().open_files()
    return sorted(Path(file.path).name for file in held if Path(file.path).parent == folder)


@pytest.mark.parametrize("end", ["finish", "close"])
def test_a_table_ended_holds_none_of_its_files_open(tmp_path, end):
    """Finished, or closed as a study stopped by Ctrl-C leaves it: no file of the study
    folder stays open (a notebook that runs study after study keeps no descriptor)."""
    header = columns(["camera.delay"], ["fell", "max_abs_psi_deg"])
    table = CaseTable(tmp_path / "s", header, resume=False)
    table.append(_record("id0", 0, 0.0))
    assert _held_open(tmp_path / "s") == [CSV, JSONL]
    table.finish(["id0"]) if end == "finish" else table.close()
    assert _held_open(tmp_path / "s") == []
    table.close()  # a second close, as run_study's after finish: nothing left to close
    assert [row["case_id"] for row in read_table(tmp_path / "s" / CSV)] == ["id0"]


def test_a_folder_with_other_files_is_refused(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.docx").write_text("precious")
    with pytest.raises(OutputError, match="holds files that no study wrote"):
        CaseTable(tmp_path / "mine", columns([], ["fell"]), resume=True)


# -- running -----------------------------------------------------------------------------------
METRICS = ["fell", "fall_time_s", "max_abs_psi_deg", "rms_psi_window_deg", "max_abs_V_x"]


def test_rows_equal_cosim_run_and_a_hanging_fmu_times_out(tmp_path, hang_fmu, capsys, monkeypatch):
    """A local cluster of two workers; one controller whose doStep never returns. The
    runners, each ended by SIGKILL (a timeout, the study's end), leave no temporary file."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))  # the workers' and their runners'
    (tmp_path / "Hang.fmu").write_bytes(hang_fmu.read_bytes())
    base_scenario(tmp_path, stop_time=1.0, controller={"fmu": "Hang.fmu"})
    path = write_study(
        tmp_path,
        {
            "scenario": "base.yaml",
            "vary": {"controller.hang_at": [-1.0, 0.25], "camera.delay": [0.008, 0.016]},
            "metrics": METRICS,
            "timeout_s": 10.0,
        },
    )
    out = tmp_path / "out"
    started = time.perf_counter()
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--no-plot"]) == 0
    assert time.perf_counter() - started < 120.0  # the hangs were ended, not waited for
    rows = read_table(out / CSV)
    assert [(r["controller.hang_at"], r["status"]) for r in rows] == [
        ("-1.0", "fell"),  # zero voltages: the pendulum falls, a result
        ("-1.0", "fell"),
        ("0.25", "timeout"),
        ("0.25", "timeout"),
    ]
    assert all("no answer within 10 s" in r["message"] for r in rows[2:])
    assert all(r[name] == "" for r in rows[2:] for name in METRICS)
    summary = read_table(out / "summary.csv")
    assert (summary[0]["fell"], summary[0]["timeout"], summary[0]["ok"]) == ("2", "2", "0")
    assert "timeout" in capsys.readouterr().out
    # each runner's FMU extractions went to a folder of its own, removed: only the
    # workers' FMU cache is left (and Dask's scratch space)
    left = sorted(path.name for path in scratch.iterdir() if path.name != "dask-scratch-space")
    assert left == [f"pendulum3d-sweep-{os.getuid()}"]
    assert_rows_equal_cosim_run(out, tmp_path, METRICS)


def test_a_case_whose_process_dies_is_an_error_and_the_next_runs(tmp_path, hang_fmu):
    (tmp_path / "Hang.fmu").write_bytes(hang_fmu.read_bytes())
    base_scenario(tmp_path, stop_time=1.0, controller={"fmu": "Hang.fmu"})
    path = write_study(
        tmp_path,
        {"scenario": "base.yaml", "vary": {"controller.crash_at": [0.25, -1.0]}},
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--no-plot"]) == 0
    rows = read_table(out / CSV)
    assert [r["status"] for r in rows] == ["error", "fell"]  # one worker: one after the other
    assert rows[0]["message"] == "the case's process died of signal SIGKILL"


def _sweep_process(study, out, *extra):
    """``cosim sweep`` in a process that ignores SIGINT until the command starts, as a
    background job of a script does (the command must take Ctrl-C itself, as `cosim run`)."""
    arguments = ["sweep", str(study), "--out", str(out), "--workers", "2", "--no-plot", *extra]
    code = (
        "import runpy, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        f"sys.argv = ['cosim', *{arguments!r}]\n"
        "runpy.run_module('pendulum3d.cosim', run_name='__main__', alter_sys=True)\n"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _without_timings(path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMINGS} for row in read_table(path)]


@pytest.mark.parametrize(("signum", "code", "said"), [
    (signal.SIGINT, 130, "interrupted (Ctrl-C)"),
    (signal.SIGTERM, 143, "terminated (SIGTERM)"),
])  # fmt: skip
def test_stopped_and_resumed_equals_straight_through(tmp_path, processes, signum, code, said):
    """Ctrl-C or SIGTERM (a service manager's) once some cases are in the table: the
    finished ones kept, the running ones recorded as interrupted, every process of the
    cluster gone; --resume runs the rest and the table equals a study run straight."""
    base_scenario(tmp_path, stop_time=2.0)
    path = write_study(
        tmp_path,
        {
            "scenario": "base.yaml",
            "controllers": ["pid", "state_feedback", "mrac"],
            "vary": {"camera.delay": {"start": 0.008, "stop": 0.032, "step": 0.008}},
            "metrics": METRICS,
        },
    )
    straight, stopped = tmp_path / "straight", tmp_path / "stopped"
    process = _sweep_process(path, stopped)
    deadline = time.monotonic() + 180.0
    while time.monotonic() < deadline:  # the signal once some cases are in the table
        if (stopped / CSV).is_file() and len(read_table(stopped / CSV)) >= 3:
            break
        time.sleep(0.05)
    processes.left()  # the cluster's processes, counted also once their parent is gone
    process.send_signal(signum)
    _, error = process.communicate(timeout=120)
    assert process.returncode == code, error
    assert f"cosim sweep: {said}; the finished cases are in the table" in error
    assert "--resume" in error
    assert processes.wait_until_gone(30.0) == []
    rows = read_table(stopped / CSV)
    interrupted = [row for row in rows if row["status"] == "interrupted"]
    assert len(interrupted) <= 2  # at most one per worker
    message = f"{said} while it ran; --resume runs it again"
    assert all(row["message"] == message for row in interrupted)
    assert all(row[name] == "" for row in interrupted for name in METRICS)
    done = len(rows) - len(interrupted)
    assert 3 <= done < 12  # a valid table of what was finished
    process = _sweep_process(path, stopped, "--resume")
    output, error = process.communicate(timeout=300)
    assert process.returncode == 0, error
    assert f"{12 - done} cases run, 12 in the table" in output
    process = _sweep_process(path, straight)
    assert process.communicate(timeout=300) and process.returncode == 0
    assert _without_timings(stopped / CSV) == _without_timings(straight / CSV)
    assert len(read_table(straight / CSV)) == 12


def _hanging_study(tmp_path, hang_fmu) -> Path:
    """Two cases whose controller never returns from doStep (after t = 0.25 s)."""
    (tmp_path / "Hang.fmu").write_bytes(hang_fmu.read_bytes())
    base_scenario(tmp_path, stop_time=1.0, controller={"fmu": "Hang.fmu", "hang_at": 0.25})
    return write_study(
        tmp_path,
        {"scenario": "base.yaml", "vary": {"camera.delay": [0.008, 0.016]}, "timeout_s": 600.0},
    )


def _wait_for_runners(processes, count: int, process) -> None:
    """Until ``count`` runner processes (each runs a case, started by its first) exist."""
    deadline = time.monotonic() + 180.0
    while time.monotonic() < deadline and process.poll() is None:
        runners = [p for p in processes.left() if "pendulum3d.cosim.study.runner" in p.cmdline()]
        if len(runners) == count:
            return
        time.sleep(0.1)
    pytest.fail(f"not {count} runners: {process.poll()} {processes.left()}")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_a_study_stopped_in_hanging_cases_leaves_no_process(tmp_path, hang_fmu, processes, signum):
    """The cases hang inside doStep: SIGTERM records both as interrupted and ends the
    cluster, its workers and their runners; after SIGKILL of the study the workers end
    with it (Dask's worker processes watch their parent) and the runners with them
    (``die_with_parent``)."""
    out = tmp_path / "out"
    process = _sweep_process(_hanging_study(tmp_path, hang_fmu), out)
    _wait_for_runners(processes, 2, process)
    time.sleep(1.0)  # the cases past t = 0.25 s, spinning
    started = processes.left()
    assert len(started) >= 5  # the study, two workers, two runners
    process.send_signal(signum)
    _, error = process.communicate(timeout=120)
    assert process.returncode == (143 if signum == signal.SIGTERM else -signal.SIGKILL), error
    assert processes.wait_until_gone(30.0) == []
    rows = read_table(out / CSV)
    if signum == signal.SIGTERM:
        assert [row["status"] for row in rows] == ["interrupted", "interrupted"]
    else:  # nothing finished, nothing written
        assert rows == []


# -- cosim compare on the same engine ------------------------------------------------------------
def test_compare_on_the_engine_gives_what_run_scenario_gives(tmp_path):
    from pendulum3d.cosim.compare import compare
    from pendulum3d.cosim.metrics import comparison_metrics
    from pendulum3d.cosim.run import run_scenario

    path = base_scenario(tmp_path, stop_time=1.0)
    scenario, runs = compare(path, ["pid", "mrac"], workers=2)
    assert [run.controller for run in runs] == ["pid", "mrac"]
    for run in runs:
        alone = run_scenario(path, controller=run.controller, write=False)
        assert list(run.columns) == list(alone.columns)
        for name, values in alone.columns.items():
            np.testing.assert_array_equal(run.columns[name], values)  # bit for bit
        timings = {"wall_time_s": 0, "realtime_factor": 0}
        assert run.metrics | timings == alone.metrics | timings
        window = scenario.stop_time - 5.0 if scenario.stop_time > 5.0 else 0.0
        assert run.table == {
            "fell": alone.metrics["fell"],
            **comparison_metrics(alone.columns, window),
        }


def test_compare_on_sigterm_ends_its_workers_and_writes_nothing(tmp_path, hang_fmu, processes):
    """Both controllers' runs hang inside doStep: SIGTERM ends the comparison (143) with
    its cluster, workers and runners, and leaves no half-written output folder."""
    (tmp_path / "Hang.fmu").write_bytes(hang_fmu.read_bytes())
    path = base_scenario(tmp_path, stop_time=1.0, controller={"fmu": "Hang.fmu", "hang_at": 0.25})
    out = tmp_path / "compared"
    process = subprocess.Popen(
        [sys.executable, "-m", "pendulum3d.cosim", "compare", path, "--out", str(out)]
        + ["--controllers", "pid,mrac", "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_runners(processes, 2, process)
    process.send_signal(signal.SIGTERM)
    _, error = process.communicate(timeout=120)
    assert process.returncode == 143, error
    assert error.strip().splitlines()[-1] == "cosim: terminated (SIGTERM)"
    assert processes.wait_until_gone(30.0) == []
    assert not out.exists() and not list(tmp_path.glob(".compared.*"))
