"""How a process of the package stops on a signal: Ctrl-C (SIGINT), SIGTERM, SIGHUP.

One mechanism for the three (docs/long-runs.md, Signals):

* in the simulation loop, :class:`StopFlag` turns each of them into a flag the loop checks
  between chunks of steps, and the master's watchdog (:mod:`pendulum3d.cosim.watchdog`)
  reads them from the signal wakeup descriptor: a first Ctrl-C stops the run at its next
  safe point, a second one, or one SIGTERM or SIGHUP, at once, with the results so far;
* everywhere else (building, a study waiting on Dask, ``cosim check``'s subprocesses),
  :func:`handled` makes SIGTERM and SIGHUP raise :class:`Terminated`, a
  :class:`KeyboardInterrupt`, so that every path that cleans up after Ctrl-C (a study's
  cluster closed, a staging folder removed, a subprocess killed) does so for them too;
* :func:`deferred` holds all three while result files are being finished;
* :func:`die_with_parent`: a child process of ours ends when the process that started it
  does, also when that one is killed with SIGKILL (Linux).

A signal the process was started to ignore stays ignored (``nohup`` ignores SIGHUP),
except Ctrl-C on the command line (:func:`handled`), which a background job of a script
starts ignoring and which still stops a command.

The exit code of a process a signal ended is 128 + the signal's number, as a shell reports
it: 130 (SIGINT), 143 (SIGTERM), 129 (SIGHUP).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: The signals that stop a run or a command.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: The stop reason (metrics.json's ``stop_reason``) of a run each signal ends.
STOP_REASONS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated", signal.SIGHUP: "hangup"}
#: What the one line on stderr calls each signal.
NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP"}
#: Stop reasons that a signal gives, with their signal (``aborted``: a second Ctrl-C).
SIGNAL_OF_REASON = {
    "interrupted": signal.SIGINT,
    "aborted": signal.SIGINT,
    "terminated": signal.SIGTERM,
    "hangup": signal.SIGHUP,
}
#: Linux prctl(2) option: the signal this process gets when its parent ends.
PR_SET_PDEATHSIG = 1


def exit_code(signum: int) -> int:
    """The exit code of a process ``signum`` ended: 128 + its number, as a shell's."""
    return 128 + int(signum)


def reason_exit_code(reason: str | None) -> int | None:
    """The exit code of a run that stopped with ``reason``, if a signal stopped it."""
    signum = SIGNAL_OF_REASON.get(reason)
    return None if signum is None else exit_code(signum)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP outside the simulation loop (see :func:`handled`).

    A :class:`KeyboardInterrupt`, so that it unwinds as Ctrl-C does.

    Attributes
    ----------
    signum : int
        The signal.
    """

    def __init__(self, signum: int):
        super().__init__(NAMES[signum])
        self.signum = signum


def signal_of(interrupt: KeyboardInterrupt) -> int:
    """The signal behind ``interrupt``: its own for :class:`Terminated`, else SIGINT."""
    return getattr(interrupt, "signum", signal.SIGINT)


def describe(signum: int) -> str:
    """``interrupted (Ctrl-C)``, ``terminated (SIGTERM)``, ``hangup (SIGHUP)``."""
    return f"{STOP_REASONS[signum]} ({NAMES[signum]})"


def _raise_terminated(signum, frame) -> None:
    raise Terminated(signum)


def _ignored(signum: int) -> bool:
    return signal.getsignal(signum) is signal.SIG_IGN


@contextmanager
def handled() -> Iterator[None]:
    """The command line's handling while the block runs: Ctrl-C raises KeyboardInterrupt
    (also in a process started with it ignored, as a background job of a script is),
    SIGTERM and SIGHUP raise :class:`Terminated` (SIGHUP not if ignored, as under
    ``nohup``).  The previous handlers are restored after it; main thread only (a no-op
    elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}
    for signum in (signal.SIGTERM, signal.SIGHUP):
        if not _ignored(signum):
            previous[signum] = signal.signal(signum, _raise_terminated)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class StopFlag:
    """The stop signals as a flag that the simulation loop checks between chunks of steps.

    An exception raised at an arbitrary bytecode would land inside an FMU's Python code
    (pythonfmu slaves run in this interpreter) and leave that FMU broken; the flag stops
    the run cleanly within one chunk (about one simulated second) instead.  The master's
    watchdog reads the same signals from the wakeup descriptor and ends a run at once on
    SIGTERM, SIGHUP or a second Ctrl-C.  Outside the main thread nothing is installed
    (the process's own handling is kept); signals the process ignores stay ignored.

    Attributes
    ----------
    requested : bool
        A stop signal arrived.
    signum : int or None
        The first that arrived.
    """

    def __init__(self):
        self.requested = False
        self.signum: int | None = None
        self._previous: dict[int, object] = {}
        if threading.current_thread() is not threading.main_thread():
            return
        for signum in STOP_SIGNALS:
            if not _ignored(signum):
                self._previous[signum] = signal.signal(signum, self._request)

    def _request(self, signum, frame) -> None:
        self.requested = True
        if self.signum is None:
            self.signum = signum

    @property
    def installed(self) -> bool:
        return bool(self._previous)

    @property
    def reason(self) -> str:
        """The stop reason of the signal that arrived (``interrupted`` before any)."""
        return STOP_REASONS[self.signum or signal.SIGINT]

    def describe(self) -> str:
        """``interrupted (Ctrl-C)``, ``terminated (SIGTERM)`` or ``hangup (SIGHUP)``."""
        return describe(self.signum or signal.SIGINT)

    def restore(self) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous = {}


@contextmanager
def deferred() -> Iterator[None]:
    """Hold the stop signals while the block runs (result files being finished).

    Ctrl-C there is dropped (the files are finished, the run has ended); SIGTERM or
    SIGHUP raises :class:`Terminated` once the block is done.  Main thread only (a no-op
    elsewhere).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []
    previous = {
        signum: signal.signal(signum, lambda signum, frame: arrived.append(signum))
        for signum in STOP_SIGNALS
        if not _ignored(signum)
    }
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    terminating = [signum for signum in arrived if signum != signal.SIGINT]
    if terminating:
        raise Terminated(terminating[0])


def die_with_parent() -> None:
    """Have the kernel end this process (SIGKILL) when its parent does, however that ends.

    For the package's child processes (study runners, ``cosim check``'s and the libcosim
    runs' subprocesses), called first thing in the child.  Linux only (``prctl(2)``,
    ``PR_SET_PDEATHSIG``); elsewhere a no-op.  The signal follows the parent *thread*
    that started the child, and a parent that ended before the call (within the child's
    first milliseconds) is not noticed.
    """
    if sys.platform.startswith("linux"):
        ctypes.CDLL(ctypes.util.find_library("c")).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
