"""The controller outside the process: the RemoteController bridge FMU, the wire format,
the reference remote (python -m pendulum3d.remote) and a C one, and every fault.

Real sockets and real processes: the remotes run as subprocesses on ports the kernel
picks (port 0), a misbehaving remote is a thread with its own socket.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from pendulum3d.cosim.cli import main as cosim_main
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import read_document
from pendulum3d.remote.wire import MAX_DATAGRAM, OPEN, REPLY, REQUEST

TESTS = Path(__file__).resolve().parent
#: The C remote's gains: V = K_P angle + K_X (r - position).
K_P, K_X = 3.0, -2.0


def _start(command: list[str]) -> tuple[subprocess.Popen, int]:
    """Start a remote; its port from the line it prints once it listens."""
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    assert " on 127.0.0.1:" in line, (line, process.stderr.read() if process.poll() else "")
    return process, int(line.rsplit(":", 1)[1])


def _stop(process: subprocess.Popen) -> None:
    process.kill()
    process.wait()
    process.stdout.close()
    process.stderr.close()


@pytest.fixture(scope="module")
def python_remote():
    process, port = _start(
        [sys.executable, "-m", "pendulum3d.remote", "robust_tracking", "--port", "0"]
    )
    yield port
    _stop(process)


@pytest.fixture(scope="module")
def c_remote(tmp_path_factory) -> Path:
    binary = tmp_path_factory.mktemp("c-remote") / "remote_controller"
    subprocess.run(
        [
            "cc", "-std=c99", "-D_DEFAULT_SOURCE", "-O2", "-Wall", "-Wextra", "-Werror",
            "-ffp-contract=off",  # the law's sums in Python's order, no fused multiply-add
            "-o", str(binary), str(TESTS / "remote" / "remote_controller.c"),
        ],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return binary


def _scenario(port: int, stop_time: float, **remote) -> dict:
    document = read_document("remote_controller")
    document["stop_time"] = stop_time
    document["controller"] = {
        **document["controller"],
        "remote": {**document["controller"]["remote"], "port": port, **remote},
    }
    return document


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_the_wire_format_is_fixed_little_endian():
    assert (REQUEST.size, REPLY.size) == (72, 24)
    packed = REQUEST.pack(7, 0.5, 0.001, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert packed[:8] == (7).to_bytes(8, "little")
    assert packed[8:16] == np.float64(0.5).astype("<f8").tobytes()
    assert packed[64:72] == np.float64(6.0).astype("<f8").tobytes()


def test_in_lockstep_the_bridge_equals_the_in_process_controller_to_the_last_bit(
    python_remote,
):
    remote = run_scenario(_scenario(python_remote, 3.0), write=False)
    inside = run_scenario("circle_ramp", stop_time=3.0, write=False)
    assert remote.stop is None and inside.stop is None
    for name, values in inside.columns.items():
        assert np.array_equal(remote.columns[name], values), name
    assert not remote.columns["controller.misses"].any()
    assert not remote.columns["controller.stale"].any()
    assert not remote.columns["controller.garbage"].any()
    assert (
        remote.metrics["rms_tracking_error_window_m"]
        == (inside.metrics["rms_tracking_error_window_m"])
    )


def test_paced_at_factor_1_the_remote_keeps_the_pendulum_up(python_remote, tmp_path):
    # lost only after 1 s of replies missed in a row: on a loaded machine the scheduler can
    # hold the remote process for several 1 ms steps (lost_after: 5 stopped a run at 1.45 s
    # under a load of 8 on 2 cores), and held voltages over a few ms keep the pendulum up
    remote = {"deadline": 0.0005, "lost_after": 1000}
    document = {**_scenario(python_remote, 2.0, **remote), "realtime": {"factor": 1.0}}
    result = run_scenario(document, out_dir=tmp_path / "paced")
    assert result.stop is None and not result.metrics["fell"]
    block = result.metrics["realtime"]
    assert block["steps"] == 2000 and block["wall_time_s"] >= 2.0
    misses = result.columns["controller.misses"][-1]
    assert 0 <= misses < 2000  # late replies held the voltages; the run went on


def test_a_remote_in_c_speaks_the_same_format(c_remote, tmp_path):
    process, port = _start([str(c_remote), "0", str(K_P), str(K_X)])
    try:
        document = {**_scenario(port, 0.2), "output_interval": 0.001}
        result = run_scenario(document, write=False)
    finally:
        _stop(process)
    c = result.columns
    # the voltages of row i are the law's of the inputs the controller saw at row i - 1
    V_x = K_P * c["camera.psi"][:-1] + K_X * (c["reference.r_x"][:-1] - c["plant.x"][:-1])
    V_y = K_P * c["camera.vartheta"][:-1] + K_X * (c["reference.r_y"][:-1] - c["plant.y"][:-1])
    assert len(c["time"]) > 100
    assert np.array_equal(c["controller.V_x"][1:], V_x)
    assert np.array_equal(c["controller.V_y"][1:], V_y)
    assert np.any(V_x != 0.0)
    assert not c["controller.misses"].any()


def test_no_remote_running_is_an_error_at_initialisation_naming_host_and_port(tmp_path, capsys):
    port = _free_port()
    scenario = tmp_path / "alone.yaml"
    scenario.write_text(json.dumps(_scenario(port, 0.1)))
    code = cosim_main(["run", str(scenario), "--no-plot", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1
    assert f"at initialisation: no remote controller answers at 127.0.0.1:{port}" in err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["stop_reason"] == "fmu_error" and metrics["steps"] == 0


def test_a_remote_that_dies_is_lost_after_its_misses_in_a_row(c_remote, tmp_path, capsys):
    process, port = _start([str(c_remote), "0", str(K_P), str(K_X), "300"])  # 300 steps
    try:
        scenario = tmp_path / "dies.yaml"
        scenario.write_text(json.dumps(_scenario(port, 2.0, deadline=0.2, lost_after=4)))
        code = cosim_main(["run", str(scenario), "--no-plot", "--out", str(tmp_path / "out")])
    finally:
        _stop(process)
    err = capsys.readouterr().err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert code == 1
    assert metrics["stop_reason"] == "remote_lost" and not metrics["completed"]
    assert 0.30 < metrics["simulated_time_s"] <= 0.32  # lost at the 4th miss, seen at a row
    assert f"remote controller at 127.0.0.1:{port} lost: 4 replies missed" in err
    rows = np.loadtxt(tmp_path / "out" / "results.csv", delimiter=",", skiprows=1, usecols=0)
    assert rows[-1] == pytest.approx(metrics["simulated_time_s"])  # the results are kept


class _BadRemote(threading.Thread):
    """Answers each step with a truncated, an oversized, a foreign-sequence, a non-finite
    and a stale datagram before the right reply, V = (k / 1000, -k / 1000) for step k."""

    def __init__(self):
        super().__init__(daemon=True)
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.port = self.socket.getsockname()[1]

    def run(self):
        buffer = bytearray(MAX_DATAGRAM)
        while True:
            try:
                size, sender = self.socket.recvfrom_into(buffer)
            except OSError:  # closed: the test is over
                return
            sequence = REQUEST.unpack_from(buffer)[0] if size == REQUEST.size else None
            if sequence is None:
                continue
            if sequence != OPEN:
                for garbage in (
                    b"\x01" * 10,
                    b"\x02" * 100,
                    REPLY.pack(sequence + 1000, 1.0, 1.0),
                    REPLY.pack(sequence, math.nan, 1.0),
                    REPLY.pack(sequence - 1, 99.0, 99.0),
                ):
                    self.socket.sendto(garbage, sender)
            self.socket.sendto(REPLY.pack(sequence, sequence / 1000, -sequence / 1000), sender)


def test_bad_datagrams_are_counted_and_dropped(tmp_path):
    remote = _BadRemote()
    remote.start()
    try:
        document = {**_scenario(remote.port, 0.05), "output_interval": 0.001}
        result = run_scenario(document, write=False)
    finally:
        remote.socket.close()
    c = result.columns
    steps = np.round(c["time"] / 0.001)
    assert result.stop is None
    assert np.array_equal(c["controller.garbage"], 4 * steps)  # truncated, oversized, ...
    assert np.array_equal(c["controller.stale"], steps)
    assert not c["controller.misses"].any()
    assert np.array_equal(c["controller.V_x"], steps / 1000)  # the right replies only
    assert np.array_equal(c["controller.V_y"], -steps / 1000)


def test_a_port_in_use_is_exit_2_with_one_line():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        done = subprocess.run(
            [sys.executable, "-m", "pendulum3d.remote", "pid", "--port", str(port)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"python -m pendulum3d.remote: error: cannot listen on 127.0.0.1:{port}: "
        "Address already in use"
    )


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--port", "70000"], "--port 70000: a port 0-65535"),
        (["--rt-priority", "0"], "--rt-priority 0: 1-99"),
        (["--bind", "no-such-host.invalid", "--port", "0"], "--bind no-such-host.invalid: "),
    ],
)
def test_bad_remote_options_are_exit_2_with_one_line(arguments, message):
    done = subprocess.run(
        [sys.executable, "-m", "pendulum3d.remote", "pid", *arguments],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and message in done.stderr


def test_a_bad_host_is_exit_2_with_one_line(tmp_path, capsys):
    scenario = tmp_path / "far.yaml"
    document = _scenario(50070, 0.1)
    document["controller"]["remote"]["host"] = "no-such-host.invalid"
    scenario.write_text(json.dumps(document))
    code = cosim_main(["run", str(scenario)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "controller.remote.host: 'no-such-host.invalid' is not allowed" in err
