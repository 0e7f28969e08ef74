"""Runs paced by the wall clock (cosim/realtime.py): duration, lateness, overruns, strict.

The paced systems are one C FMU (tests/c_fmus/sleep.c) whose doStep costs microseconds,
or sleeps a given time: their wall time is that of the pacing, not of a loaded machine's
simulation.  The bounds are the generous ones of the pacing (a step may start late; the
run cannot end early, and ends late only by the last wake-up), measured on the paced loop
itself (MasterResult.wall_time_s) and on the pacer's own clock.
"""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
import time

import pytest

from pendulum3d.cosim.cli import main as cosim_main
from pendulum3d.cosim.master import InstanceSpec, Master
from pendulum3d.cosim.realtime import FINE_US, Pacer, PacingStats, RealtimeOptions

from .c_fmus.build import build_fmu

STEP = 0.001


@pytest.fixture(scope="module")
def sleeper(tmp_path_factory):
    return build_fmu("CSleep", "2.0", tmp_path_factory.mktemp("c-sleep"))


def _paced_run(sleeper, stop_time, options, **start_values):
    n_steps = round(stop_time / STEP)
    pacer = Pacer(STEP, n_steps, options)
    master = Master([InstanceSpec("sleeper", sleeper, start_values)], [], STEP)
    began = time.perf_counter()
    result = master.run(stop_time, pace=pacer)
    return result, pacer.stats, time.perf_counter() - began


@pytest.mark.parametrize("factor", [1.0, 4.0])
def test_a_paced_run_takes_its_simulated_time_divided_by_the_factor(sleeper, factor):
    # Never shorter: every run is checked.  Longer than 5 % only if this shared machine
    # stalls the process at the very end (the last wake-up's lateness is the drift): of up
    # to three runs one must end within 5 %; a pacing that is wrong fails all three.
    expected = 2.0 / factor
    durations = []
    for _ in range(3):
        result, stats, whole = _paced_run(sleeper, 2.0, RealtimeOptions(factor=factor))
        assert result.stop is None and result.steps == 2000
        assert result.columns["sleeper.y"][-1] == 2000.0
        assert result.wall_time_s >= expected * 0.95
        assert stats.wall_time_s >= expected  # never early: absolute deadlines
        assert stats.drift_ns >= 0
        assert whole >= expected  # instantiation and initialisation come on top
        assert stats.steps == 2000 and sum(stats.histogram) == 1999  # step 0 starts the clock
        durations.append((result.wall_time_s, stats.wall_time_s))
        if all(duration <= expected * 1.05 for duration in durations[-1]):
            break
    assert all(duration <= expected * 1.05 for duration in durations[-1]), durations


def test_an_unpaced_run_is_not_held_back(sleeper):
    master = Master([InstanceSpec("sleeper", sleeper)], [], STEP)
    result = master.run(2.0)
    assert result.wall_time_s < 0.5  # 2000 steps of a C FMU: milliseconds, not 2 s


def test_steps_slower_than_the_step_are_counted_as_overruns_and_the_run_completes(sleeper):
    # from 0.1 s to 0.15 s every doStep sleeps 2 ms: 50 steps each overrun their deadline
    result, stats, _ = _paced_run(
        sleeper, 0.3, RealtimeOptions(), work=0.002, **{"from": 0.1, "until": 0.15}
    )
    assert result.stop is None and result.steps == 300
    assert stats.overruns >= 50
    assert stats.longest_overrun_run >= 50
    block = stats.report()
    assert block["overruns"] == stats.overruns
    # each slow step adds 1 ms to the lateness: the schedule is not moved
    assert block["lateness_us"]["max"] >= 1000 * 49
    assert set(block["lateness_us"]) == {"p50", "p99", "p99.9", "max"}


def test_strict_mode_stops_after_so_many_overruns_in_a_row(sleeper):
    # 200 in a row: more than a loaded machine's stall makes by chance (it makes tens)
    result, stats, _ = _paced_run(
        sleeper, 1.0, RealtimeOptions(strict=200), work=0.005, **{"from": 0.2}
    )
    assert result.stop is not None and result.stop.kind == "deadline"
    assert "200 macro steps in a row overran" in result.stop.message
    assert 0.2 < result.stop.time <= 0.401  # the 201st slow step never starts
    assert stats.overruns >= 200 and stats.longest_overrun_run == 200
    assert result.columns["time"][-1] >= 0.2  # the rows up to then are kept


def test_lateness_percentiles_follow_the_histogram():
    stats = PacingStats(1.0, STEP, 0.0, True)
    stats.histogram[3] = 997
    stats.histogram[40] = 1
    stats.histogram[FINE_US + 240] = 1  # 250 ms: 1 ms bins above 10 ms
    stats.histogram[-1] = 1  # beyond 100 s: the maximum is the value
    stats.max_lateness_ns = 250_000_000_000
    assert stats.percentile_us(50) == 3.0
    assert stats.percentile_us(99.8) == 40.0
    assert stats.percentile_us(99.9) == 250_000.0
    assert stats.percentile_us(100) == 250_000_000.0


def test_cosim_run_realtime_writes_the_block_and_prints_the_summary(tmp_path, capsys):
    out = tmp_path / "paced"
    code = cosim_main(
        ["run", "circle_ramp", "--stop-time", "0.5", "--realtime", "2", "--no-plot",
         "--out", str(out)]
    )  # fmt: skip
    printed = capsys.readouterr()
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    block = metrics["realtime"]
    assert block["factor"] == 2.0 and block["steps"] == 500
    assert 0.25 <= block["wall_time_s"] <= 0.25 * 1.05 + 0.05
    assert "real time x2: lateness p50" in printed.out
    assert metrics["completed"] and metrics["steps"] == 500


def test_the_scenario_key_paces_and_strict_stops_with_exit_1(tmp_path, sleeper, capsys):
    scenario = tmp_path / "slow.yaml"
    scenario.write_text(
        "stop_time: 1.0\nstep: 0.001\noutput_interval: 0.001\n"
        "realtime: {factor: 1.0, strict: 100}\n"
        f"system:\n  loop: none\n  instances:\n    sleeper:\n      fmu: {sleeper}\n"
        "      start: {work: 0.005, from: 0.1}\n"
    )
    code = cosim_main(["run", str(scenario), "--out", str(tmp_path / "out")])
    printed = capsys.readouterr()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert code == 1
    assert metrics["stop_reason"] == "deadline" and not metrics["completed"]
    assert metrics["realtime"]["longest_overrun_run"] == 100
    assert "overran their deadline" in printed.err


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--realtime", "0"], "--realtime: 0.0 is not allowed: a number > 0"),
        (["--realtime", "--realtime-strict", "0"], "--realtime-strict"),
        (["--rt-priority", "10"], "only with --realtime"),
        (["--realtime", "--rt-priority", "100"], "a whole number 1-99"),
        (["--realtime", "--cpu", "4096"], "--cpu: 4096 is not allowed: a CPU of this process"),
    ],
)
def test_bad_realtime_options_are_exit_2_with_one_line(arguments, message, capsys):
    code = cosim_main(["run", "circle_ramp", "--stop-time", "0.01", *arguments])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_bad_realtime_section_is_exit_2(tmp_path, capsys):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("stop_time: 0.01\ncontroller: {name: pid}\nrealtime: {facter: 2}\n")
    code = cosim_main(["run", str(scenario)])
    err = capsys.readouterr().err
    assert code == 2 and "realtime.facter" in err and "did you mean 'factor'" in err


def test_the_garbage_collector_is_frozen_during_a_paced_run_and_restored_after(sleeper):
    import gc

    pacer = Pacer(STEP, 10, RealtimeOptions())
    seen = []
    master = Master([InstanceSpec("sleeper", sleeper)], [], STEP)
    with pacer.garbage_kept_out():
        seen.append((gc.isenabled(), gc.get_freeze_count() > 0))
        master.run(0.01, pace=pacer)
    assert seen == [(False, True)]
    assert gc.isenabled() and gc.get_freeze_count() == 0
    untouched = Pacer(STEP, 10, RealtimeOptions(collect_garbage=False))
    with untouched.garbage_kept_out():
        assert gc.isenabled()


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="needs setpriv (util-linux)")
def test_settings_without_permission_are_named_in_one_line_and_the_run_goes_on(tmp_path):
    # a process without CAP_SYS_NICE and CAP_IPC_LOCK (and RLIMIT_RTPRIO 0 here): neither
    # SCHED_FIFO nor mlockall of the whole interpreter is permitted
    if resource.getrlimit(resource.RLIMIT_RTPRIO)[0] > 0:
        pytest.skip("RLIMIT_RTPRIO permits SCHED_FIFO without the capability")
    done = subprocess.run(
        ["setpriv", "--bounding-set", "-sys_nice,-ipc_lock", "--inh-caps", "-sys_nice,-ipc_lock",
         sys.executable, "-m", "pendulum3d.cosim", "run", "circle_ramp", "--stop-time", "0.2",
         "--realtime", "--rt-priority", "10", "--no-plot", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if "not applied" in line]
    assert warnings == [
        "cosim run: warning: real-time settings not applied: SCHED_FIFO priority 10 "
        "(Operation not permitted); locked memory (Cannot allocate memory); the run goes on"
    ]
    block = json.loads((tmp_path / "out" / "metrics.json").read_text())["realtime"]
    assert block["rt_priority"] is None and block["memory_locked"] is False
    assert block["steps"] == 200
