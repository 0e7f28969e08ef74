"""The master's watchdog in this process: which instance and FMI call a stuck run is in,
since which simulated time, and how the run ends (stop reason, message, exit code).

The end-to-end tests with a real stuck FMU run in a fresh process
(tests/test_stuck_fmus.py); here the thread watches a :class:`CallRecord` set by the test,
real signals arrive through the wakeup descriptor, and the process is not ended: the
watchdog's exit is replaced by one that notes the exit code and ends the thread.
"""

from __future__ import annotations

import queue
import signal
import socket
import threading
import time as wall_clock
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from pendulum3d.cosim import watchdog
from pendulum3d.cosim.fmi import Extractions
from pendulum3d.cosim.signals import StopFlag
from pendulum3d.cosim.watchdog import EXIT_TIMEOUT, CallRecord, Watchdog

pytestmark = [
    # Ctrl-C and a hangup as in a terminal, also under ``nohup`` or ``cmd &``
    pytest.mark.usefixtures("interrupt_by_default", "hangup_by_default"),
    pytest.mark.skipif(
        threading.current_thread() is not threading.main_thread(),
        reason="signal handlers are installed in the main thread only",
    ),
    # the watchdog thread ends with SystemExit where the process would end (``exits``)
    pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning"),
]

#: How long a test waits for the watchdog to act before it fails [s] (no timing is asserted).
PATIENCE = 20.0


class Ended(Exception):  # noqa: N818 - an exit, not an error
    """In place of ``os._exit``: the process would end here."""


@pytest.fixture
def exits(monkeypatch) -> queue.Queue:
    """The exit codes the watchdog would end the process with, in place of ``os._exit``."""
    codes: queue.Queue = queue.Queue()

    def exit_now(code: int) -> None:
        codes.put(code)
        raise SystemExit  # ends the watchdog thread, as the real exit ends the process

    monkeypatch.setattr(watchdog, "_exit_now", exit_now)
    return codes


class Run:
    """What the watchdog sees and does: the call record the loop would set, the aborts
    it asks for (kind, message) and the results handed to ``on_abort``."""

    def __init__(self, call=("controller", "fmi2DoStep"), time=0.25):
        self.calls = CallRecord(time)
        self.calls.call = call
        self.aborts: list[tuple[str, str]] = []
        self.handed: list[object] = []

    def abort(self, kind: str, message: str) -> str:
        self.aborts.append((kind, message))
        return f"run so far ({kind})"

    def on_abort(self, result) -> int:
        self.handed.append(result)
        return 7


@contextmanager
def watching(run: Run, call_timeout=None, on_abort=True) -> Iterator[Watchdog]:
    """A watchdog on ``run`` with the stop signals installed as the master's loop has
    them; stopped afterwards (also after it ended the run, whose lock it then holds)."""
    interrupt = StopFlag()
    dog = Watchdog(
        run.calls, interrupt, call_timeout, run.abort, run.on_abort if on_abort else None
    )
    try:
        yield dog
    finally:
        if dog._state.locked():  # the watchdog ended the run: its lock is held for good
            dog._state.release()
        dog.stop()
        interrupt.restore()


def _stderr_until(capfd, text: str) -> str:
    """The standard error written until it holds ``text`` (at most PATIENCE seconds)."""
    seen, deadline = "", wall_clock.monotonic() + PATIENCE
    while text not in seen and wall_clock.monotonic() < deadline:
        wall_clock.sleep(0.02)
        seen += capfd.readouterr().err
    return seen


def test_a_call_beyond_the_timeout_ends_the_run_naming_instance_call_and_time(exits):
    run = Run(("controller", "fmi2DoStep"), time=2.5)
    with watching(run, call_timeout=0.05):
        assert exits.get(timeout=PATIENCE) == 7  # the code on_abort gave
    assert run.aborts == [
        ("fmu_timeout", "controller: fmi2DoStep did not return within the call timeout of "
         "0.05 s (called at t = 2.5 s)"),
    ]  # fmt: skip
    assert run.handed == ["run so far (fmu_timeout)"]


def test_without_on_abort_a_timeout_says_so_and_exits_with_code_1(exits, capfd):
    run = Run(("plant", "fmi3DoStep"), time=0.125)
    with watching(run, call_timeout=0.05, on_abort=False):
        assert exits.get(timeout=PATIENCE) == EXIT_TIMEOUT == 1
    assert capfd.readouterr().err == (
        "cosim: plant: fmi3DoStep did not return within the call timeout of 0.05 s "
        "(called at t = 0.125 s); ending the process\n"
    )


def test_a_failing_write_of_the_results_is_said_and_the_run_ends_all_the_same(exits, capfd):
    run = Run(("plant", "fmi2DoStep"), time=1.0)

    def failing(kind, message):
        raise OSError("disk full")

    run.abort = failing
    with watching(run, call_timeout=0.05):
        assert exits.get(timeout=PATIENCE) == EXIT_TIMEOUT
    assert capfd.readouterr().err == (
        "cosim: plant: fmi2DoStep did not return within the call timeout of 0.05 s "
        "(called at t = 1 s); writing the results failed: disk full\n"
    )


def _steps(run: Run, seconds: float, first: float = 0.0) -> None:
    """The loop moving on: a new macro step every 10 ms for ``seconds``."""
    for k in range(1, round(seconds / 0.01) + 1):
        wall_clock.sleep(0.01)
        run.calls.time = first + k * 0.001


def test_the_timeout_counts_from_the_last_step_and_not_while_results_are_written(exits):
    """Each new call or macro step restarts the clock; it does not run while the master
    writes results (no FMU call to wait for); the call after that which stays is ended."""
    run = Run(("plant", "fmi2DoStep"), time=0.0)
    with watching(run, call_timeout=0.5):
        _steps(run, 1.5)  # 150 macro steps of 10 ms, three timeouts in all
        run.calls.call = None  # writing results, for longer than the timeout
        wall_clock.sleep(0.8)
        assert exits.empty() and run.aborts == []
        run.calls.call = ("plant", "fmi2GetReal")
        assert exits.get(timeout=PATIENCE) == 7
    assert run.aborts == [
        ("fmu_timeout", "plant: fmi2GetReal did not return within the call timeout of 0.5 s "
         "(called at t = 0.15 s)"),
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("signum", "kind", "said", "code"),
    [(signal.SIGTERM, "terminated", "terminated (SIGTERM)", 143),
     (signal.SIGHUP, "hangup", "hangup (SIGHUP)", 129)],
)  # fmt: skip
def test_sigterm_and_sighup_end_the_run_at_once_naming_the_call(exits, signum, kind, said, code):
    run = Run(("camera", "fmi2GetReal"), time=0.75)
    with watching(run, on_abort=False):
        signal.raise_signal(signum)
        assert exits.get(timeout=PATIENCE) == code
    assert run.aborts == [(kind, f"{said}: camera is inside fmi2GetReal since t = 0.75 s")]


def test_a_signal_while_the_master_writes_results_says_so(exits):
    run = Run(None, time=3.0)
    with watching(run):
        signal.raise_signal(signal.SIGTERM)
        assert exits.get(timeout=PATIENCE) == 7
    assert run.aborts == [
        ("terminated", "terminated (SIGTERM): the master is inside writing results since t = 3 s")
    ]


def test_a_first_ctrl_c_names_the_stuck_call_once_a_second_one_aborts(exits, capfd, monkeypatch):
    monkeypatch.setattr(watchdog, "INTERRUPT_NOTICE_S", 0.05)
    run = Run(("controller", "fmi2DoStep"), time=0.5)
    with watching(run, on_abort=False) as dog:
        signal.raise_signal(signal.SIGINT)
        said = _stderr_until(capfd, "again to abort")
        wall_clock.sleep(0.3)  # six notice times more: said once
        said += capfd.readouterr().err
        assert dog.interrupt.requested  # the loop stops at its next safe point
        assert exits.empty() and run.aborts == []
        signal.raise_signal(signal.SIGINT)
        assert exits.get(timeout=PATIENCE) == 130
    notice, rest = said.split("\n", 1)
    assert rest == ""
    prefix = "cosim: waiting for the loop to stop: controller is inside fmi2DoStep since t = 0.5 s"
    assert notice.startswith(prefix + " (for ")
    assert notice.endswith(" s); press Ctrl-C again to abort")
    assert float(notice[len(prefix) + 6 : -len(" s); press Ctrl-C again to abort")]) >= 0.05
    assert run.aborts == [
        ("aborted", "aborted (second Ctrl-C): controller is inside fmi2DoStep since t = 0.5 s")
    ]


def test_a_first_ctrl_c_gives_the_loop_its_time_before_anything_is_said(exits, capfd, monkeypatch):
    """A call stuck without Ctrl-C is not reported (only a timeout would end it); after
    a Ctrl-C the loop has INTERRUPT_NOTICE_S to move on, however long the call lasted
    before (the watchdog, given a call timeout, has been watching it): it does, and
    nothing is said."""
    monkeypatch.setattr(watchdog, "INTERRUPT_NOTICE_S", 0.5)
    run = Run(("controller", "fmi2DoStep"), time=0.5)
    with watching(run, call_timeout=60.0) as dog:
        wall_clock.sleep(0.7)  # stuck beyond the notice time, no Ctrl-C
        signal.raise_signal(signal.SIGINT)
        wall_clock.sleep(0.1)
        _steps(run, 0.3, first=0.5)
        run.calls.call = None
        wall_clock.sleep(0.7)
        assert dog.interrupt.requested
    assert capfd.readouterr().err == ""
    assert exits.empty() and run.aborts == []


def test_stop_ends_the_thread_and_gives_the_wakeup_descriptor_back():
    """An event loop's wakeup descriptor (asyncio sets one) is its own again after the run."""
    theirs = socket.socketpair()
    theirs[1].setblocking(False)
    previous = signal.set_wakeup_fd(theirs[1].fileno())
    try:
        run = Run()
        with watching(run) as dog:
            pass
        assert not dog._thread.is_alive()
        assert signal.set_wakeup_fd(previous) == theirs[1].fileno()
    finally:
        signal.set_wakeup_fd(previous)
        for end in theirs:
            end.close()
    assert run.aborts == []


def test_the_exit_removes_the_free_extraction_folders(monkeypatch, tmp_path):
    """The process ends without its teardown: the FMUs' free folders go first."""
    folders = Extractions()
    folder = tmp_path / "extracted"
    folder.mkdir()
    folders._free[Path("x.fmu")] = (None, [str(folder)])
    monkeypatch.setattr(watchdog, "EXTRACTIONS", folders)
    codes = []

    def exit_(code):
        codes.append(code)
        raise Ended

    monkeypatch.setattr(watchdog.os, "_exit", exit_)
    with pytest.raises(Ended):
        watchdog._exit_now(143)
    assert codes == [143]
    assert not folder.exists()


def test_a_run_outside_the_main_thread_has_the_call_timeout_and_no_signals(exits):
    """A master run in a worker thread (no signal handlers there): the watchdog starts and
    stops without the wakeup descriptor and still ends a call beyond the timeout."""
    runs, errors = [Run(("plant", "fmi2DoStep"), time=4.0), Run()], []

    def worker():
        try:
            with watching(runs[0], call_timeout=0.05) as dog:
                assert not dog.interrupt.installed
                assert exits.get(timeout=PATIENCE) == 7
            with watching(runs[1]):
                pass
        except BaseException as error:  # noqa: BLE001 - reported by the main thread
            errors.append(error)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join(PATIENCE)
    assert errors == [] and not thread.is_alive()
    assert runs[0].aborts == [
        ("fmu_timeout", "plant: fmi2DoStep did not return within the call timeout of 0.05 s "
         "(called at t = 4 s)"),
    ]  # fmt: skip
    assert runs[1].aborts == []


def test_before_the_first_call_nothing_is_timed_out(exits):
    """The record as the master creates it, at the start time: no FMU call yet, so no
    timeout, however long the loop takes to make one; then the first one that stays."""
    run = Run()
    run.calls = CallRecord(1.5)
    with watching(run, call_timeout=0.05):
        wall_clock.sleep(0.3)
        assert exits.empty()
        run.calls.call = ("camera", "fmi2DoStep")
        assert exits.get(timeout=PATIENCE) == 7
    assert run.aborts == [
        ("fmu_timeout", "camera: fmi2DoStep did not return within the call timeout of 0.05 s "
         "(called at t = 1.5 s)"),
    ]  # fmt: skip
