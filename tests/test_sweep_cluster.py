"""``cosim sweep --scheduler``: a real Dask cluster (``dask scheduler``, two ``dask worker``)."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time

import pytest

from pendulum3d.cosim.study.table import CSV

from .conftest import kill_tree
from .test_sweep import (
    METRICS,
    _hanging_study,
    _wait_for_runners,
    assert_rows_equal_cosim_run,
    base_scenario,
    read_table,
    write_study,
)

pytestmark = pytest.mark.skipif(
    shutil.which("dask") is None, reason="the dask command line (distributed) is not installed"
)


def _start(*arguments, log) -> subprocess.Popen:
    """A ``dask`` process, ended with its children by :func:`cluster`."""
    return subprocess.Popen(["dask", *arguments], stdout=log, stderr=subprocess.STDOUT)


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers on localhost, ended with their children
    after the test (a Dask process sets its title over its environment, where the
    ``processes`` fixture looks for the test's tag).  The scheduler binds a port of the
    system's choosing and writes it to its scheduler file: a port probed free beforehand
    can be taken by another process before the scheduler binds it, and a client would then
    wait on whatever listens there."""
    scheduler_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")  # noqa: SIM115 (closed below)
    started = [
        _start(
            "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
            "--scheduler-file", str(scheduler_file), log=log,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 120.0
        while not scheduler_file.is_file() and started[0].poll() is None:
            assert time.monotonic() < deadline, "the scheduler wrote no scheduler file in 120 s"
            time.sleep(0.1)
        assert started[0].poll() is None, (tmp_path / "dask.log").read_text()
        address = json.loads(scheduler_file.read_text())["address"]
        worker = ["worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"]
        workers = [_start(*worker, "--name", f"w{i}", log=log) for i in range(2)]
        started += workers
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for process in started:
            if process.poll() is None:
                kill_tree(process.pid)
        log.close()


def test_a_study_survives_a_killed_worker_and_equals_cosim_run(tmp_path, cluster):
    address, workers = cluster
    base_scenario(tmp_path, stop_time=3.0)
    path = write_study(
        tmp_path,
        {
            "scenario": "base.yaml",
            "controllers": ["pid", "state_feedback"],
            "vary": {"camera.delay": {"start": 0.008, "stop": 0.032, "step": 0.008}},
            "metrics": METRICS,
        },
    )
    out = tmp_path / "out"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "pendulum3d.cosim", "sweep", str(path), "--out", str(out)]
        + ["--scheduler", address, "--no-plot"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline and sweep.poll() is None:  # kill one in the middle
        if (out / CSV).is_file() and len(read_table(out / CSV)) >= 2:
            break
        time.sleep(0.05)
    assert sweep.poll() is None, sweep.communicate()
    kill_tree(workers[0].pid)  # its nanny, worker and runner processes
    output, error = sweep.communicate(timeout=600)
    assert sweep.returncode == 0, error
    assert "8 cases run, 8 in the table" in output
    rows = read_table(out / CSV)
    assert [(r["camera.delay"], r["controller"]) for r in rows] == [
        (delay, controller)
        for delay in ("0.008", "0.016", "0.024", "0.032")
        for controller in ("pid", "state_feedback")
    ]
    assert all(r["status"] in ("ok", "fell") for r in rows)
    assert_rows_equal_cosim_run(out, tmp_path, METRICS)


def test_sigterm_stops_the_running_cases_on_a_cluster_that_is_not_ours(
    tmp_path, cluster, hang_fmu, processes
):
    """Dask never interrupts a running task: the stopped study kills the runners of its
    cases itself (``stop_cases``); the cluster's scheduler and workers run on."""
    address, workers = cluster
    out = tmp_path / "out"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "pendulum3d.cosim", "sweep", str(_hanging_study(tmp_path, hang_fmu))]
        + ["--out", str(out), "--scheduler", address, "--no-plot"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_runners(processes, 2, sweep)
    sweep.send_signal(signal.SIGTERM)
    _, error = sweep.communicate(timeout=120)
    assert sweep.returncode == 143, error
    assert [row["status"] for row in read_table(out / CSV)] == ["interrupted", "interrupted"]
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and _runners(processes):
        time.sleep(0.2)
    assert _runners(processes) == []
    assert all(worker.poll() is None for worker in workers)  # the cluster is not ours


def _runners(processes) -> list:
    return [p for p in processes.left() if "pendulum3d.cosim.study.runner" in p.cmdline()]
