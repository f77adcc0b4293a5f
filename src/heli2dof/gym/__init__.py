"""Gymnasium environments of the 2-DOF helicopter (``pip install 'heli2dof[gym]'``).

Importing this package registers:

- ``heli2dof/Heli2DOF-v0``: any scenario (``scenario=``, default the ``tracking``
  task), nothing randomised unless ``randomize=`` says so: each episode is then
  exactly that scenario's ``heli2dof run``;
- ``heli2dof/Tracking-v0``, ``heli2dof/HoldPush-v0``, ``heli2dof/MassStep-v0``: the
  task scenarios with a default ``randomize`` table each (:data:`TASKS`);

each with a compiled vector environment for
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
See ``docs/gym.md``.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("heli2dof.gym needs Gymnasium 1.x: pip install 'heli2dof[gym]'") from exc

from heli2dof.gym.env import Heli2DOFEnv
from heli2dof.gym.episode import OptionError, task_names
from heli2dof.gym.options import FEATURES, REWARD_DEFAULTS

TASKS: dict[str, dict] = {
    "Heli2DOF-v0": {"scenario": "tracking", "randomize": None},
    "Tracking-v0": {
        "scenario": "tracking",
        "randomize": {
            "reference.pitch.amplitude_deg": {"uniform": [5.0, 15.0]},
            "reference.pitch.period_s": {"uniform": [6.0, 14.0]},
            "reference.yaw.amplitude_deg": {"uniform": [0.0, 30.0]},
            "plant.mass_kg": {"relative": 0.05},
        },
    },
    "HoldPush-v0": {
        "scenario": "push",
        "randomize": {
            "disturbance[0].t_s": {"uniform": [2.0, 8.0]},
            "disturbance[0].pitch_torque_Nm": {"uniform": [-0.8, 0.8]},
            "disturbance[1].t_s": {"uniform": [10.0, 16.0]},
            "disturbance[1].yaw_torque_Nm": {"uniform": [-0.3, 0.3]},
        },
    },
    "MassStep-v0": {
        "scenario": "mass_step",
        "randomize": {
            "plant.change[0].t_s": {"uniform": [5.0, 15.0]},
            "plant.change[0].mass_kg": {"uniform": [1.6, 2.5]},
        },
    },
}
"""Registered environments (``heli2dof/NAME``) and their default options."""

NAMESPACE = "heli2dof"


def register_envs() -> None:
    """Register :data:`TASKS` with Gymnasium (done on import; harmless to repeat)."""
    for name, kwargs in TASKS.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="heli2dof.gym.env:Heli2DOFEnv",
            vector_entry_point="heli2dof.gym.vector:Heli2DOFVectorEnv",
            kwargs=dict(kwargs),
        )


register_envs()

__all__ = [
    "FEATURES",
    "NAMESPACE",
    "REWARD_DEFAULTS",
    "TASKS",
    "Heli2DOFEnv",
    "OptionError",
    "register_envs",
    "task_names",
]
