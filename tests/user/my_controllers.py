"""A user's controllers, outside the package: plain-Python classes of the interface.

``Backstepping`` is integral backstepping (paper eqs. (7)-(16)) on both axes, with
the optional adaptive mass estimate of (17)-(21) (corrected sign) on pitch, written
here from the equations with plain math; the tests compare it with the built-in
compiled laws. ``Broken`` misbehaves on purpose.
"""

from __future__ import annotations

import math

import numpy as np


class Backstepping:
    """Integral backstepping on both axes, optionally adaptive in the mass (plain Python)."""

    def __init__(
        self,
        c1: float = 7.8,
        c2: float = 1.9,
        lam: float = 3.5,
        gamma: float = 0.0,
        mass_min_kg: float = 0.5,
        mass_max_kg: float = 5.0,
        anti_windup: bool = True,
    ) -> None:
        if c1 <= 0 or c2 <= 0 or lam <= 0:
            raise ValueError("c1, c2 and lam must be positive")
        self.c1, self.c2, self.lam, self.gamma = c1, c2, lam, gamma
        self.bounds = (mass_min_kg, mass_max_kg)
        self.anti_windup = anti_windup

    def reset(self, context) -> None:
        self.ts = context.sample_time_s
        self.p = context.plant
        self.m_hat = context.plant.mass_kg
        self.chi = [0.0, 0.0]
        self.vmax = (context.v_pitch_max_V, context.v_yaw_max_V)

    def step(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        p, m, l = self.p, self.m_hat, self.p.l_cm_m
        th, dth, dps = y[0], y[1], y[3]
        c1, c2, lam = self.c1, self.c2, self.lam
        e1, e2, acc = [], [], []
        for axis, (angle, rate) in enumerate(((y[0], y[1]), (y[2], y[3]))):
            r, dr, ddr = ref[axis]
            chi = self.chi[axis]
            a = r - angle
            b = c1 * a + dr + lam * chi - rate
            e1.append(a)
            e2.append(b)
            acc.append((1 - c1 * c1 + lam) * a + (c1 + c2) * b - c1 * lam * chi + ddr)
        s, c = math.sin(th), math.cos(th)
        u_p = (p.J_pitch_kg_m2 + m * l * l) * acc[0] + (
            p.B_pitch_Nms_rad * dth + m * l * l * s * c * dps * dps + m * p.g_m_s2 * l * c
        )
        u_y = (p.J_yaw_kg_m2 + m * l * l * c * c) * acc[1] + (
            p.B_yaw_Nms_rad * dps - 2 * m * l * l * s * c * dth * dps
        )
        det = p.K_pp_Nm_V * p.K_yy_Nm_V - p.K_py_Nm_V * p.K_yp_Nm_V
        v_p = (p.K_yy_Nm_V * u_p - p.K_py_Nm_V * u_y) / det
        v_y = (p.K_pp_Nm_V * u_y - p.K_yp_Nm_V * u_p) / det
        self._pending = (e1, e2, acc[0], th, dps)
        return v_p, v_y

    def applied(self, v_pitch_V: float, v_yaw_V: float) -> None:
        clipped = abs(v_pitch_V) >= self.vmax[0] or abs(v_yaw_V) >= self.vmax[1]
        if self.anti_windup and clipped:
            return
        e1, e2, acc, th, dps = self._pending
        l, g = self.p.l_cm_m, self.p.g_m_s2
        if self.gamma:
            phi = (
                l * l * acc + l * l * dps * dps * math.sin(th) * math.cos(th) + g * l * math.cos(th)
            )
            m = self.m_hat + self.ts * self.gamma * e2[0] * phi
            self.m_hat = min(max(m, self.bounds[0]), self.bounds[1])
        self.chi[0] += self.ts * e1[0]
        self.chi[1] += self.ts * e1[1]

    def signals(self) -> dict[str, float]:
        return {"mass_hat_kg": self.m_hat, "chi_pitch": self.chi[0]}


class Broken:
    """Misbehaves at ``at_s``: ``mode`` = raise, nan or shape."""

    def __init__(self, mode: str = "raise", at_s: float = 0.5) -> None:
        self.mode, self.at_s = mode, at_s

    def reset(self, context) -> None:
        pass

    def step(self, t_s, y, ref):
        if t_s >= self.at_s:
            if self.mode == "raise":
                raise RuntimeError("boom")
            if self.mode == "nan":
                return math.nan, 0.0
            return (1.0, 2.0, 3.0)
        return 0.0, 0.0
