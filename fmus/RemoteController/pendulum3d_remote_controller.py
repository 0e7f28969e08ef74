"""RemoteController.fmu: the controller's place, taken by a controller outside the process.

Every step sends the controller's inputs and the time as one UDP datagram to
``host:port`` and sets V_x, V_y from the reply (format: pendulum3d.remote.wire).  A reply
later than ``deadline`` is a miss: the last voltages are held and ``misses`` counts it;
after ``lost_after`` misses in a row ``lost`` turns 1 (the master stops the run there).
Replies to earlier steps (``stale``) and datagrams that are no reply (``garbage``:
truncated, oversized, of a step never sent, non-finite) are counted and dropped.
"""

from __future__ import annotations

import math
import socket
import time

from pythonfmu.enums import Fmi2Status

from pendulum3d.fmus.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pendulum3d.fmus.glue import ModelSlave, Variable
from pendulum3d.remote.wire import DEFAULT_PORT, MAX_DATAGRAM, OPEN, REPLY, REQUEST

#: How long initialisation waits for the remote's answer to the opening request [s].
OPEN_TIMEOUT = 1.0


class RemoteController(ModelSlave):
    """The bridge: a controller FMU whose law runs in another process or on another host."""

    description = (
        "Bridge to a controller outside the process (thesis 6.2): every step sends psi, "
        "vartheta, x, y, r_x, r_y and t as one UDP datagram to host:port and takes V_x, V_y "
        "from the reply (pendulum3d.remote.wire); a reply later than the deadline holds the "
        "last voltages and counts a miss"
    )
    variables = (
        *CONTROLLER_INPUTS,
        *CONTROLLER_OUTPUTS,
        Variable("misses", "output", 0.0, "1", "steps whose reply missed the deadline"),
        Variable("stale", "output", 0.0, "1", "replies to earlier steps, dropped"),
        Variable(
            "garbage",
            "output",
            0.0,
            "1",
            "datagrams dropped as no reply: truncated, oversized, of no step sent, non-finite",
        ),  # fmt: skip
        Variable("lost", "output", 0.0, "1", "1 from lost_after misses in a row on"),
        Variable(
            "host",
            "parameter",
            "",
            description="the remote controller's host name or address (empty: none, the "
            "voltages stay 0)",
        ),  # fmt: skip
        Variable(
            "port",
            "parameter",
            float(DEFAULT_PORT),
            "1",
            "the remote controller's UDP port",
            minimum=1.0,
            maximum=65535.0,
        ),  # fmt: skip
        Variable(
            "deadline",
            "parameter",
            0.0005,
            "s",
            "how long a step waits for its reply before it holds the last voltages",
            minimum=0.0,
            maximum=60.0,
        ),  # fmt: skip
        Variable(
            "lost_after",
            "parameter",
            100.0,
            "1",
            "misses in a row after which the remote controller counts as lost",
            minimum=1.0,
        ),  # fmt: skip
    )

    def exit_initialization_mode(self):
        self._socket = None
        self._failure = None
        self._sequence = OPEN
        self._in_row = 0
        self._request = bytearray(REQUEST.size)
        self._reply = bytearray(MAX_DATAGRAM)
        self._where = f"{self.host}:{int(self.port)}"
        if not self.host.strip():
            self.log("no host: no remote controller, the voltages stay 0")
            return
        try:
            family, kind, protocol, _, address = socket.getaddrinfo(
                self.host, int(self.port), type=socket.SOCK_DGRAM
            )[0]
        except socket.gaierror as error:
            self._fail(f"remote controller host {self.host!r}: {error.strerror}")
            return
        self._socket = socket.socket(family, kind, protocol)
        self._socket.connect(address)  # replies from elsewhere never reach recv
        REQUEST.pack_into(self._request, 0, OPEN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if not self._exchange(OPEN, OPEN_TIMEOUT):
            self._socket.close()
            self._socket = None
            self._fail(
                f"no remote controller answers at {self._where} within {OPEN_TIMEOUT:g} s "
                f"(is one running there? python -m pendulum3d.remote CONTROLLER --port "
                f"{int(self.port)})"
            )

    def _fail(self, reason: str) -> None:
        """Initialisation failed: say why; the first step then fails with it (fmi2Error), so
        that the importer stops cleanly (an exception here would be fmi2Fatal in
        pythonfmu's binary, which leaves the importer no clean way out)."""
        self._failure = f"at initialisation: {reason}"
        self.log(self._failure, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._socket is None:
            if self._failure is not None:
                raise RuntimeError(self._failure)
            return True
        self._sequence += 1
        REQUEST.pack_into(
            self._request, 0, self._sequence, current_time, step_size,
            self.psi, self.vartheta, self.x, self.y, self.r_x, self.r_y,
        )  # fmt: skip
        if self._exchange(self._sequence, self.deadline):
            self._in_row = 0
            return True
        self.misses += 1.0
        self._in_row += 1
        if self._in_row >= self.lost_after and not self.lost:
            self.lost = 1.0
            self.log(
                f"remote controller at {self._where} lost: {self._in_row} replies missed in "
                f"a row at t = {current_time:.3f} s",
                Fmi2Status.warning,
            )
        return True

    def _exchange(self, sequence: int, timeout: float) -> bool:
        """Send the request, wait up to ``timeout`` [s] for its reply; whether it came (and
        set V_x, V_y)."""
        sock, reply = self._socket, self._reply
        until = time.perf_counter() + timeout
        try:
            sock.send(self._request)
        except ConnectionRefusedError:  # an earlier datagram found no one listening
            return False
        while True:
            remaining = until - time.perf_counter()
            if remaining <= 0.0:
                return False
            sock.settimeout(remaining)
            try:
                size = sock.recv_into(reply)
            except TimeoutError:
                return False
            except ConnectionRefusedError:  # no one listens at host:port (any more)
                return False
            if size != REPLY.size:
                self.garbage += 1.0
                continue
            answered, V_x, V_y = REPLY.unpack_from(reply)
            if answered == sequence and math.isfinite(V_x) and math.isfinite(V_y):
                self.V_x, self.V_y = V_x, V_y
                return True
            if answered < sequence:
                self.stale += 1.0
            else:
                self.garbage += 1.0

    def terminate(self):
        if self._socket is not None:
            self._socket.close()
            self._socket = None
