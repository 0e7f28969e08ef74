"""``python -m pendulum3d.remote CONTROLLER [--port P] [--bind ADDRESS]``."""

from __future__ import annotations

import argparse
import os
import socket
import sys

from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.remote.wire import DEFAULT_PORT

EXIT_BAD_INPUT, EXIT_INTERRUPTED = 2, 130


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pendulum3d.remote",
        description=(
            "Serve one of the package's control laws, with its designed gains, to the "
            "RemoteController bridge FMU over UDP (format: pendulum3d.remote.wire; "
            "docs/realtime.md). Prints 'serving CONTROLLER on ADDRESS:PORT' once it listens."
        ),
    )
    parser.add_argument("controller", choices=list(CONTROLLERS), metavar="CONTROLLER",
                        help=f"one of {', '.join(CONTROLLERS)}")  # fmt: skip
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT,
        help=f"UDP port (default {DEFAULT_PORT}; 0: any free one, printed)",
    )  # fmt: skip
    parser.add_argument(
        "--bind", default="127.0.0.1", metavar="ADDRESS",
        help="address to listen on (default 127.0.0.1: this computer only; 0.0.0.0 for "
        "every interface, to serve a master on another computer)",
    )  # fmt: skip
    parser.add_argument(
        "--rt-priority", type=int, metavar="N",
        help="answer at SCHED_FIFO priority N (1-99) where permitted",
    )  # fmt: skip
    args = parser.parse_args(argv)
    prog = parser.prog
    if not 0 <= args.port <= 65535:
        print(f"{prog}: error: --port {args.port}: a port 0-65535", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.rt_priority is not None and not 1 <= args.rt_priority <= 99:
        print(f"{prog}: error: --rt-priority {args.rt_priority}: 1-99", file=sys.stderr)
        return EXIT_BAD_INPUT
    from pendulum3d.remote.server import RemoteServer

    try:
        server = RemoteServer(args.controller, args.bind, args.port)
    except socket.gaierror as error:
        print(f"{prog}: error: --bind {args.bind}: {error.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(
            f"{prog}: error: cannot listen on {args.bind}:{args.port}: {error.strerror}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except OSError as error:
            print(
                f"{prog}: warning: SCHED_FIFO priority {args.rt_priority} not applied "
                f"({error.strerror}); serving at normal priority",
                file=sys.stderr,
            )
    host, port = server.address
    print(f"serving {args.controller} on {host}:{port}", flush=True)
    try:
        server.serve()
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
