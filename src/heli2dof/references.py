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

import numpy as np

from heli2dof.filters import second_order_step
from heli2dof.scenario import ReferenceSpec


def reference_signal(spec: ReferenceSpec, t: np.ndarray) -> np.ndarray:
    """Evaluate a reference without prefilter.

    Parameters
    ----------
    spec : ReferenceSpec
        The reference (degrees in the spec).
    t : ndarray, shape (N,)
        Times (s).

    Returns
    -------
    ndarray, shape (N, 3)
        Columns r (rad), r' (rad/s), r'' (rad/s^2).
    """
    t = np.asarray(t, dtype=float)
    a, o, period = np.radians(spec.amplitude_deg), np.radians(spec.offset_deg), spec.period_s
    out = np.zeros((t.size, 3))
    if spec.shape == "constant":
        out[:, 0] = o
    elif spec.shape == "square":
        out[:, 0] = np.where(np.mod(t, period) < period / 2, o + a, o - a)
    elif spec.shape == "sine":
        w = 2.0 * np.pi / period
        out[:, 0] = o + a * np.sin(w * t)
        out[:, 1] = a * w * np.cos(w * t)
        out[:, 2] = -a * w * w * np.sin(w * t)
    elif spec.shape == "multisine":
        out[:, :] = _multisine(a, period, spec.harmonics, t)
        out[:, 0] += o
    elif spec.shape == "sawtooth":
        phase = t / period
        out[:, 0] = o + a * (2.0 * (phase - np.floor(phase)) - 1.0)
        out[:, 1] = 2.0 * a / period
    else:
        raise ValueError(f"unknown reference shape {spec.shape!r}")
    return out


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


def prefilter(r: np.ndarray, omega_rad_s: float, ts: float) -> np.ndarray:
    r"""Pass samples ``r`` through ``y'' = w^2 (r - y) - 2 w y'`` (backward Euler, step ``ts``).

    Returns
    -------
    ndarray, shape (N, 3)
        The filtered ``y``, ``y'`` and ``y''`` at the samples.
    """
    w = omega_rad_s
    out = np.empty((r.size, 3))
    y, v = float(r[0]), 0.0
    for k, rk in enumerate(r):
        if k > 0:
            y, v = second_order_step(y, v, float(rk), w, 1.0, ts)
        out[k] = y, v, w * w * (rk - y) - 2.0 * w * v
    return out


def reference_samples(spec: ReferenceSpec, n_samples: int, ts: float) -> np.ndarray:
    """The reference at the sample times ``t_k = k ts``, prefiltered if the spec asks.

    Returns
    -------
    ndarray, shape (n_samples, 3)
    """
    t = np.arange(n_samples) * ts
    raw = reference_signal(spec, t)
    if spec.prefilter_rad_s > 0:
        return prefilter(raw[:, 0], spec.prefilter_rad_s, ts)
    return raw
