"""Long runs in bounded memory: rows stream to the files in blocks, the metrics from the
stream equal numpy's on whole columns to the last bit, the plots come from a bounded copy."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
import yaml

from pendulum3d.cosim.build import build_source
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.master import Connection, InstanceSpec, Master
from pendulum3d.cosim.metrics import PairwiseSum, RunMetrics, compute_metrics
from pendulum3d.cosim.results import CsvWriter, Decimated, LogFile, MatWriter, read_mat
from pendulum3d.cosim.run import run_scenario
from pendulum3d.fmus.catalogue import FmuSource

from .conftest import SCENARIOS, TESTS

mat73 = pytest.importorskip("mat73", reason="mat73 reads MAT-file v7.3 (test extra)")


# -- numpy's summation order, streamed ------------------------------------------------------
@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 127, 128, 129, 136, 1000, 4097, 12001, 100_003])
def test_pairwise_sum_equals_numpy_to_the_last_bit(n):
    rng = np.random.default_rng(n)
    values = rng.standard_normal(n) ** 2 * 10.0 ** rng.integers(-9, 3, n)
    expected = np.sum(values)
    for pieces in (1, 3, 64, 4096, 5000):
        summed = PairwiseSum(n)
        for piece in np.array_split(values, max(1, n // pieces)) if n else []:
            summed.add(piece)
        assert summed.total == expected, (n, pieces)
    assert math.fsum(values) == pytest.approx(expected, rel=1e-12, abs=0.0)  # a sum at all


def _columns(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    names = "plant.psi plant.vartheta plant.x plant.y reference.r_x reference.r_y "
    names += "controller.V_x controller.V_y camera.psi camera.vartheta"
    columns = {"time": 0.01 * np.arange(n)}
    columns.update({name: 1e-2 * rng.standard_normal(n) for name in names.split()})
    return columns


def test_metrics_from_blocks_equal_numpy_on_whole_columns():
    columns, window_start, theta, gamma = _columns(12_001), 60.0, 0.01, -0.02
    psi = columns["plant.psi"] - theta
    distance = np.hypot(
        columns["plant.x"] - columns["reference.r_x"], columns["plant.y"] - columns["reference.r_y"]
    )
    window = columns["time"] >= window_start - 1e-9
    independent = {  # the definitions, in plain numpy
        "max_abs_psi_deg": np.degrees(np.max(np.abs(psi))),
        "rms_tracking_error_m": np.sqrt(np.mean(distance**2)),
        "rms_psi_window_deg": np.sqrt(np.mean(psi[window] ** 2)) * 180.0 / math.pi,
        "max_tracking_error_window_m": np.max(distance[window]),
        "rms_measurement_error_psi_deg": (
            np.sqrt(np.mean((columns["camera.psi"] - psi) ** 2)) * 180.0 / math.pi
        ),
    }
    whole = compute_metrics(columns, window_start, theta, gamma)
    for key, value in independent.items():
        assert whole[key] == pytest.approx(float(value), rel=1e-15), key
    assert whole["rms_psi_window_deg"] == float(
        np.sqrt(np.mean(psi[window] * psi[window])) * (180.0 / math.pi)
    )
    for block in (1, 7, 100, 4096, 5000):
        streamed = RunMetrics(12_001, window_start, theta, gamma)
        for first in range(0, 12_001, block):
            streamed.add({k: v[first : first + block] for k, v in columns.items()})
        assert streamed.result() == whole, block


# -- the files of a written run ------------------------------------------------------------
def _regulation(**changes) -> dict:
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["camera"]["mode"] = "geometric"
    document.update(changes)
    return document


@pytest.mark.parametrize(
    "changes",
    [{"stop_time": 3.0}, {"stop_time": 5.0, "fall_limit_deg": 2.0}],
    ids=["complete", "fallen"],
)
def test_streamed_files_and_metrics_equal_the_in_memory_run(tmp_path, changes):
    """Blocks of 7 rows: results.mat holds the very doubles, results.csv their %.10g, and
    metrics.json the metrics of the in-memory run to the last bit (a fallen run's sums
    are replayed from results.mat with the actual row count)."""
    document = _regulation(**changes)
    memory = run_scenario(document, write=False)
    written = run_scenario(document, out_dir=tmp_path / "out", chunk_rows=7)
    assert (memory.stop is None) == ("fall_limit_deg" not in changes)
    for key in ("wall_time_s", "realtime_factor"):
        memory.metrics.pop(key), written.metrics.pop(key)
    on_disk = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert written.metrics == memory.metrics
    assert {k: v for k, v in on_disk.items() if k in memory.metrics} == memory.metrics
    stored = read_mat(tmp_path / "out" / "results.mat", list(memory.columns))
    for name, values in memory.columns.items():
        np.testing.assert_array_equal(stored[name], values, err_msg=name)
    with open(tmp_path / "out" / "results.csv", newline="") as file:
        rows = list(csv.reader(file))
    assert rows[0] == list(memory.columns)
    expected = [[f"{v:.10g}" for v in row] for row in zip(*memory.columns.values(), strict=True)]
    assert rows[1:] == expected


def test_results_mat_is_a_mat_file_7_3(tmp_path):
    h5py = pytest.importorskip("h5py")
    columns = {
        "time": np.arange(5.0),
        "plant.psi": np.linspace(0, 1, 5),
        "camera.K[1,2]": -np.ones(5),
    }
    writer = MatWriter(tmp_path / "r.mat", chunk_rows=2)
    writer.open(list(columns), 5)
    table = np.column_stack(list(columns.values()))
    writer.write(table[:3])
    writer.write(table[3:])
    writer.close()
    header = (tmp_path / "r.mat").read_bytes()[:128]
    assert header.startswith(b"MATLAB 7.3 MAT-file") and header[124:] == b"\x00\x02IM"
    with h5py.File(tmp_path / "r.mat", "r") as file:
        assert file.userblock_size == 512
        assert file["plant"].attrs["MATLAB_class"] == b"struct"
        assert file["plant/psi"].attrs["MATLAB_class"] == b"double"
        assert file["plant/psi"].shape == (1, 5)  # MATLAB: 5 x 1
    content = mat73.loadmat(str(tmp_path / "r.mat"))
    np.testing.assert_array_equal(content["camera"]["K_1_2"], -np.ones(5))
    np.testing.assert_array_equal(content["time"], np.arange(5.0))


def test_decimated_keeps_evenly_spaced_rows_within_its_capacity():
    rows = np.arange(10_000.0).reshape(-1, 2)  # 5000 rows
    for block in (1, 3, 999, 5000):
        kept = Decimated(capacity=600)
        kept.open(["a", "b"], 5000)
        for first in range(0, 5000, block):
            kept.write(rows[first : first + block])
        columns = kept.columns()
        assert kept.stride == 16  # 5000 rows -> 313 of at most 600, every 16th
        np.testing.assert_array_equal(columns["a"], rows[::16, 0])
    short = Decimated(capacity=600)
    short.open(["a", "b"], 500)
    short.write(rows[:500])
    np.testing.assert_array_equal(short.columns()["b"], rows[:500, 1])


def test_results_that_would_not_fit_the_disk_are_refused(tmp_path, capsys):
    out = tmp_path / "huge"
    path = tmp_path / "regulation.yaml"
    path.write_text(yaml.safe_dump(_regulation()))
    assert main(["run", str(path), "--out", str(out), "--stop-time", "1e9"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "1e+11 rows x 36 columns need about" in error
    assert "shorten stop_time or lengthen output_interval" in error
    assert not out.exists() and not list(tmp_path.glob(".huge.*"))


# -- memory does not grow with the stop time -----------------------------------------------
@pytest.fixture(scope="module")
def small_fmus(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("small-fmus")
    sources = {
        "RampSource": "ramp_source_fmu.py",
        "SampleHold": "sample_hold_fmu.py",
        "Chatty": "chatty_fmu.py",
    }
    return {
        name: build_source(FmuSource(name, str(TESTS / "fmus" / file), ()), out, force=True)[0]
        for name, file in sources.items()
    }


class _Files:
    """results.csv, results.mat and the decimated copy, as cosim run writes them."""

    def __init__(self, folder):
        self.writers = [
            CsvWriter(folder / "results.csv"),
            MatWriter(folder / "results.mat", 64),
            Decimated(500),
        ]
        self.largest = 0

    def open(self, names, rows):
        for writer in self.writers:
            writer.open(names, rows)

    def write(self, block):
        self.largest = max(self.largest, len(block))
        for writer in self.writers:
            writer.write(block)


def _peak_memory(small_fmus, folder, stop_time) -> tuple[int, _Files, object]:
    folder.mkdir()
    master = Master(
        [
            InstanceSpec("source", small_fmus["RampSource"]),
            InstanceSpec("hold", small_fmus["SampleHold"]),
        ],
        [Connection("source.y", "hold.u")],
        step=0.01,
        output_interval=0.01,
        chunk_rows=64,
    )
    files = _Files(folder)
    tracemalloc.start()
    try:
        result = master.run(stop_time, sink=files)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    for writer in files.writers[:2]:
        writer.close()
    return peak, files, result


def test_memory_does_not_grow_with_the_stop_time(small_fmus, tmp_path):
    """100 s and 300 s, a row every 10 ms (10 001 and 30 001 rows of 4 columns, 0.32 and
    0.96 MB in memory): the same traced peak to within half of the 0.64 MB the extra rows
    would take if they were kept, blocks of at most 64 rows.

    (The peak itself varies by up to ~0.2 MB from run to run, with whatever the
    interpreter allocates besides; a recorder that kept its rows would add 0.64 MB.)"""
    _peak_memory(small_fmus, tmp_path / "warm", 1.0)  # one-time caches and imports first
    short, _, _ = _peak_memory(small_fmus, tmp_path / "short", 100.0)
    peak, files, result = _peak_memory(small_fmus, tmp_path / "long", 300.0)
    assert result.stop is None and result.rows == 30_001 and files.largest == 64
    held = (30_001 - 10_001) * 4 * 8  # [bytes] the extra rows as float64
    assert abs(peak - short) < held / 2, (short, peak)
    stored = read_mat(tmp_path / "long" / "results.mat", ["time", "hold.y"])
    np.testing.assert_allclose(stored["time"], 0.01 * np.arange(30_001), atol=1e-9)
    np.testing.assert_allclose(stored["hold.y"], stored["time"], atol=1e-9)  # y(t) = t


# -- FMU messages ---------------------------------------------------------------------------------
def test_fmu_log_has_every_message_and_the_summary_is_bounded(small_fmus, tmp_path):
    log = LogFile(tmp_path / "fmu.log")
    master = Master(
        [
            InstanceSpec("a", small_fmus["Chatty"]),
            InstanceSpec("b", small_fmus["Chatty"], period=0.002),
        ],
        [],
        step=0.001,
        log=log,
    )
    result = master.run(2.0)
    log.close()
    lines = (tmp_path / "fmu.log").read_text().splitlines()
    assert sum(line.startswith("a [Warning]") for line in lines) == 2000
    assert sum(line.startswith("b [Warning]") for line in lines) == 1000
    summary = result.log.lines()
    assert summary == [
        "a: 2000 messages of status Warning",
        "  first: a [Warning] logStatusWarning: step 1 at t = 0.000 s",
        "  last:  a [Warning] logStatusWarning: step 2000 at t = 1.999 s",
        "b: 1000 messages of status Warning",
        "  first: b [Warning] logStatusWarning: step 1 at t = 0.000 s",
        "  last:  b [Warning] logStatusWarning: step 1000 at t = 1.998 s",
    ]


_MAT_RSS = """
import os, sys
import numpy as np
from pendulum3d.cosim.results import MatWriter

def rss_mb():
    with open(f"/proc/{os.getpid()}/status") as status:
        return next(int(l.split()[1]) for l in status if l.startswith("VmRSS")) / 1024

writer = MatWriter(sys.argv[1])
writer.open(["time"] + [f"plant.v{j}" for j in range(30)], 300_000)
block = np.random.default_rng(0).standard_normal((4096, 31))
writer.write(block)
before = rss_mb()
for _ in range(72):
    writer.write(block)
print(rss_mb() - before)
writer.close()
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/<pid>/status")
def test_results_mat_writer_does_not_keep_what_it_wrote(tmp_path):
    """300 000 rows x 31 columns (74 MB) through MatWriter: the process grows by far less
    (HDF5's default chunk cache kept every byte: +74 MB)."""
    completed = subprocess.run(
        [sys.executable, "-c", _MAT_RSS, str(tmp_path / "r.mat")],
        capture_output=True, text=True, check=True, timeout=300,
    )  # fmt: skip
    assert float(completed.stdout) < 16.0, completed.stdout
    assert read_mat(tmp_path / "r.mat", ["time"])["time"].shape == (73 * 4096,)


def test_a_sink_that_cannot_write_stops_the_run_cleanly(small_fmus):
    """A full disk mid-run: the run stops with what the FMUs computed, naming the error."""

    class FullDisk:
        def open(self, names, rows):
            self.blocks = 0

        def write(self, block):
            self.blocks += 1
            if self.blocks == 3:
                raise OSError(28, "No space left on device")

    master = Master(
        [InstanceSpec("source", small_fmus["RampSource"])], [], step=0.01, chunk_rows=10
    )
    result = master.run(10.0, sink=FullDisk())
    assert result.stop.kind == "output_error"
    assert result.stop.time == pytest.approx(0.29)  # the 30th row filled the third block
    assert "No space left on device" in result.stop.message and result.rows == 20
