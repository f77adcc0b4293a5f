r"""Integral backstepping, paper eqs. (7)-(16) with the errata applied.

For one axis with output ``y``, rate ``y'``, reference ``(r, r', r'')`` and gains
``c1, c2, lambda > 0``:

.. math::

    e_1 = r - y, \qquad \chi' = e_1, \qquad
    e_2 = c_1 e_1 + r' + \lambda\chi - y'

    P = (1 - c_1^2 + \lambda) e_1 + (c_1 + c_2) e_2 - c_1\lambda\chi + r''

and the generalised torque ``u = M P + h``, where ``M`` and ``h`` are the model's
inertia and bias torques (:func:`heli2dof.model.inertias`,
:func:`heli2dof.model.bias_torques`) evaluated with the controller's mass belief.
On the true plant with a correct model this gives ``e_2' = -c_2 e_2 - e_1`` and the
Lyapunov function (13) decreases as ``-c_1 e_1^2 - c_2 e_2^2``. The integral
``chi`` is discretised by forward Euler at the sample time.
"""

from __future__ import annotations

from heli2dof.jit import compiled


@compiled(inline="always")
def tracking_errors(
    r: float, dr: float, y: float, dy: float, chi: float, c1: float, lam: float
) -> tuple[float, float]:
    """Tracking errors of eqs. (7)-(8).

    ``e1 = r - y`` (rad) and ``e2 = c1 e1 + r' + lambda chi - y'`` (rad/s).
    """
    e1 = r - y
    return e1, c1 * e1 + dr + lam * chi - dy


@compiled(inline="always")
def commanded_acceleration(
    e1: float, e2: float, chi: float, ddr: float, c1: float, c2: float, lam: float
) -> float:
    """``P = (1 - c1^2 + lambda) e1 + (c1 + c2) e2 - c1 lambda chi + r''`` (rad/s^2), eq. (12)."""
    return (1.0 - c1 * c1 + lam) * e1 + (c1 + c2) * e2 - c1 * lam * chi + ddr
