"""Throughput of `cosim sweep` and its per-case overhead: python -m benchmarks.sweep_throughput

1. The delay-margin study (studies/delay_margin.yaml, 100 cases of 10 s) on a local cluster
   of 1 and of 2 worker processes: cases per second and their ratio (want >= 1.8 on two free
   cores).
2. The per-case overhead outside the simulation loop, from ``--cases`` runs of the 20 s
   regulation scenario on one worker: the case's wall time on its worker minus the loop's
   (metrics.json ``wall_time_s``), split into ``run_scenario``'s own set-up (load, FMU
   instantiation, camera calibration, metrics) and the engine's (pipe, pickles, Dask), and
   the time between two replies at the client minus the loop's (want <= 10 % of the loop).

The times exclude resolving the study (``load_study``) and starting the cluster and the
runners (once per study, printed apart).  Never a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

from pendulum3d.cosim.study.spec import load_study
from pendulum3d.cosim.sweep import execute


def timed_study(study, workers: int) -> dict:
    """Run the study's cases; the times of its replies at the client."""
    stamps, replies = [], []
    started = time.perf_counter()

    def on_reply(case, reply):
        stamps.append(time.perf_counter())
        replies.append(reply)

    execute(study.cases, on_reply, timeout_s=study.timeout_s, workers=workers)
    first = stamps[0] - started  # cluster start, FMU cache, runner start and one case
    steady = (stamps[-1] - stamps[0]) / max(len(stamps) - 1, 1)
    return {"first_s": first, "steady_s_per_case": steady, "replies": replies, "stamps": stamps}


def throughput(study_path: str, cases: int | None) -> None:
    study = load_study(study_path)
    if cases:
        study.cases = study.cases[:cases]
    rows = {}
    for workers in (1, 2):
        run = timed_study(study, workers)
        rows[workers] = run
        print(
            f"delay margin, {len(study.cases)} cases, {workers} worker(s): "
            f"{1.0 / run['steady_s_per_case']:.3f} cases/s after the first "
            f"({run['first_s']:.1f} s to the first reply; "
            f"{run['stamps'][-1] - run['stamps'][0] + run['first_s']:.1f} s in all)"
        )
    ratio = rows[1]["steady_s_per_case"] / rows[2]["steady_s_per_case"]
    print(f"throughput 2 workers / 1 worker: {ratio:.2f} (want >= 1.8)")


def overhead(cases: int) -> None:
    study = load_study(
        {"scenario": "regulation", "vary": {"seed": list(range(1, cases + 1))}, "metrics": ["fell"]}
    )
    run = timed_study(study, 1)
    replies = run["replies"][1:]  # the first case also imports in its fresh runner
    loop = statistics.median(r["metrics"]["wall_time_s"] for r in replies)
    setup = statistics.median(r["run_time_s"] - r["metrics"]["wall_time_s"] for r in replies)
    engine = statistics.median(r["wall_time_s"] - r["run_time_s"] for r in replies)
    client = run["steady_s_per_case"] - loop
    # the gap at the client beyond the worker's own time (scheduling, table), as means
    gap = run["steady_s_per_case"] - statistics.mean(r["wall_time_s"] for r in replies)
    print(f"20 s regulation, {cases} cases on 1 worker (medians, from the second case):")
    print(f"  simulation loop                      {loop:7.3f} s")
    print(f"  run_scenario outside the loop        {setup:7.3f} s  ({100 * setup / loop:5.1f} %)")
    print(f"  engine (pipe, pickles, worker)       {engine:7.3f} s  ({100 * engine / loop:5.1f} %)")
    print(f"  client's time per case - loop        {client:7.3f} s  ({100 * client / loop:5.1f} %)")
    print(f"  of which Dask and the client (means) {gap:7.3f} s  ({100 * gap / loop:5.1f} %)")
    print(f"  first reply after {run['first_s']:.1f} s (cluster, FMU cache, runner start, 1 case)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", default="studies/delay_margin.yaml")
    parser.add_argument("--cases", type=int, help="only the first N cases of the study")
    parser.add_argument("--overhead-cases", type=int, default=6)
    parser.add_argument("--only", choices=("throughput", "overhead"))
    args = parser.parse_args(argv)
    if args.only != "overhead":
        throughput(args.study, args.cases)
    if args.only != "throughput":
        overhead(args.overhead_cases)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
