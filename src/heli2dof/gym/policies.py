"""Controllers as policies, and policies as controllers.

:class:`ControllerPolicy` runs any heli2dof controller (the built-in laws, or a
controller class of :mod:`heli2dof.controllers.interface`) as a policy: from a
step's ``info`` (the float64 ``measured_state``, ``reference``, ``t_s`` and the
amplifier limits in ``true_params``) it computes the controller's voltages exactly
as ``heli2dof run`` does at that sample and returns ``a = V / v_max``. Driving an
environment with it reproduces the scenario's ``heli2dof run`` trajectory (to
rounding); it is also the expert of imitation learning and the base of residual
policies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from heli2dof.controllers.pair import ControllerPair
from heli2dof.engine.loop import PythonSample, build_controller, controller_label
from heli2dof.scenario import ControllerSpec, Scenario


class ControllerPolicy:
    """A heli2dof controller as a policy ``(obs, info) -> action``.

    Parameters
    ----------
    scenario : Scenario
        Its ``[controller]`` table is the controller (built-in laws or ``class``);
        its initial ``[plant]`` and ``sample_time_s`` give the controller's belief
        and period, as in ``heli2dof run``.
    controller : ControllerSpec, optional
        A controller other than the scenario's.
    env : gymnasium.Env, optional
        Follow this environment's episodes: :meth:`reset` rebuilds the controller
        for the current episode's scenario when it changed (a randomised draw).

    Notes
    -----
    Call :meth:`reset` at every episode start (after ``env.reset``), then the
    policy once per step with the latest ``(obs, info)``. Without ``info`` the
    float32 observation is used (the measurement rounded to about 1e-7 relative,
    the time unknown: 0).
    """

    def __init__(
        self, scenario: Scenario, controller: ControllerSpec | None = None, env: Any = None
    ) -> None:
        self._spec = controller
        self._env = env
        self._build(scenario)

    def _build(self, scenario: Scenario) -> None:
        self._source = scenario
        if self._spec is not None:
            scenario = scenario.replace(controller=self._spec)
        self.scenario = scenario
        if scenario.controller.is_class:
            self._pair = None
            self._sample = PythonSample(build_controller(scenario), controller_label(scenario))
        else:
            self._sample = None
            self._pair = ControllerPair(scenario.controller, scenario.plant, scenario.sample_time_s)

    @classmethod
    def of_env(cls, env: Any, controller: ControllerSpec | None = None) -> ControllerPolicy:
        """The policy of an environment's scenario, following its episodes."""
        base = env.unwrapped
        scenario = base.episode.scenario if base.episode is not None else base.source.scenario
        return cls(scenario, controller, env=base)

    def reset(self) -> None:
        """Restore the controller's initial state (rebuilt for a new episode's scenario)."""
        episode = None if self._env is None else self._env.episode
        current = self._source if episode is None else episode.scenario
        if self._pair is not None and current is self._source:
            self._pair.reset()
        else:  # a class is built and reset(context) afresh, as for a new run
            self._build(current)

    def _limits(self, info: dict[str, Any] | None) -> tuple[float, float]:
        p = self.scenario.plant if info is None else info["true_params"]
        return p.v_pitch_max_V, p.v_yaw_max_V

    def voltages(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The controller's voltages (V, clipped to the limits in force) at this sample."""
        if info is not None:
            y, ref, t_s = info["measured_state"], info["reference"], float(info["t_s"])
        else:
            o = np.asarray(obs, dtype=np.float64)
            y, ref, t_s = o[:4], o[4:10].reshape(2, 3), 0.0
        v_max = self._limits(info)
        if self._pair is not None:
            v, _ = self._pair.step(y, ref, v_max)
            return v
        y = np.array(y, dtype=np.float64)
        ref = np.array(ref, dtype=np.float64)
        y.setflags(write=False)
        ref.setflags(write=False)
        vp, vy, _, _ = self._sample(t_s, y, ref, v_max)
        return np.array([vp, vy])

    def __call__(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """The action ``V / v_max`` (float64) of the controller at this sample."""
        v = self.voltages(obs, info)
        vp_max, vy_max = self._limits(info)
        return np.array([v[0] / vp_max, v[1] / vy_max])
