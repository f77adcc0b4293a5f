"""The literature baselines: each law's mathematics on its own (pole placement, reaching
time, finite-time convergence, the QP's optimality and limits, the Lyapunov identity)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from plain_loop import closed_loop, context, sine

from heli2dof.controllers.baseline import BaselineOptionError
from heli2dof.controllers.mpc import MPC, box_qp
from heli2dof.controllers.mrac import MRAC, adaptation_rate, regressor
from heli2dof.controllers.pid import PID, axis_model
from heli2dof.controllers.sliding_mode import SlidingMode
from heli2dof.controllers.super_twisting import SuperTwisting, twisting_gains, twisting_step
from heli2dof.model import linearize
from heli2dof.params import PlantParams

BASELINES = (PID, SlidingMode, SuperTwisting, MPC, MRAC)
PLANT = PlantParams()


# --------------------------------------------------------------------------- options


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"bandwidth": 3.0}, "controller.options.bandwidth: pid has no such option"),
        ({"filter_ratio": -1.0}, "controller.options.filter_ratio must be positive"),
        ({"filter_ratio": "fast"}, "controller.options.filter_ratio must be a number"),
        ({"anti_windup": 1}, "controller.options.anti_windup must be true or false"),
    ],
)
def test_bad_option_is_refused_naming_it(options, message) -> None:
    with pytest.raises(BaselineOptionError, match=message):
        PID(**options)


def test_bad_solver_is_refused() -> None:
    with pytest.raises(BaselineOptionError, match="controller.options.solver must be one of"):
        MPC(solver="cvx")


# --------------------------------------------------------------------------- nominal sine


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.NAME)
def test_nominal_sine_pitch_rms_below_one_degree(cls) -> None:
    """10 deg sine, period 20 s, Ts = 10 ms, from the rest at -40 deg: RMS after 5 s < 1 deg."""
    result, _ = closed_loop(cls.NAME, duration_s=30.0, sample_time_s=0.01,
                            reference={"pitch": sine()})  # fmt: skip
    assert result.scenario.initial.pitch_deg == -40.0
    late = result.t >= 5.0
    error = np.degrees(result.references[late, 0, 0] - result.x[late, 0])
    assert np.sqrt(np.mean(error**2)) < 1.0


# --------------------------------------------------------------------------- PID


def _zoh(a: np.ndarray, b: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * ts)
    return e[:n, :n], e[:n, n:]


@pytest.mark.parametrize("ts", [0.001, 0.01, 0.05])
def test_pid_closed_loop_poles_are_the_designs(ts: float) -> None:
    """The one-sample map of the sampled linearised loop (the zero-order hold of the
    package's Jacobians at zero, closed by the controller's own ``step``, probed column by
    column: the loop is affine away from the limits) has the designed poles exp(s_i Ts),
    s = -omega (x3) and -N omega per axis; the realisation's two further states (the last
    measurements) add nothing but two poles at 0."""
    from heli2dof.controllers.pid import N_STATE, STARTED

    pid = PID()
    a, b = linearize(PLANT)
    trim = np.linalg.solve(
        [[PLANT.K_pp_Nm_V, PLANT.K_py_Nm_V], [PLANT.K_yp_Nm_V, PLANT.K_yy_Nm_V]],
        [PLANT.gravity_torque_Nm, 0.0],
    )
    phi, gamma = _zoh(a, b, ts)
    pid.reset(context(PLANT, ts))
    n_c = N_STATE - 1

    def one_sample(joint: np.ndarray) -> np.ndarray:
        x, pid.state[:n_c], pid.state[STARTED] = joint[:4], joint[4:], 1.0
        v = np.array(pid.step(0.0, x.copy(), np.zeros((2, 3))))
        return np.concatenate([phi @ x + gamma @ (v - trim), pid.state[:n_c]])

    origin, probe = one_sample(np.zeros(4 + n_c)), 1e-4  # small: no voltage near a limit
    loop = np.column_stack([(one_sample(probe * col) - origin) / probe for col in np.eye(4 + n_c)])
    o = pid.options
    bandwidths = (o["bandwidth_pitch_rad_s"], o["bandwidth_yaw_rad_s"])
    design = [-w * m for w in bandwidths for m in (1, 1, 1, o["filter_ratio"])]
    # characteristic polynomials, not roots: a triple root moves by the cube root of rounding
    expected = np.concatenate([np.poly(np.exp(np.array(design) * ts)), [0.0, 0.0]])
    np.testing.assert_allclose(np.poly(loop), expected, rtol=0, atol=1e-7)
    wrong = np.concatenate([np.poly(np.exp(np.array(design) * 1.01 * ts)), [0.0, 0.0]])
    assert np.max(np.abs(wrong - expected)) > 1e3 * np.max(np.abs(np.poly(loop) - expected))


def test_pid_axis_model_is_the_linearisation() -> None:
    a, b = linearize(PLANT)
    ap, bp = axis_model(PLANT, 0)
    ay, by = axis_model(PLANT, 1)
    assert a[1, 1] == pytest.approx(-ap) and b[1, 0] == pytest.approx(bp)
    assert a[3, 3] == pytest.approx(-ay) and b[3, 1] == pytest.approx(by)


# --------------------------------------------------------------------------- sliding mode


def test_sliding_variable_reaches_the_layer_within_the_reaching_time() -> None:
    """Nominal model, Ts = 1 ms: |s| <= max(|s0| - k t, phi) along the run (to one sample's
    decrease), and s enters the layer by (|s0| - phi) / k and stays there, on both axes."""
    ts = 0.001
    result, smc = closed_loop(
        "smc",
        duration_s=3.0,
        sample_time_s=ts,
        step_s=0.0001,
        initial={"pitch_deg": 0.0},
        reference={"pitch": {"offset_deg": 15.0}, "yaw": {"offset_deg": 30.0}},
        controller={"options": {"mass_uncertainty": 0.25, "layer_ratio": 20.0}},
    )  # a thin layer: a long reaching phase
    refs = result.references
    assert not result.clipped.any()
    e = refs[:, :, 0] - result.x[:, [0, 2]]
    de = refs[:, :, 1] - result.x[:, [1, 3]]
    sigma = np.vstack([np.zeros(2), np.cumsum(e, axis=0)[:-1] * ts])
    for axis in range(2):
        lam, k, phi = smc.gains[axis]
        s = de[:, axis] + 2 * lam * e[:, axis] + lam**2 * sigma[:, axis]
        s0 = abs(s[0])
        assert s0 > 3 * phi  # a real reaching phase
        bound = np.maximum(s0 - k * result.t, phi) + k * ts
        assert np.all(np.abs(s) <= bound)
        t_reach = (s0 - phi) / k
        inside = np.flatnonzero(np.abs(s) <= phi)
        assert result.t[inside[0]] <= t_reach + ts
        assert np.all(np.abs(s[inside[0] :]) <= phi * (1 + 1e-6))


# --------------------------------------------------------------------------- super-twisting


def _sta_time_bound(k1: float, k2: float, lip: float, s0: float, z0: float, log_p) -> float:
    """The reaching-time bound 2 V(0)^{1/2} / gamma of V = zeta^T P zeta, or inf.

    zeta = (|s|^{1/2} sign s, z~) obeys zeta' = A zeta / |zeta_1| + (0, rho), |rho| <= lip,
    A = [[-k1/2, 1/2], [-k2, 0]]. With Q = -(A^T P + P A) and any eps > 0,
    2 rho (P zeta)_2 <= lip (eps zeta_1^2 + (P_2 zeta)^2 / eps) / |zeta_1|, so
    V' <= -zeta^T Q_L zeta / |zeta_1| with Q_L = Q - lip (eps e1 e1^T + P_2 P_2^T / eps);
    |zeta_1| <= |zeta| and |zeta|^2 >= V / lambda_max(P) give V' <= -gamma V^{1/2},
    gamma = lambda_min(Q_L) / lambda_max(P)^{1/2}. ``log_p`` = (log P11, log P22, P12, log eps).
    """
    p = np.array([[math.exp(log_p[0]), log_p[2]], [log_p[2], math.exp(log_p[1])]])
    eig_p = np.linalg.eigvalsh(p)
    a = np.array([[-k1 / 2, 0.5], [-k2, 0.0]])
    eps = math.exp(log_p[3])
    q_l = -(a.T @ p + p @ a) - lip * (eps * np.diag([1.0, 0.0]) + np.outer(p[1], p[1]) / eps)
    lowest = np.linalg.eigvalsh(q_l)[0]
    if eig_p[0] <= 0 or lowest <= 0:
        return math.inf
    zeta = np.array([math.sqrt(abs(s0)) * np.sign(s0), z0])
    return 2 * math.sqrt(zeta @ p @ zeta) * math.sqrt(eig_p[-1]) / lowest


def test_super_twisting_gain_rule_is_certified_by_moreno_osorio() -> None:
    """The module's claim: with k1 = 3 sqrt(L), k2 = 3 L, Moreno & Osorio's
    P = [[4 k2 + k1^2, -k1], [-k1, 2]] / 2 proves convergence for every |d'| <= L."""
    for lip in (0.5, 2.0, 5.0, 40.0):
        k1, k2 = twisting_gains(lip)
        log_p = (math.log(2 * k2 + k1**2 / 2), 0.0, -k1 / 2)
        assert (
            min(
                _sta_time_bound(k1, k2, lip, 1.0, 0.0, (*log_p, e)) for e in np.linspace(-4, 4, 161)
            )
            < math.inf
        )


def _disturbed_double_integrator(ts: float, duration: float, lip: float, c: float = 1.0):
    """x'' = u + d(t), d = 0.8 sin(t lip / 0.8) (|d'| <= lip), s = x' + c x, sampled STA."""
    k1, k2 = twisting_gains(lip)
    sub = 5
    h = ts / sub
    x, dx, z = 1.0, 0.0, 0.0
    t_all, s_all = [], []
    for k in range(round(duration / ts)):
        t = k * ts
        s = dx + c * x
        t_all.append(t)
        s_all.append(s)
        v, z = twisting_step(s, z, k1, k2, ts)
        u = -c * dx - v
        for j in range(sub):  # the plant between samples, finely (u held)
            tj = t + j * h
            d = 0.8 * math.sin(tj * lip / 0.8)
            x, dx = x + h * dx + 0.5 * h * h * (u + d), dx + h * (u + d)
    return np.array(t_all), np.array(s_all), (k1, k2)


def test_super_twisting_converges_in_finite_time_on_a_disturbed_double_integrator() -> None:
    """s reaches zero (to 1e-5, the sampled loop's accuracy) before the Lyapunov bound of
    the best quadratic V found, and stays there."""
    from scipy.optimize import minimize

    lip = 2.0
    k1, k2 = twisting_gains(lip)
    s0, z0 = 1.0, 0.0  # x = 1, x' = 0, z~(0) = z(0) - d(0) = 0
    best = minimize(
        lambda v: min(_sta_time_bound(k1, k2, lip, s0, z0, v), 1e9),
        [2.0, 0.0, -1.5, 1.4],
        method="Nelder-Mead",
    )
    bound = best.fun
    assert bound < 20.0
    t, s, _ = _disturbed_double_integrator(2e-4, bound + 1.0, lip)
    outside = np.flatnonzero(np.abs(s) >= 1e-5)
    settled_at = t[outside[-1] + 1]  # from here on |s| < 1e-5 to the end
    assert settled_at <= bound


def test_super_twisting_sampled_accuracy_is_second_order() -> None:
    """|s| after convergence scales with Ts^2 (Levant 1993), not Ts."""
    worst = []
    for ts in (2e-3, 1e-3):
        t, s, _ = _disturbed_double_integrator(ts, 6.0, 2.0)
        worst.append(np.max(np.abs(s[t > 4.0])))
    assert worst[0] / worst[1] > 3.0


# --------------------------------------------------------------------------- MPC


def _mpc(ts: float = 0.01, **options) -> MPC:
    mpc = MPC(**options)
    mpc.reset(context(PLANT, ts))
    return mpc


def test_mpc_first_move_is_the_discrete_lqr_when_no_limit_is_active(rng) -> None:
    mpc = _mpc()
    k = np.linalg.solve(mpc.r + mpc.bd.T @ mpc.p @ mpc.bd, mpc.bd.T @ mpc.p @ mpc.ad)
    ref = np.zeros((2, 3))
    ff = np.linalg.solve(
        [[PLANT.K_pp_Nm_V, PLANT.K_py_Nm_V], [PLANT.K_yp_Nm_V, PLANT.K_yy_Nm_V]],
        [PLANT.gravity_torque_Nm, 0.0],
    )
    for _ in range(20):
        y = rng.normal(0.0, 0.02, 4)
        v = np.array(mpc.step(0.0, y, ref))
        assert mpc.iterations == 0
        xi_before = np.array([y[0], y[2], y[1], y[3], *(mpc.z - 0.01 * np.array([y[0], y[2]]))])
        np.testing.assert_allclose(v - ff, -k @ xi_before, atol=1e-9)


@pytest.mark.parametrize("n", [5, 25])
def test_mpc_terminal_cost_makes_the_horizon_irrelevant_unconstrained(n: int) -> None:
    short = _mpc(horizon_s=n * 0.01)
    assert short.n == n
    np.testing.assert_allclose(
        short.unconstrained[:2], _mpc(horizon_s=0.5).unconstrained[:2], atol=1e-9
    )


@settings(max_examples=60, deadline=None)
@given(
    y=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
    r=st.lists(st.floats(-0.8, 0.8), min_size=2, max_size=2),
    solver=st.sampled_from(["box", "osqp"]),
)
def test_mpc_never_exceeds_the_limits(y, r, solver) -> None:
    mpc = _mpc(solver=solver)
    ref = np.zeros((2, 3))
    ref[:, 0] = r
    for k in range(3):
        v = mpc.step(k * 0.01, np.array(y), ref)
        assert abs(v[0]) <= PLANT.v_pitch_max_V + 1e-9
        assert abs(v[1]) <= PLANT.v_yaw_max_V + 1e-9


def test_box_qp_meets_the_optimality_conditions_and_agrees_with_osqp(rng) -> None:
    mpc = _mpc(solver="osqp", tolerance_V=1e-9)
    for _ in range(10):
        xi = rng.normal(0.0, 0.5, 6)
        f = mpc.f @ xi
        lb, ub = -mpc.v_max - 3.0, mpc.v_max - 12.0
        u = np.zeros_like(f)
        iterations = box_qp(mpc.h, f, lb, ub, u, mpc.inv_lipschitz, 1e-10, 100000)
        assert iterations < 100000
        grad = mpc.h @ u + f
        free = (u > lb + 1e-8) & (u < ub - 1e-8)
        assert np.all(np.abs(grad[free]) < 1e-6)
        assert np.all(grad[u <= lb + 1e-8] > -1e-6) and np.all(grad[u >= ub - 1e-8] < 1e-6)
        mpc._osqp.update(q=f, l=lb, u=ub)
        np.testing.assert_allclose(mpc._osqp.solve(raise_error=True).x, u, atol=1e-5)


# --------------------------------------------------------------------------- MRAC


def test_mrac_update_makes_the_lyapunov_derivative_exactly_minus_e_squared(rng) -> None:
    """V = e^T P e + tr(Th~^T Th~)/gamma with e' = A_ref e - B Th~^T Phi: V' = -e^T e."""
    mrac = MRAC()
    mrac.reset(context(PLANT, 0.01))
    gamma = mrac.options["gamma"]
    for _ in range(20):
        e = rng.normal(size=6)
        y = rng.normal(size=4)
        theta_err = rng.normal(size=(3, 2))
        phi = regressor(y)
        de = mrac.a_ref @ e - mrac.b @ (theta_err.T @ phi)
        dtheta = adaptation_rate(phi, e, mrac.pb, gamma)
        dv = 2 * e @ mrac.p @ de + 2 * np.trace(theta_err.T @ dtheta) / gamma
        assert dv == pytest.approx(-e @ e, rel=1e-9, abs=1e-9)


def test_mrac_learns_the_gravity_error_of_a_heavier_helicopter() -> None:
    """With m = 2.5 kg against a belief of 1.3872 kg, -Theta_hat's cos(theta) row tends to
    the voltages K^{-1} [dm g l, 0] that carry the extra weight."""
    _, mrac = closed_loop(
        "mrac",
        duration_s=40.0,
        sample_time_s=0.01,
        initial={"pitch_deg": 0.0},
        plant={"mass_kg": 2.5},
        reference={"pitch": sine()},
        controller={"model_mass_kg": PLANT.mass_kg},
    )
    k = np.array([[PLANT.K_pp_Nm_V, PLANT.K_py_Nm_V], [PLANT.K_yp_Nm_V, PLANT.K_yy_Nm_V]])
    expected = np.linalg.solve(k, [(2.5 - PLANT.mass_kg) * PLANT.g_m_s2 * PLANT.l_cm_m, 0.0])
    np.testing.assert_allclose(-mrac.theta[0], expected, rtol=0.05)
