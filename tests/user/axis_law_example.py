"""A built-in-style per-axis law defined outside the package (for the registration tests):
a PD voltage law on either axis, ``V = kp (r - y) - kd y' + ff``."""

from __future__ import annotations

from typing import Any

import numpy as np

from heli2dof.controllers.laws import VOLTAGE, AxisLaw
from heli2dof.jit import compiled

KP, KD, FF = range(3)
E = 0  # state: the last sample's error (rad), the "integral" it accumulates at index 1
SUM = 1


@compiled(inline="always")
def step(axis, y, ref, params, state, model, signals):  # noqa: ARG001
    e = ref[axis, 0] - y[2 * axis]
    state[E] = e
    signals[0] = state[SUM]
    return params[KP] * e - params[KD] * y[2 * axis + 1] + params[FF]


@compiled(inline="always")
def update(axis, params, state, model):  # noqa: ARG001
    state[SUM] += state[E]


def arrays(spec: Any, belief: Any, sample_time_s: float, axis: int):  # noqa: ARG001
    return np.array([20.0, 4.0, 6.0 if axis == 0 else 0.0]), np.zeros(2)


LAW = AxisLaw(
    name="pd_voltage",
    label="PD",
    description="a PD voltage law (test)",
    options="(none)",
    axes=("pitch", "yaw"),
    output=VOLTAGE,
    n_params=3,
    n_state=2,
    step=step,
    update=update,
    arrays=arrays,
    signal_names=("error_sum",),
)


class PythonPD:
    """The same pitch law, and a constant yaw voltage, as a plain-Python class."""

    def __init__(self, v_yaw_V: float = 0.0):
        self.v_yaw = v_yaw_V

    def reset(self, context):
        self.e = self.sum = 0.0

    def step(self, t_s, y, ref):
        self.e = ref[0, 0] - y[0]
        self.recorded = self.sum
        return 20.0 * self.e - 4.0 * y[1] + 6.0, self.v_yaw

    def applied(self, v_pitch_V, v_yaw_V):
        if not (abs(v_pitch_V) >= 24.0 or abs(v_yaw_V) >= 15.0):
            self.sum += self.e

    def signals(self):
        return {"error_sum": self.recorded}
