"""Train a small policy for the 2-DOF helicopter with the cross-entropy method, then score it.

No deep-learning framework: the policy is linear, ``a = tanh(W obs + b)``
(:class:`heli2dof.gym.policies.LinearPolicy`, 26 numbers), and the cross-entropy
method (CEM) searches its parameters with numpy. Each CEM iteration evaluates a
population of candidates on the same few randomised episodes of the
``Tracking-v0`` task (common random numbers), all at once in one compiled vector
environment (population x episodes environments), keeps the best fifth and refits
a Gaussian to them.

Then it scores the result: the mean return on held-out episodes against the
random policy and Quanser's LQR+I (``ControllerPolicy``), and the saved policy run
as a heli2dof controller (``PolicyController``) through ``heli2dof.simulate`` on
the task scenario, beside LQR+I's ``heli2dof run``. The controller file it writes
is what ``heli2dof run`` / ``sweep`` / ``benchmark`` take.

Run: ``python examples/train_cem.py [--budget-s 60] [--out cem-out]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium
import numpy as np

import heli2dof
import heli2dof.gym
from heli2dof.gym.episode import scenario_mapping
from heli2dof.gym.policies import ControllerPolicy, LinearPolicy, batched_linear
from heli2dof.gym.vector import Heli2DOFVectorEnv

FEATURES = ("tracking_error",)
RANDOMIZE = heli2dof.gym.TASKS["Tracking-v0"]["randomize"]
TASK = scenario_mapping("tracking")[0]
TRAIN = {**TASK, "duration_s": 10.0}  # shorter episodes while training


def returns(env: Heli2DOFVectorEnv, act, seeds: list[int]) -> np.ndarray:
    """Each environment's return over one episode (its first), with ``act(obs) -> actions``."""
    obs, _ = env.reset(seed=seeds)
    total = np.zeros(env.num_envs)
    running = np.ones(env.num_envs, dtype=bool)
    while running.any():
        obs, reward, terminated, truncated, _ = env.step(act(obs))
        total += np.where(running, reward, 0.0)
        running &= ~(terminated | truncated)
    return total


def train(budget_s: float, population: int, episodes: int, seed: int) -> tuple:
    rng = np.random.default_rng(seed)
    env = Heli2DOFVectorEnv(
        population * episodes,
        scenario=TRAIN,
        randomize=RANDOMIZE,
        features=FEATURES,
        autoreset_mode="disabled",  # one episode each: no new draws for ended envs
    )
    dim = LinearPolicy.n_parameters(FEATURES)
    mean, sd = np.zeros(dim), np.full(dim, 0.5)
    n_elite = max(2, population // 5)
    history, start, it = [], time.perf_counter(), 0
    while time.perf_counter() - start < budget_s:
        theta = mean + sd * rng.standard_normal((population, dim))
        theta[0] = mean  # keep the current mean in the race
        seeds = [seed + 1000 * it + j for _ in range(population) for j in range(episodes)]

        def act(obs, theta=theta):
            o = obs.reshape(population, episodes, -1)
            return batched_linear(theta, FEATURES, o).reshape(-1, 2)

        score = returns(env, act, seeds).reshape(population, episodes).mean(axis=1)
        elite = theta[np.argsort(score)[-n_elite:]]
        mean, sd = elite.mean(axis=0), elite.std(axis=0) + 0.02
        history.append((it, time.perf_counter() - start, score.max(), score[0]))
        print(
            f"iteration {it:3d}  {history[-1][1]:6.1f} s  best {score.max():10.1f}  "
            f"mean-policy {score[0]:10.1f}"
        )
        it += 1
    env.close()
    return LinearPolicy.from_vector(mean, FEATURES), history, time.perf_counter() - start


def evaluate(policy: LinearPolicy, n: int, seed: int) -> dict[str, float]:
    """Mean return on ``n`` held-out full-length Tracking-v0 episodes of each policy."""
    env = Heli2DOFVectorEnv(
        n, scenario=TASK, randomize=RANDOMIZE, features=FEATURES, autoreset_mode="disabled"
    )
    seeds = [seed + j for j in range(n)]
    rng = np.random.default_rng(seed)
    out = {
        "random policy": returns(env, lambda o: rng.uniform(-1, 1, (n, 2)), seeds).mean(),
        "trained policy": returns(env, policy, seeds).mean(),
    }
    single = gymnasium.make(
        "heli2dof/Tracking-v0", features=FEATURES
    )  # LQR+I through the policy wrapper, on the same episodes
    lqr = []
    for s in seeds:
        obs, info = single.reset(seed=s)
        expert = ControllerPolicy.of_env(single)
        total, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, info = single.step(expert(obs, info))
            total, done = total + r, terminated or truncated
        lqr.append(total)
    out["LQR+I (ControllerPolicy)"] = float(np.mean(lqr))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget-s", type=float, default=60.0, help="training time (s)")
    parser.add_argument("--population", type=int, default=48)
    parser.add_argument("--episodes", type=int, default=4, help="per candidate and iteration")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=16, help="held-out episodes")
    parser.add_argument("--out", default="cem-out")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    policy, history, trained_s = train(args.budget_s, args.population, args.episodes, args.seed)
    path = out / "policy.npz"
    policy.save(path)
    scores = evaluate(policy, args.eval_episodes, seed=10**6)
    print(
        f"\ntrained for {trained_s:.1f} s ({len(history)} iterations), "
        f"{time.perf_counter() - t0:.1f} s with the scoring"
    )
    print(f"mean return on {args.eval_episodes} held-out Tracking-v0 episodes (20 s, randomised):")
    for name, value in scores.items():
        print(f"  {name:<26} {value:12.1f}")

    controller = out / "policy_controller.toml"
    controller.write_text(
        '[controller]\nclass = "heli2dof.gym.policies:PolicyController"\n'
        f'[controller.options]\npolicy = "{path.resolve()}"\n'
    )
    task = heli2dof.parse_scenario(TASK)
    as_controller = heli2dof.parse_scenario(
        {**TASK, "controller": {"class": "heli2dof.gym.policies:PolicyController",
                                "options": {"policy": str(path.resolve())}}}
    )  # fmt: skip
    print("\nthe tracking task's scenario through heli2dof.simulate (RMS error, deg):")
    for name, scenario in (("trained policy", as_controller), ("LQR+I", task)):
        m = heli2dof.simulate(scenario).metrics
        print(
            f"  {name:<16} pitch {m['pitch']['rms_error_deg']:6.2f}  "
            f"yaw {m['yaw']['rms_error_deg']:6.2f}  diverged {m['diverged']}"
        )
    print(
        f"\n{controller} is a controller file: score it with "
        f"`heli2dof benchmark {controller} --out bench/`"
    )


if __name__ == "__main__":
    main()
