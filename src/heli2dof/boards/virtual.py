"""The virtual helicopter: the nonlinear plant against the wall clock, behind a UDP socket.

It behaves like the rig seen through a data-acquisition board and an amplifier:

- **Plant.** The equations of :mod:`heli2dof.model` advanced by the engine's
  :func:`~heli2dof.engine.kernel.rk4_step` in fixed steps of the scenario's
  ``step_s``, with the scenario's true parameters, parameter changes and
  disturbance torques looked up by RK4 step index exactly as the simulator does
  (:func:`~heli2dof.engine.simulate.parameter_schedule`,
  :func:`~heli2dof.engine.kernel.external_torque`). The plant rests at the
  scenario's initial state until the first command arrives; that arrival is plant
  time 0. From then on, whenever a datagram arrives (or the watchdog fires) the
  plant catches up with the wall clock: it has done ``round(t_wall / step_s)``
  steps. A command's voltages hold from the first step not yet done, so a command
  sent at a sample instant ``k Ts`` acts on ``[k Ts, ...)`` as in the simulator,
  as long as it arrives within half a step.
- **Amplifier.** Voltages are clipped to the true ``v_pitch_max_V`` and
  ``v_yaw_max_V`` in force; a non-finite voltage counts as 0 V.
- **Encoders.** Counts since the initial pose, ``encoder_counts`` of
  :mod:`heli2dof.sensors` with the scenario's counts per revolution (the same
  function the encoder measurement model uses).
- **Link.** Each command is lost with probability ``loss`` (no effect, no reply),
  else delivered after ``latency_s + jitter_s u``, ``u`` uniform on [0, 1), in
  order, from ``numpy.random.default_rng(seed)`` (one or two draws per command).
- **Watchdog.** No command for ``watchdog_s`` and the motors go to 0 V from that
  instant; the next reply carries :data:`~heli2dof.boards.protocol.WATCHDOG_TRIPPED`.

No mechanical stops are modelled (the rig's pitch rests on a stop near -40 deg).
The wire format is in :mod:`heli2dof.boards.protocol`.
"""

from __future__ import annotations

import collections
import math
import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from heli2dof.boards import protocol as P
from heli2dof.boards.base import freeze_heap
from heli2dof.engine.kernel import hold_voltages, is_diverged
from heli2dof.engine.simulate import kernel_inputs
from heli2dof.params import V_PITCH_MAX, V_YAW_MAX
from heli2dof.scenario import Scenario
from heli2dof.sensors import S_PITCH0, S_Q_PITCH, S_Q_YAW, S_YAW0, encoder_counts


@dataclass(frozen=True)
class LinkModel:
    """Seeded imperfections of the link, applied to commands (not to status queries).

    Attributes
    ----------
    latency_s : float
        Fixed delay of each command (s).
    jitter_s : float
        Extra delay, uniform on ``[0, jitter_s)`` (s).
    loss : float
        Probability that a command is lost (no effect, no reply).
    seed : int
        Seed of ``numpy.random.default_rng``.
    """

    latency_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("latency_s", "jitter_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be a non-negative number")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError("loss must be in [0, 1)")


class VirtualHelicopter:
    """The plant of ``scenario`` served on a UDP socket (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        Initial state, true parameters and their changes, disturbances, ``step_s``
        and the encoders' counts per revolution.
    host, port : str, int
        Where to listen; port 0 picks a free port (read it from :attr:`port`).
    link : LinkModel
        Latency, jitter and loss of commands.
    watchdog_s : float
        Without a command for this long (s), the motors go to 0 V.
    """

    def __init__(
        self,
        scenario: Scenario,
        host: str = "127.0.0.1",
        port: int = 0,
        link: LinkModel = LinkModel(),
        watchdog_s: float = 0.1,
    ) -> None:
        if not watchdog_s > 0:
            raise ValueError("watchdog_s must be positive")
        inputs = kernel_inputs(scenario)
        self._h = scenario.step_s
        self._plant = (
            inputs.param_rows,
            inputs.param_start,
            inputs.dist_start,
            inputs.dist_end,
            inputs.dist_torque,
        )
        cfg = inputs.sensor_cfg
        self._encoders = (cfg[S_PITCH0], cfg[S_Q_PITCH], cfg[S_YAW0], cfg[S_Q_YAW])
        self._x = tuple(float(v) for v in inputs.x0)
        self._steps = 0
        self._t0: float | None = None
        self._v = (0.0, 0.0)
        self._v_last = (0.0, 0.0)
        self._last_command: float | None = None
        self._tripped = False
        self._diverged = False
        self.watchdog_s = watchdog_s
        self.link = link
        self._rng = np.random.default_rng(link.seed)
        self._queue: collections.deque[tuple[float, P.Request, tuple]] = collections.deque()
        self._stop = False
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self.host, self.port = self._sock.getsockname()[:2]
        # load every compiled function before serving, not at the first datagrams
        hold_voltages(self._x, 0, 0, 0.0, 0.0, self._h, *self._plant)
        encoder_counts(self._x[0], self._encoders[0], self._encoders[1])
        is_diverged(self._x)

    # ------------------------------------------------------------------ plant

    def _catch_up(self, wall: float) -> None:
        """Advance the plant to ``round((wall - t0) / step_s)`` steps."""
        if self._t0 is None or self._diverged:
            return
        target = math.floor((wall - self._t0) / self._h + 0.5)
        if target > self._steps:
            x, done, diverged = hold_voltages(
                self._x, self._steps, target, *self._v, self._h, *self._plant
            )
            self._x, self._steps, self._diverged = x, done, diverged

    def _amplifier(self, v_pitch: float, v_yaw: float) -> tuple[float, float]:
        """Commanded voltages as the amplifiers give them now: clipped to the limits
        in force at the current step (a non-finite command gives 0 V)."""
        rows, starts = self._plant[0], self._plant[1]
        p = rows[np.searchsorted(starts, self._steps, side="right") - 1]
        out = []
        for v, limit in ((v_pitch, p[V_PITCH_MAX]), (v_yaw, p[V_YAW_MAX])):
            out.append(min(max(v, -limit), limit) if math.isfinite(v) else 0.0)
        return out[0], out[1]

    def _check_watchdog(self, wall: float) -> None:
        """Set 0 V from the instant the watchdog expired, if it has."""
        if self._last_command is None or self._tripped:
            return
        expiry = self._last_command + self.watchdog_s
        if wall >= expiry:
            self._catch_up(expiry)
            self._v = (0.0, 0.0)
            self._tripped = True

    def _reply(self, req: P.Request, flags: int) -> bytes:
        p0, qp, y0, qy = self._encoders
        if self._diverged:
            flags |= P.DIVERGED
        return P.pack_reply(
            P.Reply(
                kind=req.kind,
                flags=flags,
                seq=req.seq,
                plant_time_s=self._steps * self._h,
                pitch_counts=encoder_counts(self._x[0], p0, qp) if not self._diverged else 0,
                yaw_counts=encoder_counts(self._x[2], y0, qy) if not self._diverged else 0,
                v_pitch_last=self._v_last[0],
                v_yaw_last=self._v_last[1],
            )
        )

    def handle(self, req: P.Request, wall: float) -> bytes:
        """Process one delivered request at wall time ``wall`` (s); return the reply."""
        self._check_watchdog(wall)
        self._catch_up(wall)
        flags = P.WATCHDOG_TRIPPED if self._tripped else 0
        if req.kind == P.COMMAND:
            if self._t0 is None:
                self._t0 = wall
            self._tripped = False
            self._v_last = (req.v_pitch, req.v_yaw)
            self._v = self._amplifier(*self._v_last)
            self._last_command = wall
        return self._reply(req, flags)

    @property
    def state(self) -> tuple[float, float, float, float]:
        """The plant state at the last step done (rad, rad/s)."""
        return self._x

    @property
    def applied_voltages(self) -> tuple[float, float]:
        """The voltages now held on the motors (V, before the amplifier's clipping)."""
        return self._v

    # ------------------------------------------------------------------ serving

    def _receive(self, wall: float) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(256)
            except BlockingIOError:
                return
            req = P.unpack_request(data)
            if req is None:
                continue
            if req.kind == P.STATUS:
                self._sock.sendto(self.handle(req, wall), addr)
                continue
            link = self.link
            if link.loss and self._rng.random() < link.loss:
                continue
            delay = link.latency_s + (link.jitter_s * self._rng.random() if link.jitter_s else 0.0)
            if not self._queue and delay == 0.0:
                self._sock.sendto(self.handle(req, wall), addr)
                continue
            due = max(wall + delay, self._queue[-1][0]) if self._queue else wall + delay
            self._queue.append((due, req, addr))

    def _deliver(self, wall: float) -> None:
        while self._queue and self._queue[0][0] <= wall:
            due, req, addr = self._queue.popleft()
            self._sock.sendto(self.handle(req, due), addr)

    def stop(self) -> None:
        """Make :meth:`serve` return (from a signal handler or another thread)."""
        self._stop = True

    def serve(self, ready: Callable[[VirtualHelicopter], None] | None = None) -> None:
        """Answer datagrams until :meth:`stop` is called; ``ready(self)`` once listening."""
        sel = selectors.DefaultSelector()
        sel.register(self._sock, selectors.EVENT_READ)
        freeze_heap()
        if ready is not None:
            ready(self)
        try:
            while not self._stop:
                now = time.perf_counter()
                wake = now + 0.05
                if self._queue:
                    wake = min(wake, self._queue[0][0])
                if self._last_command is not None and not self._tripped:
                    wake = min(wake, self._last_command + self.watchdog_s)
                if sel.select(max(0.0, wake - now)):
                    self._receive(time.perf_counter())
                now = time.perf_counter()
                self._deliver(now)
                self._check_watchdog(now)
        finally:
            sel.close()

    def close(self) -> None:
        """Release the socket."""
        self._sock.close()
