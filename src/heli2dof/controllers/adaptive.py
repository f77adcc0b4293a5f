r"""Adaptive mass estimate for the pitch axis, eqs. (17)-(21) with the errata.

The pitch law (18) is the backstepping law with the estimate ``m_hat`` in every
model term. With ``m_tilde = m - m_hat`` the error dynamics are

.. math:: e_2' = -c_2 e_2 - e_1 + \frac{\tilde m}{J_{eq,p} + m l^2}\,\Phi,
    \qquad \Phi = l^2 P + l^2 \dot\psi^2\sin\theta\cos\theta + g l\cos\theta

(the paper's (19) prints the opposite sign), and the Lyapunov function (20)

.. math:: V = \tfrac12\lambda\chi^2 + \tfrac12 e_1^2 + \tfrac12 e_2^2
    + \frac{\tilde m^2}{2\gamma(J_{eq,p} + m l^2)}

has ``V' = -c_1 e_1^2 - c_2 e_2^2`` under the update ``m_hat' = +gamma e2 Phi``
(``law = "corrected"``). The printed (21), ``m_hat' = -gamma e2 Phi``, is
``law = "paper"``. The update is discretised by forward Euler and projected onto
``[mass_min_kg, mass_max_kg]``.
"""

from __future__ import annotations

from heli2dof.jit import compiled

ADAPTATION_SIGNS: dict[str, float] = {"corrected": 1.0, "paper": -1.0}
"""Sign of the update for each ``law`` name."""


@compiled(inline="always")
def mass_update(
    m_hat: float, e2: float, phi: float, gamma: float, sign: float, ts: float, lo: float, hi: float
) -> float:
    """One forward-Euler step of ``m_hat' = sign gamma e2 Phi``, projected onto ``[lo, hi]``.

    Masses in kg, ``ts`` in s.
    """
    m_next = m_hat + ts * sign * gamma * e2 * phi
    return min(max(m_next, lo), hi)


def lyapunov(
    e1: float,
    e2: float,
    chi: float,
    m_tilde: float,
    lam: float,
    gamma: float,
    pitch_inertia_kg_m2: float,
) -> float:
    """The Lyapunov function (20); ``pitch_inertia_kg_m2`` is the true ``J_eq,p + m l^2``.

    Works element-wise on arrays.
    """
    return (
        0.5 * lam * chi**2
        + 0.5 * e1**2
        + 0.5 * e2**2
        + m_tilde**2 / (2.0 * gamma * pitch_inertia_kg_m2)
    )
