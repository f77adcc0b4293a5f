r"""Linear model-predictive control on the linearised, integral-augmented model, with
the voltage limits as hard constraints.

Model (the LQR+I model of :func:`heli2dof.controllers.lqr.augmented_model`, sampled):
the error state
``xi = [theta - r_theta, psi - r_psi, theta' - r_theta', psi' - r_psi', z_theta, z_psi]``
and the input ``u = V - V_ff`` (the voltages less the feed-forward ``V_ff``, the model's inverse
dynamics along the reference, :func:`~heli2dof.controllers.baseline.computed_torque`
at ``(r, r', r'')``) evolve as

.. math:: \xi_{k+1} = A_d \xi_k + B_d u_k

with the mechanical part sampled by zero-order hold and the integrals by forward
Euler, ``z_{k+1} = z_k + T_s (y_k - r_k)``, exactly as the controller integrates them.
At every sample the controller solves

.. math:: \min_{u_0..u_{N-1}} \sum_{k=0}^{N-1} \left(\xi_k^T Q_d \xi_k + u_k^T R_d u_k\right)
    + \xi_N^T P \xi_N \quad \text{s.t.}\ -V_{max} \le u_k + V_{ff} \le V_{max}

and applies ``u_0`` (Rawlings, Mayne & Diehl, *Model Predictive Control*, 2nd ed.,
2017, ch. 1-2). ``Q_d = T_s Q``, ``R_d = T_s R`` with Quanser's LQR+I weights ``Q``,
``R`` by default, and ``P`` solves the discrete algebraic Riccati equation: with no
limit active the first move is the discrete LQR's, ``u_0 = -K \xi_0``, for every
horizon. The reference is held constant over the horizon.

The QP (condensed: ``min 1/2 U^T H U + (F xi_0)^T U`` over a box) is solved by

- ``solver = "box"`` (default): the unconstrained minimiser ``U = -H^{-1} F xi_0`` when
  it lies in the box (then exact); otherwise accelerated projected gradient (FISTA
  with adaptive restart; Beck & Teboulle 2009, O'Donoghue & Candès 2015) from the
  previous solution shifted by one sample, compiled, until the projected-gradient
  step moves no entry by more than ``tolerance_V``;
- ``solver = "osqp"``: OSQP (Stellato et al. 2020), warm-started the same way
  (needs the ``osqp`` package: ``pip install "heli2dof[mpc]"``).

``benchmarks/bench_mpc.py`` measures both. The integrals hold while a first move
sits on its limit (conditional integration against wind-up).

Default gains (the rule): Quanser's LQR+I weights, and a horizon of ``horizon_s``
(0.25 s) in samples, at least 2 and at most ``max_steps`` (25).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg

from heli2dof.controllers.baseline import Baseline, computed_torque
from heli2dof.controllers.lqr import LqrSpec, augmented_model
from heli2dof.jit import compiled
from heli2dof.params import PlantParams

N_X, N_U = 6, 2
ACTIVE_TOL_V = 1e-9
"""A first move within this of a limit (V) counts as on it."""


def sampled_model(params: PlantParams, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)`` of the module's model for the sample time ``ts`` (s)."""
    a, b = augmented_model(params)
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4:] = a[:4, :4], b[:4]
    m = scipy.linalg.expm(block * ts)
    ad, bd = np.eye(N_X), np.zeros((N_X, N_U))
    ad[:4, :4], bd[:4] = m[:4, :4], m[:4, 4:]
    ad[4, 0] = ad[5, 1] = ts
    return ad, bd


def condensed_qp(
    ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray, p: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(H, F)`` of the horizon-``n`` cost ``1/2 U^T H U + xi_0^T F^T U`` (+ a constant).

    ``U`` stacks ``u_0 .. u_{n-1}``; ``q``, ``r``, ``p`` are the stage and terminal weights.
    """
    sx = np.zeros((n * N_X, N_X))
    su = np.zeros((n * N_X, n * N_U))
    power = np.eye(N_X)
    for k in range(n):
        power = ad @ power
        sx[k * N_X : (k + 1) * N_X] = power
        for j in range(k + 1):
            block = np.linalg.matrix_power(ad, k - j) @ bd
            su[k * N_X : (k + 1) * N_X, j * N_U : (j + 1) * N_U] = block
    qbar = scipy.linalg.block_diag(*([q] * (n - 1) + [p]))
    rbar = scipy.linalg.block_diag(*([r] * n))
    h = 2.0 * (su.T @ qbar @ su + rbar)
    return 0.5 * (h + h.T), 2.0 * su.T @ qbar @ sx


@compiled
def box_qp(
    h: np.ndarray,
    f: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    u: np.ndarray,
    inv_lipschitz: float,
    tol: float,
    max_iter: int,
) -> int:
    """Minimise ``1/2 u^T h u + f^T u`` on ``lb <= u <= ub`` from ``u`` (overwritten).

    Accelerated projected gradient with step ``inv_lipschitz`` (1 / the largest
    eigenvalue of ``h``) and gradient restart; stops when a projected-gradient step
    moves no entry by more than ``tol``. Returns the iterations taken.
    """
    y = u.copy()
    t = 1.0
    for it in range(1, max_iter + 1):
        grad = h @ y + f
        nxt = np.minimum(np.maximum(y - inv_lipschitz * grad, lb), ub)
        step = nxt - u
        if np.max(np.abs(nxt - y)) <= tol:
            u[:] = nxt
            return it
        t_next = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
        if np.dot(grad, step) > 0.0:  # the momentum points uphill: restart
            t_next, y = 1.0, nxt.copy()
        else:
            y = nxt + ((t - 1.0) / t_next) * step
        u[:] = nxt
        t = t_next
    return max_iter


@compiled
def error_state(y: np.ndarray, ref: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``xi = [theta - r_theta, psi - r_psi, theta' - r_theta', psi' - r_psi', z_theta, z_psi]``."""
    return np.array(
        [y[0] - ref[0, 0], y[2] - ref[1, 0], y[1] - ref[0, 1], y[3] - ref[1, 1], z[0], z[1]]
    )


@compiled
def prepare(
    gain: np.ndarray,
    f: np.ndarray,
    v_max: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    p: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool, np.ndarray]:
    """The sample's QP: ``(xi, F xi, lb, ub, unconstrained U, whether it lies in the box, V_ff)``.

    The bounds are the limits ``v_max`` (tiled over the horizon) less the feed-forward
    ``V_ff`` (V, shape (2,)).
    """
    xi = error_state(y, ref, z)
    ff_p, ff_y = computed_torque(ref[0, 0], ref[0, 1], ref[1, 1], ref[0, 2], ref[1, 2], p)
    ff = np.empty(v_max.size)
    ff[0::2], ff[1::2] = ff_p, ff_y
    lb, ub = -v_max - ff, v_max - ff
    u = gain @ xi
    inside = bool(np.all(u >= lb) and np.all(u <= ub))
    return xi, f @ xi, lb, ub, u, inside, ff[:N_U]


@compiled
def warm_start(previous: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """The previous solution shifted by one sample (its last move repeated), in the box."""
    shifted = np.empty_like(previous)
    shifted[:-N_U], shifted[-N_U:] = previous[N_U:], previous[-N_U:]
    return np.minimum(np.maximum(shifted, lb), ub)


@compiled
def finish(
    u: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    ff: np.ndarray,
    xi: np.ndarray,
    z: np.ndarray,
    ts: float,
) -> tuple[float, float]:
    """Voltages (V) of the first move; the integrals advance unless it sits on a limit."""
    on_limit = False
    for i in range(N_U):
        on_limit |= u[i] - lb[i] < ACTIVE_TOL_V or ub[i] - u[i] < ACTIVE_TOL_V
    if not on_limit:
        z[0] += ts * xi[0]
        z[1] += ts * xi[1]
    return u[0] + ff[0], u[1] + ff[1]


@compiled
def box_mpc_step(
    gain: np.ndarray,
    h: np.ndarray,
    f: np.ndarray,
    v_max: np.ndarray,
    z: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    p: np.ndarray,
    ts: float,
    inv_lipschitz: float,
    tol: float,
    max_iter: int,
) -> tuple[float, float, int]:
    """One sample with the compiled solver: voltages (V) and QP iterations (0: unconstrained).

    ``u`` holds the previous solution on entry and this sample's on return.
    """
    xi, fx, lb, ub, free, inside, ff = prepare(gain, f, v_max, z, y, ref, p)
    iterations = 0
    if inside:
        u[:] = free
    else:
        u[:] = warm_start(u, lb, ub)
        iterations = box_qp(h, fx, lb, ub, u, inv_lipschitz, tol, max_iter)
    v_p, v_y = finish(u, lb, ub, ff, xi, z, ts)
    return v_p, v_y, iterations


class MPC(Baseline):
    """Linear MPC on the LQR+I model with the voltage limits as hard constraints (baseline)."""

    NAME = "mpc"
    OPTIONS = {
        "horizon_s": 0.25,
        "max_steps": 25,
        "solver": "box",
        "tolerance_V": 1e-6,
        "max_iterations": 2000,
    }
    CHOICES = {"solver": ("box", "osqp")}

    def reset(self, context: Any) -> None:
        """Build the model, the Riccati terminal cost and the QP; zero the integrals."""
        o = self.options
        self.ts = ts = float(context.sample_time_s)
        self.model = context.plant.to_array()
        self.n = n = max(2, min(int(o["max_steps"]), round(o["horizon_s"] / ts)))
        spec = LqrSpec()
        self.q, self.r = ts * np.diag(spec.q), ts * np.diag(spec.r)
        self.ad, self.bd = sampled_model(context.plant, ts)
        self.p = scipy.linalg.solve_discrete_are(self.ad, self.bd, self.q, self.r)
        self.h, self.f = condensed_qp(self.ad, self.bd, self.q, self.r, self.p, n)
        self.unconstrained = -np.linalg.solve(self.h, self.f)
        self.inv_lipschitz = 1.0 / np.linalg.eigvalsh(self.h)[-1]
        self.v_max = np.tile([context.v_pitch_max_V, context.v_yaw_max_V], n)
        self.z = np.zeros(2)
        self.u = np.zeros(n * N_U)
        self.iterations = 0
        self._osqp = None
        if o["solver"] == "osqp":
            self._osqp = self._osqp_problem()

    def _osqp_problem(self) -> Any:
        try:
            import osqp
        except ImportError:
            raise RuntimeError(
                'mpc: solver = "osqp" needs the osqp package (pip install "heli2dof[mpc]")'
            ) from None
        import scipy.sparse

        problem = osqp.OSQP()
        size = self.h.shape[0]
        problem.setup(
            P=scipy.sparse.csc_matrix(np.triu(self.h)),
            q=np.zeros(size),
            A=scipy.sparse.identity(size, format="csc"),
            l=-self.v_max,
            u=self.v_max,
            eps_abs=self.options["tolerance_V"],
            eps_rel=0.0,
            polishing=True,
            warm_starting=True,
            verbose=False,
        )
        return problem

    def step(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
        """Voltages (V), within the limits: the first move of the QP plus the feed-forward."""
        o = self.options
        if self._osqp is None:
            v_p, v_y, self.iterations = box_mpc_step(
                self.unconstrained,
                self.h,
                self.f,
                self.v_max,
                self.z,
                self.u,
                y,
                ref,
                self.model,
                self.ts,
                self.inv_lipschitz,
                o["tolerance_V"],
                int(o["max_iterations"]),
            )
            return v_p, v_y
        xi, fx, lb, ub, u, inside, ff = prepare(
            self.unconstrained, self.f, self.v_max, self.z, y, ref, self.model
        )
        self.iterations = 0
        if not inside:
            self._osqp.update(q=fx, l=lb, u=ub)
            self._osqp.warm_start(x=warm_start(self.u, lb, ub))
            result = self._osqp.solve(raise_error=False)  # inaccurate: clipped below
            self.iterations = int(result.info.iter)
            u = np.minimum(np.maximum(result.x, lb), ub)
        self.u = u
        return finish(u, lb, ub, ff, xi, self.z, self.ts)
