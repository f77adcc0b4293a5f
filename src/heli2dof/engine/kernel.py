"""The compiled closed loop: sample-and-hold control over an RK4 plant.

At sample ``k`` (``t_k = k Ts``) the sensor model measures ``x(t_k)``, the
controller computes and clips ``V_k`` and updates its internal state, and RK4
advances the plant over ``[t_k, t_k + Ts)`` in ``substeps`` steps of ``h`` with
``V_k`` held. The true parameters and the external torques are those at each RK4
step's start, looked up by the global step index ``i = k substeps + j`` so that no
floating-point clock can put a change one step early or late.

A non-finite state or a rate above :data:`MAX_RATE_RAD_S` stops the run.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numba import types

from heli2dof.controllers.layout import MASS_HAT
from heli2dof.controllers.step import control_step
from heli2dof.jit import compiled
from heli2dof.model.dynamics import input_torques, state_derivative
from heli2dof.params import MASS, V_PITCH_MAX, V_YAW_MAX
from heli2dof.sensors import measure

MAX_RATE_RAD_S = 1000.0
"""A rate above this (rad/s) counts as divergence."""


@compiled(inline="always")
def _shifted(
    x: tuple[float, float, float, float], k: tuple[float, float, float, float], f: float
) -> tuple[float, float, float, float]:
    """``x + f k`` for 4-tuples."""
    return x[0] + f * k[0], x[1] + f * k[1], x[2] + f * k[2], x[3] + f * k[3]


@compiled(inline="always")
def rk4_step(
    x: tuple[float, float, float, float], tau: tuple[float, float], p: np.ndarray, h: float
) -> tuple[float, float, float, float]:
    """One classical Runge-Kutta step of length ``h`` (s) with constant torques ``tau`` (N m)."""
    a = state_derivative(x, tau, p)
    b = state_derivative(_shifted(x, a, 0.5 * h), tau, p)
    c = state_derivative(_shifted(x, b, 0.5 * h), tau, p)
    d = state_derivative(_shifted(x, c, h), tau, p)
    slope = (
        a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0],
        a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1],
        a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2],
        a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3],
    )
    return _shifted(x, slope, h / 6.0)


@compiled(inline="always")
def external_torque(
    i: int, starts: np.ndarray, ends: np.ndarray, torques: np.ndarray
) -> tuple[float, float]:
    """Sum of the disturbance torques (N m) active at RK4 step ``i`` (``starts <= i < ends``)."""
    tp, ty = 0.0, 0.0
    for d in range(starts.size):
        if starts[d] <= i < ends[d]:
            tp += torques[d, 0]
            ty += torques[d, 1]
    return tp, ty


@compiled(inline="always")
def is_diverged(x: tuple[float, float, float, float]) -> bool:
    """True for a non-finite state or a rate above :data:`MAX_RATE_RAD_S`."""
    for v in x:
        if not math.isfinite(v):
            return True
    return abs(x[1]) > MAX_RATE_RAD_S or abs(x[3]) > MAX_RATE_RAD_S


@compiled(inline="always")
def hold_voltages(
    x: tuple[float, float, float, float],
    i0: int,
    i1: int,
    v_pitch: float,
    v_yaw: float,
    h: float,
    param_rows: np.ndarray,
    param_start: np.ndarray,
    dist_start: np.ndarray,
    dist_end: np.ndarray,
    dist_torque: np.ndarray,
) -> tuple[tuple[float, float, float, float], int, bool]:
    """Advance the plant over RK4 steps ``i0 .. i1-1`` with the voltages (V) held.

    Each step uses the true parameters and disturbance torques at its index (see
    :func:`run_samples` for the arrays).

    Returns
    -------
    (x, steps, diverged)
        The state, the index after the last step taken (``i1``, or the step after
        which the state diverged) and whether it diverged.
    """
    seg = 0
    for i in range(i0, i1):
        while seg + 1 < param_start.size and param_start[seg + 1] <= i:
            seg += 1
        p = param_rows[seg]
        tp, ty = input_torques(v_pitch, v_yaw, p)
        dp, dy = external_torque(i, dist_start, dist_end, dist_torque)
        x = rk4_step(x, (tp + dp, ty + dy), p, h)
        if is_diverged(x):
            return x, i + 1, True
    return x, i1, False


@compiled(inline="always")
def segment(param_start: np.ndarray, seg: int, i: int) -> int:
    """The parameter segment in force at RK4 step ``i``, searching on from ``seg``."""
    while seg + 1 < param_start.size and param_start[seg + 1] <= i:
        seg += 1
    return seg


@compiled(inline="always")
def record_and_hold(
    k: int,
    x: tuple[float, float, float, float],
    vp: float,
    vy: float,
    cp: bool,
    cy: bool,
    mass_true: float,
    substeps: int,
    h: float,
    param_rows: np.ndarray,
    param_start: np.ndarray,
    dist_start: np.ndarray,
    dist_end: np.ndarray,
    dist_torque: np.ndarray,
    out_x: np.ndarray,
    out_v: np.ndarray,
    out_mass: np.ndarray,
    out_clipped: np.ndarray,
) -> tuple[tuple[float, float, float, float], int, bool]:
    """Write row ``k`` (state, held voltages, true mass, clipping), then hold the voltages.

    Returns :func:`hold_voltages`' ``(x, steps, diverged)`` for the sample.
    """
    out_x[k, 0], out_x[k, 1], out_x[k, 2], out_x[k, 3] = x
    out_v[k, 0], out_v[k, 1] = vp, vy
    out_mass[k, 1] = mass_true
    out_clipped[k, 0], out_clipped[k, 1] = cp, cy
    i0 = k * substeps
    return hold_voltages(
        x, i0, i0 + substeps, vp, vy, h, param_rows, param_start, dist_start, dist_end,
        dist_torque,
    )  # fmt: skip


@compiled(_nrt=False)
def run_samples(
    k0: int,
    k1: int,
    x: np.ndarray,
    substeps: int,
    h: float,
    param_rows: np.ndarray,
    param_start: np.ndarray,
    dist_start: np.ndarray,
    dist_end: np.ndarray,
    dist_torque: np.ndarray,
    refs: np.ndarray,
    laws: np.ndarray,
    cfg: np.ndarray,
    gain: np.ndarray,
    model: np.ndarray,
    cstate: np.ndarray,
    sensor_cfg: np.ndarray,
    sensor_state: np.ndarray,
    noise: np.ndarray,
    out_x: np.ndarray,
    out_v: np.ndarray,
    out_mass: np.ndarray,
    out_clipped: np.ndarray,
) -> tuple[int, int]:
    """Run the closed loop over samples ``k0 .. k1-1`` from the given state, writing rows.

    The steppable loop: plant, controller and sensor state go in and come back out,
    so a run can be split into any pieces (one sample at a time, say) with the same
    result bit for bit as one call over all samples.

    Parameters
    ----------
    k0, k1 : int
        First sample and one past the last (``0 <= k0 <= k1 <= refs.shape[0]``).
    x : ndarray, shape (4,)
        True state at ``t_{k0}`` (rad, rad/s); overwritten with the state at the
        sample where the call stopped.
    substeps, h : int, float
        RK4 steps per sample and their length (s).
    param_rows, param_start : ndarray, shapes (S, N_PARAMS) and (S,)
        True parameter vectors and the first RK4 step index of each (``param_start[0] == 0``).
    dist_start, dist_end, dist_torque : ndarray, shapes (D,), (D,), (D, 2)
        Disturbances active on RK4 steps ``[start, end)`` with pitch and yaw torques (N m).
    refs : ndarray, shape (N, 2, 3)
        Pitch and yaw ``(r, r', r'')`` at each sample.
    laws, cfg, gain, model, cstate : ndarray
        Controller arrays (:mod:`heli2dof.controllers.layout`); ``cstate`` is updated.
    sensor_cfg, sensor_state, noise : ndarray
        Sensor arrays (:func:`heli2dof.sensors.sensor_arrays`); ``sensor_state`` is updated.
    out_x, out_v, out_mass, out_clipped : ndarray, shapes (N, 4), (N, 2), (N, 2), (N, 2)
        Row ``k`` is written at sample ``k``: true state at ``t_k``, held voltages,
        ``[mass_hat, mass_true]`` and whether each voltage was clipped.

    Returns
    -------
    (k_end, diverged_step)
        One past the last sample written (``k1`` unless the state diverged), and the
        RK4 step index (counted from 1) after which the state diverged, or -1.
    """
    xt = (x[0], x[1], x[2], x[3])
    seg = 0
    for k in range(k0, k1):
        i0 = k * substeps
        seg = segment(param_start, seg, i0)
        p = param_rows[seg]
        xm = measure(sensor_cfg, sensor_state, xt, noise[k, 0], noise[k, 1], k == 0)
        out_mass[k, 0] = cstate[MASS_HAT]
        vp, vy, cp, cy = control_step(
            laws, cfg, gain, model, cstate, xm, refs[k], p[V_PITCH_MAX], p[V_YAW_MAX]
        )
        xt, i_end, diverged = record_and_hold(
            k, xt, vp, vy, cp, cy, p[MASS], substeps, h, param_rows, param_start,
            dist_start, dist_end, dist_torque, out_x, out_v, out_mass, out_clipped,
        )  # fmt: skip
        if diverged:
            x[0], x[1], x[2], x[3] = xt
            return k + 1, i_end
    x[0], x[1], x[2], x[3] = xt
    return k1, -1


@compiled(inline="always")
def measure_into(
    k: int,
    x: np.ndarray,
    sensor_cfg: np.ndarray,
    sensor_state: np.ndarray,
    noise: np.ndarray,
    y: np.ndarray,
) -> None:
    """Write the measurement of the true state ``x`` at sample ``k`` into ``y`` (shape (4,))."""
    xt = (x[0], x[1], x[2], x[3])
    y[0], y[1], y[2], y[3] = measure(sensor_cfg, sensor_state, xt, noise[k, 0], noise[k, 1], k == 0)


@compiled(_nrt=False)
def hold_sample(
    k: int,
    x: np.ndarray,
    vp: float,
    vy: float,
    cp: bool,
    cy: bool,
    mass_hat: float,
    substeps: int,
    h: float,
    param_rows: np.ndarray,
    param_start: np.ndarray,
    dist_start: np.ndarray,
    dist_end: np.ndarray,
    dist_torque: np.ndarray,
    sensor_cfg: np.ndarray,
    sensor_state: np.ndarray,
    noise: np.ndarray,
    y: np.ndarray,
    out_x: np.ndarray,
    out_v: np.ndarray,
    out_mass: np.ndarray,
    out_clipped: np.ndarray,
) -> int:
    """The plant's half of sample ``k`` for a controller outside the compiled loop.

    Writes row ``k`` (as :func:`run_samples` does) with the clipped voltages ``vp``,
    ``vy`` (V), holds them over the sample, leaves the state at ``t_{k+1}`` in ``x``
    and, when there is a next sample, its measurement in ``y``. Returns the RK4 step
    index (counted from 1) after which the state diverged, or -1.
    """
    seg = segment(param_start, 0, k * substeps)
    out_mass[k, 0] = mass_hat
    xt, i_end, diverged = record_and_hold(
        k, (x[0], x[1], x[2], x[3]), vp, vy, cp, cy, param_rows[seg, MASS], substeps, h,
        param_rows, param_start, dist_start, dist_end, dist_torque, out_x, out_v, out_mass,
        out_clipped,
    )  # fmt: skip
    x[0], x[1], x[2], x[3] = xt
    if diverged:
        return i_end
    if k + 1 < noise.shape[0]:
        measure_into(k + 1, x, sensor_cfg, sensor_state, noise, y)
    return -1


def _run_law_samples(
    k0: int,
    k1: int,
    x: np.ndarray,
    substeps: int,
    h: float,
    param_rows: np.ndarray,
    param_start: np.ndarray,
    dist_start: np.ndarray,
    dist_end: np.ndarray,
    dist_torque: np.ndarray,
    refs: np.ndarray,
    ts: float,
    step: Any,
    applied: Any,
    params: np.ndarray,
    state: np.ndarray,
    signals: np.ndarray,
    sensor_cfg: np.ndarray,
    sensor_state: np.ndarray,
    noise: np.ndarray,
    out_x: np.ndarray,
    out_v: np.ndarray,
    out_mass: np.ndarray,
    out_clipped: np.ndarray,
) -> tuple[int, int, int]:
    """:func:`run_samples` with a compiled law (:mod:`heli2dof.controllers.compiled`).

    ``step`` and ``applied`` are the law's first-class functions, ``params`` and
    ``state`` its arrays (``state`` is updated), ``signals`` (shape (N, S)) gets row
    ``k`` filled by ``step`` at sample ``k``, and ``ts`` is the sample time (s). The
    voltages are clipped here to the limits of the true parameters, as for the
    built-in laws. Returns ``(k_end, diverged_step, bad_sample)``: as
    :func:`run_samples`, plus the sample at which ``step`` returned a non-finite
    voltage (the loop stops before holding it), or -1.
    """
    xt = (x[0], x[1], x[2], x[3])
    seg = 0
    for k in range(k0, k1):
        i0 = k * substeps
        seg = segment(param_start, seg, i0)
        p = param_rows[seg]
        xm = measure(sensor_cfg, sensor_state, xt, noise[k, 0], noise[k, 1], k == 0)
        vp, vy = step(k * ts, xm, refs[k], params, state, signals[k])
        if not (math.isfinite(vp) and math.isfinite(vy)):
            x[0], x[1], x[2], x[3] = xt
            return k, -1, k
        mp, my = p[V_PITCH_MAX], p[V_YAW_MAX]
        cp, cy = abs(vp) > mp, abs(vy) > my
        vp, vy = min(max(vp, -mp), mp), min(max(vy, -my), my)
        applied(vp, vy, cp, cy, params, state)
        out_mass[k, 0] = math.nan
        xt, i_end, diverged = record_and_hold(
            k, xt, vp, vy, cp, cy, p[MASS], substeps, h, param_rows, param_start,
            dist_start, dist_end, dist_torque, out_x, out_v, out_mass, out_clipped,
        )  # fmt: skip
        if diverged:
            x[0], x[1], x[2], x[3] = xt
            return k + 1, i_end, -1
    x[0], x[1], x[2], x[3] = xt
    return k1, -1, -1


@functools.cache
def law_loop() -> Any:
    """:func:`_run_law_samples` compiled for its one signature (built at first use)."""
    from heli2dof.controllers.compiled import APPLIED_SIGNATURE, STEP_SIGNATURE

    f8, i8 = types.float64, types.int64

    def arr(dtype: Any, ndim: int) -> Any:
        return types.Array(dtype, ndim, "C")

    signature = types.UniTuple(i8, 3)(
        i8, i8, arr(f8, 1), i8, f8, arr(f8, 2), arr(i8, 1), arr(i8, 1), arr(i8, 1),
        arr(f8, 2), arr(f8, 3), f8, types.FunctionType(STEP_SIGNATURE),
        types.FunctionType(APPLIED_SIGNATURE), arr(f8, 1), arr(f8, 1), arr(f8, 2),
        arr(f8, 1), arr(f8, 1), arr(f8, 2), arr(f8, 2), arr(f8, 2), arr(f8, 2),
        arr(types.boolean, 2),
    )  # fmt: skip
    return compiled(signature=signature, _nrt=False)(_run_law_samples)
