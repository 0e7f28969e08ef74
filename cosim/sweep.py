"""Studies: many cases of one scenario over parameters and controllers, run on Dask.

:func:`run_study` runs the cases of a study (:mod:`pendulum3d.cosim.study.spec`) that are
not yet in its folder's table, on a local cluster of worker processes (one per core, one
thread each: pythonfmu FMUs share their process's interpreter) or on an existing Dask
cluster, and appends each finished case to ``cases.csv`` at once
(:mod:`pendulum3d.cosim.study.table`); then writes the summary and the plots
(:mod:`pendulum3d.cosim.study.report`).  :func:`execute` is the engine underneath, also
used by ``cosim compare``.

The FMUs are built once, here, and reach the workers as bytes (:class:`FmuCache`); each
case crosses the wire as plain data and runs in a runner process on its worker
(:mod:`pendulum3d.cosim.study.runner`), which is killed when the case exceeds its timeout.
A worker that dies (killed, lost) has its case run again on another worker by Dask.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pendulum3d.cosim import signals
from pendulum3d.cosim.scenario import ScenarioError
from pendulum3d.cosim.study.spec import Case, Study
from pendulum3d.cosim.study.table import INTERRUPTED
from pendulum3d.cosim.study.worker import FmuCache, digest_of, run_case, stop_cases

#: How long to try to reach a scheduler given by address [s].
SCHEDULER_TIMEOUT_S = 30.0


def case_fmus(cases: list[Case]) -> tuple[dict[str, str], dict[str, bytes], dict[str, dict]]:
    """The FMUs of the cases, read once.

    Returns
    -------
    ours : dict
        Model identifier -> content digest of every FMU of ours the cases use.
    blobs : dict
        Content digest -> bytes of every FMU (ours and those given by ``fmu:``).
    foreign : dict
        Case id -> {instance: content digest} of the FMUs the case brings with ``fmu:``.
    """
    from pendulum3d.cosim.run import our_fmus

    ours, blobs, foreign, digests = {}, {}, {}, {}

    def digest(path: Path) -> str:
        if path not in digests:
            data = path.read_bytes()
            digests[path] = digest_of(data)
            blobs[digests[path]] = data
        return digests[path]

    built: dict[str, Path] = {}
    for case in cases:
        components = case.scenario.components
        if any(c.fmu is None and c.model_identifier not in built for c in components.values()):
            built.update(our_fmus(case.scenario))  # already built by load_study: a check
        foreign[case.id] = {}
        for instance, component in components.items():
            if component.fmu is None:
                ours[component.model_identifier] = digest(built[component.model_identifier])
            else:
                foreign[case.id][instance] = digest(Path(component.fmu))
    return ours, blobs, foreign


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A Dask client: of a new local cluster of ``workers`` processes, or of ``scheduler``.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); ``workers`` is then ignored.

    Raises
    ------
    ScenarioError
        The scheduler cannot be reached (a bad ``--scheduler``).
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, ValueError, TypeError) as error:
            raise ScenarioError(
                "command line", "--scheduler", scheduler, f"a running Dask scheduler ({error})"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,  # one case per process: pythonfmu FMUs share the interpreter
        processes=True,
        dashboard_address=":0",  # a free port (its HTTP server runs even without a dashboard)
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def execute(
    cases: list[Case],
    on_reply: Callable[[Case, dict], None],
    *,
    timeout_s: float,
    workers: int | None = None,
    scheduler: str | None = None,
    columns: bool = False,
) -> None:
    """Run ``cases`` on Dask and call ``on_reply(case, reply)`` as each one finishes.

    ``reply`` is :func:`pendulum3d.cosim.study.worker.run_case`'s: ``status``, ``message``,
    ``metrics``, ``log``, ``run_time_s``, ``wall_time_s`` and, with ``columns``, the
    trajectories.  A case whose worker died four times (Dask's ``allowed-failures``) is
    reported as ``error``.  Ctrl-C, SIGTERM or SIGHUP (a KeyboardInterrupt,
    :mod:`pendulum3d.cosim.signals`) stops the cases running on a worker then (their
    runner processes killed, also on a cluster given by ``scheduler``) and reports them
    with status ``interrupted`` and raises it again.  Leaving this function, by its end or
    an exception, closes its client, which releases the cases not finished (Dask runs
    none of them after), and a local cluster, whose worker processes end with it.
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    if not cases:
        return
    ours, blobs, foreign = case_fmus(cases)
    token = uuid.uuid4().hex[:8]
    with dask_client(workers, scheduler) as client:
        client.register_plugin(FmuCache(blobs))
        futures = {}
        for case in cases:
            key = f"case-{case.id}-{token}"
            payload = {
                "key": key,
                "document": case.document,
                "ours": ours,
                "foreign": foreign[case.id],
                "timeout_s": timeout_s,
                "columns": columns,
            }
            futures[client.submit(run_case, payload, key=key)] = case
        try:
            for future in as_completed(futures):
                case = futures.pop(future)
                try:
                    reply = future.result()
                except KilledWorker as error:
                    reply = _lost(f"every worker that ran it died ({error})")
                except Exception as error:  # failed on the worker itself, cancelled on the cluster
                    reply = _lost(f"{type(error).__name__}: {error}")
                future.release()
                on_reply(case, reply)
        except KeyboardInterrupt as stop:
            with signals.deferred():  # a second signal waits until this is written
                for case in _stop_running(client, {f.key: case for f, case in futures.items()}):
                    on_reply(case, _interrupted(signals.signal_of(stop)))
            raise


def _stop_running(client, cases: dict[str, Case]) -> list[Case]:
    """Stop those of ``cases`` (by task key) that a worker is running; them, in order."""
    try:
        found = client.run(stop_cases, list(cases))
    except Exception:  # noqa: BLE001 - a worker gone meanwhile: its cases are not running
        found = {}
    keys = {key for stopped in found.values() for key in stopped}
    return [case for key, case in cases.items() if key in keys]


def _interrupted(signum: int) -> dict:
    reply = _lost(f"{signals.describe(signum)} while it ran; --resume runs it again")
    reply["status"] = INTERRUPTED
    return reply


def _lost(message: str) -> dict:
    return {
        "status": "error",
        "message": message,
        "metrics": None,
        "log": [],
        "run_time_s": None,
        "wall_time_s": None,
    }


class StudyProgress:
    """Cases done, failed and the time left, on one line of stderr.

    On a terminal the line is redrawn after each case; otherwise a line is printed after
    each tenth of the cases.
    """

    def __init__(self, total: int, label: str, stream=None):
        self.total, self.label = total, label
        self.stream = stream if stream is not None else sys.stderr  # the current one
        self.done = self.failed = self.fell = 0
        self.started = time.perf_counter()
        self.tty = self.stream.isatty()
        self._next_line = 0.1

    def __call__(self, status: str) -> None:
        self.done += 1
        self.failed += status in ("timeout", "error")
        self.fell += status == "fell"
        fraction = self.done / self.total  # called once per case: total >= done >= 1
        if not self.tty and fraction < self._next_line - 1e-12 and self.done < self.total:
            return
        self._next_line = math.floor(fraction * 10 + 1e-9) / 10 + 0.1
        elapsed = time.perf_counter() - self.started
        remaining = elapsed * (1.0 - fraction) / fraction
        width = 30
        filled = int(width * fraction)
        line = (
            f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
            f"done, {self.fell} fell, {self.failed} failed, ETA {remaining:4.0f} s"
        )
        self.stream.write(f"\r{line} " if self.tty else f"{line}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class StudyResult:
    """Outcome of :func:`run_study`."""

    study: Study
    out_dir: Path
    records: list[dict]
    ran: int
    summary: str


def record_of(case: Case, reply: dict) -> dict:
    """A case's line of ``cases.jsonl`` (see :meth:`CaseTable.append`)."""
    return {
        "case_id": case.id,
        "index": case.index,
        "controller": case.controller,
        "values": case.values,
        "status": reply["status"],
        "message": reply["message"],
        "metrics": reply["metrics"],
        "wall_time_s": reply["wall_time_s"],
        "scenario": case.document,
    }


def run_study(
    study: Study,
    out_dir: Path | str | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    plot: bool = True,
) -> StudyResult:
    """Run the cases of ``study`` not yet in its table; then write the summary and plots.

    Parameters
    ----------
    study : Study
        From :func:`pendulum3d.cosim.study.spec.load_study`.
    out_dir : path, optional
        The study folder (default ``results/study-<name>``).
    workers, scheduler : optional
        As :func:`dask_client`.
    resume : bool
        Continue the study in ``out_dir``: run only the cases not in its table, or
        recorded there as ``interrupted``.
    progress : bool
        Show the progress line on stderr.
    plot : bool
        Draw the PNG plots.

    Raises
    ------
    OutputError
        ``out_dir`` cannot hold this study.
    KeyboardInterrupt
        Ctrl-C, SIGTERM or SIGHUP (:class:`pendulum3d.cosim.signals.Terminated`): the
        table holds every case finished until then, and those running then as
        ``interrupted``.
    """
    import yaml

    from pendulum3d.cosim.study import report
    from pendulum3d.cosim.study.table import CaseTable, columns

    out = Path(out_dir) if out_dir is not None else Path("results") / f"study-{study.name}"
    table = CaseTable(out, columns(study.keys, study.metrics), resume)
    try:
        text = (
            Path(study.source).read_text()
            if study.source != "<study>"
            else yaml.safe_dump(study.document, sort_keys=False)
        )
        (out / "study.yaml").write_text(text)  # the study as run
        pending = [case for case in study.cases if not table.finished(case.id)]
        bar = StudyProgress(len(pending), study.name) if progress else None

        def on_reply(case: Case, reply: dict) -> None:
            table.append(record_of(case, reply))
            if bar is not None and reply["status"] != INTERRUPTED:  # not done
                bar(reply["status"])

        try:
            execute(
                pending, on_reply, timeout_s=study.timeout_s, workers=workers, scheduler=scheduler
            )
        finally:
            if bar is not None:
                bar.close()
        table.finish([case.id for case in study.cases])
    finally:
        table.close()
    records = list(table.records.values())
    summary = report.write_report(out, study, records, plot=plot)
    return StudyResult(study, out, records, len(pending), summary)
