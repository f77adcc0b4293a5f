"""A plain closed loop for testing controllers of the controller interface on their own:
sample-and-hold voltages over the engine's RK4 step, ideal sensor, amplifier clipping."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from heli2dof.engine.kernel import rk4_step
from heli2dof.model import input_torques
from heli2dof.params import PlantParams


def context(plant: PlantParams, ts: float, **options) -> SimpleNamespace:
    """A duck-typed reset context: the controller believes ``plant``."""
    return SimpleNamespace(
        sample_time_s=ts,
        plant=plant,
        v_pitch_max_V=plant.v_pitch_max_V,
        v_yaw_max_V=plant.v_yaw_max_V,
        options=options,
    )


@dataclass
class Run:
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    refs: np.ndarray
    clipped: np.ndarray


def sine_refs(n: int, ts: float, amp_deg: float = 10.0, period_s: float = 20.0) -> np.ndarray:
    """Pitch sine (r, r', r''), yaw at zero, shape (n, 2, 3)."""
    t = np.arange(n) * ts
    w, a = 2 * np.pi / period_s, np.radians(amp_deg)
    refs = np.zeros((n, 2, 3))
    refs[:, 0, 0], refs[:, 0, 1] = a * np.sin(w * t), a * w * np.cos(w * t)
    refs[:, 0, 2] = -a * w * w * np.sin(w * t)
    return refs


def run(
    controller,
    plant: PlantParams,
    ts: float,
    refs: np.ndarray,
    x0,
    step_s: float = 0.001,
    belief: PlantParams | None = None,
) -> Run:
    """Reset ``controller`` with ``belief`` (default ``plant``) and run it on ``plant``."""
    controller.reset(context(belief or plant, ts))
    p = plant.to_array()
    sub = max(1, round(ts / step_s))
    h = ts / sub
    n = refs.shape[0]
    x = tuple(float(v) for v in x0)
    xs, vs, clipped = np.empty((n, 4)), np.empty((n, 2)), np.zeros((n, 2), bool)
    vmax = np.array([plant.v_pitch_max_V, plant.v_yaw_max_V])
    for k in range(n):
        xs[k] = x
        v = np.asarray(controller.step(k * ts, np.array(x), refs[k]), float)
        clipped[k] = np.abs(v) > vmax
        v = np.clip(v, -vmax, vmax)
        vs[k] = v
        if hasattr(controller, "applied"):
            controller.applied(float(v[0]), float(v[1]))
        tau = input_torques(v[0], v[1], p)
        for _ in range(sub):
            x = rk4_step(x, tau, p, h)
    return Run(np.arange(n) * ts, xs, vs, refs, clipped)
