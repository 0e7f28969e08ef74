"""What runs on a Dask worker: the FMU cache and the task that runs one case.

The client builds the FMUs once and registers :class:`FmuCache` with the FMUs' bytes; Dask
runs its ``setup`` on every worker, also on one that joins or restarts later, and each
worker stores each FMU once per content digest (``$COSIM_SWEEP_CACHE``, default
``<temp>/pendulum3d-sweep-<uid>``; a shared path works too, writes are atomic).
:func:`run_case` gets a case as plain data, points ``fmu_dir`` at the cached FMUs and has
the worker's :class:`Runner` process run it, with the case's timeout.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

#: How long a new runner may take to import everything before it counts as broken [s].
RUNNER_START_TIMEOUT_S = 300.0


def cache_root() -> Path:
    """Where this machine's workers keep the FMUs of studies."""
    default = Path(tempfile.gettempdir()) / f"pendulum3d-sweep-{os.getuid()}"
    return Path(os.environ.get("COSIM_SWEEP_CACHE", default))


def digest_of(data: bytes) -> str:
    """Content digest of an FMU (SHA-256, hex)."""
    return hashlib.sha256(data).hexdigest()


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(handle, "wb") as file:
        file.write(data)
    os.replace(temporary, path)


class FmuCache(WorkerPlugin):
    """Stores a study's FMUs on each worker, once per content digest.

    Parameters
    ----------
    blobs : dict
        Content digest -> the FMU's bytes.
    """

    def __init__(self, blobs: dict[str, bytes]):
        self.blobs = blobs
        self.name = "pendulum3d-fmus-" + digest_of("".join(sorted(blobs)).encode())[:16]

    def setup(self, worker=None) -> None:
        for digest, data in self.blobs.items():
            path = cache_root() / "blobs" / f"{digest}.fmu"
            if not path.is_file():
                _write_atomically(path, data)


def fmu_folder(ours: dict[str, str]) -> Path:
    """A folder holding our FMUs as ``<model identifier>.fmu`` (``run_scenario``'s fmu_dir).

    Parameters
    ----------
    ours : dict
        Model identifier -> content digest, all stored by :class:`FmuCache`.
    """
    key = digest_of(repr(sorted(ours.items())).encode())[:16]
    folder = cache_root() / "sets" / key
    if folder.is_dir():
        return folder
    staging = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=_made(cache_root() / "sets")))
    for identifier, digest in ours.items():
        os.link(_blob(digest), staging / f"{identifier}.fmu")
    try:
        os.rename(staging, folder)
    except OSError:  # another worker of this machine was first
        for path in staging.iterdir():
            path.unlink()
        staging.rmdir()
    return folder


def _made(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _blob(digest: str) -> Path:
    path = cache_root() / "blobs" / f"{digest}.fmu"
    if not path.is_file():
        raise FileNotFoundError(f"FMU {digest[:12]} is not in this worker's cache ({path})")
    return path


class CaseTimeoutError(Exception):
    """The case did not finish within its timeout."""


class RunnerDiedError(Exception):
    """The runner process ended while running a case (a crash, the OOM killer)."""


class Runner:
    """A :mod:`pendulum3d.cosim.study.runner` process serving cases over two pipes.

    Its temporary files (its FMUs' extractions) go to a folder of its own, removed once it
    has ended: a runner ends by SIGKILL (a case's timeout, a stopped study, its worker's
    end), which leaves it no chance to remove them itself.
    """

    def __init__(self):
        from multiprocessing.connection import Connection

        self.scratch = tempfile.mkdtemp(prefix="pendulum3d-runner-")
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "pendulum3d.cosim.study.runner"]
            + [str(request_read), str(reply_write)],
            pass_fds=(request_read, reply_write),
            stdin=subprocess.DEVNULL,
            stdout=sys.__stderr__.fileno(),  # an FMU's prints go to the worker's log
            start_new_session=True,  # the terminal's Ctrl-C is for the client, not a case
            # one case per core: OpenCV's own thread pool (the camera's image processing)
            # would compete with the other workers' cases (30 % longer cases on 2 workers)
            env={**os.environ, "OPENCV_FOR_THREADS_NUM": "1", "TMPDIR": self.scratch},
        )
        os.close(request_read)
        os.close(reply_write)
        self.requests = Connection(request_write, readable=False)
        self.replies = Connection(reply_read, writable=False)
        _LIVE.add(self)
        self._receive(RUNNER_START_TIMEOUT_S)

    def run(self, request: dict, timeout: float) -> dict:
        """Send one case; its reply, or CaseTimeoutError / RunnerDiedError (runner gone)."""
        try:
            self.requests.send_bytes(pickle.dumps(request))
        except OSError:
            raise RunnerDiedError(self._ended()) from None
        return self._receive(timeout)

    def _receive(self, timeout: float) -> dict:
        try:
            ready = self.replies.poll(timeout)
            if ready:
                return pickle.loads(self.replies.recv_bytes())
        except (EOFError, OSError):
            raise RunnerDiedError(self._ended()) from None
        self.kill()
        raise CaseTimeoutError(f"no answer within {timeout:g} s")

    def _ended(self) -> str:
        code = self.process.wait()
        self.close()
        if code < 0:
            return f"the case's process died of signal {signal.Signals(-code).name}"
        return f"the case's process exited with code {code}"

    def kill(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()
        self.close()

    def close(self) -> None:
        """Once the process has ended: its pipes closed, its folder removed."""
        self.requests.close()
        self.replies.close()
        shutil.rmtree(self.scratch, ignore_errors=True)
        _LIVE.discard(self)


#: The runners of this process not yet ended: ended at its exit (:func:`_end_runners`).
_LIVE: set[Runner] = set()


@atexit.register
def _end_runners() -> None:
    """At the worker's exit: end its runners and remove their folders (their parent's end
    would kill them, but leave their folders)."""
    for runner in list(_LIVE):
        runner.kill()


#: Each worker thread's runner, started by its first case (one thread per worker process
#: on our local cluster; a worker with more threads runs one case per thread and runner).
_RUNNERS = threading.local()
#: The cases this worker is running, by task key: their runner (None while it starts).
_RUNNING: dict[str, Runner | None] = {}
#: Keys of cases stopped (:func:`stop_cases`) before their runner had started.
_STOPPED: set[str] = set()


def run_case(payload: dict) -> dict:
    """Run one case on this worker (the Dask task of a study).

    Parameters
    ----------
    payload : dict
        ``key`` (the task's); ``document`` (the case's scenario); ``ours`` (model
        identifier -> digest); ``foreign`` (instance -> digest of its ``fmu:``);
        ``timeout_s``; ``columns`` (whether to return the trajectories).

    Returns
    -------
    dict
        The runner's reply (:func:`pendulum3d.cosim.study.runner.run_request`) with
        ``status`` ``timeout`` or ``error`` if the case hung or its process died (or was
        killed by :func:`stop_cases`), and ``wall_time_s``, the case's wall time on the
        worker.
    """
    started = time.perf_counter()
    key = payload["key"]
    _RUNNING[key] = None
    document = dict(payload["document"])
    for instance, digest in payload["foreign"].items():
        document[instance] = {**document[instance], "fmu": str(_blob(digest))}
    request = {
        "document": document,
        "fmu_dir": str(fmu_folder(payload["ours"])),
        "columns": payload["columns"],
    }
    try:
        if getattr(_RUNNERS, "runner", None) is None:
            _RUNNERS.runner = Runner()
        _RUNNING[key] = _RUNNERS.runner
        if key in _STOPPED:
            raise RunnerDiedError("stopped before it ran")
        reply = _RUNNERS.runner.run(request, payload["timeout_s"])
    except CaseTimeoutError as error:
        _drop_runner()
        reply = _failure("timeout", f"timeout: {error}; its process was killed")
    except RunnerDiedError as error:
        _drop_runner()
        reply = _failure("error", str(error))
    finally:
        _RUNNING.pop(key, None)
        _STOPPED.discard(key)
    reply["wall_time_s"] = time.perf_counter() - started
    return reply


def _drop_runner() -> None:
    """This thread's runner ended (if it has not already: a case stopped while its runner
    started leaves it alive, unused) and forgotten; the next case starts a new one."""
    runner = getattr(_RUNNERS, "runner", None)
    if runner is not None:
        runner.kill()
    _RUNNERS.runner = None


def stop_cases(keys: list[str]) -> list[str]:
    """On a worker (``Client.run``, from a study that was stopped): kill the runners of
    the cases among ``keys`` that it is running, so that none runs on; their keys."""
    stopped = [key for key in keys if key in _RUNNING]
    for key in stopped:
        runner = _RUNNING.get(key)
        if runner is None:  # still starting: refused once it has started
            _STOPPED.add(key)
        elif runner.process.poll() is None:
            os.killpg(runner.process.pid, signal.SIGKILL)  # its case ends as RunnerDiedError
    return stopped


def _failure(status: str, message: str) -> dict:
    return {"status": status, "message": message, "metrics": None, "log": [], "run_time_s": None}
