"""The virtual helicopter's UDP protocol (version 2), little-endian, one datagram each way.

Request, 40 bytes (``struct`` format ``<4sBBHQQdd``):

======  =======  ==========================================================
offset  type     field
======  =======  ==========================================================
0       4 bytes  magic ``b"H2DV"``
4       uint8    version, 2
5       uint8    kind: 0 command, 1 status query, 2 claim, 3 release
6       uint16   reserved, 0
8       uint64   sequence number, chosen by the client (echoed in the reply)
16      uint64   token: the owner's, from its claim (0 in a status query or a claim)
24      float64  pitch motor voltage (V); used by a command only
32      float64  yaw motor voltage (V); used by a command only
======  =======  ==========================================================

Reply, 82 bytes (``<4sBBHQdqqddQQdH``):

======  =======  ==========================================================
offset  type     field
======  =======  ==========================================================
0       4 bytes  magic ``b"H2DV"``
4       uint8    version, 2
5       uint8    kind of the request answered
6       uint16   status flags: :data:`WATCHDOG_TRIPPED`, :data:`DIVERGED`,
                 :data:`OWNED`, :data:`REFUSED`
8       uint64   sequence number of the request answered
16      float64  plant time (s) of the reported state (0 until the first command)
24      int64    pitch encoder counts since the claim
32      int64    yaw encoder counts since the claim
40      float64  pitch voltage of the owner's last command received (V, as received)
48      float64  yaw voltage of the owner's last command received (V, as received)
56      uint64   token granted (in the reply to a granted claim; 0 in every other reply)
64      uint64   foreign datagrams ignored since the last claim
72      float64  the helicopter's watchdog time (s)
80      uint16   the run's own port (in the reply to a granted claim; 0 otherwise)
======  =======  ==========================================================

Ownership. A run *claims* the rig on the public port and gets a random token and a
port of its own: a socket connected to the claim's address, to which the kernel
delivers nothing from anywhere else, so a flood of the public port cannot crowd out
the run's datagrams. From then on the run sends everything to its port, and only
its commands carrying the token are obeyed. Any other datagram (on the public port
anything but a status query or a claim; on the run's port a datagram without the
token; a claim while the rig is owned; anything malformed or of another version) is
ignored, not answered, and counted in the *foreign* field; a refused claim is
answered with :data:`REFUSED` so a second run can say why. A claim repeated from
the owner's address (its reply was lost) gets the same token and port. The owner's
*release* (with its token) ends the claim. The claim also lapses when the watchdog
expires; the owner's later commands are then refused (answered with
:data:`WATCHDOG_TRIPPED` and :data:`REFUSED`) and the rig stays at 0 V until a new
claim. A status query is answered to anyone, commands nothing and never reveals the
token: it is the test and diagnostics channel.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

MAGIC = b"H2DV"
VERSION = 2
COMMAND, STATUS, CLAIM, RELEASE = 0, 1, 2, 3
KINDS = (COMMAND, STATUS, CLAIM, RELEASE)

WATCHDOG_TRIPPED = 1
"""Flag: the watchdog expired and set the motors to 0 V; the claim lapsed with it."""
DIVERGED = 2
"""Flag: the plant's state became non-finite or too fast; the plant is frozen."""
OWNED = 4
"""Flag: a run holds the rig's claim (its watchdog has not expired)."""
REFUSED = 8
"""Flag: this request was not obeyed (a claim while owned, or the lapsed owner's command)."""

REQUEST = struct.Struct("<4sBBHQQdd")
REPLY = struct.Struct("<4sBBHQdqqddQQdH")


class Request(NamedTuple):
    """A decoded request."""

    kind: int
    seq: int
    token: int
    v_pitch: float
    v_yaw: float


class Reply(NamedTuple):
    """A decoded reply."""

    kind: int
    flags: int
    seq: int
    plant_time_s: float
    pitch_counts: int
    yaw_counts: int
    v_pitch_last: float
    v_yaw_last: float
    token: int
    foreign: int
    watchdog_s: float
    port: int


def pack_request(kind: int, seq: int, token: int, v_pitch: float, v_yaw: float) -> bytes:
    """Encode a request."""
    return REQUEST.pack(MAGIC, VERSION, kind, 0, seq, token, v_pitch, v_yaw)


def unpack_request(data: bytes) -> Request | None:
    """Decode a request; ``None`` for a datagram that is not one."""
    if len(data) != REQUEST.size:
        return None
    magic, version, kind, _, seq, token, vp, vy = REQUEST.unpack(data)
    if magic != MAGIC or version != VERSION or kind not in KINDS:
        return None
    return Request(kind, seq, token, vp, vy)


def pack_reply(reply: Reply) -> bytes:
    """Encode a reply."""
    return REPLY.pack(MAGIC, VERSION, *reply)


def unpack_reply(data: bytes) -> Reply | None:
    """Decode a reply; ``None`` for a datagram that is not one."""
    if len(data) != REPLY.size:
        return None
    magic, version, *fields = REPLY.unpack(data)
    if magic != MAGIC or version != VERSION:
        return None
    return Reply(*fields)
