"""Real time on this computer: ``python -m benchmarks.realtime`` (docs/realtime.md).

Runs circle_ramp paced at factor 1 (``--stop-time``, default 60 s) in configurations of
the pacing, each in its own process (the real-time settings belong to a process): with the
machine as it is and with a CPU-loading neighbour process (a busy loop), the garbage
collector frozen (default) or untouched, SCHED_FIFO priority where permitted, and the
poll before each deadline (``spin``) 0, 150 µs (default) and 500 µs, and once with the rows
kept in memory instead of written to the result files.  Reports per
configuration the lateness of the step starts (p50, p99, p99.9, max), the overruns, the
drift and the load average of the machine during the run.  Then the bridge to a remote
controller: the round trip of one request on localhost (p50, p99), and circle_ramp with
robust_tracking served by ``python -m pendulum3d.remote`` paced at factor 1 (deadline
0.5 ms) against the same law in the process.  Not a test: it takes about a quarter of an
hour at 60 s per run.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: (label, neighbour, collect_garbage, rt_priority, spin [s], write the result files).
CONFIGURATIONS = (
    ("as is", False, True, None, 150e-6, True),
    ("as is, GC untouched", False, False, None, 150e-6, True),
    ("as is, spin 0 (sleep only)", False, True, None, 0.0, True),
    ("as is, spin 500 µs", False, True, None, 500e-6, True),
    ("as is, SCHED_FIFO 50", False, True, 50, 150e-6, True),
    ("as is, SCHED_FIFO 50, no files", False, True, 50, 150e-6, False),
    ("neighbour", True, True, None, 150e-6, True),
    ("neighbour, GC untouched", True, False, None, 150e-6, True),
    ("neighbour, SCHED_FIFO 50", True, True, 50, 150e-6, True),
)
REMOTE_DEADLINE = 0.0005


def child(arguments: dict) -> None:
    """One paced run (in this process); prints its metrics as one JSON line."""
    from pendulum3d.cosim.realtime import RealtimeOptions
    from pendulum3d.cosim.run import run_scenario

    options = RealtimeOptions(
        factor=1.0,
        collect_garbage=arguments["collect_garbage"],
        rt_priority=arguments["rt_priority"],
        spin=arguments["spin"],
    )
    with tempfile.TemporaryDirectory() as folder:
        result = run_scenario(
            arguments["scenario"], stop_time=arguments["stop_time"], out_dir=Path(folder),
            realtime=options, write=arguments.get("write", True),
        )  # fmt: skip
    misses = result.columns.get("controller.misses")
    extra = {} if misses is None else {"misses": float(misses[-1])}
    print(json.dumps({**result.metrics, **extra}), flush=True)


def _run_child(arguments: dict) -> dict:
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.realtime", "--child", json.dumps(arguments)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def paced_runs(stop_time: float) -> list[dict]:
    rows = []
    for label, neighbour, collect, priority, spin, write in CONFIGURATIONS:
        busy = None
        if neighbour:
            busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            load_before = os.getloadavg()[0]
            metrics = _run_child(
                {"scenario": "circle_ramp", "stop_time": stop_time, "collect_garbage": collect,
                 "rt_priority": priority, "spin": spin, "write": write}
            )  # fmt: skip
            load = (load_before + os.getloadavg()[0]) / 2
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()
        block = metrics["realtime"]
        rows.append({"configuration": label, "load": load, **block})
        print(_row(rows[-1]), flush=True)
    return rows


def _row(row: dict) -> str:
    late = row["lateness_us"]
    priority = row["rt_priority"] if row["rt_priority"] is not None else "-"
    refused = "; ".join(row["not_applied"]) or ""
    return (
        f"| {row['configuration']} | {row['load']:.1f} | {priority} | {late['p50']:.0f} | "
        f"{late['p99']:.0f} | {late['p99.9']:.0f} | {late['max']:.0f} | {row['overruns']} | "
        f"{row['longest_overrun_run']} | {row['drift_us']:.0f} | {refused} |"
    )


def _start_remote(priority: int | None = None) -> tuple[subprocess.Popen, int]:
    command = [sys.executable, "-m", "pendulum3d.remote", "robust_tracking", "--port", "0"]
    if priority is not None:
        command += ["--rt-priority", str(priority)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    return process, int(process.stdout.readline().rsplit(":", 1)[1])


def round_trip(port: int, count: int = 5000) -> dict:
    """Round trips of one request on localhost, one every millisecond [µs]."""
    from pendulum3d.remote.wire import MAX_DATAGRAM, OPEN, REPLY, REQUEST

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", port))
    reply = bytearray(MAX_DATAGRAM)
    sock.send(REQUEST.pack(OPEN, *([0.0] * 8)))
    sock.recv_into(reply)
    times = []
    for k in range(1, count + 1):
        began = time.perf_counter_ns()
        sock.send(REQUEST.pack(k, k * 0.001, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        while not (sock.recv_into(reply) == REPLY.size and REPLY.unpack_from(reply)[0] == k):
            pass
        times.append((time.perf_counter_ns() - began) / 1e3)
        time.sleep(max(0.0, 0.001 - (time.perf_counter_ns() - began) / 1e9))
    sock.close()
    times.sort()
    return {
        "p50": times[len(times) // 2],
        "p99": times[int(0.99 * len(times))],
        "max": times[-1],
    }


def remote_run(port: int, stop_time: float, priority: int | None) -> dict:
    """robust_tracking through the bridge, paced at factor 1 (misses counted, never lost),
    against the same law inside."""
    from pendulum3d.cosim.run import run_scenario
    from pendulum3d.cosim.scenario import read_document

    document = read_document("remote_controller")
    document["stop_time"] = stop_time
    document["controller"]["remote"].update(
        port=port, deadline=REMOTE_DEADLINE, lost_after=round(stop_time * 1000) + 1
    )
    paced = _run_child(
        {"scenario": document, "stop_time": stop_time, "collect_garbage": True,
         "rt_priority": priority, "spin": 150e-6}
    )  # fmt: skip
    inside = run_scenario("circle_ramp", stop_time=stop_time, write=False).metrics
    error = paced["rms_tracking_error_window_m"]
    return {
        "priority": priority,
        "paced_rms_tracking_error_mm": None if error is None else 1e3 * error,
        "in_process_rms_tracking_error_mm": 1e3 * inside["rms_tracking_error_window_m"],
        "stop_reason": paced["stop_reason"],
        "misses": paced["misses"],
        "realtime": paced["realtime"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.realtime", description=__doc__)
    parser.add_argument("--stop-time", type=float, default=60.0, help="simulated s per run")
    parser.add_argument("--out", type=Path, help="write every number as JSON here")
    parser.add_argument(
        "--skip-paced", action="store_true", help="only the bridge's round trip and runs"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        child(json.loads(args.child))
        return 0
    print(f"circle_ramp, {args.stop_time:g} s at factor 1; lateness in µs; {os.cpu_count()} CPUs")
    print(
        "| configuration | load | FIFO | p50 | p99 | p99.9 | max | overruns | longest run | "
        "drift µs | not applied |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = [] if args.skip_paced else paced_runs(args.stop_time)
    trips, remotes = [], []
    for priority in (None, 50):
        process, port = _start_remote(priority)
        try:
            trip = round_trip(port)
            remote = remote_run(port, args.stop_time, priority)
        finally:
            process.kill()
            process.wait()
        trips.append(trip)
        remotes.append(remote)
        label = "normal priority" if priority is None else f"SCHED_FIFO {priority} both"
        print(
            f"bridge round trip on localhost, {label} (one request per ms): p50 "
            f"{trip['p50']:.0f} µs, p99 {trip['p99']:.0f} µs, max {trip['max']:.0f} µs"
        )
        print(_remote_line(remote, label), flush=True)
    if args.out is not None:
        args.out.write_text(
            json.dumps({"paced": rows, "round_trip_us": trips, "remote": remotes}, indent=1)
        )
    return 0


def _remote_line(remote: dict, label: str) -> str:
    block = remote["realtime"]
    paced, inside = (
        remote["paced_rms_tracking_error_mm"],
        remote["in_process_rms_tracking_error_mm"],
    )
    error = "-" if paced is None else f"{paced:.4f} mm (x{paced / inside:.4f})"
    return (
        f"remote robust_tracking paced at factor 1, {label}, deadline "
        f"{REMOTE_DEADLINE * 1e3:g} ms: RMS tracking error {error} against {inside:.4f} mm in "
        f"the process; stop {remote['stop_reason']}, {remote['misses']:.0f} misses; lateness "
        f"p99 {block['lateness_us']['p99']:.0f} µs, {block['overruns']} overruns"
    )


if __name__ == "__main__":
    sys.exit(main())
