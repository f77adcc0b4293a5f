"""What the controller sees: the measurement models ``ideal`` and ``encoder``.

``ideal`` passes the true state (plus optional angle noise). ``encoder`` models the
rig: angles are counted by quadrature encoders from the initial pose (pitch 4096,
yaw 8192 counts per revolution by default), so the measured angle is
``x0 + q round((x - x0) / q)`` with ``q = 2 pi / counts``; the rates are
estimated from the measured angles with Quanser's second-order filtered
derivative (:mod:`heli2dof.filters`, 20 Hz, damping 0.85 by default) at the
controller's sample time. Seeded Gaussian noise (``noise_*_deg``) is added to the
angles before quantisation.

The compiled :func:`measure` works on a config vector (indices ``S_*``) and a filter
state vector (``[y_pitch, v_pitch, y_yaw, v_yaw]``), both built by :func:`sensor_arrays`.
"""

from __future__ import annotations

import math

import numpy as np

from heli2dof.filters import second_order_step
from heli2dof.jit import compiled
from heli2dof.scenario import SensorSpec

IDEAL, ENCODER = 0, 1
SENSOR_CODES = {"ideal": IDEAL, "encoder": ENCODER}

S_MODE, S_Q_PITCH, S_Q_YAW, S_PITCH0, S_YAW0, S_OMEGA, S_ZETA, S_TS = range(8)
N_SENSOR_CFG = 8


def counts_to_angle(counts: float, counts_per_rev: int) -> float:
    """Angle (rad) of an encoder count."""
    return counts * 2.0 * math.pi / counts_per_rev


def sensor_arrays(
    spec: SensorSpec, x0: np.ndarray, ts: float, n_samples: int, empty_if_silent: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Config, initial filter state and the angle noise of a run.

    Returns
    -------
    cfg : ndarray, shape (N_SENSOR_CFG,)
    state : ndarray, shape (4,)
        Filtered angles and rates, started at rest at the initial angles.
    noise : ndarray, shape (n_samples, 2)
        Pitch and yaw angle noise (rad) at each sample, from ``numpy.random.default_rng(seed)``;
        without noise, zeros, or with ``empty_if_silent`` shape (0, 2) (for a reader
        that uses :func:`angle_noise`).
    """
    cfg = np.zeros(N_SENSOR_CFG)
    cfg[S_MODE] = SENSOR_CODES[spec.model]
    cfg[S_Q_PITCH] = counts_to_angle(1, spec.pitch_counts_per_rev)
    cfg[S_Q_YAW] = counts_to_angle(1, spec.yaw_counts_per_rev)
    cfg[S_PITCH0], cfg[S_YAW0] = x0[0], x0[2]
    cfg[S_OMEGA] = 2.0 * math.pi * spec.derivative_cutoff_hz
    cfg[S_ZETA] = spec.derivative_damping
    cfg[S_TS] = ts
    state = np.array([x0[0], 0.0, x0[2], 0.0])
    sd = np.radians([spec.noise_pitch_deg, spec.noise_yaw_deg])
    noise = np.zeros((0 if empty_if_silent else n_samples, 2))
    if sd.any():
        noise = np.random.default_rng(spec.seed).standard_normal((n_samples, 2)) * sd
    return cfg, state, noise


@compiled(inline="always")
def angle_noise(noise: np.ndarray, k: int) -> tuple[float, float]:
    """The pitch and yaw angle noise (rad) at sample ``k``: 0 for an empty ``noise``."""
    if noise.shape[0] == 0:
        return 0.0, 0.0
    return noise[k, 0], noise[k, 1]


@compiled(inline="always")
def encoder_counts(angle: float, origin: float, step: float) -> int:
    """Count of an encoder zeroed at ``origin`` (rad) with ``step`` rad per count at ``angle``."""
    return math.floor((angle - origin) / step + 0.5)


@compiled(inline="always")
def counts_angle(counts: float, origin: float, step: float) -> float:
    """Angle (rad) that an encoder zeroed at ``origin`` with ``step`` rad per count reports."""
    return origin + step * counts


@compiled(inline="always")
def quantize(angle: float, origin: float, step: float) -> float:
    """Angle (rad) as an encoder counting from ``origin`` with ``step`` rad per count reports it.

    The composition of :func:`encoder_counts` and :func:`counts_angle`, the two halves
    that a real board (counts) and the runner (angles) each use.
    """
    return counts_angle(encoder_counts(angle, origin, step), origin, step)


@compiled(inline="always")
def filtered_rates(
    cfg: np.ndarray, state: np.ndarray, pitch: float, yaw: float, first: bool
) -> tuple[float, float]:
    """Advance the derivative filters with measured angles; return the rate estimates (rad/s)."""
    if first:
        state[0], state[1], state[2], state[3] = pitch, 0.0, yaw, 0.0
    else:
        w, z, ts = cfg[S_OMEGA], cfg[S_ZETA], cfg[S_TS]
        state[0], state[1] = second_order_step(state[0], state[1], pitch, w, z, ts)
        state[2], state[3] = second_order_step(state[2], state[3], yaw, w, z, ts)
    return state[1], state[3]


@compiled(inline="always")
def measure(
    cfg: np.ndarray,
    state: np.ndarray,
    x: tuple[float, float, float, float],
    noise_pitch: float,
    noise_yaw: float,
    first: bool,
) -> tuple[float, float, float, float]:
    """The state as the controller sees it at one sample (rad, rad/s)."""
    pitch = x[0] + noise_pitch
    yaw = x[2] + noise_yaw
    if cfg[S_MODE] == IDEAL:
        return pitch, x[1], yaw, x[3]
    pitch = quantize(pitch, cfg[S_PITCH0], cfg[S_Q_PITCH])
    yaw = quantize(yaw, cfg[S_YAW0], cfg[S_Q_YAW])
    dpitch, dyaw = filtered_rates(cfg, state, pitch, yaw, first)
    return pitch, dpitch, yaw, dyaw
