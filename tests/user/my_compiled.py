"""A user's compiled law, outside the package: integral backstepping on both axes
(paper eqs. (7)-(16)) as numba functions that run inside heli2dof's compiled loop."""

from __future__ import annotations

import math

import numpy as np

from heli2dof.controllers.compiled import CompiledLaw, law_applied, law_step

C1, C2, LAM, TS, M, L, JP, JY, BP, BY, G, KPP, KPY, KYP, KYY = range(15)
CHI_P, CHI_Y, E1_P, E1_Y = range(4)


@law_step
def step(t_s, y, ref, params, state, signals):
    c1, c2, lam = params[C1], params[C2], params[LAM]
    m, l = params[M], params[L]
    acc = np.empty(2)
    for axis in range(2):
        a = ref[axis, 0] - y[2 * axis]
        b = c1 * a + ref[axis, 1] + lam * state[CHI_P + axis] - y[2 * axis + 1]
        acc[axis] = (1 - c1 * c1 + lam) * a + (c1 + c2) * b - c1 * lam * state[CHI_P + axis]
        acc[axis] += ref[axis, 2]
        state[E1_P + axis] = a
    th, dth, dps = y[0], y[1], y[3]
    s, c = math.sin(th), math.cos(th)
    u_p = (params[JP] + m * l * l) * acc[0] + (
        params[BP] * dth + m * l * l * s * c * dps * dps + m * params[G] * l * c
    )
    u_y = (params[JY] + m * l * l * c * c) * acc[1] + (
        params[BY] * dps - 2 * m * l * l * s * c * dth * dps
    )
    det = params[KPP] * params[KYY] - params[KPY] * params[KYP]
    signals[0] = state[CHI_P]
    return (params[KYY] * u_p - params[KPY] * u_y) / det, (
        params[KPP] * u_y - params[KYP] * u_p
    ) / det


@law_applied
def applied(v_pitch_V, v_yaw_V, clipped_pitch, clipped_yaw, params, state):
    if clipped_pitch or clipped_yaw:
        return  # anti-windup: hold the integrals while a voltage is at its limit
    state[CHI_P] += params[TS] * state[E1_P]
    state[CHI_Y] += params[TS] * state[E1_Y]


class CompiledBackstepping:
    """Integral backstepping on both axes, compiled (runs inside the loop)."""

    def __init__(self, c1: float = 7.8, c2: float = 1.9, lam: float = 3.5) -> None:
        self.gains = (c1, c2, lam)

    def reset(self, context) -> None:
        p = context.plant
        self.params = np.array(
            [*self.gains, context.sample_time_s, p.mass_kg, p.l_cm_m, p.J_pitch_kg_m2,
             p.J_yaw_kg_m2, p.B_pitch_Nms_rad, p.B_yaw_Nms_rad, p.g_m_s2, p.K_pp_Nm_V,
             p.K_py_Nm_V, p.K_yp_Nm_V, p.K_yy_Nm_V]
        )  # fmt: skip

    def compiled_law(self) -> CompiledLaw:
        return CompiledLaw(step, self.params, np.zeros(4), applied, ("chi_pitch",))


@law_step
def nan_step(t_s, y, ref, params, state, signals):
    return (math.nan if t_s >= params[0] else 0.0), 0.0


class CompiledBroken:
    """Returns a NaN pitch voltage from ``at_s`` on."""

    def __init__(self, at_s: float = 0.5) -> None:
        self.at_s = at_s

    def reset(self, context) -> None:
        pass

    def compiled_law(self) -> CompiledLaw:
        return CompiledLaw(nan_step, np.array([self.at_s]))
