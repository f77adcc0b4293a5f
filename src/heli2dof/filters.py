r"""The second-order low-pass filter used for reference smoothing and rate estimation.

.. math:: y'' = \omega^2 (u - y) - 2\zeta\omega y'

discretised by backward Euler with step ``ts`` (stable for every ``omega ts``, and a
plain backward difference of ``u`` when ``omega ts`` is large):

.. math::

    v_k = \frac{v_{k-1} + t_s\omega^2 (u_k - y_{k-1})}{1 + 2\zeta\omega t_s + \omega^2 t_s^2},
    \qquad y_k = y_{k-1} + t_s v_k

``y`` is the filtered signal and ``v`` its filtered derivative (the rate estimate
of Quanser's ``omega^2 s / (s^2 + 2 zeta omega s + omega^2)``).
"""

from __future__ import annotations

from heli2dof.jit import compiled


@compiled(inline="always")
def second_order_step(
    y: float, v: float, u: float, omega: float, zeta: float, ts: float
) -> tuple[float, float]:
    """One backward-Euler step: returns the new ``(y, v)`` after input ``u``."""
    v = (v + ts * omega * omega * (u - y)) / (1.0 + 2.0 * zeta * omega * ts + (omega * ts) ** 2)
    return y + ts * v, v
