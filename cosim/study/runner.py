"""The process that runs a study's cases on a worker, one after the other.

Each thread of a Dask worker starts one runner
(:class:`pendulum3d.cosim.study.worker.Runner`) and hands it one case at a time over a
pipe.  The runner is a separate process so that a case whose
FMU never returns from doStep (the worker kills the runner after the case's timeout) or
crashes (a segfault, the OOM killer) ends that case only, not the worker; it is reused
across cases so that a case costs no interpreter start or imports.

Protocol, over two pipes whose file descriptors are the command-line arguments: the
runner sends ``{"ready": True}`` once imported, then answers each request
``{"document", "fmu_dir", "columns"}`` with one reply (:func:`run_request`); pickles of
plain data (dicts, floats, strings, bytes), length-prefixed by
:class:`multiprocessing.connection.Connection`.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import time
from multiprocessing.connection import Connection

#: How often the runner checks that the worker that started it is alive [s].
PARENT_CHECK_S = 1.0


def run_request(request: dict) -> dict:
    """Run one case: ``run_scenario(write=False)`` on its document.

    Returns
    -------
    dict
        ``status`` (``ok``, ``fell`` or ``error``), ``message`` (why the run stopped, or
        None), ``metrics`` (metrics.json's content), ``log`` (the FMUs' messages),
        ``run_time_s`` (wall time of ``run_scenario``) and, if ``columns`` was asked for,
        ``columns``: name -> (dtype string, bytes) of each recorded column.
    """
    from pendulum3d.cosim.run import run_scenario

    started = time.perf_counter()
    try:
        result = run_scenario(request["document"], fmu_dir=request["fmu_dir"], write=False)
    except Exception as error:  # a bad FMU, a bad case: recorded, the study goes on
        return {
            "status": "error",
            "message": f"{type(error).__name__}: {error}",
            "metrics": None,
            "log": [],
            "run_time_s": time.perf_counter() - started,
        }
    stop = result.stop
    status = "ok" if stop is None else ("fell" if result.metrics["fell"] else "error")
    reply = {
        "status": status,
        "message": None if stop is None else stop.message,
        "metrics": result.metrics,
        "log": [f"{m.instance}: {m.text.strip()}" for m in result.log],
        "run_time_s": time.perf_counter() - started,
    }
    if request.get("columns"):
        reply["columns"] = {
            name: (values.dtype.str, values.tobytes()) for name, values in result.columns.items()
        }
    return reply


def _exit_when_orphaned(parent: int) -> None:
    """End this process once the worker that started it is gone (killed, crashed), within
    :data:`PARENT_CHECK_S`: where :func:`pendulum3d.cosim.signals.die_with_parent` cannot
    (not Linux), or the worker ended before the runner made that call."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


def main(argv: list[str]) -> None:
    """Serve cases from the pipe ``argv[0]``, answer on ``argv[1]``, until the pipe closes."""
    from pendulum3d.cosim.signals import die_with_parent

    die_with_parent()  # at once when its worker ends, however (Linux; elsewhere the thread)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's to handle
    requests = Connection(int(argv[0]), writable=False)
    replies = Connection(int(argv[1]), readable=False)
    threading.Thread(target=_exit_when_orphaned, args=(os.getppid(),), daemon=True).start()
    import pendulum3d.cosim.run  # noqa: F401  (imported before "ready": not a case's time)

    replies.send_bytes(pickle.dumps({"ready": True}))
    while True:
        try:
            request = pickle.loads(requests.recv_bytes())
        except (EOFError, OSError):
            break
        reply = run_request(request)
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            replies.send_bytes(pickle.dumps(reply))
        except OSError:
            break


if __name__ == "__main__":
    main(sys.argv[1:])
