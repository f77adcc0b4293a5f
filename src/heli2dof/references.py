r"""Reference signals ``(r, r', r'')`` for one axis (angles in rad inside the code).

With amplitude ``A``, period ``P`` and offset ``o``:

=============  ================================  ================  ===========
shape          r                                 r'                r''
=============  ================================  ================  ===========
``constant``   o                                 0                 0
``square``     o + A if (t mod P) < P/2 else o-A  0                 0
``sine``       o + A sin(2 pi t / P)             A w cos(w t)      -A w^2 sin
``sawtooth``   o + A (2 frac(t/P) - 1)           2A/P              0
``multisine``  o + A c sum_k sin(k w t + phi_k)  analytic          analytic
=============  ================================  ================  ===========

(``w = 2 pi / P``.) The square and sawtooth derivatives ignore the jumps, as a
sampled controller does. The multisine sums the harmonics ``k = 1 .. H``
(``harmonics``) of ``1/P`` with equal amplitudes and Schroeder's phases
``phi_k = -pi k (k - 1) / H``, which keep the crest factor low; ``c`` scales its
peak over a period to ``A`` (found on a grid of 64 points per period of the highest
harmonic, so the true peak exceeds ``A`` by at most 0.2 %). It excites every
harmonic by the same amount, which is what system identification wants.

An optional prefilter (critically damped, second order, natural frequency
``prefilter_rad_s``) smooths any shape; it is discretised by backward Euler at the
controller's sample time and starts at rest at ``r(0)``.
"""

from __future__ import annotations

import math

import numpy as np

from heli2dof.filters import second_order_step
from heli2dof.jit import compiled
from heli2dof.scenario import REFERENCE_SHAPES, ReferenceSpec

CONSTANT, SQUARE, SINE, SAWTOOTH = (
    REFERENCE_SHAPES.index(s) for s in ("constant", "square", "sine", "sawtooth")
)
MULTISINE = REFERENCE_SHAPES.index("multisine")


_EDGE = 1e-6
"""Within this fraction of a period of an edge, :func:`_first_half` uses the exact remainder."""


@compiled(inline="always")
def _first_half(t: float, period: float) -> bool:
    """``(t mod period) < period / 2`` for ``t >= 0``, exactly.

    The phase ``t / period - floor(t / period)`` decides away from the edges (its
    rounding error is far below :data:`_EDGE`); near an edge the exact floating-point
    remainder does, which costs a library ``fmod`` call per sample.
    """
    q = t / period
    f = q - math.floor(q)
    if _EDGE < f < 0.5 - _EDGE:
        return True
    if 0.5 + _EDGE < f < 1.0 - _EDGE:
        return False
    return t % period < period / 2


@compiled
def _evaluate(t: np.ndarray, shape: int, a: float, o: float, period: float, out: np.ndarray) -> int:
    """Write ``(r, r', r'')`` at times ``t`` (s) into the rows of ``out`` (shape (N, 3)).

    Returns the first row that is not finite (extreme numbers overflow), or -1.
    """
    w = 2.0 * np.pi / period
    bad = -1
    for k in range(t.size):
        tk = t[k]
        r, dr, ddr = o, 0.0, 0.0
        if shape == SQUARE:
            r = o + a if _first_half(tk, period) else o - a
        elif shape == SINE:
            sin_wt = math.sin(w * tk)
            r = o + a * sin_wt
            dr = a * w * math.cos(w * tk)
            ddr = -a * w * w * sin_wt
        elif shape == SAWTOOTH:
            phase = tk / period
            r = o + a * (2.0 * (phase - math.floor(phase)) - 1.0)
            dr = 2.0 * a / period
        out[k, 0], out[k, 1], out[k, 2] = r, dr, ddr
        if bad < 0 and not (math.isfinite(r) and math.isfinite(dr) and math.isfinite(ddr)):
            bad = k
    return bad


@compiled
def _prefilter(r: np.ndarray, omega: float, ts: float, out: np.ndarray) -> int:
    """The filtered ``(y, y', y'')`` of the samples ``r`` into ``out`` (may be ``r``'s rows).

    Returns the first row that is not finite, or -1.
    """
    w = omega
    y, v = r[0], 0.0
    bad = -1
    for k in range(r.size):
        rk = r[k]
        if k > 0:
            y, v = second_order_step(y, v, rk, w, 1.0, ts)
        acc = w * w * (rk - y) - 2.0 * w * v
        out[k, 0], out[k, 1], out[k, 2] = y, v, acc
        if bad < 0 and not (math.isfinite(y) and math.isfinite(v) and math.isfinite(acc)):
            bad = k
    return bad


MULTISINE_GRID = 64
"""Grid points per period of the highest harmonic on which the multisine's peak is found."""


def _multisine(amplitude: float, period: float, harmonics: int, t: np.ndarray) -> np.ndarray:
    """``(r, r', r'')`` of the zero-offset multisine of peak ``amplitude`` (rad) at ``t`` (s)."""
    k = np.arange(1, harmonics + 1)
    phase = -np.pi * k * (k - 1) / harmonics
    w = 2.0 * np.pi * k / period
    grid = np.linspace(0.0, period, MULTISINE_GRID * harmonics, endpoint=False)
    peak = np.abs(np.sin(np.outer(grid, w) + phase).sum(axis=1)).max()
    arg = np.outer(t, w) + phase
    c = amplitude / peak
    return np.column_stack(
        [c * np.sin(arg).sum(axis=1), c * np.cos(arg) @ w, -c * np.sin(arg) @ (w * w)]
    )


def _shape_code(spec: ReferenceSpec) -> int:
    if spec.shape not in REFERENCE_SHAPES:
        raise ValueError(f"unknown reference shape {spec.shape!r}")
    return REFERENCE_SHAPES.index(spec.shape)


def _fill(spec: ReferenceSpec, t: np.ndarray, out: np.ndarray) -> int:
    """Write the reference without prefilter at the times ``t`` into ``out``; return the
    first row that is not finite, or -1."""
    a, o = math.radians(spec.amplitude_deg), math.radians(spec.offset_deg)
    shape = _shape_code(spec)
    if shape != MULTISINE:
        return _evaluate(t, shape, a, o, float(spec.period_s), out)
    out[:, :] = _multisine(a, spec.period_s, spec.harmonics, t)
    out[:, 0] += o
    finite = np.isfinite(out).all(axis=1)
    return -1 if finite.all() else int(np.argmin(finite))


def reference_signal(
    spec: ReferenceSpec, t: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Evaluate a reference without prefilter.

    Parameters
    ----------
    spec : ReferenceSpec
        The reference (degrees in the spec).
    t : ndarray, shape (N,)
        Times (s).
    out : ndarray, shape (N, 3), optional
        Where to write (e.g. one axis of a run's ``(N, 2, 3)`` references).

    Returns
    -------
    ndarray, shape (N, 3)
        Columns r (rad), r' (rad/s), r'' (rad/s^2).
    """
    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    out = np.empty((t.size, 3)) if out is None else out
    _fill(spec, t, out)
    return out


def prefilter(r: np.ndarray, omega_rad_s: float, ts: float) -> np.ndarray:
    r"""Pass samples ``r`` through ``y'' = w^2 (r - y) - 2 w y'`` (backward Euler, step ``ts``).

    Returns
    -------
    ndarray, shape (N, 3)
        The filtered ``y``, ``y'`` and ``y''`` at the samples.
    """
    out = np.empty((len(r), 3))
    _prefilter(np.ascontiguousarray(r, dtype=float), float(omega_rad_s), float(ts), out)
    return out


def _samples(spec: ReferenceSpec, t: np.ndarray, ts: float, out: np.ndarray) -> int:
    """The reference at the sample times ``t`` into ``out``, prefiltered if the spec asks;
    the first row that is not finite, or -1."""
    with np.errstate(all="ignore"):  # extreme specs overflow: the caller is told where
        bad = _fill(spec, t, out)
        if spec.prefilter_rad_s > 0:
            raw = np.ascontiguousarray(out[:, 0])
            bad = _prefilter(raw, float(spec.prefilter_rad_s), float(ts), out)
    return bad


def reference_samples(
    spec: ReferenceSpec, n_samples: int, ts: float, out: np.ndarray | None = None
) -> np.ndarray:
    """The reference at the sample times ``t_k = k ts``, prefiltered if the spec asks.

    Returns
    -------
    ndarray, shape (n_samples, 3)
        ``out`` when given; not finite where the spec's numbers overflow (e.g. a
        period of 1e-320 s).
    """
    out = np.empty((n_samples, 3)) if out is None else out
    _samples(spec, np.arange(n_samples) * ts, ts, out)
    return out


def run_references(
    pitch: ReferenceSpec, yaw: ReferenceSpec, n_samples: int, ts: float
) -> tuple[np.ndarray, tuple[int, int]]:
    """Both axes' references at the samples, shape ``(n_samples, 2, 3)`` (pitch, yaw), and
    each axis's first sample that is not finite (its numbers overflow), or -1."""
    t = np.arange(n_samples) * ts
    refs = np.empty((n_samples, 2, 3))
    bad_pitch = _samples(pitch, t, ts, refs[:, 0, :])
    bad_yaw = _samples(yaw, t, ts, refs[:, 1, :])
    return refs, (bad_pitch, bad_yaw)
