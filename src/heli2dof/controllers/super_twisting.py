r"""Super-twisting (second-order sliding mode) control on both axes.

Per axis (``e = r - y``) the sliding variable is ``s = e' + lambda e`` and the
commanded acceleration, realised through the controller's model
(:func:`~heli2dof.controllers.baseline.computed_torque`), is

.. math:: a = \ddot r + \lambda\dot e + k_1 |s|^{1/2}\mathrm{sign}(s) - z,
    \qquad \dot z = -k_2\,\mathrm{sign}(s)

(Levant, "Sliding order and sliding accuracy in sliding mode control", Int. J.
Control 58(6), 1993). With a model error ``d`` in the acceleration, ``s`` obeys the
super-twisting system

.. math:: \dot s = -k_1 |s|^{1/2}\mathrm{sign}(s) + \tilde z, \qquad
    \dot{\tilde z} = -k_2\,\mathrm{sign}(s) - \dot d, \qquad \tilde z = z - d

which reaches ``s = s' = 0`` in finite time whenever ``|d'| <= L`` and the gains are
large enough for ``L``. ``z`` is integrated by forward Euler at the sample time; the
sampled loop keeps ``|s| = O(T_s^2)`` (Levant 1993), against ``O(T_s)`` for first-order
sliding mode.

Default gains (the rule): ``lambda`` = ``bandwidth_*_rad_s``; for the bound ``L`` =
``disturbance_rate`` (rad/s^3) on ``|d'|``, ``k_1 = 3 sqrt(L)`` and ``k_2 = 3 L``. With
these the quadratic Lyapunov function of Moreno & Osorio ("Strict Lyapunov functions
for the super-twisting algorithm", IEEE TAC 57(4), 2012),
``V = zeta^T P zeta`` with ``zeta = (|s|^{1/2} sign s, z~)`` and
``P = [[4 k_2 + k_1^2, -k_1], [-k_1, 2]] / 2``, decreases as ``V' <= -gamma V^{1/2}``
for every disturbance with ``|d'| <= L`` (Levant's ``1.5 sqrt(L)``, ``1.1 L`` converge too,
but that ``P`` does not prove it), so ``s`` reaches zero by ``2 V(0)^{1/2} / gamma``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from heli2dof.controllers.baseline import Baseline, computed_torque
from heli2dof.jit import compiled

LAMBDA, K1, K2 = range(3)
"""Columns of the gain array (one row per axis): ``lambda`` (1/s), ``k_1``
(rad^{1/2}/s^{3/2}) and ``k_2`` (rad/s^3)."""


def twisting_gains(disturbance_rate: float) -> tuple[float, float]:
    """``(k_1, k_2) = (3 sqrt(L), 3 L)`` for the bound ``L`` (rad/s^3) on ``|d'|``."""
    return 3.0 * math.sqrt(disturbance_rate), 3.0 * disturbance_rate


@compiled
def twisting_step(s: float, z: float, k1: float, k2: float, ts: float) -> tuple[float, float]:
    """The super-twisting term ``k_1 |s|^{1/2} sign(s) - z`` and the next ``z`` (forward Euler)."""
    sign = 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0
    return k1 * math.sqrt(abs(s)) * sign - z, z - ts * k2 * sign


@compiled
def super_twisting_step(
    gains: np.ndarray, z: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, ts: float
) -> tuple[float, float]:
    """Voltages (V) of one sample; ``z`` (rad/s^2, per axis) advances (the module's law)."""
    acc = np.empty(2)
    for axis in range(2):
        lam = gains[axis, LAMBDA]
        e = ref[axis, 0] - y[2 * axis]
        de = ref[axis, 1] - y[2 * axis + 1]
        v, z[axis] = twisting_step(de + lam * e, z[axis], gains[axis, K1], gains[axis, K2], ts)
        acc[axis] = ref[axis, 2] + lam * de + v
    return computed_torque(y[0], y[1], y[3], acc[0], acc[1], p)


class SuperTwisting(Baseline):
    """Super-twisting second-order sliding mode on both axes (baseline)."""

    NAME = "sta"
    OPTIONS = {
        "bandwidth_pitch_rad_s": 3.0,
        "bandwidth_yaw_rad_s": 2.0,
        "disturbance_rate_pitch": 5.0,
        "disturbance_rate_yaw": 2.0,
    }

    def reset(self, context: Any) -> None:
        """Set the gains; zero the disturbance estimates ``z``."""
        o = self.options
        self.ts = float(context.sample_time_s)
        self.model = context.plant.to_array()
        self.gains = np.array(
            [
                [o["bandwidth_pitch_rad_s"], *twisting_gains(o["disturbance_rate_pitch"])],
                [o["bandwidth_yaw_rad_s"], *twisting_gains(o["disturbance_rate_yaw"])],
            ]
        )
        self.z = np.zeros(2)

    def step(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        """Voltages (V) before the amplifier limits."""
        return super_twisting_step(self.gains, self.z, self.model, y, ref, self.ts)
