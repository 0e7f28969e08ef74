"""Entry point of the fresh processes that ``cosim check`` and the libcosim runs start.

``python -m pendulum3d.cosim.commands.isolated smoke {master,libcosim} FMU`` runs one smoke
run of :mod:`pendulum3d.cosim.check`; ``... libcosim SSP STOP_TIME OUTPUT_INTERVAL
[COLUMN ...]`` simulates an SSP archive in OSP libcosim
(:func:`pendulum3d.cosim.ssp.run_ssp_in_libcosim`).  Each answers with one JSON line on
standard output: pythonfmu FMUs loaded into one process share one interpreter, so a run
that must see only the code an FMU carries, or may crash, gets a process of its own.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m pendulum3d.cosim.commands.isolated")
    runs = parser.add_subparsers(dest="run", required=True)
    smoke = runs.add_parser("smoke")
    smoke.add_argument("kind", choices=("master", "libcosim"))
    smoke.add_argument("fmu", type=Path)
    libcosim = runs.add_parser("libcosim")
    libcosim.add_argument("ssp", type=Path)
    libcosim.add_argument("stop_time", type=float)
    libcosim.add_argument("output_interval", type=float)
    libcosim.add_argument("columns", nargs="*")
    args = parser.parse_args(argv)
    if args.run == "smoke":
        from pendulum3d.cosim.check import SMOKE_RUNS

        try:
            answer = {"ok": True, "text": SMOKE_RUNS[args.kind](args.fmu)}
        except Exception as error:  # noqa: BLE001 - reported to the parent as a failed check
            answer = {"ok": False, "text": f"{type(error).__name__}: {error}".strip()}
    else:
        from pendulum3d.cosim.ssp import PLANT_COLUMNS, run_ssp_in_libcosim

        recorded, wall_time = run_ssp_in_libcosim(
            args.ssp, args.stop_time, args.output_interval, tuple(args.columns) or PLANT_COLUMNS
        )
        if not all(math.isfinite(v) for values in recorded.values() for v in values):
            print("non-finite values in the libcosim run", file=sys.stderr)
        answer = {"ok": True, "columns": recorded, "wall_time_s": wall_time}
    sys.stdout.write("\n" + json.dumps(answer) + "\n")
    sys.stdout.flush()
    return 0 if answer["ok"] else 1


if __name__ == "__main__":
    from pendulum3d.cosim.signals import die_with_parent

    die_with_parent()  # a killed `cosim check` leaves no smoke run behind
    sys.exit(main(sys.argv[1:]))
