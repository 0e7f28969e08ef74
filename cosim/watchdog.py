"""The master's way out of an FMU call that never returns (docs/long-runs.md).

:class:`CallRecord` is what the loop notes before each FMI call; :class:`Watchdog` is the
thread that reads it when the loop cannot act: after a first Ctrl-C it says which call
the loop is waiting for, after a second one, a SIGTERM or a SIGHUP (or a call longer than
``call_timeout``) it has the results so far written and ends the process.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import sys
import threading
import time as wall_clock

from pendulum3d.cosim.fmi import EXTRACTIONS
from pendulum3d.cosim.signals import STOP_REASONS, describe, exit_code

#: After a first Ctrl-C, how long the loop may take to reach its next safe point before
#: the run says which FMU call it is waiting for [s].
INTERRUPT_NOTICE_S = 2.0
#: Exit code of a run the watchdog ends because an FMU call went beyond ``call_timeout``
#: (as the command line's failed run; a signal's is 128 + its number).
EXIT_TIMEOUT = 1


class CallRecord:
    """The FMI call the loop is in (or made last) and the macro step's time: plain
    attribute stores in the hot path, read by the watchdog of a stuck run.

    Attributes
    ----------
    call : tuple of (str, str) or None
        (instance, FMI function); None while the master writes results.
    time : float
        Start of the current macro step [s].
    """

    __slots__ = ("call", "time")

    def __init__(self, time: float = 0.0):
        self.call: tuple[str, str] | None = None
        self.time = time

    def describe(self) -> str:
        instance, function = self.call or ("the master", "writing results")
        return f"{instance} is inside {function} since t = {self.time:.6g} s"


class Watchdog:
    """A thread that acts when the loop cannot: an FMU call that does not return.

    Python runs a signal handler only in the main thread and between bytecodes, never
    inside a C call, so while an FMU is stuck the loop never sees its interrupt flag.
    The C-level handler still writes each signal's number to the wakeup file descriptor
    (:func:`signal.set_wakeup_fd`); this thread waits on it and on the clock:

    * a first Ctrl-C sets the flag; if the loop is still inside the same FMU call
      :data:`INTERRUPT_NOTICE_S` later, one line on stderr says which (:class:`CallRecord`);
    * a second Ctrl-C, one SIGTERM or SIGHUP, or one call lasting ``call_timeout``, ends
      the run from here: ``abort`` locks the recorder and returns the run so far,
      ``on_abort`` writes it and gives the exit code, and the process ends
      at once (:func:`_exit_now`).

    The thread holds no lock the loop waits for and wakes only on a signal or, with a
    ``call_timeout``, a few times per second.  It can act while the loop is in a native FMU
    (called without the GIL, :class:`pendulum3d.cosim.fmi.FmuInstance`) or in Python code
    of a pythonfmu FMU (which hands over the GIL every few milliseconds); not while a
    pythonfmu FMU is stuck in a C extension that holds the GIL.
    """

    def __init__(self, calls, interrupt, call_timeout, abort, on_abort):
        self.calls, self.interrupt, self.call_timeout = calls, interrupt, call_timeout
        self.abort, self.on_abort = abort, on_abort
        self._state = threading.Lock()  # taken for good by an abort, or by stop()
        self._stopped = False
        self._previous_fd = None
        self._receive, self._send = socket.socketpair()
        for end in (self._receive, self._send):
            end.setblocking(False)
        if interrupt.installed:
            self._previous_fd = signal.set_wakeup_fd(self._send.fileno(), warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="cosim-watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the thread (the loop is done); blocks for good if an abort is under way."""
        with self._state:
            self._stopped = True
        try:
            self._send.send(b"\0")  # wake it up
        except OSError:
            pass
        self._thread.join()
        if self._previous_fd is not None:
            signal.set_wakeup_fd(self._previous_fd)
        self._receive.close()
        self._send.close()

    def _watch(self) -> None:
        interrupts, first_interrupt, noticed = 0, 0.0, False
        seen, seen_since = None, wall_clock.monotonic()
        while True:
            if self.call_timeout is not None:
                poll = min(0.1, self.call_timeout / 4)
            else:
                poll = 0.1 if interrupts and not noticed else None
            readable, _, _ = select.select([self._receive], [], [], poll)
            if self._stopped:
                return
            if readable:
                try:
                    data = self._receive.recv(64)
                except BlockingIOError:
                    data = b""
                for signum in data:
                    if signum == signal.SIGINT:
                        interrupts += 1
                        self.interrupt.requested = True
                        if interrupts == 1:
                            first_interrupt = wall_clock.monotonic()
                    elif signum in STOP_REASONS:  # SIGTERM, SIGHUP: at once
                        message = f"{describe(signum)}: {self.calls.describe()}"
                        self._end(STOP_REASONS[signum], message, exit_code(signum))
                if interrupts >= 2:
                    message = f"aborted (second Ctrl-C): {self.calls.describe()}"
                    self._end("aborted", message, exit_code(signal.SIGINT))
            now = wall_clock.monotonic()
            current = (self.calls.call, self.calls.time)
            if current != seen:
                seen, seen_since = current, now
            stuck_for = now - seen_since if current[0] is not None else 0.0
            if (
                interrupts == 1
                and not noticed
                and now - first_interrupt >= INTERRUPT_NOTICE_S
                and stuck_for >= INTERRUPT_NOTICE_S
            ):
                noticed = True
                _say(
                    f"cosim: waiting for the loop to stop: {self.calls.describe()} "
                    f"(for {stuck_for:.1f} s); press Ctrl-C again to abort"
                )
            if self.call_timeout is not None and stuck_for >= self.call_timeout:
                instance, function = current[0]
                self._end(
                    "fmu_timeout",
                    f"{instance}: {function} did not return within the call timeout of "
                    f"{self.call_timeout:g} s (called at t = {current[1]:.6g} s)",
                    EXIT_TIMEOUT,
                )

    def _end(self, kind: str, message: str, code: int) -> None:
        """Have the run so far written (``kind``: its stop reason) and end the process
        with exit code ``code`` (unless ``on_abort`` gives another)."""
        if not self._state.acquire(blocking=False) or self._stopped:
            return  # the loop has finished on its own
        try:
            result = self.abort(kind, message)
            if self.on_abort is not None:
                code = self.on_abort(result)
            else:
                _say(f"cosim: {message}; ending the process")
        except BaseException as error:  # noqa: BLE001 - the process ends either way
            _say(f"cosim: {message}; writing the results failed: {error}")
        _exit_now(code)


def _exit_now(code: int) -> None:
    """End the process from the watchdog thread, without its normal teardown.

    The one exit of the package that does not return normally: the main thread is inside
    an FMU call that does not return, so it cannot be joined, nor can the FMU be terminated
    or freed; an interpreter teardown would wait for it forever.  The results are written
    by then; the FMUs' free extraction folders are removed and the standard streams flushed.
    """
    EXTRACTIONS.clear()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _say(line: str) -> None:
    """One line on stderr, from any thread."""
    try:
        os.write(sys.stderr.fileno(), (line + "\n").encode(errors="replace"))
    except (OSError, ValueError):
        pass
