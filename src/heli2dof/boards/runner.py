"""The real-time runner: a scenario's controller at its sample time against a board.

At sample ``k`` the runner takes the encoder counts of the board's timed read
(:meth:`~heli2dof.boards.base.Board.read_next_sample`), turns them into angles with
the encoder model's :func:`~heli2dof.sensors.counts_angle` (origin = the scenario's
initial angles, counts per revolution from its ``[sensor]`` table), estimates the
rates with the same filter as the measurement model
(:func:`~heli2dof.sensors.filtered_rates`), runs the scenario's controller on that
measurement and the reference at ``t_k = k Ts``
(:func:`~heli2dof.references.reference_samples`), and writes the voltages. So the
loop is the simulator's with the plant replaced by the board, whatever the
scenario's ``[sensor] model`` says (a board only has encoders).

Timing. Deadlines are absolute, ``t_first + k Ts`` on :func:`time.perf_counter`
from the start of sample 0, so errors do not accumulate. A sample's *start* is when
its counts are in hand; its *jitter* is ``|start - deadline|``; its *compute* time
runs from the start to the voltages written. A deadline is *missed* when the sample
started more than half a period late or its compute ran past the next deadline. A
late loop is not made to skip samples; it catches up.

Safety. Both voltages go to 0 V and the run stops, with :class:`Interlock` naming
the reason, when a measured pitch or rate leaves the limits, a value is not finite,
the board fails or stops answering, the controller raises or returns a non-finite
value or the wrong shape, SIGINT/SIGTERM arrives, or the :class:`LiveFeed` asks (the
dashboard's STOP button). Whatever happens, the last command is 0 V
(``try``/``finally``) and the log holds its header and complete rows only.

Outputs. ``trajectory.csv`` has the simulator's columns
(:data:`~heli2dof.engine.result.CSV_COLUMNS`): ``t_s`` is ``k Ts``, the angles and
rates are the *measured* ones (there is no true state), ``mass_true_kg`` is the
scenario's schedule at ``t_k``. Rows are appended as the run goes and written to
disk, complete, at least every :data:`FLUSH_S` seconds. ``timing.json`` holds the
timing statistics (:meth:`LoopTiming.summary`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np

from heli2dof.boards.base import Board, BoardError, freeze_heap
from heli2dof.controllers.interface import ControllerError
from heli2dof.engine.loop import controller_sample
from heli2dof.engine.result import CSV_COLUMNS, format_row
from heli2dof.engine.simulate import kernel_inputs
from heli2dof.params import MASS, V_PITCH_MAX, V_YAW_MAX
from heli2dof.scenario import Scenario
from heli2dof.sensors import S_PITCH0, S_Q_PITCH, S_Q_YAW, S_YAW0, counts_angle, filtered_rates

FLUSH_S = 0.1
"""The log reaches the disk at least this often (s)."""

STATUS_S = 0.2
"""Period of the live status line (s)."""

EXIT_INTERLOCK = 1
"""Exit code of a run stopped by an interlock."""


class Interlock(Exception):
    """A safety stop; the message says why, :attr:`exit_code` what the command returns."""

    def __init__(self, message: str, exit_code: int = EXIT_INTERLOCK) -> None:
        super().__init__(message)
        self.exit_code = exit_code


@dataclass(frozen=True)
class Limits:
    """Interlock limits on the measurement.

    Attributes
    ----------
    pitch_deg : float
        Largest allowed ``|pitch|`` (deg).
    rate_deg_s : float
        Largest allowed ``|pitch rate|`` and ``|yaw rate|`` (deg/s).
    """

    pitch_deg: float = 60.0
    rate_deg_s: float = 500.0


class LoopTiming:
    """Start lateness and compute time of every sample, and their statistics."""

    def __init__(self, period_s: float, n: int) -> None:
        self.period_s = period_s
        self.start = np.zeros(n)
        self.end = np.zeros(n)
        self.n = 0

    @classmethod
    def of(cls, period_s: float, start: np.ndarray, end: np.ndarray) -> LoopTiming:
        """The timing of samples already recorded elsewhere (starts and ends, s)."""
        timing = cls(period_s, 0)
        timing.start, timing.end, timing.n = start, end, len(start)
        return timing

    def record(self, start: float, end: float) -> None:
        """Add one sample's start and end (s, :func:`time.perf_counter`)."""
        self.start[self.n], self.end[self.n] = start, end
        self.n += 1

    def missed(self) -> int:
        """Deadlines missed so far (see the module docstring)."""
        n, ts = self.n, self.period_s
        if n == 0:
            return 0
        deadline = self.start[0] + ts * np.arange(n)
        late = self.start[:n] - deadline > 0.5 * ts
        overrun = self.end[:n] > deadline + ts
        return int(np.count_nonzero(late | overrun))

    def summary(self) -> dict[str, Any]:
        """The statistics of ``timing.json`` (s, except the counts)."""
        n, ts = self.n, self.period_s
        out: dict[str, Any] = {"period_target_s": ts, "samples": n, "deadlines_missed": 0}
        keys = ("period_mean_s", "jitter_p50_s", "jitter_p99_s", "jitter_max_s")
        out.update({k: None for k in keys + ("compute_p50_s", "compute_p99_s")})
        if n == 0:
            return out
        start = self.start[:n]
        jitter = np.abs(start - (start[0] + ts * np.arange(n)))
        compute = self.end[:n] - start
        out["period_mean_s"] = float((start[-1] - start[0]) / (n - 1)) if n > 1 else None
        out["jitter_p50_s"] = float(np.percentile(jitter, 50))
        out["jitter_p99_s"] = float(np.percentile(jitter, 99))
        out["jitter_max_s"] = float(jitter.max())
        out["compute_p50_s"] = float(np.percentile(compute, 50))
        out["compute_p99_s"] = float(np.percentile(compute, 99))
        out["deadlines_missed"] = self.missed()
        return out


class TrajectoryLog:
    """``trajectory.csv`` written as the run goes: complete rows, on disk every ``FLUSH_S``.

    Rows are formatted into memory and written with one ``write`` and a flush, so a
    process killed at any instant leaves whole rows behind.
    """

    def __init__(self, path: Path) -> None:
        self._fh = open(path, "w", newline="", encoding="utf-8")
        self._buf = io.StringIO()
        self._writer = csv.writer(self._buf)
        self._writer.writerow(CSV_COLUMNS)
        self._last = -math.inf
        self.flush()

    def append(self, row: np.ndarray, now: float) -> None:
        """Add one row; write to disk if the last write is ``FLUSH_S`` old."""
        self._writer.writerow(format_row(row))
        if now - self._last >= FLUSH_S:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Write the buffered rows to disk."""
        self._fh.write(self._buf.getvalue())
        self._fh.flush()
        self._buf.seek(0)
        self._buf.truncate()
        self._last = time.perf_counter() if now is None else now

    def close(self) -> None:
        """Write what is left and close the file."""
        self.flush()
        self._fh.close()


@contextlib.contextmanager
def _signals_to_flag() -> Iterator[dict[str, int | None]]:
    """Turn SIGINT and SIGTERM into a flag the loop polls (main thread only)."""
    flag: dict[str, int | None] = {"signal": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, _frame: object) -> None:
        flag["signal"] = signum

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _status_line(stream: TextIO, t: float, x: tuple, v: np.ndarray, missed: int) -> None:
    stream.write(
        f"\rt {t:7.2f} s  pitch {math.degrees(x[0]):7.2f} deg  yaw {math.degrees(x[2]):7.2f} deg"
        f"  Vp {v[0]:6.2f} V  Vy {v[1]:6.2f} V  missed {missed}  "
    )
    stream.flush()


@dataclass(frozen=True)
class RunOutcome:
    """How a real-time run ended.

    Attributes
    ----------
    samples : int
        Rows logged.
    stop_reason : str or None
        The interlock's message, ``None`` when the run completed.
    exit_code : int
        0, :data:`EXIT_INTERLOCK`, or 128 + the signal number.
    timing : dict
        The contents of ``timing.json``.
    """

    samples: int
    stop_reason: str | None
    exit_code: int
    timing: dict[str, Any]


class LiveFeed(Protocol):
    """Where a run publishes each sample as it goes, and from where a stop can come
    (:class:`heli2dof.explore.live.LiveStatus`, read by the dashboard's process).

    Each call is made from the loop and must take microseconds, never block.
    """

    STOP_MESSAGE: str
    """The interlock's reason when a stop was requested."""

    def publish(self, k: int, start: float, end: float, row: np.ndarray) -> None: ...

    def stop_requested(self) -> bool: ...

    def finish(self) -> None: ...


def _check(x: tuple[float, float, float, float], limits: Limits) -> None:
    if not all(math.isfinite(v) for v in x):
        raise Interlock(f"non-finite measurement {x}")
    if abs(math.degrees(x[0])) > limits.pitch_deg:
        raise Interlock(
            f"pitch {math.degrees(x[0]):.1f} deg beyond the limit of ±{limits.pitch_deg:g} deg"
        )
    for name, rate in (("pitch", x[1]), ("yaw", x[3])):
        if abs(math.degrees(rate)) > limits.rate_deg_s:
            raise Interlock(
                f"{name} rate {math.degrees(rate):.0f} deg/s beyond the limit of "
                f"±{limits.rate_deg_s:g} deg/s"
            )


class RealtimeRun:
    """One real-time run of a scenario's controller (see the module docstring).

    Building it prepares the references, the rate filter, the parameter schedule
    and the controller, runs each compiled function once on scratch copies, so that
    no compilation or cache load falls into the first samples, and freezes the heap
    (:func:`~heli2dof.boards.base.freeze_heap`): build it *before* opening the board.

    Parameters
    ----------
    scenario : Scenario
        Controller, references, sample time, duration (``N`` samples), initial
        angles (the encoders' origin), encoder resolution and rate filter, and the
        true-parameter schedule (amplifier limits; logged as ``mass_true_kg``).
    limits : Limits
        The interlocks' limits.
    """

    def __init__(self, scenario: Scenario, limits: Limits = Limits()) -> None:
        self.scenario, self.limits = scenario, limits
        inputs = kernel_inputs(scenario)
        self._refs, self._rows, self._starts = inputs.refs, inputs.param_rows, inputs.param_start
        self._s_cfg, self._s_state = inputs.sensor_cfg, inputs.sensor_state
        c = self._s_cfg
        self._encoders = (c[S_PITCH0], c[S_Q_PITCH], c[S_YAW0], c[S_Q_YAW])
        self.controller = controller_sample(scenario)
        x = (counts_angle(0, *self._encoders[:2]), 0.0, counts_angle(0, *self._encoders[2:]), 0.0)
        filtered_rates(self._s_cfg, self._s_state.copy(), x[0], x[2], False)
        if scenario.controller.is_class:  # its step sees read-only arrays, as in the simulator
            self._refs = self._refs.copy()
            self._refs.setflags(write=False)
        else:  # compile or load the built-in step now (a class's step may keep state)
            controller_sample(scenario)(0.0, np.array(x), self._refs[0], (1.0, 1.0))
        freeze_heap()

    def _sample(self, k: int, counts: tuple[int, int]) -> tuple[tuple, np.ndarray, np.ndarray]:
        """Measurement, voltages and log row of sample ``k`` (raises :class:`Interlock`)."""
        e, refs = self._encoders, self._refs
        pitch = counts_angle(counts[0], e[0], e[1])
        yaw = counts_angle(counts[1], e[2], e[3])
        dpitch, dyaw = filtered_rates(self._s_cfg, self._s_state, pitch, yaw, k == 0)
        x = (pitch, dpitch, yaw, dyaw)
        _check(x, self.limits)
        seg = np.searchsorted(self._starts, k * self.scenario.substeps, side="right") - 1
        p = self._rows[seg]
        ctrl = self.controller
        mass_hat = ctrl.mass_hat
        y = np.array(x)
        y.setflags(write=False)
        try:
            vp, vy, _, _ = ctrl(
                k * self.scenario.sample_time_s, y, refs[k], (p[V_PITCH_MAX], p[V_YAW_MAX])
            )
        except ControllerError as exc:  # a class's step raised, or returned NaN or a bad shape
            raise Interlock(str(exc)) from None
        except Exception as exc:  # any controller failure stops the motors
            raise Interlock(f"controller raised {type(exc).__name__}: {exc}") from None
        v = np.array([vp, vy])
        if not np.isfinite(v).all():
            raise Interlock(f"non-finite voltages {tuple(v)}")
        t = k * self.scenario.sample_time_s
        row = np.array(
            [t, pitch, yaw, dpitch, dyaw, refs[k, 0, 0], refs[k, 1, 0], *v, mass_hat, p[MASS]]
        )
        return x, v, row

    def run(
        self,
        board: Board,
        out_dir: str | Path,
        status: TextIO | None = None,
        live: LiveFeed | None = None,
    ) -> RunOutcome:
        """Run against an opened board, logging into ``out_dir``; the board is closed after.

        Parameters
        ----------
        board : Board
            Opened with the scenario's sample time; closed, after 0 V, before this returns.
        out_dir : str or Path
            An existing folder for ``trajectory.csv`` and ``timing.json``.
        status : text stream, optional
            Where the live one-line status goes (``None``: nowhere).
        live : LiveFeed, optional
            Gets every sample as it is logged, and may ask for a stop (the dashboard).
        """
        out = Path(out_dir)
        ts, n = self.scenario.sample_time_s, self.scenario.n_samples
        timing = LoopTiming(ts, n)
        reason, code, last_status = None, 0, -math.inf
        log = TrajectoryLog(out / "trajectory.csv")
        try:
            with _signals_to_flag() as flag:
                for k in range(n):
                    if flag["signal"] is not None:
                        sig = flag["signal"]
                        raise Interlock(f"{signal.Signals(sig).name} received", 128 + sig)
                    if live is not None and live.stop_requested():
                        raise Interlock(live.STOP_MESSAGE)
                    try:
                        counts = board.read_next_sample()
                        start = time.perf_counter()
                        x, v, row = self._sample(k, counts)
                        board.write_voltages(v[0], v[1])
                    except BoardError as exc:
                        raise Interlock(str(exc)) from None
                    end = time.perf_counter()
                    timing.record(start, end)
                    log.append(row, end)
                    if live is not None:
                        live.publish(k, start, end, row)
                    if status is not None and end - last_status >= STATUS_S:
                        _status_line(status, k * ts, x, v, timing.missed())
                        last_status = end
        except Interlock as exc:
            reason, code = str(exc), exc.exit_code
            reason += f" at t = {timing.n * ts:.3f} s (sample {timing.n})"
        finally:
            _zero_and_close(board)
            log.close()
            summary = timing.summary()
            summary.update(board=board.url, stop_reason=reason)
            _write_json(out / "timing.json", summary)
            if live is not None:
                live.finish()
            if status is not None:
                status.write("\n")
                status.flush()
        return RunOutcome(samples=timing.n, stop_reason=reason, exit_code=code, timing=summary)


def _zero_and_close(board: Board) -> None:
    """Command 0 V, then close the board (which sends 0 V again where it can confirm it)."""
    try:
        board.write_voltages(0.0, 0.0)
    except BoardError:
        pass  # close() tries again; the board may be gone
    try:
        board.close()
    except BoardError as exc:
        print(f"warning: {exc}", file=sys.stderr)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def status_stream() -> TextIO | None:
    """stderr when it is a terminal, else ``None`` (no live status in logs and pipes)."""
    return sys.stderr if sys.stderr.isatty() else None
