"""The board that talks to a virtual helicopter (``virtual://HOST:PORT``).

:meth:`VirtualBoard.open` claims the rig (protocol version 2: the claim's random
token goes with every later command, and a rig claimed by another run is refused
with a message that says so). Each read sends a command carrying the voltages now
held (so it also reloads the helicopter's watchdog) and waits up to ``timeout_s``
for the reply of the same sequence number, dropping older replies; there is no
retransmission, since a late sample is of no use to a controller: a missing reply
is a :class:`BoardError`. Writes are sent without waiting.
:meth:`VirtualBoard.close` sends 0 V until one is acknowledged (up to
:data:`ZERO_TRIES` times), then releases the claim, so that the next run can claim
the rig. Timed reads are paced by the wall clock
(:class:`~heli2dof.boards.base.Pacer`).
"""

from __future__ import annotations

import socket
import time

from heli2dof.boards import protocol as P
from heli2dof.boards.base import BoardError, Pacer

ZERO_TRIES = 20
"""How many times :meth:`VirtualBoard.close` sends 0 V before it gives up."""

CLAIM_TRIES = 10
"""How many times :meth:`VirtualBoard.open` sends its claim (a flood of the public port
can drop some) before it gives up."""


class VirtualBoard:
    """Client of :class:`~heli2dof.boards.virtual.VirtualHelicopter`.

    Parameters
    ----------
    host, port : str, int
        The helicopter's address.
    timeout_s : float
        How long a read waits for its reply (s).
    """

    def __init__(self, host: str, port: int, timeout_s: float = 0.05) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self.url = f"virtual://{host}:{port}"
        self._sock: socket.socket | None = None
        self._seq = 0
        self._held = (0.0, 0.0)
        self._pacer: Pacer | None = None
        self._token = 0
        self.plant_lag_max_s = 0.0
        self.zero_confirmed = False
        self.last_reply: P.Reply | None = None

    @property
    def foreign_datagrams(self) -> int | None:
        """Datagrams the helicopter ignored since this run's claim (from its last reply)."""
        return None if self.last_reply is None else self.last_reply.foreign

    @property
    def armed_watchdog_s(self) -> float | None:
        """The helicopter's watchdog time (s), as its last reply gives it."""
        return None if self.last_reply is None else self.last_reply.watchdog_s

    def _send(self, kind: int, v_pitch: float, v_yaw: float) -> int:
        self._seq += 1
        try:
            self._sock.send(P.pack_request(kind, self._seq, self._token, v_pitch, v_yaw))
        except OSError as exc:
            raise BoardError(f"{self.url}: cannot send ({exc.strerror or exc})") from None
        return self._seq

    def _exchange(self, kind: int, v_pitch: float, v_yaw: float, timeout_s: float) -> P.Reply:
        seq = self._send(kind, v_pitch, v_yaw)
        deadline = time.perf_counter() + timeout_s
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                break
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(256)
            except TimeoutError:
                break
            except OSError as exc:  # e.g. ICMP port unreachable: nobody listens
                raise BoardError(f"{self.url}: not answering ({exc.strerror or exc})") from None
            reply = P.unpack_reply(data)
            if reply is not None and reply.seq == seq:
                self.last_reply = reply
                return reply
        raise BoardError(f"{self.url}: no answer within {timeout_s * 1e3:g} ms")

    def connect(self) -> None:
        """Open the socket to the helicopter (no claim: enough for :meth:`status`)."""
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect((self.host, self.port))
        except OSError as exc:
            self._sock.close()
            self._sock = None
            raise BoardError(f"{self.url}: cannot connect ({exc.strerror or exc})") from None

    def open(self, sample_time_s: float) -> None:
        """Connect and claim the rig; raises :class:`BoardError` if another run holds it."""
        self.connect()
        for attempt in range(CLAIM_TRIES):
            try:
                reply = self._exchange(P.CLAIM, 0.0, 0.0, min(self.timeout_s, 0.1))
                break
            except BoardError:
                if attempt == CLAIM_TRIES - 1:
                    self.disconnect()
                    raise
        if reply.flags & P.REFUSED:
            self.disconnect()
            raise BoardError(
                f"{self.url}: the rig is claimed by another run (it is free when that run "
                f"ends, or {reply.watchdog_s * 1e3:g} ms after its last command)"
            )
        self._token = reply.token
        try:
            self._sock.connect((self.host, reply.port))  # the run's own port from now on
        except OSError as exc:
            self.disconnect()
            raise BoardError(f"{self.url}: cannot connect ({exc.strerror or exc})") from None
        self._pacer = Pacer(sample_time_s)

    def status(self) -> P.Reply:
        """Ask for the helicopter's state without commanding anything."""
        return self._exchange(P.STATUS, 0.0, 0.0, self.timeout_s)

    def read_encoders(self) -> tuple[int, int]:
        """Encoder counts now (re-sends the held voltages)."""
        reply = self._exchange(P.COMMAND, *self._held, self.timeout_s)
        if reply.flags & P.DIVERGED:
            raise BoardError(f"{self.url}: the virtual plant diverged")
        if reply.flags & P.WATCHDOG_TRIPPED:
            raise BoardError(
                f"{self.url}: the helicopter's watchdog expired: no command for "
                f"{reply.watchdog_s * 1e3:g} ms (motors at 0 V, claim lapsed)"
            )
        return reply.pitch_counts, reply.yaw_counts

    def read_next_sample(self) -> tuple[int, int]:
        """Wait for the next sample instant (wall clock), then read the encoders.

        Also keeps :attr:`plant_lag_max_s`, the most the plant's time in a reply ran
        ahead of the sample's own time ``k Ts``: how late the helicopter saw a
        sample, whoever was late (the runner, the link or the helicopter itself).
        """
        self._pacer.wait()
        counts = self.read_encoders()
        lag = self.last_reply.plant_time_s - self._pacer.k * self._pacer.period_s
        self.plant_lag_max_s = max(self.plant_lag_max_s, lag)
        return counts

    def write_voltages(self, v_pitch: float, v_yaw: float) -> None:
        """Send a command; it is held until the next one."""
        self._held = (float(v_pitch), float(v_yaw))
        self._send(P.COMMAND, *self._held)

    def close(self) -> None:
        """Send 0 V until acknowledged (sets :attr:`zero_confirmed`), release the claim
        (the helicopter then holds 0 V whatever it last received), close the socket."""
        if self._sock is None:
            return
        self._held = (0.0, 0.0)
        for kind in (P.COMMAND, P.RELEASE):
            for _ in range(ZERO_TRIES):
                try:
                    self._exchange(kind, 0.0, 0.0, min(self.timeout_s, 0.02))
                except BoardError:
                    continue
                self.zero_confirmed |= kind == P.COMMAND
                break
        self._token = 0
        self.disconnect()

    def disconnect(self) -> None:
        """Release the socket without commanding anything."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
