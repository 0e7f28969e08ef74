"""Soak: ``cosim run regulation`` for a long simulated time in bounded memory.

``python -m benchmarks.soak`` runs the command line twice, for 20 s (the reference) and
for ``--stop-time`` (default 3600 s), each in its own process, and reports each run's
peak resident memory (``ru_maxrss`` of that process, from ``os.wait4``), wall time,
simulated time and the sizes of its result files.  ``--interrupt-after S`` sends Ctrl-C
to the long run S seconds after it started (e.g. ``--stop-time 1e6 --interrupt-after 60``)
and checks that the files it leaves are complete.  Not a test: it takes minutes.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REFERENCE_STOP_TIME = 20.0


def run(stop_time: float, out: Path, camera: str, interrupt_after: float | None) -> dict:
    """One ``cosim run`` process; its peak RSS [MB], wall time [s] and result files."""
    scenario = out.parent / f"{out.name}.yaml"
    import yaml

    from pendulum3d.cosim.scenario.schema import SHIPPED_SCENARIOS

    document = yaml.safe_load((SHIPPED_SCENARIOS / "regulation.yaml").read_text())
    document["camera"]["mode"] = camera
    scenario.write_text(yaml.safe_dump(document))
    command = [sys.executable, "-m", "pendulum3d.cosim", "run", str(scenario)]
    command += ["--stop-time", repr(stop_time), "--out", str(out), "--no-plot"]
    began = time.perf_counter()
    with open(out.parent / f"{out.name}.stderr", "w") as stderr:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr)
        if interrupt_after is not None:
            time.sleep(interrupt_after)  # a benchmark: a person pressing Ctrl-C
            process.send_signal(signal.SIGINT)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - began
    metrics = json.loads((out / "metrics.json").read_text())
    with open(out / "results.csv", newline="") as file:
        lengths = {len(row) for row in csv.reader(file)}
    return {
        "stop_time_s": stop_time,
        "exit_code": process.returncode,
        "peak_rss_mb": usage.ru_maxrss / 1024,  # kB on Linux
        "process_wall_time_s": wall,
        "simulated_time_s": metrics["simulated_time_s"],
        "realtime_factor": metrics["realtime_factor"],
        "stop_reason": metrics["stop_reason"],
        "csv_rows_all_complete": len(lengths) == 1,
        "files_mb": {p.name: p.stat().st_size / 1e6 for p in sorted(out.iterdir()) if p.is_file()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.soak", description=__doc__)
    parser.add_argument("--stop-time", type=float, default=3600.0, help="long run [s]")
    parser.add_argument("--interrupt-after", type=float, metavar="S", help="Ctrl-C after S s")
    parser.add_argument("--camera", choices=("image", "geometric"), default="image")
    parser.add_argument("--out", type=Path, help="folder for both runs (default: a temporary one)")
    parser.add_argument("--json", type=Path, help="also write the numbers as JSON")
    args = parser.parse_args(argv)
    folder = args.out or Path(tempfile.mkdtemp(prefix="cosim-soak-"))
    folder.mkdir(parents=True, exist_ok=True)
    runs = [
        run(REFERENCE_STOP_TIME, folder / "reference", args.camera, None),
        run(args.stop_time, folder / "long", args.camera, args.interrupt_after),
    ]
    print(f"{'stop time [s]':>14} {'simulated [s]':>14} {'wall [s]':>9} {'peak RSS [MB]':>14} "
          f"{'exit':>5}  files [MB]")  # fmt: skip
    for r in runs:
        files = ", ".join(f"{name} {size:.2f}" for name, size in r["files_mb"].items())
        print(
            f"{r['stop_time_s']:>14g} {r['simulated_time_s']:>14.1f} "
            f"{r['process_wall_time_s']:>9.1f} {r['peak_rss_mb']:>14.1f} {r['exit_code']:>5}  "
            f"{files}"
        )
    growth = runs[1]["peak_rss_mb"] - runs[0]["peak_rss_mb"]
    print(f"peak RSS of the long run - the 20 s run's: {growth:+.1f} MB; "
          f"result files complete: {all(r['csv_rows_all_complete'] for r in runs)}")  # fmt: skip
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": runs, "rss_growth_mb": growth}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
