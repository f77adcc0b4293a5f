r"""Sliding-mode control with a boundary layer on both axes, on the nonlinear model.

Per axis (``e = r - y``, ``sigma' = e`` by forward Euler at the sample time) the
integral sliding variable of Slotine & Li (*Applied Nonlinear Control*, Prentice
Hall 1991, sec. 7.1, eq. 7.4 with ``n = 2``) is

.. math:: s = \dot e + 2\lambda e + \lambda^2 \sigma

and the commanded acceleration (the equivalent control plus the switching term,
sec. 7.2, with the sign replaced by a saturation of width ``phi``, sec. 7.2.3)

.. math:: a = \ddot r + 2\lambda\dot e + \lambda^2 e + k\,\mathrm{sat}(s/\phi)

is realised through the controller's model (:func:`~heli2dof.controllers.baseline.computed_torque`).
On the model (continuous time) this gives the reaching law ``s' = -k sat(s/phi)``:
``|s|`` falls at the rate ``k`` and enters the boundary layer ``|s| <= phi`` by
``t_r = (|s(0)| - phi) / k``; inside it ``s' = -(k/phi) s``, and on ``s = 0`` the error
obeys ``(d/dt + lambda)^2 e = 0``. A model error ``d`` in the acceleration is
rejected while ``|d| < k`` outside the layer; inside, the integral removes a
constant one.

Default gains (the rule): ``lambda`` = ``bandwidth_*_rad_s``; ``k = F + eta`` where ``F``
bounds the acceleration error of a mass error of ``mass_uncertainty`` (a fraction;
default 1, the mass may double, which covers the paper's +80 % step) at zero pitch,
``F = mass_uncertainty m g l / (J_{eq,p} + m l^2)`` (applied to both
axes), and ``eta`` = ``reaching_rate`` (rad/s^2, the least rate at which ``|s|`` falls
under that error); the layer's width gives its dynamics the bandwidth ``layer_ratio``
x ``lambda``: ``phi = k / (layer_ratio lambda)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from heli2dof.controllers.baseline import Baseline, computed_torque, saturation
from heli2dof.jit import compiled

LAMBDA, K, PHI = range(3)
"""Columns of the gain array (one row per axis): ``lambda`` (1/s), the switching gain
``k`` (rad/s^2) and the layer's width ``phi`` (rad/s)."""


def switching_gain(plant: Any, mass_uncertainty: float, reaching_rate: float) -> float:
    """``k = mass_uncertainty m g l / (J_eq,p + m l^2) + reaching_rate`` (rad/s^2)."""
    return mass_uncertainty * plant.gravity_torque_Nm / plant.pitch_inertia_kg_m2 + reaching_rate


@compiled
def sliding_variables(
    gains: np.ndarray, sigma: np.ndarray, y: np.ndarray, ref: np.ndarray
) -> tuple[float, float]:
    """``s = e' + 2 lambda e + lambda^2 sigma`` of pitch and yaw (rad/s)."""
    out = np.empty(2)
    for axis in range(2):
        lam = gains[axis, LAMBDA]
        e = ref[axis, 0] - y[2 * axis]
        de = ref[axis, 1] - y[2 * axis + 1]
        out[axis] = de + 2.0 * lam * e + lam * lam * sigma[axis]
    return out[0], out[1]


@compiled
def sliding_mode_step(
    gains: np.ndarray, sigma: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, ts: float
) -> tuple[float, float]:
    """Voltages (V) of one sample; the integrals ``sigma`` advance (the module's law)."""
    s = sliding_variables(gains, sigma, y, ref)
    acc = np.empty(2)
    for axis in range(2):
        lam, k, phi = gains[axis, LAMBDA], gains[axis, K], gains[axis, PHI]
        e = ref[axis, 0] - y[2 * axis]
        de = ref[axis, 1] - y[2 * axis + 1]
        acc[axis] = ref[axis, 2] + 2.0 * lam * de + lam * lam * e + k * saturation(s[axis] / phi)
        sigma[axis] += ts * e
    return computed_torque(y[0], y[1], y[3], acc[0], acc[1], p)


class SlidingMode(Baseline):
    """Sliding mode with a boundary layer and an integral surface on both axes (baseline)."""

    NAME = "smc"
    OPTIONS = {
        "bandwidth_pitch_rad_s": 3.0,
        "bandwidth_yaw_rad_s": 2.0,
        "mass_uncertainty": 1.0,
        "reaching_rate": 1.0,
        "layer_ratio": 3.0,
    }

    def reset(self, context: Any) -> None:
        """Set the gains for ``context.plant``; zero the integrals."""
        o = self.options
        self.ts = float(context.sample_time_s)
        self.model = context.plant.to_array()
        k = switching_gain(context.plant, o["mass_uncertainty"], o["reaching_rate"])
        lams = (o["bandwidth_pitch_rad_s"], o["bandwidth_yaw_rad_s"])
        self.gains = np.array([[lam, k, k / (o["layer_ratio"] * lam)] for lam in lams])
        self.sigma = np.zeros(2)

    def step(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        """Voltages (V) before the amplifier limits."""
        return sliding_mode_step(self.gains, self.sigma, self.model, y, ref, self.ts)

    def sliding_variables(self, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        """The current ``s`` of pitch and yaw for a measurement and reference (rad/s)."""
        return sliding_variables(self.gains, self.sigma, y, ref)
