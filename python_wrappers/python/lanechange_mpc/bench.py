"""Environment throughput on this machine: ``python -m lanechange_mpc.bench [--steps N] [--memory-steps N]``.

Prints JSON: single-env ``env.step`` steps/s through ``gymnasium.make`` (default config: the agent drives
the EV, the TV runs its MPC), native vector-env steps/s for 1, 2, 8 and 64 environments, and - when
``highway-env`` is installed - HighwayEnv's steps/s in its closest configuration (3 lanes, 1 other
vehicle, continuous actions, 5 Hz policy, 15 Hz simulation) measured in the same run, with the ratios.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from typing import Any

import gymnasium as gym
import numpy as np

import lanechange_mpc  # noqa: F401  (registers the environment)


def timed_random_steps(env: gym.Env, steps: int) -> float:
    """Steps/s of ``env`` driven by uniformly random actions (drawn before timing), resets inside the loop."""
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def single_env_steps_per_s(steps: int) -> float:
    return timed_random_steps(gym.make("LaneChangeMPC-v0"), steps)


def vector_env_steps_per_s(num_envs: int, steps: int) -> float:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    iterations = max(1, steps // num_envs)
    rng = np.random.default_rng(0)
    batches = [rng.uniform(-1.0, 1.0, size=(num_envs, 2)).astype(np.float32) for _ in range(iterations)]
    start = time.perf_counter()
    for actions in batches:
        venv.step(actions)
    return iterations * num_envs / (time.perf_counter() - start)


def highway_env_steps_per_s(steps: int) -> float | None:
    try:
        import highway_env  # noqa: F401
    except ImportError:
        return None
    config = {
        "lanes_count": 3,
        "vehicles_count": 1,
        "action": {"type": "ContinuousAction"},
        "policy_frequency": 5,
        "simulation_frequency": 15,
    }
    return timed_random_steps(gym.make("highway-v0", config=config), steps)


def max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory_growth_mb(steps: int, num_envs: int = 64) -> dict[str, float]:
    """Peak RSS before and after ``steps`` vector-env steps (episodes reset automatically)."""
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", max_episode_steps=50)
    venv.reset(seed=0)
    actions = np.zeros((num_envs, 2))
    for _ in range(200):  # warm up: allocations of the first episodes
        venv.step(actions)
    before = max_rss_mb()
    for _ in range(max(1, steps // num_envs)):
        venv.step(actions)
    return {"steps": float(steps), "max_rss_before_mb": before, "max_rss_after_mb": max_rss_mb()}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per measurement")
    parser.add_argument("--memory-steps", type=int, default=0, help="also measure peak RSS over this many steps (e.g. 1000000)")
    args = parser.parse_args(argv)
    single = single_env_steps_per_s(args.steps)
    result: dict[str, Any] = {"single_env_steps_per_s": single, "vector_env_steps_per_s": {}}
    for n in (1, 2, 8, 64):
        # At least 500 batch steps: fewer (64 envs at --steps 6000 = 94) varied by 2x between runs.
        result["vector_env_steps_per_s"][str(n)] = vector_env_steps_per_s(n, max(args.steps, 500 * n))
    result["vector64_over_single"] = result["vector_env_steps_per_s"]["64"] / single
    highway = highway_env_steps_per_s(max(100, args.steps // 10))
    result["highway_env_steps_per_s"] = highway
    result["single_over_highway_env"] = None if highway is None else single / highway
    if args.memory_steps:
        result["memory"] = memory_growth_mb(args.memory_steps)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
