"""The wire format between the RemoteController bridge FMU and a remote controller.

One UDP datagram each way per controller step, fixed layout, little-endian, no padding:

request (bridge -> remote), :data:`REQUEST`, 72 bytes::

    offset  0  uint64   sequence number: 1, 2, ... per step of a run; 0 opens a run
    offset  8  float64  t         [s]    the step's communication point
    offset 16  float64  h         [s]    the step size
    offset 24  float64  psi       [rad]  measured angle psi (the camera's)
    offset 32  float64  vartheta  [rad]  measured angle vartheta
    offset 40  float64  x         [m]    cart position x
    offset 48  float64  y         [m]    cart position y
    offset 56  float64  r_x       [m]    reference position x
    offset 64  float64  r_y       [m]    reference position y

reply (remote -> bridge), :data:`REPLY`, 24 bytes::

    offset  0  uint64   the sequence number of the request it answers
    offset  8  float64  V_x       [V]    motor voltage x axis
    offset 16  float64  V_y       [V]    motor voltage y axis

A request with sequence number 0 (:data:`OPEN`) starts a run: the remote resets its
controller and answers with sequence number 0 and zero voltages; the bridge sends it at
its initialisation and fails if no answer comes.  A reply of another size, or with a
sequence number the bridge did not send, is garbage; one of an earlier step is stale.
Both are counted and dropped.  This module imports only the standard library: the bridge
FMU bundles it.
"""

from __future__ import annotations

import struct

#: The request datagram: sequence number, t, h, psi, vartheta, x, y, r_x, r_y.
REQUEST = struct.Struct("<Q8d")
#: The reply datagram: sequence number, V_x, V_y.
REPLY = struct.Struct("<Q2d")
#: The sequence number of the request that opens a run.
OPEN = 0
#: Default UDP port of a remote controller (unassigned by IANA in the dynamic range).
DEFAULT_PORT = 50_070
#: Largest datagram read: anything longer than a request or reply is garbage, and a
#: buffer one byte larger tells an oversized datagram from one of the right size.
MAX_DATAGRAM = REQUEST.size + 1
