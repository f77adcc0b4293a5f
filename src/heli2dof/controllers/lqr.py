r"""Quanser's feed-forward + LQR + integral (FF+LQR+I) controller.

Linear model at ``theta = psi = 0`` (gravity is carried by the feed-forward, and
its derivative vanishes there), augmented with the integrals of the angle errors:

.. math::

    \xi = [\theta - \theta_d,\ \psi - \psi_d,\ \dot\theta,\ \dot\psi,\ z_\theta,\ z_\psi],
    \qquad z' = [\theta - \theta_d,\ \psi - \psi_d]

    V = -K\xi + [m g l\cos\theta_d / K_{pp},\ 0]

with ``K = R^{-1} B^T P`` from the continuous algebraic Riccati equation. The
rate references are zero, as in Quanser's design. The integrals are discretised
by forward Euler at the sample time.
"""

from __future__ import annotations

import warnings

import numpy as np

from heli2dof.jit import compiled
from heli2dof.model.linear import linearize
from heli2dof.params import PlantParams
from heli2dof.scenario import ScenarioError


def augmented_model(params: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """State-space ``(A, B)`` of the linear model at zero augmented with the two integrals.

    Returns
    -------
    A : ndarray, shape (6, 6)
    B : ndarray, shape (6, 2)
        For the state ``[theta, psi, theta', psi', z_theta, z_psi]``.
    """
    a4, b4 = linearize(params)
    order = [0, 2, 1, 3]  # model state (theta, theta', psi, psi') -> (theta, psi, theta', psi')
    a = np.zeros((6, 6))
    a[:4, :4] = a4[np.ix_(order, order)]
    a[4, 0] = a[5, 1] = 1.0
    b = np.zeros((6, 2))
    b[:4] = b4[order]
    return a, b


def design_gain(params: PlantParams, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """LQR+I gain for the controller's model ``params``.

    Parameters
    ----------
    params : PlantParams
        The controller's model of the plant.
    q : array_like, shape (6,)
        Diagonal of the state weight (for ``[theta, psi, theta', psi', z_theta, z_psi]``).
    r : array_like, shape (2,)
        Diagonal of the input weight.

    Returns
    -------
    ndarray, shape (2, 6)
        ``K = R^{-1} B^T P`` (V per rad, V s per rad, V per rad s).

    Raises
    ------
    ScenarioError
        When the Riccati equation has no finite solution for these weights and model.
    """
    import scipy.linalg  # here, not at module level: runs without an LQR axis skip its import

    a, b = augmented_model(params)
    q_mat, r_mat = np.diag(np.asarray(q, float)), np.diag(np.asarray(r, float))
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # a failure is reported below
            p = scipy.linalg.solve_continuous_are(a, b, q_mat, r_mat)
            gain = np.linalg.solve(r_mat, b.T @ p)
    except (ValueError, np.linalg.LinAlgError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError(
            f"controller.lqr: no LQR gain for these weights and controller model ({reason})"
        ) from None
    if not np.all(np.isfinite(gain)):
        raise ScenarioError("controller.lqr: the LQR gain for these weights is not finite")
    return gain


@compiled(inline="always")
def lqr_voltage(
    axis: int,
    gain: np.ndarray,
    x: tuple[float, float, float, float],
    theta_d: float,
    psi_d: float,
    z_pitch: float,
    z_yaw: float,
) -> float:
    """Row ``axis`` (0 pitch, 1 yaw) of ``-K xi`` (V), without the feed-forward."""
    k = gain[axis]
    return -(
        k[0] * (x[0] - theta_d)
        + k[1] * (x[2] - psi_d)
        + k[2] * x[1]
        + k[3] * x[3]
        + k[4] * z_pitch
        + k[5] * z_yaw
    )
