"""One sample of a pitch/yaw controller pair, compiled; shared by the simulator and
the real-time runner.

How the axes combine: an LQR or open-loop axis sets its own voltage; a
backstepping axis sets its generalised torque, and its voltage is solved from
``u_p = K_pp V_p + K_py V_y`` (pitch) or ``u_y = K_yp V_p + K_yy V_y`` (yaw) given the
other axis's (unclipped) voltage; two backstepping axes solve the 2x2 system. The
voltages are then clipped to the amplifier limits. Finally the internal states
step by forward Euler, unless anti-windup is on and either voltage was clipped.
"""

from __future__ import annotations

import numpy as np

from heli2dof.controllers.adaptive import mass_update
from heli2dof.controllers.backstepping import commanded_acceleration, tracking_errors
from heli2dof.controllers.layout import (
    ADAPT_SIGN,
    AIBS,
    ANTI_WINDUP,
    C1_PITCH,
    C1_YAW,
    C2_PITCH,
    C2_YAW,
    CHI_PITCH,
    CHI_YAW,
    GAMMA,
    IBS,
    LAMBDA_PITCH,
    LAMBDA_YAW,
    LQR,
    MASS_HAT,
    MASS_MAX,
    MASS_MIN,
    MODEL_MASS,
    SAMPLE_TIME,
    V_OPEN_PITCH,
    V_OPEN_YAW,
    Z_PITCH,
    Z_YAW,
)
from heli2dof.controllers.lqr import lqr_voltage
from heli2dof.jit import compiled
from heli2dof.model.dynamics import bias_torques, inertias, pitch_mass_regressor
from heli2dof.params import K_PP, K_PY, K_YP, K_YY, L_CM, MASS, G


@compiled(inline="always")
def _axis_voltage(
    axis: int,
    law: int,
    cfg: np.ndarray,
    gain: np.ndarray,
    model: np.ndarray,
    state: np.ndarray,
    x: tuple[float, float, float, float],
    ref: np.ndarray,
) -> float:
    """Voltage of an LQR or open-loop axis (V); 0 for a backstepping axis (solved later)."""
    if law == LQR:
        v = lqr_voltage(axis, gain, x, ref[0, 0], ref[1, 0], state[Z_PITCH], state[Z_YAW])
        if axis == 0:
            v += cfg[MODEL_MASS] * model[G] * model[L_CM] * np.cos(ref[0, 0]) / model[K_PP]
        return v
    if law == IBS or law == AIBS:
        return 0.0
    return cfg[V_OPEN_PITCH] if axis == 0 else cfg[V_OPEN_YAW]


@compiled(inline="always")
def control_step(
    laws: np.ndarray,
    cfg: np.ndarray,
    gain: np.ndarray,
    model: np.ndarray,
    state: np.ndarray,
    x: tuple[float, float, float, float],
    ref: np.ndarray,
    v_max_pitch: float,
    v_max_yaw: float,
) -> tuple[float, float, bool, bool]:
    """Compute the held voltages for one sample and advance the internal state.

    Parameters
    ----------
    laws, cfg, gain, model, state : ndarray
        The controller arrays described in :mod:`heli2dof.controllers.layout`;
        ``state`` is updated in place and ``model``'s mass is set to the estimate.
    x : tuple of 4 float
        Measured state ``(theta, theta', psi, psi')`` at the sample (rad, rad/s).
    ref : ndarray, shape (2, 3)
        ``(r, r', r'')`` of pitch (row 0) and yaw (row 1) at the sample (rad, rad/s, rad/s^2).
    v_max_pitch, v_max_yaw : float
        Amplifier limits (V).

    Returns
    -------
    (v_p, v_y, clipped_p, clipped_y)
        Clipped voltages (V) and whether each was clipped.
    """
    model[MASS] = state[MASS_HAT]
    theta, dtheta, psi, dpsi = x
    ts = cfg[SAMPLE_TIME]
    e1_p, e2_p = tracking_errors(
        ref[0, 0], ref[0, 1], theta, dtheta, state[CHI_PITCH], cfg[C1_PITCH], cfg[LAMBDA_PITCH]
    )
    e1_y, e2_y = tracking_errors(
        ref[1, 0], ref[1, 1], psi, dpsi, state[CHI_YAW], cfg[C1_YAW], cfg[LAMBDA_YAW]
    )
    acc_p = commanded_acceleration(
        e1_p, e2_p, state[CHI_PITCH], ref[0, 2], cfg[C1_PITCH], cfg[C2_PITCH], cfg[LAMBDA_PITCH]
    )
    acc_y = commanded_acceleration(
        e1_y, e2_y, state[CHI_YAW], ref[1, 2], cfg[C1_YAW], cfg[C2_YAW], cfg[LAMBDA_YAW]
    )
    m_p, m_y = inertias(theta, model)
    h_p, h_y = bias_torques(theta, dtheta, dpsi, model)
    u_p = m_p * acc_p + h_p
    u_y = m_y * acc_y + h_y

    v_p = _axis_voltage(0, laws[0], cfg, gain, model, state, x, ref)
    v_y = _axis_voltage(1, laws[1], cfg, gain, model, state, x, ref)
    bs_p, bs_y = laws[0] >= IBS, laws[1] >= IBS
    if bs_p and bs_y:
        det = model[K_PP] * model[K_YY] - model[K_PY] * model[K_YP]
        v_p = (model[K_YY] * u_p - model[K_PY] * u_y) / det
        v_y = (model[K_PP] * u_y - model[K_YP] * u_p) / det
    elif bs_p:
        v_p = (u_p - model[K_PY] * v_y) / model[K_PP]
    elif bs_y:
        v_y = (u_y - model[K_YP] * v_p) / model[K_YY]

    clipped_p = abs(v_p) > v_max_pitch
    clipped_y = abs(v_y) > v_max_yaw
    v_p = min(max(v_p, -v_max_pitch), v_max_pitch)
    v_y = min(max(v_y, -v_max_yaw), v_max_yaw)

    if cfg[ANTI_WINDUP] == 0.0 or not (clipped_p or clipped_y):
        if laws[0] == AIBS:
            phi = pitch_mass_regressor(theta, dpsi, acc_p, model)
            state[MASS_HAT] = mass_update(
                state[MASS_HAT],
                e2_p,
                phi,
                cfg[GAMMA],
                cfg[ADAPT_SIGN],
                ts,
                cfg[MASS_MIN],
                cfg[MASS_MAX],
            )
        state[CHI_PITCH] += ts * e1_p
        state[CHI_YAW] += ts * e1_y
        state[Z_PITCH] -= ts * e1_p
        state[Z_YAW] -= ts * e1_y
    return v_p, v_y, clipped_p, clipped_y
