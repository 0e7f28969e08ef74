"""Metrics of a closed-loop run, computed from the recorded rows as they stream past.

:class:`RunMetrics` takes the rows in blocks of any size and keeps only running extremes
and the partial sums of :class:`PairwiseSum`, so a run of any length needs the same
memory; :func:`compute_metrics` is the same computation on whole columns.  Both give the
numbers numpy gives on whole columns to the last bit (``np.max`` and the pairwise
summation of ``np.mean``).
"""

from __future__ import annotations

import math
from collections.abc import Generator, Mapping, Sequence

import numpy as np

DEG = 180.0 / math.pi
#: Length of the "last seconds" window used for regulation runs [s].
REGULATION_WINDOW = 5.0
#: Cut-off [Hz] of the high-pass that gives the angles' high-frequency part in the window,
#: a fourth-order Butterworth run causally from the first row (a stepper's jerks, 6.2).
HIGH_PASS_CUTOFF = 10.0


class ButterworthHighPass:
    """A causal fourth-order Butterworth high-pass, run over blocks with its state kept.

    Two biquads (the bilinear transform, prewarped at the cut-off, of the analogue
    sections ``s^2 / (s^2 + (omega_c / Q) s + omega_c^2)`` with ``Q = 1 / (2 cos(pi/8))``
    and ``1 / (2 cos(3 pi/8))``), each in transposed direct form II.  Plain floats, sample
    by sample: the same numbers whatever the blocks (and no scipy.signal to import, which
    costs a run more than its metrics).

    Parameters
    ----------
    cutoff : float
        [Hz], below the rows' Nyquist frequency.
    interval : float
        The rows' spacing [s].
    """

    def __init__(self, cutoff: float, interval: float):
        k = math.tan(math.pi * cutoff * interval)
        self.sections = []
        for q in (0.5 / math.cos(math.pi / 8.0), 0.5 / math.cos(3.0 * math.pi / 8.0)):
            norm = 1.0 / (1.0 + k / q + k * k)
            # b = norm (1, -2, 1); a = (1, a1, a2)
            self.sections.append((norm, 2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm))
        self.states = [[0.0, 0.0], [0.0, 0.0]]

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """The next values through the filter, shape as ``values``."""
        signal = values.tolist()
        for (b0, a1, a2), state in zip(self.sections, self.states, strict=True):
            s1, s2 = state
            out = []
            append = out.append
            for x in signal:
                y = b0 * x + s1
                s1 = -2.0 * b0 * x - a1 * y + s2
                s2 = b0 * x - a2 * y
                append(y)
            state[0], state[1] = s1, s2
            signal = out
        return np.array(signal)


def default_window_start(stop_time: float, problem: str) -> float:
    """Start of the window for the settled metrics: the last 5 s for regulation, the
    second half of the run (t > 60 s of the 120 s circle runs) for tracking."""
    if problem == "regulation":
        return max(0.0, stop_time - REGULATION_WINDOW)
    return 0.5 * stop_time


#: numpy sums at most this many values without splitting (``PW_BLOCKSIZE``).
NUMPY_PAIRWISE_BLOCK = 128


class PairwiseSum:
    """The sum of ``n`` float64 values fed in pieces, bit-identical to ``np.sum`` of all.

    numpy adds a contiguous float64 array by pairwise summation: an array of more than 128
    values is split at ``n2 = n // 2`` rounded down to a multiple of 8 and each part is
    summed the same way, so the tree of partial sums depends on ``n`` alone.  With ``n``
    known up front the same tree is walked as values arrive: each subtree of at most
    ``block`` values is summed by numpy itself (``np.add.reduce(part, initial=-0.0)`` is
    that subtree's sum exactly, -0.0 adding nothing), and the subtree sums are added in the
    tree's order, ``0.0 + root`` as ``np.add.reduce`` starts from its identity.  Memory: at
    most ``block`` pending values plus what one :meth:`add` brings.

    Parameters
    ----------
    n : int
        How many values will be added.
    block : int
        Largest subtree summed at once (>= 128).
    """

    def __init__(self, n: int, block: int = 4096):
        self.n = n
        self.count = 0
        self.total: float | None = 0.0 if n == 0 else None
        self._pending: list[np.ndarray] = []
        self._pending_count = 0
        self._tree = _pairwise_tree(n, max(block, NUMPY_PAIRWISE_BLOCK))
        self._need = next(self._tree) if n > 0 else 0

    def add(self, values: np.ndarray) -> None:
        """Add the next values (1-D float64, any length; together at most ``n``)."""
        if values.size == 0:
            return
        self.count += values.size
        if self.count > self.n:
            raise ValueError(f"more than the announced {self.n} values")
        self._pending.append(values)
        self._pending_count += values.size
        while self.total is None and self._pending_count >= self._need:
            data = self._pending[0] if len(self._pending) == 1 else np.concatenate(self._pending)
            part = float(np.add.reduce(data[: self._need], initial=-0.0))
            rest = data[self._need :]
            self._pending = [rest] if rest.size else []
            self._pending_count = rest.size
            try:
                self._need = self._tree.send(part)
            except StopIteration as finished:
                self.total = 0.0 + finished.value


def _pairwise_tree(n: int, block: int) -> Generator[int, float, float]:
    """numpy's summation tree of ``n`` values: yields the sizes of the subtrees to sum
    (in order), receives their sums, returns the root's."""
    if n <= block:
        return (yield n)
    half = n // 2
    half -= half % 8
    left = yield from _pairwise_tree(half, block)
    right = yield from _pairwise_tree(n - half, block)
    return left + right


class IncompleteRowsError(ValueError):
    """Fewer rows arrived than :class:`RunMetrics` was told: replay them with their count."""


class RunMetrics:
    """The metrics of :func:`compute_metrics`, accumulated over blocks of rows.

    Parameters
    ----------
    rows : int
        How many rows will arrive (the sums follow numpy's order, which depends on it).
    window_start : float
        Start of the window of the settled metrics [s].
    theta, gamma : float
        Camera inclinations of the plant [rad]: angle metrics are taken from gravity.
    has_camera : bool
        Whether the rows hold ``camera.psi`` and ``camera.vartheta``.
    interval : float, optional
        The rows' spacing [s] (the scenario's ``output_interval``): with it, the angles'
        part above :data:`HIGH_PASS_CUTOFF` and the cart's jerk (third differences of x, y)
        in the window; without it (or rows too sparse for the cut-off) those are None.
    """

    _WHOLE = ("distance", "measurement_psi", "measurement_vartheta")
    _WINDOW = ("psi", "vartheta", "distance")
    _MAXIMA = ("psi", "vartheta", "V_x", "V_y", "distance_window", "offset_window")

    def __init__(
        self,
        rows: int,
        window_start: float,
        theta: float = 0.0,
        gamma: float = 0.0,
        has_camera: bool = True,
        interval: float | None = None,
    ):
        self.rows, self.window_start = rows, float(window_start)
        self.theta, self.gamma, self.has_camera = theta, gamma, has_camera
        self.interval = interval
        self.high_pass = None  # one filter per angle
        if interval is not None and 2.0 * HIGH_PASS_CUTOFF * interval < 1.0:
            self.high_pass = {
                name: ButterworthHighPass(HIGH_PASS_CUTOFF, interval)
                for name in ("psi", "vartheta")
            }
        self.cart_history = (np.empty(0), np.empty(0))  # the last three x, y [m]
        self.lost_steps: float | None = None
        self.seen = 0
        self.window_rows: int | None = None  # rows of the window, once it has begun
        whole = self._WHOLE if has_camera else self._WHOLE[:1]
        self.sums = {name: PairwiseSum(rows) for name in whole}
        self.window_sums: dict[str, PairwiseSum] = {}
        self.maxima: dict[str, float] = {}

    def add(self, columns: Mapping[str, np.ndarray]) -> None:
        """The next rows: ``time``, ``plant.psi``, ... -> 1-D arrays of one length."""
        time = columns["time"]
        if time.size == 0:
            return
        psi = columns["plant.psi"] - self.theta
        vartheta = columns["plant.vartheta"] - self.gamma
        distance = np.hypot(
            columns["plant.x"] - columns["reference.r_x"],
            columns["plant.y"] - columns["reference.r_y"],
        )
        self._maximum("psi", psi)
        self._maximum("vartheta", vartheta)
        if "plant.psi_2" in columns:  # the double pendulum's upper link
            self._maximum("psi_2", columns["plant.psi_2"] - self.theta)
            self._maximum("vartheta_2", columns["plant.vartheta_2"] - self.gamma)
        if "plant.lost_steps" in columns:  # a stepper drive's count, the last row's
            self.lost_steps = float(columns["plant.lost_steps"][-1])
        high = self._high_passed(psi, vartheta)
        jerk, without_jerk = self._cart_jerk(columns["plant.x"], columns["plant.y"])
        self._maximum("V_x", columns["controller.V_x"])
        self._maximum("V_y", columns["controller.V_y"])
        self.sums["distance"].add(distance * distance)
        if self.has_camera:
            for name, angle in (("psi", psi), ("vartheta", vartheta)):
                error = columns[f"camera.{name}"] - angle
                self.sums[f"measurement_{name}"].add(error * error)
        inside = np.flatnonzero(time >= self.window_start - 1e-9)
        if inside.size:
            first = int(inside[0])
            if inside.size != time.size - first:
                raise ValueError("time must increase: the window is the last rows")
            if self.window_rows is None:
                self.window_rows = self.rows - (self.seen + first)
                self.window_sums = {n: PairwiseSum(self.window_rows) for n in self._WINDOW}
                if high is not None:
                    for name in ("psi_high", "vartheta_high"):
                        self.window_sums[name] = PairwiseSum(self.window_rows)
                # the jerk needs three rows before it: none for the run's first three
                self.window_sums["jerk"] = PairwiseSum(
                    max(0, self.window_rows - max(0, 3 - (self.seen + first)))
                )
            elif first:
                raise ValueError("time must increase: the window is the last rows")
            for name, values in (("psi", psi), ("vartheta", vartheta), ("distance", distance)):
                part = values[first:]
                self.window_sums[name].add(part * part)
            if high is not None:
                for name, values in zip(("psi_high", "vartheta_high"), high, strict=True):
                    part = values[first:]
                    self.window_sums[name].add(part * part)
            self.window_sums["jerk"].add(jerk[max(first - without_jerk, 0) :])
            self._maximum("distance_window", distance[first:])
            self._maximum(
                "offset_window", np.hypot(columns["plant.x"][first:], columns["plant.y"][first:])
            )
        self.seen += time.size

    def _high_passed(self, psi: np.ndarray, vartheta: np.ndarray):
        """The angles through the high-pass, its states carried on (None without it)."""
        if self.high_pass is None:
            return None
        return self.high_pass["psi"](psi), self.high_pass["vartheta"](vartheta)

    def _cart_jerk(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, int]:
        """Squared third differences of the cart's x, y per row [m^2], and how many of the
        block's first rows have none (the run's first three rows)."""
        history_x, history_y = self.cart_history
        without = 3 - history_x.size
        x, y = np.concatenate((history_x, x)), np.concatenate((history_y, y))
        self.cart_history = (x[-3:], y[-3:])
        jerk_x, jerk_y = np.diff(x, 3), np.diff(y, 3)
        return jerk_x * jerk_x + jerk_y * jerk_y, without

    def _maximum(self, name: str, values: np.ndarray) -> None:
        largest = np.max(np.abs(values))
        previous = self.maxima.get(name)
        self.maxima[name] = float(largest if previous is None else np.maximum(previous, largest))

    def result(self) -> dict[str, float | None]:
        """The metrics (as :func:`compute_metrics`); IncompleteRowsError if rows are missing."""
        if self.seen != self.rows:
            raise IncompleteRowsError(f"{self.seen} of {self.rows} rows arrived")

        def rms(summed: PairwiseSum | None) -> float:
            if summed is None or summed.n == 0:
                return math.nan
            return math.sqrt(summed.total / summed.n)

        window = self.window_sums.get
        metrics = {
            "max_abs_psi_deg": self.maxima.get("psi", math.nan) * DEG,
            "max_abs_vartheta_deg": self.maxima.get("vartheta", math.nan) * DEG,
            "max_abs_V_x": self.maxima.get("V_x", math.nan),
            "max_abs_V_y": self.maxima.get("V_y", math.nan),
            "rms_tracking_error_m": rms(self.sums["distance"]),
            "window_start_s": self.window_start,
            "rms_psi_window_deg": rms(window("psi")) * DEG,
            "rms_vartheta_window_deg": rms(window("vartheta")) * DEG,
            "rms_tracking_error_window_m": rms(window("distance")),
            "max_tracking_error_window_m": self.maxima.get("distance_window", math.nan),
            "max_cart_offset_window_m": self.maxima.get("offset_window", math.nan),
            "rms_psi_above_10Hz_window_deg": rms(window("psi_high")) * DEG,
            "rms_vartheta_above_10Hz_window_deg": rms(window("vartheta_high")) * DEG,
            "rms_cart_jerk_window_m_s3": (
                math.nan if self.interval is None else rms(window("jerk")) / self.interval**3
            ),
            "lost_steps": math.nan if self.lost_steps is None else self.lost_steps,
        }
        for name in ("psi_2", "vartheta_2"):
            if name in self.maxima:
                metrics[f"max_abs_{name}_deg"] = self.maxima[name] * DEG
        if self.has_camera:
            metrics["rms_measurement_error_psi_deg"] = rms(self.sums["measurement_psi"]) * DEG
            metrics["rms_measurement_error_vartheta_deg"] = (
                rms(self.sums["measurement_vartheta"]) * DEG
            )
        return {
            key: (None if isinstance(v, float) and math.isnan(v) else v)
            for key, v in metrics.items()
        }


def gravity_angles(columns: dict[str, np.ndarray], theta: float = 0.0, gamma: float = 0.0):
    """The pendulum's angles from gravity, psi' = psi - theta and vartheta' = vartheta - gamma.

    The plant's psi and vartheta include the camera inclinations theta and gamma (3.19).

    Returns
    -------
    psi, vartheta : ndarray, shape (n,)
        [rad]
    """
    return columns["plant.psi"] - theta, columns["plant.vartheta"] - gamma


def compute_metrics(
    columns: dict[str, np.ndarray],
    window_start: float,
    theta: float = 0.0,
    gamma: float = 0.0,
    interval: float | None = None,
) -> dict[str, float]:
    """Angles, voltages, tracking and measurement errors of one run.

    Parameters
    ----------
    columns : dict
        Recorded columns (``time``, ``plant.psi``, ``camera.psi``, ``controller.V_x``,
        ``reference.r_x``, ...), each of shape (n,).
    window_start : float
        Start of the window of the settled metrics [s].
    theta, gamma : float
        Camera inclinations of the plant [rad]: angle metrics are taken from gravity.
    interval : float, optional
        The rows' spacing [s], for the high-frequency part and the jerk (:class:`RunMetrics`).

    Returns
    -------
    dict
        Angles in degrees (keys ending ``_deg``), positions in m, voltages in V.  RMS
        values are ``sqrt(np.mean(v * v))`` and maxima ``np.max(np.abs(v))`` of the whole
        columns, to the last bit (:class:`RunMetrics` on a single block).
    """
    metrics = RunMetrics(
        len(columns["time"]), window_start, theta, gamma, "camera.psi" in columns, interval
    )
    metrics.add(columns)
    return metrics.result()


def metrics_of_blocks(
    blocks: Sequence[Mapping[str, np.ndarray]] | None,
    rows: int,
    window_start: float,
    theta: float = 0.0,
    gamma: float = 0.0,
    has_camera: bool = True,
    interval: float | None = None,
) -> dict[str, float | None]:
    """:func:`compute_metrics` of ``rows`` rows that arrive as ``blocks`` (an iterable)."""
    metrics = RunMetrics(rows, window_start, theta, gamma, has_camera, interval)
    for block in blocks or ():
        metrics.add(block)
    return metrics.result()


#: Bands for the settling times of the comparison table: 2 % of the initial angle
#: (4.2.1.5 starts from 1.72 deg) and 1 mm for the cart.
ANGLE_BAND_FRACTION = 0.02
CART_BAND = 0.001


def _settling_time(time: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """Last time |error| leaves the band (None if it is still outside at the end)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return 0.0
    if outside[-1] == error.size - 1:
        return None
    return float(time[outside[-1] + 1])


def comparison_metrics(
    columns: dict[str, np.ndarray], window_start: float, theta: float = 0.0, gamma: float = 0.0
) -> dict:
    """The per-controller figures of the thesis's comparisons (4.2.1.5, 4.2.2.5).

    Returns
    -------
    dict
        ``overshoot_<angle>_deg``: largest excursion past zero opposite to the initial
        angle (below zero from an initial angle of 0, as from a positive one);
        ``settling_<signal>_s``: last time outside the band (2 % of the initial
        angle, 1 mm for the cart); ``max_abs_x_mm``, ``max_abs_y_mm``; peak voltages; RMS
        tracking errors (whole run and from ``window_start``).
    """
    time = columns["time"]
    base = compute_metrics(columns, window_start, theta, gamma)
    angles = dict(zip(("psi", "vartheta"), gravity_angles(columns, theta, gamma), strict=True))
    table = {
        "max_abs_psi_deg": base["max_abs_psi_deg"],
        "max_abs_vartheta_deg": base["max_abs_vartheta_deg"],
    }
    for angle in ("psi", "vartheta"):
        values = angles[angle]
        initial = values[0] if values.size else 0.0
        sign = 1.0 if initial >= 0 else -1.0
        table[f"overshoot_{angle}_deg"] = float(max(0.0, -np.min(sign * values))) * DEG
        band = ANGLE_BAND_FRACTION * abs(initial) if initial else ANGLE_BAND_FRACTION * 1e-2
        table[f"settling_{angle}_s"] = _settling_time(time, values, band)
    for axis in ("x", "y"):
        error = columns[f"plant.{axis}"] - columns[f"reference.r_{axis}"]
        table[f"max_abs_{axis}_mm"] = 1e3 * float(np.max(np.abs(columns[f"plant.{axis}"])))
        table[f"settling_{axis}_s"] = _settling_time(time, error, CART_BAND)
    table["max_abs_V_x"] = base["max_abs_V_x"]
    table["max_abs_V_y"] = base["max_abs_V_y"]
    table["rms_tracking_error_mm"] = 1e3 * base["rms_tracking_error_m"]
    table["rms_tracking_error_window_mm"] = (
        None
        if base["rms_tracking_error_window_m"] is None
        else 1e3 * base["rms_tracking_error_window_m"]
    )
    return table
