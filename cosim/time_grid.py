"""The time grid of a run: start, stop, master step and recording interval.

The master steps from the start time t_0 at a fixed step h: the communication points are
t_k = t_0 + k h, k = 0 ... n, and the last one is the stop time.  Rows are recorded every
``output_interval`` (a whole multiple of h) from t_0 on, and at the stop time.  A start
or stop time off that grid, or an interval that is no multiple of the step, is bad input
named with its numbers; the 10 ms bound on the interval belongs to the pendulum loop's
figures (:data:`pendulum3d.cosim.scenario.schema.MAX_OUTPUT_INTERVAL`), not to systems in
general.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LOOP_OUTPUT_INTERVAL", "TimeGrid", "default_output_interval", "time_grid"]

#: Relative tolerance of "a whole multiple" (a decimal step such as 0.01 s is no binary
#: fraction: 3 / 0.01 is 299.99999999999994).
TOLERANCE = 1e-6
#: The recording interval of the pendulum loop and the default of any system whose step
#: divides it [s].
LOOP_OUTPUT_INTERVAL = 0.01


class GridError(ValueError):
    """Times that do not lie on the grid of the step; the message names the numbers."""


@dataclass(frozen=True)
class TimeGrid:
    """A validated grid: ``steps`` macro steps of ``step`` from ``start`` to ``stop``,
    a row every ``record_every`` steps (and at the stop)."""

    start: float
    stop: float
    step: float
    steps: int
    record_every: int


def whole_multiple(value: float, step: float) -> int | None:
    """``value / step`` as an int if it is a whole number >= 1 (to 1e-6), else None."""
    ratio = value / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > TOLERANCE * max(1.0, ratio):
        return None
    return n


def default_output_interval(step: float) -> float:
    """10 ms when it is a whole multiple of ``step`` [s], else the step itself (a system
    stepped at 0.1 s records every 0.1 s)."""
    return LOOP_OUTPUT_INTERVAL if whole_multiple(LOOP_OUTPUT_INTERVAL, step) else step


def time_grid(start: float, stop: float, step: float, output_interval: float) -> TimeGrid:
    """The grid of a run, or GridError naming the numbers that do not fit.

    Parameters
    ----------
    start, stop : float
        Start and stop time [s]; ``stop - start`` a whole multiple of ``step``.
    step : float
        Master step h [s], > 0.
    output_interval : float
        Recording interval [s], a whole multiple of ``step``.
    """
    if not step > 0.0:
        raise GridError(f"the step {step!r} s must be > 0")
    if not stop > start:
        raise GridError(f"the stop time {stop!r} s must be after the start time {start!r} s")
    steps = whole_multiple(stop - start, step)
    if steps is None:
        raise GridError(
            f"start time {start!r} s and stop time {stop!r} s are not on one grid of the "
            f"step {step!r} s (stop - start = {stop - start!r} s is no whole multiple of it)"
        )
    record_every = whole_multiple(output_interval, step)
    if record_every is None:
        raise GridError(
            f"the output interval {output_interval!r} s is no whole multiple of the step {step!r} s"
        )
    return TimeGrid(start, stop, step, steps, record_every)
