"""Policies as controllers: a saved policy runs in ``heli2dof.simulate`` exactly as in the env."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import heli2dof
from heli2dof.gym import Heli2DOFEnv
from heli2dof.gym.episode import scenario_mapping
from heli2dof.gym.policies import (
    ControllerPolicy,
    LinearPolicy,
    PolicyController,
    batched_linear,
    observation_scale,
)

ROOT = Path(__file__).resolve().parents[1]
FEATURES = ("tracking_error", "action")


def _policy(seed: int = 0) -> LinearPolicy:
    """A rough PD law in the policy's form, perturbed: it flies, and is not the LQR."""
    size = observation_scale(FEATURES).size
    w = np.random.default_rng(seed).normal(0.0, 0.05, (2, size))
    w[0, 10] += 2.0  # pitch error (scaled by 0.2 rad)
    w[0, 1] -= 0.5  # pitch rate (scaled by 5 rad/s)
    w[1, 11] += 1.0  # yaw error
    w[1, 3] -= 0.5  # yaw rate
    return LinearPolicy(w, np.array([0.45, 0.0]), FEATURES)


def test_a_saved_policy_runs_as_a_controller_exactly_as_in_the_environment(tmp_path):
    policy = _policy()
    path = tmp_path / "p.npz"
    policy.save(path)
    loaded = LinearPolicy.load(path)
    assert loaded.features == FEATURES and np.array_equal(loaded.weights, policy.weights)

    data = {**scenario_mapping("tracking")[0], "duration_s": 3.0}
    env = Heli2DOFEnv(scenario=data, features=FEATURES)
    obs, info = env.reset()
    states = [info["true_state"]]
    while True:
        obs, _, terminated, truncated, info = env.step(loaded(obs))
        states.append(info["true_state"])
        if terminated or truncated:
            break
    assert truncated
    data["controller"] = {
        "class": "heli2dof.gym.policies:PolicyController",
        "options": {"policy": str(path)},
    }
    result = heli2dof.simulate(heli2dof.parse_scenario(data))
    n = result.x.shape[0]
    assert np.max(np.abs(result.x - np.array(states[:n]))) <= 1e-12
    assert info["metrics"]["pitch"]["rms_error_deg"] == pytest.approx(
        result.metrics["pitch"]["rms_error_deg"], rel=1e-9
    )


def test_batched_policies_equal_one_at_a_time():
    rng = np.random.default_rng(1)
    size = observation_scale(FEATURES).size
    theta = rng.normal(size=(3, LinearPolicy.n_parameters(FEATURES)))
    obs = rng.normal(size=(3, 4, size))
    out = batched_linear(theta, FEATURES, obs)
    for p in range(3):
        one = LinearPolicy.from_vector(theta[p], FEATURES)
        assert np.allclose(out[p], one(obs[p]), rtol=1e-14, atol=1e-15)


def test_a_policy_observing_time_cannot_be_a_controller(tmp_path):
    theta = np.zeros(LinearPolicy.n_parameters(("time",)))
    path = tmp_path / "t.npz"
    LinearPolicy.from_vector(theta, ("time",)).save(path)
    with pytest.raises(ValueError, match="'time'"):
        PolicyController(str(path))


def test_controller_policy_follows_randomised_episodes():
    env = Heli2DOFEnv(randomize={"plant.mass_kg": {"uniform": [1.2, 1.6]}})
    env.reset(seed=1)
    policy = ControllerPolicy.of_env(env)
    first = policy.scenario
    env.reset(seed=2)
    policy.reset()
    assert policy.scenario is env.episode.scenario and policy.scenario is not first


def test_the_training_example_runs_end_to_end(tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train_cem.py"), "--budget-s", "0.5",
         "--population", "4", "--episodes", "1", "--eval-episodes", "2", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "trained policy" in done.stdout and (tmp_path / "policy.npz").exists()
    assert (tmp_path / "policy_controller.toml").exists()
