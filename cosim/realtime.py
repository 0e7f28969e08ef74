"""A run paced by the wall clock: macro step k starts at t_wall0 + k h / factor.

The pacer stands on the master's per-step hook (``Master.run(pace=...)``): it wraps the
function that steps the due instances of a macro step, so a run that is not paced runs
the master's loop unchanged.  Before the instances of step k step, the pacer waits for
the step's absolute deadline ``t_wall0 + k h / factor`` (absolute: an early or late step
moves no later deadline, so the wall clock and the simulated time do not drift apart):
it sleeps until :data:`SPIN` before the deadline and then polls the clock until the
deadline has passed (time.sleep wakes about 80 µs late on this kind of machine, by
milliseconds when it is loaded; the poll takes that error out; docs/realtime.md has the
measurements).  After the last step it waits for ``t_wall0 + N h / factor``, so a run of
stop time T takes T / factor of wall time.

What it measures (:meth:`PacingStats.report`, the ``realtime`` block of metrics.json):
the lateness of each step's start against its deadline (a histogram of 1 µs bins: fixed
memory, however long the run), the overruns (steps whose work, with the recording that
follows it, ended after the next deadline) and their longest run, and the drift, the
end of the run against ``t_wall0 + N h / factor``.  A machine that cannot keep up still
completes the run; ``strict`` stops it after that many overruns in a row
(``stop_reason: deadline``).

Python's garbage collector is kept out of the loop (``collect_garbage=False`` leaves it
alone, to measure its effect): the objects alive at the start are frozen (gc.freeze),
automatic collection is off during the run, and the youngest generation is collected at
safe points, in the slack of a step that has at least :data:`GC_SLACK` of it left, once
every :data:`GC_EVERY` steps.

:func:`realtime_settings` applies the Linux settings a real-time run may use (SCHED_FIFO
priority, locked memory, one CPU) and says which of them were not permitted.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from pendulum3d.cosim.master import StopInfo, StopSimulation

#: Wait this long before a deadline by polling the clock instead of sleeping [s]: longer
#: than time.sleep's usual late wake-up (p50 80 µs measured on the 2-core machine of
#: docs/realtime.md), short enough to leave the CPU to others for most of a 1 ms step.
SPIN = 150e-6
#: Collect the youngest generation once every this many steps (frozen GC) ...
GC_EVERY = 1000
#: ... in a step with at least this much slack before its deadline [s].
GC_SLACK = 400e-6
#: Lateness histogram: 1 µs bins below FINE_US, then 1 ms bins up to COARSE_MS; later
#: starts go to the last bin (their maximum is kept exactly).  Fixed memory (110 000
#: counts), however long the run.
FINE_US = 10_000
COARSE_MS = 100_000
#: ``histogram[COARSE_OFFSET + m]`` counts the starts m ms late (m >= FINE_US / 1000).
COARSE_OFFSET = FINE_US - FINE_US // 1000
#: The percentiles of the lateness reported.
PERCENTILES = (50.0, 99.0, 99.9)


@dataclass(frozen=True)
class RealtimeOptions:
    """How a run is paced (``cosim run --realtime``; the scenario's ``realtime`` key).

    Attributes
    ----------
    factor : float
        Simulated seconds per wall-clock second (1: real time; 4: four times faster).
    strict : int or None
        Stop the run after this many overruns in a row (None: never).
    collect_garbage : bool
        Keep Python's garbage collector out of the loop (frozen, collected at safe points).
    spin : float
        Poll the clock for this long before each deadline [s] (:data:`SPIN`).
    rt_priority : int or None
        SCHED_FIFO priority of the loop's thread (1-99), if permitted.
    cpu : int or None
        Run the loop on this CPU only, if permitted.
    lock_memory : bool
        mlockall(MCL_CURRENT | MCL_FUTURE), if permitted.
    """

    factor: float = 1.0
    strict: int | None = None
    collect_garbage: bool = True
    spin: float = SPIN
    rt_priority: int | None = None
    cpu: int | None = None
    lock_memory: bool = True


@dataclass
class PacingStats:
    """What a paced run measured (filled by :class:`Pacer` while the run goes on).

    ``histogram[i]``: the steps that started i µs after their deadline (i < FINE_US), or
    i - COARSE_OFFSET ms after it.
    """

    factor: float
    step: float
    spin: float
    collect_garbage: bool
    histogram: list[int] = field(default_factory=lambda: [0] * (COARSE_OFFSET + COARSE_MS))
    max_lateness_ns: int = 0
    steps: int = 0
    overruns: int = 0
    longest_overrun_run: int = 0
    drift_ns: int | None = None
    wall_time_s: float = 0.0
    gc_collections: int = 0
    settings: dict = field(default_factory=dict)

    def percentile_us(self, q: float) -> float | None:
        """The ``q``-th percentile of the lateness [µs] (nearest rank; to the µs below
        FINE_US, to the ms above, never above the maximum)."""
        total = sum(self.histogram)
        if total == 0:
            return None
        rank = max(1, math.ceil(q * total / 100.0 - 1e-9))  # 99.9 % of 1000: the 999th
        seen, last = 0, len(self.histogram) - 1
        for index, count in enumerate(self.histogram):
            seen += count
            if seen >= rank:
                if index < FINE_US:
                    return float(index)
                if index == last:  # beyond the histogram: the largest is known
                    return self.max_lateness_ns / 1e3
                return min(1000.0 * (index - COARSE_OFFSET), self.max_lateness_ns / 1e3)
        raise AssertionError("unreachable: the ranks add up to total")

    def report(self) -> dict:
        """The ``realtime`` block of metrics.json (µs, s)."""
        return {
            "factor": self.factor,
            "step_s": self.step,
            "steps": self.steps,
            "lateness_us": {
                **{f"p{q:g}": self.percentile_us(q) for q in PERCENTILES},
                "max": self.max_lateness_ns / 1e3,
            },
            "overruns": self.overruns,
            "longest_overrun_run": self.longest_overrun_run,
            "drift_us": None if self.drift_ns is None else self.drift_ns / 1e3,
            "wall_time_s": self.wall_time_s,
            "spin_us": self.spin * 1e6,
            "gc": "frozen, collected at safe points" if self.collect_garbage else "untouched",
            "gc_collections": self.gc_collections,
            **self.settings,
        }


class Pacer:
    """Paces a master's macro steps by the wall clock (the hook ``Master.run(pace=...)``).

    Parameters
    ----------
    step : float
        Macro step h [s].
    n_steps : int
        Steps of the run (after the last one the pacer waits for the end of the run).
    options : RealtimeOptions
    """

    def __init__(self, step: float, n_steps: int, options: RealtimeOptions):
        if not (math.isfinite(options.factor) and options.factor > 0):
            raise ValueError(f"realtime factor {options.factor!r}: a number > 0")
        self.step, self.n_steps, self.options = step, n_steps, options
        self.stats = PacingStats(options.factor, step, options.spin, options.collect_garbage)

    def __call__(self, advance: Callable[[tuple, float], None]) -> Callable[[tuple, float], None]:
        """``advance(due, t)`` (the master's stepping of one macro step), paced."""
        stats, options = self.stats, self.options
        histogram = stats.histogram
        clock, sleep = time.perf_counter_ns, time.sleep
        period_ns = self.step * 1e9 / options.factor  # float: k * period_ns does not drift
        spin_ns = round(options.spin * 1e9)
        fine, coarse_offset = FINE_US, COARSE_OFFSET
        last_bin = len(histogram) - 1
        strict = options.strict or 0
        n_steps = self.n_steps
        collect = options.collect_garbage
        gc_slack_ns = round(GC_SLACK * 1e9)
        state = {"k": 0, "wall0": 0, "in_row": 0, "since_gc": 0}

        def paced(due: tuple, t: float) -> None:
            k = state["k"]
            if k == 0:  # step 0 starts the clock: it has no lateness of its own
                state["wall0"] = clock()
            else:
                deadline = state["wall0"] + int(k * period_ns)
                now = clock()
                if now > deadline:  # the previous step's work ended after this deadline
                    _overran(state, stats, strict, t)
                else:
                    state["in_row"] = 0
                    if collect:
                        state["since_gc"] += 1
                        if state["since_gc"] >= GC_EVERY and deadline - now > gc_slack_ns:
                            gc.collect(0)
                            stats.gc_collections += 1
                            state["since_gc"] = 0
                            now = clock()
                    if deadline - now > spin_ns:
                        sleep((deadline - now - spin_ns) * 1e-9)
                    while now < deadline:
                        now = clock()
                late = now - deadline
                if late > stats.max_lateness_ns:
                    stats.max_lateness_ns = late
                late_us = late // 1000
                if late_us < fine:
                    histogram[late_us] += 1
                else:
                    histogram[min(late_us // 1000 + coarse_offset, last_bin)] += 1
            advance(due, t)
            k += 1
            state["k"] = stats.steps = k
            if k == n_steps:
                self._finish(state["wall0"] + int(k * period_ns), state["wall0"])

        return paced

    def _finish(self, end_deadline: int, wall0: int) -> None:
        """After the last step: wait for the end of the run; the drift against it."""
        now = time.perf_counter_ns()
        if now <= end_deadline:
            spin_ns = round(self.options.spin * 1e9)
            if end_deadline - now > spin_ns:
                time.sleep((end_deadline - now - spin_ns) * 1e-9)
            while now < end_deadline:
                now = time.perf_counter_ns()
        else:  # the last step overran the end
            self.stats.overruns += 1
        self.stats.drift_ns = now - end_deadline
        self.stats.wall_time_s = (now - wall0) / 1e9

    @contextmanager
    def garbage_kept_out(self) -> Iterator[None]:
        """Around the run: the GC frozen and switched off (with ``collect_garbage``)."""
        if not self.options.collect_garbage:
            yield
            return
        was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            yield
        finally:
            if was_enabled:
                gc.enable()
            gc.unfreeze()


def _overran(state: dict, stats: PacingStats, strict: int, t: float) -> None:
    """Count an overrun; StopSimulation after ``strict`` of them in a row."""
    stats.overruns += 1
    state["in_row"] += 1
    if state["in_row"] > stats.longest_overrun_run:
        stats.longest_overrun_run = state["in_row"]
    if strict and state["in_row"] >= strict:
        raise StopSimulation(
            StopInfo(
                "deadline",
                t,
                f"{state['in_row']} macro steps in a row overran their deadline at "
                f"t = {t:.3f} s (realtime factor {stats.factor:g}, strict after {strict})",
            )
        )


def summary_line(block: dict) -> str:
    """One line of a paced run's ``realtime`` block, for the terminal."""
    late = block["lateness_us"]

    def us(value):
        return "-" if value is None else f"{value:.0f}"

    drift = block["drift_us"]
    return (
        f"  real time x{block['factor']:g}: lateness p50 {us(late['p50'])} / p99 "
        f"{us(late['p99'])} / p99.9 {us(late['p99.9'])} / max {us(late['max'])} µs, "
        f"{block['overruns']} overruns (longest run {block['longest_overrun_run']}), "
        f"drift {'-' if drift is None else f'{drift:.0f} µs'}"
    )


MCL_CURRENT, MCL_FUTURE = 1, 2  # <sys/mman.h>


@contextmanager
def realtime_settings(options: RealtimeOptions) -> Iterator[tuple[dict, list[str]]]:
    """Apply the Linux real-time settings of ``options`` to this thread while the block
    runs; yields (what was applied, one text per setting that was not permitted).

    SCHED_FIFO at ``rt_priority`` (needs CAP_SYS_NICE or an RLIMIT_RTPRIO), memory
    locked by mlockall (needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK), the CPU affinity
    ``cpu``.  The scheduling policy and the affinity are restored afterwards; locked
    memory is unlocked.
    """
    applied: dict = {"rt_priority": None, "cpu": None, "memory_locked": False}
    refused: list[str] = []
    previous_policy = os.sched_getscheduler(0)
    previous_param = os.sched_getparam(0)
    previous_cpus = os.sched_getaffinity(0)
    libc = ctypes.CDLL(None, use_errno=True)
    if options.cpu is not None:
        try:
            os.sched_setaffinity(0, {options.cpu})
            applied["cpu"] = options.cpu
        except OSError as error:
            refused.append(f"CPU affinity {options.cpu} ({error.strerror})")
    if options.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.rt_priority))
            applied["rt_priority"] = options.rt_priority
        except OSError as error:
            refused.append(f"SCHED_FIFO priority {options.rt_priority} ({error.strerror})")
    if options.lock_memory:
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            applied["memory_locked"] = True
        else:
            refused.append(f"locked memory ({os.strerror(ctypes.get_errno())})")
    try:
        yield applied, refused
    finally:
        if applied["memory_locked"]:
            libc.munlockall()
        if applied["rt_priority"] is not None:
            os.sched_setscheduler(0, previous_policy, previous_param)
        if applied["cpu"] is not None:
            os.sched_setaffinity(0, previous_cpus)
