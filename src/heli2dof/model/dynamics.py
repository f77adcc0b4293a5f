r"""Equations of motion of the 2-DOF helicopter, from the Lagrangian.

With the corrections of the errata (yaw rotor inertia ``J_eq,y`` in the kinetic
energy, ``cos^2`` in the yaw inertia, ``+`` sign on the yaw Coriolis term):

.. math::

    (J_{eq,p} + m l^2)\,\ddot\theta &= \tau_p - B_p\dot\theta - m g l\cos\theta
        - m l^2 \sin\theta\cos\theta\,\dot\psi^2 \\
    (J_{eq,y} + m l^2\cos^2\theta)\,\ddot\psi &= \tau_y - B_y\dot\psi
        + 2 m l^2 \sin\theta\cos\theta\,\dot\theta\dot\psi

with the generalised input torques :math:`\tau_p = K_{pp}V_p + K_{py}V_y` and
:math:`\tau_y = K_{yp}V_p + K_{yy}V_y` (plus any external torque). The equations
are written as ``M(theta) x'' = tau - h(x)``: :func:`inertias` gives ``M``,
:func:`bias_torques` gives ``h``; the simulator (:func:`state_derivative`), the
linearisation and every model-based controller use these two functions, so the
equations exist once.

All functions take scalars and the parameter vector ``p`` of
:meth:`heli2dof.params.PlantParams.to_array` and are compiled with numba; the
plain-Python path of each is its ``.py_func``.
"""

from __future__ import annotations

import numpy as np

from heli2dof.jit import compiled
from heli2dof.params import B_PITCH, B_YAW, J_PITCH, J_YAW, K_PP, K_PY, K_YP, K_YY, L_CM, MASS, G


@compiled(inline="always")
def inertias(theta: float, p: np.ndarray) -> tuple[float, float]:
    """Pitch and yaw inertias about the pivot at pitch ``theta`` (rad).

    Returns
    -------
    (M_p, M_y) : tuple of float
        ``J_eq,p + m l^2`` and ``J_eq,y + m l^2 cos^2(theta)`` (kg m^2).
    """
    ml2 = p[MASS] * p[L_CM] ** 2
    c = np.cos(theta)
    return p[J_PITCH] + ml2, p[J_YAW] + ml2 * c * c


@compiled(inline="always")
def bias_torques(theta: float, dtheta: float, dpsi: float, p: np.ndarray) -> tuple[float, float]:
    """Damping, gravity and Coriolis/centrifugal torques ``h`` in ``M x'' = tau - h``.

    Parameters
    ----------
    theta, dtheta, dpsi : float
        Pitch (rad), pitch rate and yaw rate (rad/s).
    p : ndarray, shape (N_PARAMS,)
        Parameter vector.

    Returns
    -------
    (h_p, h_y) : tuple of float
        ``B_p theta' + m l^2 sin cos psi'^2 + m g l cos`` and
        ``B_y psi' - 2 m l^2 sin cos theta' psi'`` (N m).
    """
    m, l = p[MASS], p[L_CM]
    s, c = np.sin(theta), np.cos(theta)
    ml2sc = m * l * l * s * c
    h_p = p[B_PITCH] * dtheta + ml2sc * dpsi * dpsi + m * p[G] * l * c
    h_y = p[B_YAW] * dpsi - 2.0 * ml2sc * dtheta * dpsi
    return h_p, h_y


@compiled(inline="always")
def input_torques(v_p: float, v_y: float, p: np.ndarray) -> tuple[float, float]:
    """Generalised torques ``(tau_p, tau_y)`` (N m) of the motor voltages (V)."""
    return p[K_PP] * v_p + p[K_PY] * v_y, p[K_YP] * v_p + p[K_YY] * v_y


@compiled(inline="always")
def state_derivative(
    x: tuple[float, float, float, float], tau: tuple[float, float], p: np.ndarray
) -> tuple[float, float, float, float]:
    """Time derivative of the state ``x = (theta, theta', psi, psi')``.

    Parameters
    ----------
    x : tuple of 4 float
        State (rad, rad/s, rad, rad/s).
    tau : tuple of 2 float
        Generalised torques on pitch and yaw (N m): :func:`input_torques` plus any
        external torque.
    p : ndarray, shape (N_PARAMS,)
        Parameter vector.

    Returns
    -------
    tuple of 4 float
        ``(theta', theta'', psi', psi'')``.
    """
    theta, dtheta, _, dpsi = x
    m_p, m_y = inertias(theta, p)
    h_p, h_y = bias_torques(theta, dtheta, dpsi, p)
    return dtheta, (tau[0] - h_p) / m_p, dpsi, (tau[1] - h_y) / m_y


@compiled(inline="always")
def pitch_mass_regressor(theta: float, dpsi: float, accel: float, p: np.ndarray) -> float:
    r"""Sensitivity of the pitch torque ``M_p accel + h_p`` to the mass.

    .. math:: \Phi = l^2 a + l^2 \dot\psi^2 \sin\theta\cos\theta + g l \cos\theta

    This is the regressor of the adaptive law (the paper's bracket in (19)-(21)),
    the partial derivative of ``M_p(m) a + h_p(m)`` with respect to ``m`` (the
    damping term does not depend on the mass). Units: m^2 / s^2.
    """
    l = p[L_CM]
    s, c = np.sin(theta), np.cos(theta)
    return l * l * accel + l * l * dpsi * dpsi * s * c + p[G] * l * c
