"""Controllers as policies, and policies as controllers.

:class:`ControllerPolicy` runs a heli2dof controller as a policy: from a step's
``info`` (the float64 ``measured_state``, ``reference`` and the amplifier limits in
``true_params``) it computes the controller's voltages exactly as ``heli2dof run``
does at that sample and returns ``a = V / v_max``. Driving an environment with it
reproduces the scenario's ``heli2dof run`` trajectory (to rounding); it is also the
expert of imitation learning and the base of residual policies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from heli2dof.controllers.pair import ControllerPair
from heli2dof.scenario import ControllerSpec, Scenario


class ControllerPolicy:
    """A heli2dof controller as a policy ``(obs, info) -> action``.

    Parameters
    ----------
    scenario : Scenario
        Its ``[controller]`` table is the controller; its initial ``[plant]`` and
        ``sample_time_s`` give the controller's belief and period.
    controller : ControllerSpec, optional
        A controller other than the scenario's.

    Notes
    -----
    Call :meth:`reset` at every episode start (``env.reset``), then the policy
    once per step with the latest ``(obs, info)``. Without ``info`` the float32
    observation is used, which rounds the measurement to about 1e-7 relative.
    """

    def __init__(self, scenario: Scenario, controller: ControllerSpec | None = None) -> None:
        self.scenario = scenario
        spec = scenario.controller if controller is None else controller
        self.controller = ControllerPair(spec, scenario.plant, scenario.sample_time_s)

    @classmethod
    def of_env(cls, env: Any, controller: ControllerSpec | None = None) -> ControllerPolicy:
        """The policy of an environment's scenario (its current episode's, after a reset)."""
        base = env.unwrapped
        scenario = base.episode.scenario if base.episode is not None else base.source.scenario
        return cls(scenario, controller)

    def reset(self) -> None:
        """Restore the controller's initial internal state (integrals, estimate)."""
        self.controller.reset()

    def _limits(self, info: dict[str, Any] | None) -> tuple[float, float]:
        p = self.scenario.plant if info is None else info["true_params"]
        return p.v_pitch_max_V, p.v_yaw_max_V

    def voltages(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The controller's voltages (V, clipped to the limits in force) at this sample."""
        if info is not None:
            y, ref = info["measured_state"], info["reference"]
        else:
            o = np.asarray(obs, dtype=np.float64)
            y, ref = o[:4], o[4:10].reshape(2, 3)
        v, _ = self.controller.step(y, ref, self._limits(info))
        return v

    def __call__(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The action ``V / v_max`` (float64) of the controller at this sample."""
        v = self.voltages(obs, info)
        vp_max, vy_max = self._limits(info)
        return np.array([v[0] / vp_max, v[1] / vy_max])
