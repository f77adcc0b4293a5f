r"""Model-reference adaptive control: Quanser's LQR+I with an adaptive augmentation
for matched uncertainty (Lavretsky & Wise, *Robust and Adaptive Control*, Springer
2013, ch. 9-10: MRAC with a baseline LQR and integral action).

The error state is that of :mod:`heli2dof.controllers.mpc`,
``xi = [theta - r_theta, psi - r_psi, theta' - r_theta', psi' - r_psi', z_theta, z_psi]``
(``z' = y - r``), with the linear model ``(A, B)`` of
:func:`heli2dof.controllers.lqr.augmented_model`. The voltages are

.. math:: V = V_{ff} - K\xi - \hat\Theta^T\Phi(y), \qquad
    \Phi(y) = [\cos\theta,\ \dot\theta,\ \dot\psi]^T

with ``V_ff`` the model's inverse dynamics along the reference
(:func:`~heli2dof.controllers.baseline.computed_torque` at ``(r, r', r'')``), ``K``
the continuous LQR+I gain (:func:`heli2dof.controllers.lqr.design_gain`, Quanser's
weights) and ``Theta_hat`` (3 x 2, V) the estimate of a matched model error
``B Theta^T Phi`` (a mass error acts through ``cos theta``, damping errors through the
rates; a constant error is left to the integrals).
The reference model is the nominal closed loop of the error, ``xi_m' = A_ref xi_m``,
``A_ref = A - B K``, started at ``xi(0)`` and sampled exactly; a step of the
reference beyond its own rate moves ``xi_m`` with it (the model's absolute state
does not jump). With ``e = xi - xi_m``, ``P`` from ``A_ref^T P + P A_ref = -I`` and

.. math:: \dot{\hat\Theta} = \Gamma\,\Phi\, e^T P B

the Lyapunov function ``V = e^T P e + tr(Theta~^T Gamma^{-1} Theta~)``,
``Theta~ = Theta_hat - Theta``, has ``V' = -e^T e`` (Lavretsky & Wise, Theorem 9.1).
The update is discretised by forward Euler and projected onto
``|Theta_hat_ij| <= theta_max_V``; it and the integrals hold while a voltage
exceeds its limit.

Default gains (the rule): the baseline is Quanser's LQR+I; ``Gamma = gamma I`` with
``gamma`` (default 300) chosen so the gravity estimate settles within about 10 s
after the paper's mass step at 10 ms sampling, and the 50 ms loop stays smooth.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg

from heli2dof.controllers.baseline import Baseline, computed_torque
from heli2dof.controllers.lqr import LqrSpec, augmented_model, design_gain
from heli2dof.controllers.mpc import error_state
from heli2dof.jit import compiled
from heli2dof.params import V_PITCH_MAX, V_YAW_MAX

N_PHI = 3


@compiled
def regressor(y: np.ndarray) -> np.ndarray:
    """``Phi(y) = [cos(theta), theta', psi']``."""
    return np.array([math.cos(y[0]), y[1], y[3]])


@compiled
def adaptation_rate(phi: np.ndarray, e: np.ndarray, pb: np.ndarray, gamma: float) -> np.ndarray:
    """``Gamma Phi e^T P B`` (shape (3, 2)) for ``pb = P B`` and ``Gamma = gamma I``."""
    return gamma * np.outer(phi, e @ pb)


@compiled
def mrac_step(
    gain: np.ndarray,
    pb: np.ndarray,
    phi_ref: np.ndarray,
    theta: np.ndarray,
    xi_m: np.ndarray,
    z: np.ndarray,
    last_ref: np.ndarray,
    p: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    ts: float,
    gamma: float,
    theta_max: float,
) -> tuple[float, float]:
    """Voltages (V) of one sample; estimate, reference model and integrals advance.

    ``phi_ref`` is the reference model's transition matrix over one sample,
    ``last_ref`` (shape (2, 3)) the previous sample's reference (NaN before the first).
    """
    xi = error_state(y, ref, z)
    if math.isnan(last_ref[0, 0]):
        xi_m[:] = xi
    else:
        for axis in range(2):  # the part of the reference's change its own rate does not explain
            xi_m[axis] -= ref[axis, 0] - last_ref[axis, 0] - ts * last_ref[axis, 1]
            xi_m[2 + axis] -= ref[axis, 1] - last_ref[axis, 1] - ts * last_ref[axis, 2]
    last_ref[:] = ref
    phi = regressor(y)
    ff_p, ff_y = computed_torque(ref[0, 0], ref[0, 1], ref[1, 1], ref[0, 2], ref[1, 2], p)
    u = gain @ xi + theta.T @ phi
    v_p, v_y = ff_p - u[0], ff_y - u[1]
    if abs(v_p) <= p[V_PITCH_MAX] and abs(v_y) <= p[V_YAW_MAX]:
        rate = adaptation_rate(phi, xi - xi_m, pb, gamma)
        theta[:] = np.minimum(np.maximum(theta + ts * rate, -theta_max), theta_max)
        z[0] += ts * xi[0]
        z[1] += ts * xi[1]
    xi_m[:] = phi_ref @ xi_m
    return v_p, v_y


class MRAC(Baseline):
    """Quanser's LQR+I with a model-reference adaptive augmentation (baseline)."""

    NAME = "mrac"
    OPTIONS = {"gamma": 300.0, "theta_max_V": 20.0}

    def reset(self, context: Any) -> None:
        """Design the baseline and the Lyapunov matrix; zero the estimate."""
        self.ts = float(context.sample_time_s)
        self.model = context.plant.to_array()
        self.model[[V_PITCH_MAX, V_YAW_MAX]] = context.v_pitch_max_V, context.v_yaw_max_V
        spec = LqrSpec()
        a, b = augmented_model(context.plant)
        self.gain = design_gain(context.plant, np.array(spec.q), np.array(spec.r))
        self.a_ref = a - b @ self.gain
        self.b = b
        self.p = scipy.linalg.solve_continuous_lyapunov(self.a_ref.T, -np.eye(6))
        self.pb = self.p @ b
        self.phi_ref = scipy.linalg.expm(self.a_ref * self.ts)
        self.theta = np.zeros((N_PHI, 2))
        self.xi_m = np.zeros(6)
        self.z = np.zeros(2)
        self.last_ref = np.full((2, 3), np.nan)

    def step(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        """Voltages (V) before the amplifier limits."""
        o = self.options
        return mrac_step(
            self.gain,
            self.pb,
            self.phi_ref,
            self.theta,
            self.xi_m,
            self.z,
            self.last_ref,
            self.model,
            y,
            ref,
            self.ts,
            o["gamma"],
            o["theta_max_V"],
        )
