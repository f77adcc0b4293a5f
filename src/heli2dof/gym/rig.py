"""The environment over a board: the rig (or ``heli2dof virtual-heli``) instead of the simulator.

``gymnasium.make(id, board="virtual://HOST:PORT" | "quanser://CARD/ID", rig={...})``.

Timing. ``step(a_k)`` writes ``V_k`` at once, then blocks in the board's timed read
(:meth:`~heli2dof.boards.base.Board.read_next_sample`) until the sample instant
``t_{k+1}``: the real-time runner's absolute deadlines ``t_0 + k Ts`` (the wall clock
for the virtual board, the card's hardware clock for Quanser's), so the agent's
own time between two steps is the runner's compute time. A late step is not made
to skip samples. ``info["timing"]`` at the end of an episode is the runner's
timing summary (:class:`~heli2dof.boards.session.LoopTiming`).

Measurement. The encoder counts become angles with the scenario's counts per
revolution and origin (its initial angles), the rates come from the runner's
filtered derivative (:func:`~heli2dof.sensors.filtered_rates`); there is no true
state, so ``info["true_state"]`` is the measurement, and the reward and the
termination use it. The termination limits are the runner's interlocks: a
measured ``|pitch|`` or ``|rate|`` beyond :class:`~heli2dof.boards.runner.Limits`
or a non-finite measurement ends the episode with 0 V at once.

Reset on a rig: 0 V; wait until the encoders have not moved for ``rest_s``
(polled every ``poll_s``; more than ``rest_timeout_s`` is an error); close and
re-open the board, which zeros the encoders where the board can (Quanser's) and
restarts its sample clock; the counts at rest become the scenario's initial
angles (the re-zeroing for a board that cannot zero itself, the virtual one). So
every episode starts at rest, at the pose the scenario calls its initial one: the
real rig rests on its pitch stop. ``heli2dof virtual-heli`` models no stop: at 0 V
its pitch swings down to hang at about -90 deg, so only its first episode starts
where the scenario says.

Safety: 0 V on every exit path we can catch. The end of an episode, any board
error and :meth:`Rig.close` command 0 V (close confirms it where the board can,
through the runner's own closing). Closing happens on ``env.close()``, on leaving
``with env:``, when the environment is garbage-collected and at interpreter exit
(:func:`weakref.finalize`). While the board is open, SIGTERM, SIGHUP and SIGQUIT (whose
default would kill the process without any of that) raise :class:`SystemExit`,
so the same paths run; Ctrl-C raises ``KeyboardInterrupt`` as usual. What no
process can catch (SIGKILL, a crash, power loss) is left to the board's watchdog.
"""

from __future__ import annotations

import signal
import threading
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from heli2dof.boards import BoardURLError, board_from_url
from heli2dof.boards.base import Board, BoardError
from heli2dof.boards.session import STOP_SIGNALS, LoopTiming, _zero_and_close
from heli2dof.gym.episode import OptionError
from heli2dof.scenario import Scenario
from heli2dof.sensors import (
    S_PITCH0,
    S_Q_PITCH,
    S_Q_YAW,
    S_YAW0,
    counts_angle,
    filtered_rates,
    sensor_arrays,
)

_SIGNALS = tuple(s for s in STOP_SIGNALS if s != signal.SIGINT)
"""Stop signals whose default action would skip the safe stop (SIGHUP, SIGQUIT, SIGTERM);
they raise SystemExit instead. SIGINT keeps Python's ``KeyboardInterrupt``."""


@dataclass(frozen=True)
class RigOptions:
    """Options of a board run (the ``rig`` table), in seconds.

    Attributes
    ----------
    rest_s : float
        The encoders must not move for this long to count as at rest.
    rest_timeout_s : float
        Give up waiting for rest after this long (a :class:`BoardError`).
    poll_s : float
        How often the encoders are read while waiting.
    timeout_s : float
        The board's silence limit (reply timeout, or the Quanser card's watchdog).
    """

    rest_s: float = 1.0
    rest_timeout_s: float = 30.0
    poll_s: float = 0.02
    timeout_s: float = 0.1

    @classmethod
    def parse(cls, table: Mapping[str, Any] | None) -> RigOptions:
        """The options of ``table``; an :class:`OptionError` names a bad key (``rig.KEY``)."""
        if table is None:
            return cls()
        if not isinstance(table, Mapping):
            raise OptionError(f"rig must be a table (got {table!r})")
        names = [f.name for f in fields(cls)]
        for key, value in table.items():
            if key not in names:
                raise OptionError(f"rig: unknown option {key!r} (use {', '.join(names)})")
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise OptionError(f"rig.{key} must be a positive number of seconds (got {value!r})")
        return cls(**{k: float(v) for k, v in table.items()})


def _raise_exit(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


class Rig:
    """A board driven one sample at a time, with the runner's pacing and safe stop.

    Parameters
    ----------
    url : str
        The board (:func:`heli2dof.boards.board_from_url`).
    scenario : Scenario
        Sample time of the board's clock.
    options : mapping, optional
        :class:`RigOptions`.

    Raises
    ------
    OptionError
        For a bad URL or option (nothing is opened yet).
    """

    def __init__(self, url: str, scenario: Scenario, options: Mapping[str, Any] | None) -> None:
        self.options = RigOptions.parse(options)
        if not isinstance(url, str):
            raise OptionError(f"board must be a board URL (got {url!r})")
        try:
            self.board: Board = board_from_url(url, self.options.timeout_s)
        except BoardURLError as exc:
            raise OptionError(str(exc).replace(f"--board {url}", f"board={url!r}", 1)) from None
        self.sample_time_s = scenario.sample_time_s
        self.is_open = False
        self.timing: LoopTiming | None = None
        self._counts = (0, 0)
        self._origin = (0, 0)
        self._previous: dict[int, Any] = {}
        self._finalizer: weakref.finalize | None = None
        self._sample_start = 0.0

    def warm_up(self) -> None:
        """Run the measurement's compiled functions once (before any sample clock)."""
        cfg, state, _ = sensor_arrays(Scenario().sensor, np.zeros(4), self.sample_time_s, 1)
        counts_angle(0, 0.0, 1.0)
        filtered_rates(cfg, state, 0.0, 0.0, False)

    # ------------------------------------------------------------------ opening

    def _open(self) -> None:
        self.board.open(self.sample_time_s)
        self.is_open = True
        if self._finalizer is None:
            self._finalizer = weakref.finalize(self, _zero_and_close, self.board)
        if not self._previous and threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, _raise_exit) for s in _SIGNALS}

    def _wait_until_rest(self) -> None:
        o = self.options
        start = last_move = time.perf_counter()
        counts = self.board.read_encoders()
        while True:
            time.sleep(o.poll_s)
            self.board.write_voltages(0.0, 0.0)
            now_counts = self.board.read_encoders()
            now = time.perf_counter()
            if now_counts != counts:
                counts, last_move = now_counts, now
            elif now - last_move >= o.rest_s:
                return
            if now - start > o.rest_timeout_s:
                raise BoardError(
                    f"{self.board.url}: the rig did not come to rest within "
                    f"{o.rest_timeout_s:g} s (encoders still moving)"
                )

    def reset(self, scenario: Scenario, n: int) -> None:
        """0 V, wait for rest, re-open (zero the encoders, restart the clock), first sample.

        ``scenario`` gives the encoder origin, resolution and rate filter of the
        episode, ``n`` its number of steps (for the timing record).
        """
        try:
            if not self.is_open:
                self._open()
            self.board.write_voltages(0.0, 0.0)
            self._wait_until_rest()
            self.board.close()
            self.is_open = False
            self._open()
            self._origin = self.board.read_encoders()
            x0 = scenario.initial.to_state()
            self._cfg, self._state, _ = sensor_arrays(scenario.sensor, x0, self.sample_time_s, 1)
            self.timing = LoopTiming(self.sample_time_s, n)
            self._counts = self.board.read_next_sample()
            self._sample_start = time.perf_counter()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ samples

    def measure(self, y: np.ndarray, first: bool) -> None:
        """Write the measurement of the latest counts into ``y`` (rad, rad/s)."""
        c = self._cfg
        pitch = counts_angle(self._counts[0] - self._origin[0], c[S_PITCH0], c[S_Q_PITCH])
        yaw = counts_angle(self._counts[1] - self._origin[1], c[S_YAW0], c[S_Q_YAW])
        dpitch, dyaw = filtered_rates(c, self._state, pitch, yaw, first)
        y[0], y[1], y[2], y[3] = pitch, dpitch, yaw, dyaw

    def step(self, v_pitch: float, v_yaw: float) -> None:
        """Write the voltages now, then wait for the next sample's counts.

        Any failure (the board's, or an interrupt while waiting) closes the board
        at 0 V before it propagates.
        """
        try:
            self.board.write_voltages(v_pitch, v_yaw)
            self.timing.record(self._sample_start, time.perf_counter())
            self._counts = self.board.read_next_sample()
            self._sample_start = time.perf_counter()
        except BaseException:
            self.close()
            raise

    def stop_motors(self) -> None:
        """Command 0 V (the end of an episode); a failing board is closed."""
        try:
            self.board.write_voltages(0.0, 0.0)
        except BoardError:
            self.close()
            raise

    def close(self) -> None:
        """0 V and release the board (the runner's closing); harmless to repeat."""
        if self._finalizer is not None:
            self._finalizer()  # runs _zero_and_close once
            self._finalizer = None
        self.is_open = False
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}
