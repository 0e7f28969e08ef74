"""The `cosim` command line as README.md and docs/architecture.md describe it: every
subcommand's exit codes (0 done, 1 a failed run, 2 bad input, 130 Ctrl-C in
test_faults.py), compare, design, list, build and run's --profile and --algorithm."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml

from pendulum3d.cosim import master as master_module
from pendulum3d.cosim.cli import main
from pendulum3d.fmus.catalogue import FMUS

from .conftest import SCENARIOS
from .test_riccati import STATE_FEEDBACK_Q, STATE_FEEDBACK_R, printed_4_42, riccati_gain

#: Every controller id, written out (not read from the registry the command prints).
CONTROLLER_IDS = (
    "pid state_feedback feedback_linearization mrac state_feedback_tracking mrac_tracking "
    "robust_tracking feedback_linearization_mrac mpc universal_tracking double_state_feedback "
    "double_state_feedback_tracking"
).split()


def short_regulation(tmp_path, stop_time=1.0, **changes):
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=stop_time, **changes)
    document["camera"]["mode"] = "geometric"
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def read_csv(path):
    with open(path, newline="") as file:
        rows = list(csv.reader(file))
    return rows[0], np.array(rows[1:], dtype=float)


def exit_code(argv: list[str]) -> int:
    """``cosim ARGV``'s exit code: what main returns, or argparse's exit (bad arguments)."""
    try:
        return main(argv)
    except SystemExit as exiting:
        return exiting.code


# -- bad input: exit 2 and one line naming what is wrong ------------------------------------
@pytest.mark.parametrize(
    "argv, named",
    [
        (["run", "no-such-scenario.yaml"], "no-such-scenario"),
        (["run", "regulation", "--controller", "lqg"], "lqg"),
        (["compare", "regulation", "--controllers", "pid,lqg"], "lqg"),
        (["compare", "regulation", "--jobs", "0"], "--jobs"),
        (["compare", "no-such-scenario.yaml"], "no-such-scenario"),
        (["design", "lqg"], "lqg"),
        (["list", "--all"], "--all"),
        (["build", "--fast"], "--fast"),
        (["export", "no-such-scenario.yaml", "--ssp", "x.ssp"], "no-such-scenario"),
        (["check", "no-such.fmu"], "no-such.fmu"),
        (["calibrate", "--no-such-flag"], "--no-such-flag"),
        (["bench", "--repeat", "many"], "many"),
        (["frobnicate"], "frobnicate"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, named, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert exit_code(argv) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1, error
    assert named in error and "error" in error


# -- a run that fails: exit 1, the results so far kept ------------------------------------
def test_run_with_an_fmu_error_exits_1_and_keeps_the_results(tmp_path, monkeypatch, capsys):
    original = master_module.FmuInstance

    class Failing(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            if self.name == "controller":
                real = self.do_step_function
                self.do_step_function = lambda c, t, h, flag: (
                    3 if t >= 0.25 else real(c, t, h, flag)  # fmi2Error
                )

    monkeypatch.setattr(master_module, "FmuInstance", Failing)
    out = tmp_path / "out"
    assert main(["run", str(short_regulation(tmp_path)), "--out", str(out), "--no-plot"]) == 1
    error = capsys.readouterr().err
    assert "error" in error and "t = 0.25" in error and "results up to then are kept" in error
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["fell"] is False
    _, data = read_csv(out / "results.csv")
    assert data[-1, 0] == pytest.approx(0.25) and data.shape[0] == 26


# -- the pendulum falls on either angle -------------------------------------------------------
@pytest.mark.parametrize("angle", ["psi", "vartheta"])
def test_either_angle_alone_falling_stops_the_run(angle, tmp_path, capsys):
    """Only ``angle`` starts off upright (8 deg) with too little voltage to catch it."""
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=5.0, fall_limit_deg=10.0)
    document["camera"]["mode"] = "geometric"
    document["plant"]["initial"] = {f"{angle}_deg": 8.0}
    document["plant"]["V_limit"] = 0.5
    path = tmp_path / "falls.yaml"
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plot"]) == 0
    assert "warning: the pendulum fell at t = " in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fell"] is True and 0.0 < metrics["fall_time_s"] < 5.0
    header, data = read_csv(out / "results.csv")
    fallen = np.degrees(np.abs(data[-1, header.index(f"plant.{angle}")]))
    other = "vartheta" if angle == "psi" else "psi"
    assert fallen > 10.0 and np.degrees(np.abs(data[:, header.index(f"plant.{other}")])).max() < 1
    assert data[-1, 0] == pytest.approx(metrics["fall_time_s"])


# -- compare -----------------------------------------------------------------------------------
def test_compare_writes_the_table_and_each_controllers_trajectories(tmp_path, capsys):
    out = tmp_path / "cmp"
    path = short_regulation(tmp_path, stop_time=2.0)
    argv = ["compare", str(path), "--controllers", "state_feedback,pid", "--jobs", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "state_feedback" in printed and "pid" in printed and "2 controllers" in printed
    header, *rows = (out / "comparison.csv").read_text().splitlines()
    assert header.split(",")[0] == "controller"
    assert [row.split(",")[0] for row in rows] == ["state_feedback", "pid"]
    table = json.loads((out / "comparison.json").read_text())
    assert sorted(table) == ["pid", "state_feedback"]
    for controller in ("state_feedback", "pid"):
        columns, data = read_csv(out / f"{controller}.csv")
        assert data[-1, 0] == pytest.approx(2.0)
        psi = data[:, columns.index("plant.psi")]
        x = data[:, columns.index("plant.x")]
        entry = table[controller]["table"]
        assert entry["max_abs_psi_deg"] == pytest.approx(np.degrees(np.abs(psi).max()))
        assert entry["max_abs_x_mm"] == pytest.approx(1e3 * np.abs(x).max())
        assert table[controller]["metrics"]["controller"] == controller
        row = dict(
            zip(
                header.split(","),
                rows[["state_feedback", "pid"].index(controller)].split(","),
                strict=True,
            )
        )
        assert float(row["max_abs_psi_deg"]) == pytest.approx(entry["max_abs_psi_deg"])
    # the two controllers are different runs
    assert table["pid"]["table"]["max_abs_V_x"] != table["state_feedback"]["table"]["max_abs_V_x"]
    assert {p.name for p in out.glob("*.png")} == {
        "angles.png",
        "cart.png",
        "voltages.png",
        "xy.png",
    }


# -- design, list, build ---------------------------------------------------------------------
def test_design_json_prints_the_riccati_gain(capsys):
    assert main(["design", "state_feedback", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    A, B, _ = printed_4_42()
    expected = riccati_gain(A, B, STATE_FEEDBACK_Q, STATE_FEEDBACK_R)
    np.testing.assert_allclose(payload["state_feedback"]["K"], expected, rtol=1e-6)
    assert np.asarray(payload["state_feedback"]["L"]).shape == (8, 4)


def test_design_without_an_id_prints_every_controller(capsys):
    assert main(["design"]) == 0
    printed = capsys.readouterr().out
    for controller in CONTROLLER_IDS:
        assert f"== {controller} (" in printed


def test_list_names_every_controller_and_fmu(capsys):
    assert main(["list"]) == 0
    printed = capsys.readouterr().out
    for controller in CONTROLLER_IDS:
        assert f"  {controller} " in printed
    for identifier in FMUS:
        assert f"{identifier}.fmu" in printed
    # plant, camera, reference, angle filter, the bridge to a remote controller, the double
    # pendulum's plant and camera
    assert len(FMUS) == len(CONTROLLER_IDS) + 7


def test_build_into_a_folder_then_skips_what_is_current(tmp_path, capsys):
    out = tmp_path / "built"
    assert main(["build", "--out", str(out)]) == 0
    *first, summary = capsys.readouterr().out.splitlines()
    assert len(first) == len(FMUS) and all(line.startswith("built") for line in first)
    assert summary == f"{len(FMUS)} FMUs in {out.resolve()}"
    assert sorted(p.name for p in out.glob("*.fmu")) == sorted(f"{i}.fmu" for i in FMUS)
    assert main(["build", "--out", str(out)]) == 0
    *second, _ = capsys.readouterr().out.splitlines()
    assert len(second) == len(FMUS) and all(line.startswith("current") for line in second)


# -- run's options ----------------------------------------------------------------------------
def test_run_profile_reports_the_time_per_instance(tmp_path, capsys):
    out = tmp_path / "out"
    path = short_regulation(tmp_path)
    assert main(["run", str(path), "--out", str(out), "--no-plot", "--profile"]) == 0
    assert "µs per macro step: " in capsys.readouterr().out
    profile = json.loads((out / "metrics.json").read_text())["profile_us_per_step"]
    assert {"plant", "camera", "controller", "reference"} <= set(profile)
    assert all(value > 0.0 for value in profile.values())


def test_run_algorithm_jacobi_from_the_command_line(tmp_path):
    """Jacobi adds one step of delay on the connections Gauss-Seidel passes on within the
    step: the runs differ (by about a millimetre of cart position over 1 s), and the extra
    delay makes the regulation's angle excursion larger."""
    path = short_regulation(tmp_path, output_interval=0.001)
    runs = {}
    for algorithm in ("gauss-seidel", "jacobi"):
        out = tmp_path / algorithm
        assert (
            main(["run", str(path), "--out", str(out), "--no-plot", "--algorithm", algorithm]) == 0
        )
        assert json.loads((out / "metrics.json").read_text())["algorithm"] == algorithm
        assert yaml.safe_load((out / "scenario.yaml").read_text())["algorithm"] == algorithm
        runs[algorithm] = read_csv(out / "results.csv")
    (header, gauss), (_, jacobi) = runs["gauss-seidel"], runs["jacobi"]
    x = header.index("plant.x")
    assert not np.array_equal(gauss[:, x], jacobi[:, x])
    assert np.abs(gauss[:, x] - jacobi[:, x]).max() < 5e-3
    psi = header.index("plant.psi")
    assert np.abs(jacobi[:, psi]).max() > np.abs(gauss[:, psi]).max()


def test_run_windowed_metrics_start_where_the_scenario_says(tmp_path):
    """metrics.window_start (s): the settled metrics over t >= 0.6 s of the written results;
    by default the last 5 s of a regulation run (from 0 s on a 1 s run)."""
    for window, expected_start in ((None, 0.0), (0.6, 0.6)):
        changes = {} if window is None else {"metrics": {"window_start": window}}
        path = short_regulation(tmp_path, **changes)
        out = tmp_path / f"window-{window}"
        assert main(["run", str(path), "--out", str(out), "--no-plot"]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        header, data = read_csv(out / "results.csv")
        settled = data[data[:, 0] >= expected_start - 1e-9]
        psi = np.degrees(settled[:, header.index("plant.psi")])
        assert metrics["window_start_s"] == expected_start
        assert metrics["rms_psi_window_deg"] == pytest.approx(np.sqrt(np.mean(psi**2)))
        x, y = (settled[:, header.index(f"plant.{axis}")] for axis in ("x", "y"))
        assert metrics["max_cart_offset_window_m"] == pytest.approx(np.hypot(x, y).max())
