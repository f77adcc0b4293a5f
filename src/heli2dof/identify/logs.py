"""Logs for identification: reading and checking CSV files, and simulated logs as the rig
would record them.

A log has the columns of ``trajectory.csv`` (:data:`heli2dof.engine.result.CSV_COLUMNS`,
from ``heli2dof run`` or ``heli2dof hil``). Identification uses four of them and the
time: ``t_s``, ``pitch_rad``, ``yaw_rad`` and the held voltages ``v_pitch_V``,
``v_yaw_V`` (the voltage of row ``k`` acts from ``t_k`` to ``t_k+1``); the last row of a
``hil`` log, the stop's 0 V (a non-empty ``event``), is not a sample and is skipped. The
logged rates
are not used: on the rig they are filtered derivatives of the encoder angles
(delayed by the filter), so the fit treats the rates as unknown states instead.

CSV files of other tools are read through a column map (:func:`parse_column_map`).
Every problem with a log is a :class:`LogError` naming the file, the problem and its
line in the file (the header is line 1).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli2dof.boards.session import EVENT
from heli2dof.engine.result import SimulationResult, write_trajectory_csv
from heli2dof.sensors import measure, sensor_arrays

REQUIRED = ("t_s", "pitch_rad", "yaw_rad", "v_pitch_V", "v_yaw_V")
"""The columns identification reads (names of ``trajectory.csv``)."""

UNITS = {
    "t_s": {"s": 1.0, "ms": 1e-3},
    "pitch_rad": {"rad": 1.0, "deg": math.pi / 180.0},
    "yaw_rad": {"rad": 1.0, "deg": math.pi / 180.0},
    "v_pitch_V": {"V": 1.0},
    "v_yaw_V": {"V": 1.0},
}
"""Units a mapped column may be given in, and their factor to the package's unit."""

MAX_PITCH_RAD = math.pi / 2
"""A logged pitch beyond this (rad) is refused: the rig cannot get there (degrees?)."""


class LogError(ValueError):
    """A log that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class ColumnMap:
    """Where each of :data:`REQUIRED` is in a user's CSV, and its unit factor."""

    names: Mapping[str, str]
    factors: Mapping[str, float]


def parse_column_map(text: str | None) -> ColumnMap:
    """Parse ``KEY=NAME[:UNIT],...`` (e.g. ``t_s=time:ms,pitch_rad=theta:deg``).

    Keys are :data:`REQUIRED`; a key not given keeps its own name and unit.

    Raises
    ------
    ValueError
        For an unknown key or unit, or a malformed item (the message names it).
    """
    names = {k: k for k in REQUIRED}
    factors = {k: 1.0 for k in REQUIRED}
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        key, sep, rest = item.partition("=")
        key = key.strip()
        if not sep or not rest.strip():
            raise ValueError(f"--columns item {item!r} must be KEY=NAME[:UNIT]")
        if key not in REQUIRED:
            raise ValueError(f"--columns: unknown key {key!r} (keys: {', '.join(REQUIRED)})")
        name, _, unit = rest.rpartition(":") if ":" in rest else (rest, "", "")
        unit = unit.strip()
        if unit and unit not in UNITS[key]:
            raise ValueError(
                f"--columns {key}: unit {unit!r} is not one of {', '.join(UNITS[key])}"
            )
        names[key] = name.strip()
        factors[key] = UNITS[key][unit] if unit else 1.0
    return ColumnMap(names=names, factors=factors)


@dataclass(frozen=True, eq=False)
class Log:
    """One experiment: samples ``k = 0 .. n-1``.

    Attributes
    ----------
    name : str
        Where it came from (the file path).
    t : ndarray, shape (n,)
        Sample times (s), strictly increasing.
    angles : ndarray, shape (n, 2)
        Measured pitch and yaw (rad).
    voltages : ndarray, shape (n, 2)
        Pitch and yaw motor voltages held from ``t_k`` to ``t_k+1`` (V).
    """

    name: str
    t: np.ndarray
    angles: np.ndarray
    voltages: np.ndarray

    @property
    def duration_s(self) -> float:
        """``t[-1] - t[0]`` (s)."""
        return float(self.t[-1] - self.t[0])


def check_log(log: Log, min_duration_s: float, skip_s: float = 0.0) -> Log:
    """Refuse a log that cannot be fitted; return it, less its first ``skip_s`` seconds.

    The values and times are checked on the whole log (so the line numbers are the
    file's), the length and the excitation on what is kept.

    Raises
    ------
    LogError
        A time that is not strictly increasing, a non-finite value, a pitch beyond
        :data:`MAX_PITCH_RAD`, a log shorter than ``min_duration_s``, or voltages that
        are both constant (nothing excites the plant).
    """
    name, t = log.name, log.t
    if t.size < 2:
        raise LogError(f"{name}: too short ({t.size} sample); identification needs a log")
    table = np.column_stack([t, log.angles, log.voltages])
    bad = ~np.isfinite(table)
    if bad.any():
        row = int(np.argmax(bad.any(axis=1)))
        cols = [REQUIRED[i] for i in np.flatnonzero(bad[row])]
        raise LogError(f"{name}: line {row + 2} has a missing or non-finite {', '.join(cols)}")
    steps = np.diff(t)
    if not (steps > 0).all():
        k = int(np.argmax(steps <= 0))
        raise LogError(
            f"{name}: t_s is not increasing at line {k + 3} ({t[k]:g} s then {t[k + 1]:g} s)"
        )
    keep = t >= t[0] + skip_s - 1e-9
    log = Log(name=name, t=t[keep], angles=log.angles[keep], voltages=log.voltages[keep])
    if log.t.size < 2 or log.duration_s < min_duration_s:
        kept = log.duration_s if log.t.size else 0.0
        after = f" after skipping {skip_s:g} s" if skip_s else ""
        raise LogError(
            f"{name}: too short ({kept:g} s{after}); identification needs at least "
            f"{min_duration_s:g} s (one segment)"
        )
    peak = float(np.abs(log.angles[:, 0]).max())
    if peak > MAX_PITCH_RAD:
        raise LogError(
            f"{name}: pitch_rad reaches {peak:g} rad, beyond ±pi/2 (angles in degrees? "
            "map the column with --columns pitch_rad=NAME:deg)"
        )
    if (np.ptp(log.voltages, axis=0) == 0).all():
        raise LogError(
            f"{name}: v_pitch_V and v_yaw_V are constant ({log.voltages[0, 0]:g} V, "
            f"{log.voltages[0, 1]:g} V): nothing excites the plant"
        )
    return log


def read_log(path: str | Path, columns: ColumnMap | None = None) -> Log:
    """Read a CSV log (a header row, then one row per sample).

    Parameters
    ----------
    path : str or Path
        The file.
    columns : ColumnMap, optional
        Where the columns are (:func:`parse_column_map`); default the names of
        ``trajectory.csv``.

    Raises
    ------
    LogError
        For a missing or unreadable file, a missing column or a value that is not a
        number (empty fields read as NaN and are refused by :func:`check_log`).
    """
    columns = columns or parse_column_map(None)
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a directory, not a log") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise LogError(f"{path}: cannot be read ({exc})") from None
    if not rows:
        raise LogError(f"{path}: empty file, no header row")
    header = [h.strip() for h in rows[0]]
    missing = [columns.names[k] for k in REQUIRED if columns.names[k] not in header]
    if missing:
        raise LogError(f"{path}: missing column {', '.join(missing)} (see --columns)")
    index = [header.index(columns.names[k]) for k in REQUIRED]
    event = header.index(EVENT) if EVENT in header else None
    samples = [
        (r, row)
        for r, row in enumerate(rows[1:])
        if event is None or event >= len(row) or not row[event].strip()
    ]
    data = np.empty((len(samples), len(REQUIRED)))
    for j, (r, row) in enumerate(samples):
        for c, i in enumerate(index):
            field = row[i].strip() if i < len(row) else ""
            try:
                data[j, c] = float(field) if field else math.nan
            except ValueError:
                raise LogError(
                    f"{path}: line {r + 2} column {header[i]}: {field!r} is not a number"
                ) from None
    data *= np.array([columns.factors[k] for k in REQUIRED])
    return Log(name=str(path), t=data[:, 0], angles=data[:, 1:3], voltages=data[:, 3:5])


def measured_states(result: SimulationResult) -> np.ndarray:
    """The state the controller saw in a simulated run, shape (n, 4) (rad, rad/s).

    Replays the run's measurement model (:func:`heli2dof.sensors.measure`, with the
    same seeded noise) on its true states: for an ``encoder`` sensor these are the
    quantised angles and filtered rates a rig's log holds, for ``ideal`` the true
    state plus the angle noise.
    """
    scenario = result.scenario
    n = result.t.size
    cfg, state, noise = sensor_arrays(scenario.sensor, result.x[0], scenario.sample_time_s, n)
    out = np.empty((n, 4))
    for k in range(n):
        x = tuple(float(v) for v in result.x[k])
        out[k] = measure(cfg, state, x, noise[k, 0], noise[k, 1], k == 0)
    return out


def log_of(result: SimulationResult, name: str = "simulated") -> Log:
    """A simulated run as the rig would log it: measured angles, held voltages."""
    angles = measured_states(result)[:, [0, 2]]
    volts = np.asarray(result.voltages)
    return Log(name=name, t=np.asarray(result.t), angles=angles, voltages=volts)


def write_measured_csv(result: SimulationResult, path: str | Path) -> None:
    """Write ``trajectory.csv`` of a simulated run with the *measured* angles and rates,
    as ``heli2dof hil`` logs a rig (the simulator's own CSV holds the true state)."""
    table = result.table()
    table[:, 1:5] = measured_states(result)[:, [0, 2, 1, 3]]
    write_trajectory_csv(path, table)
