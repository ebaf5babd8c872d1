"""A short Gymnasium rollout: the GRU-MPC baseline and a random policy drive the EV over the same seeded
episodes of LaneChangeMPC-v0; prints their returns and collisions and writes a strip of frames.

Run with ``.venv/bin/python python_wrappers/examples/gymnasium_rollout.py [--out DIR] [--episodes N]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import lanechange_mpc  # noqa: F401  (registers LaneChangeMPC-v0)
from lanechange_mpc.policies import MpcPolicy


def run_episode(env: gym.Env, policy, seed: int, frames: list | None = None) -> tuple[float, bool, int]:
    obs, _ = env.reset(seed=seed)
    total, collided, steps = 0.0, False, 0
    while True:
        action = policy(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        collided |= info["collision"]
        if frames is not None and steps % 5 == 0:
            frames.append(env.render())
        if terminated or truncated:
            return total, collided, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"))
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args()
    env = gym.make("LaneChangeMPC-v0", render_mode="rgb_array")
    gru = MpcPolicy(env, "gru_mpc")
    rng = np.random.default_rng(0)
    policies = {
        "gru_mpc": lambda obs: gru.predict(obs)[0],
        "random": lambda obs: rng.uniform(-1, 1, 2).astype(np.float32),
    }
    frames: list[np.ndarray] = []
    print(f"LaneChangeMPC-v0, {args.episodes} seeded episodes (seeds 0..{args.episodes - 1}), agent = EV")
    for name, policy in policies.items():
        results = [run_episode(env, policy, seed, frames if name == "gru_mpc" and seed == 0 else None) for seed in range(args.episodes)]
        returns = [r[0] for r in results]
        print(
            f"  {name:8s} mean return {np.mean(returns):8.2f}  collisions {sum(r[1] for r in results)}/{len(results)}  mean length {np.mean([r[2] for r in results]):.1f} steps"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    strip = np.concatenate(frames[:6], axis=0)
    path = args.out / "gym_rollout_frames.png"
    plt.imsave(path, strip)
    print(f"  wrote {path} (GRU-MPC, seed 0, every 5th step)")


if __name__ == "__main__":
    main()
