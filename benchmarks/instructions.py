"""``python -m benchmarks.instructions``: instructions per macro step, under callgrind.

On a machine shared with other jobs even CPU times move by a factor of two between runs;
the number of instructions a loop executes does not.  This runs circle_ramp (robust
tracker) under our master (a) and in the direct-call loop (c), each in its own process
under ``valgrind --tool=callgrind`` with instrumentation only around the runs (a small
helper of callgrind's client requests, compiled here with the system C compiler), and
prints one JSON line: instructions per 1 ms step of each, the difference of a
``--long`` and a ``--short`` run so that the set-up cancels, and their ratio.  The
garbage collector is off during the counted runs (a collection of the whole heap would
land in one of the two), and OpenCV runs in the calling thread (its worker threads wait
spinning, for a number of instructions that changes from run to run).  Needs valgrind,
its ``valgrind/callgrind.h`` and a C compiler; about a minute per loop.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: Callgrind's client requests as two functions ctypes can call.
HELPER_SOURCE = """#include <valgrind/callgrind.h>
void count_from_here(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void count_until_here(const char *name)
{
    CALLGRIND_DUMP_STATS_AT(name);
    CALLGRIND_STOP_INSTRUMENTATION;
}
"""

#: The program counted: argv = helper library, loop ("master" or "direct"), stop times.
COUNTED_RUN = """
import ctypes, gc, sys
import cv2
cv2.setNumThreads(0)  # the camera's OpenCV in this thread: no worker spinning, counted or not
from pendulum3d.cosim.bench import CONTROLLER, SCENARIO
from pendulum3d.cosim.direct import run_direct
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario
helper = ctypes.CDLL(sys.argv[1])
run = run_direct if sys.argv[2] == "direct" else lambda s: run_scenario(s, write=False)
run(load_scenario(SCENARIO, controller=CONTROLLER, stop_time=0.2))  # imports, caches
for stop in sys.argv[3:]:
    scenario = load_scenario(SCENARIO, controller=CONTROLLER, stop_time=float(stop))
    gc.collect()
    gc.disable()
    helper.count_from_here()
    run(scenario)
    helper.count_until_here(stop.encode())
    gc.enable()
"""


def count(loop: str, short: float, long: float, folder: Path, helper: Path) -> float:
    """Instructions per macro step of ``loop`` (``master`` or ``direct``)."""
    out = folder / f"{loop}.%p"  # one file per process: the runs may start others
    subprocess.run(
        ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}"]
        + [sys.executable, "-c", COUNTED_RUN, str(helper), loop, str(short), str(long)],
        check=True,
        capture_output=True,
    )
    (first,) = folder.glob(f"{loop}.*.1")  # one dump per counted run
    totals = []
    for dump in (first, first.with_suffix(".2")):
        text = dump.read_text()
        totals.append(int(re.search(r"^summary: (\d+)", text, re.MULTILINE).group(1)))
    return (totals[1] - totals[0]) / round((long - short) / 0.001)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.instructions")
    parser.add_argument("--short", type=float, default=0.5, help="stop time [s] (default 0.5)")
    parser.add_argument("--long", type=float, default=1.5, help="stop time [s] (default 1.5)")
    args = parser.parse_args()
    compiler = shutil.which("cc")
    if shutil.which("valgrind") is None or compiler is None:
        sys.exit("benchmarks.instructions needs valgrind and a C compiler (cc)")
    with tempfile.TemporaryDirectory(prefix="instructions-") as temp:
        folder = Path(temp)
        (folder / "helper.c").write_text(HELPER_SOURCE)
        helper = folder / "helper.so"
        subprocess.run(
            [compiler, "-shared", "-fPIC", "-O2", "-o", str(helper), str(folder / "helper.c")],
            check=True,
        )
        per_step = {
            f"{loop}_per_step": count(loop, args.short, args.long, folder, helper)
            for loop in ("master", "direct")
        }
    per_step["master_over_direct"] = per_step["master_per_step"] / per_step["direct_per_step"]
    print(json.dumps(per_step))


if __name__ == "__main__":
    main()
