"""The reference remote controller: one of the package's control laws served over UDP.

The law is the one its controller FMU runs, built the same way (the FMU shell with the
build's designed gains, initialised without FMI: :func:`pendulum3d.cosim.direct.initialised_shell`),
so a run through the bridge in lockstep equals the in-process run to the last bit.  A
request that opens a run (:data:`pendulum3d.remote.wire.OPEN`) initialises a new law;
every other request is one step of it.  Datagrams of the wrong size are dropped.
"""

from __future__ import annotations

import socket

from pendulum3d.controllers.registry import CONTROLLERS
from pendulum3d.cosim.direct import initialised_shell
from pendulum3d.fmus.catalogue import slave_classes
from pendulum3d.remote.wire import MAX_DATAGRAM, OPEN, REPLY, REQUEST

#: Where the remote listens unless told otherwise: this computer only.
DEFAULT_BIND = "127.0.0.1"


class RemoteServer:
    """Serves controller ``controller_id`` on UDP ``bind:port`` (port 0: any free one).

    Raises
    ------
    OSError
        The address cannot be bound (a port in use, an address of no interface here).
    socket.gaierror
        ``bind`` is no host name or address.
    """

    def __init__(self, controller_id: str, bind: str = DEFAULT_BIND, port: int = 0):
        info = CONTROLLERS[controller_id]
        self.shell = initialised_shell(
            slave_classes()[info.model_identifier], "remote", {}, 0.0, None
        )
        family, kind, protocol, _, address = socket.getaddrinfo(bind, port, type=socket.SOCK_DGRAM)[
            0
        ]
        self.socket = socket.socket(family, kind, protocol)
        try:
            self.socket.bind(address)
        except OSError:
            self.socket.close()
            raise
        self.address = self.socket.getsockname()[:2]
        self.garbage = 0  # datagrams dropped: not a request

    def serve(self) -> None:
        """Answer requests until the process is stopped."""
        request, reply = bytearray(MAX_DATAGRAM), bytearray(REPLY.size)
        sock = self.socket
        step = self.shell.law.step
        while True:
            size, sender = sock.recvfrom_into(request)
            if size != REQUEST.size:
                self.garbage += 1
                continue
            sequence, t, h, psi, vartheta, x, y, r_x, r_y = REQUEST.unpack_from(request)
            if sequence == OPEN:
                self.shell.exit_initialization_mode()  # a new law: the state of a new run
                step = self.shell.law.step
                V_x = V_y = 0.0
            else:
                V_x, V_y = step(psi, vartheta, x, y, r_x, r_y, h)
            REPLY.pack_into(reply, 0, sequence, V_x, V_y)
            sock.sendto(reply, sender)

    def close(self) -> None:
        self.socket.close()
