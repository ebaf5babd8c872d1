"""Native vectorised stepping, the SB3 adapter and the PettingZoo environment."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lanechange_mpc
from lanechange_mpc.sb3 import make_vec_env


def single_trajectory(seed: int, actions: np.ndarray) -> list[np.ndarray]:
    """Observations of one env driven by `actions`, resetting the Rust core with `seed` directly."""
    env = gym.make("LaneChangeMPC-v0").unwrapped
    (obs,) = env._core.reset(seed, None)
    out = [obs]
    for a in actions:
        (obs,), _, terminated, _ = env._core.step([tuple(map(float, a))])
        out.append(obs)
        if terminated:
            break
    return out


def test_make_vec_steps_like_independent_single_envs() -> None:
    n = 4
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (n, 8) and obs.dtype == np.float32
    base = venv._core  # the Rust batch: environment i was reset with base seed + i
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.3, 0.3, (12, n, 2))
    history = [obs]
    for a in actions:
        obs, rewards, terminated, truncated, infos = venv.step(a)
        assert rewards.shape == (n,) and infos["_distance_m"].shape == (n,)
        history.append(obs)
    # Rebuild the same episodes one environment at a time.
    seed = int(np.random.default_rng(5).integers(0, 2**62))
    gym_seeded = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
    obs2, _ = gym_seeded.reset(seed=5)
    np.testing.assert_array_equal(obs2, history[0])
    del base, seed
    for i in range(n):
        single = single_trajectory(_base_seed(5) + i, actions[:, i, :])
        for k, o in enumerate(single):
            np.testing.assert_allclose(o, history[k][i], atol=1e-6)


def _base_seed(seed: int) -> int:
    """The per-batch base seed the vector env derives from a Gymnasium seed."""
    from gymnasium.utils import seeding

    rng, _ = seeding.np_random(seed)
    return int(rng.integers(0, 2**62))


def test_vector_env_next_step_autoreset_and_truncation() -> None:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3)
    venv.reset(seed=0)
    dones = []
    for _ in range(4):
        _, rewards, terminated, truncated, infos = venv.step(np.zeros((2, 2)))
        dones.append((terminated | truncated).copy())
    assert dones[2].all(), "truncated after 3 steps"
    assert not dones[3].any() and not infos["_distance_m"].any(), "the next step resets"
    with pytest.raises(lanechange_mpc.InvalidActionError):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(lanechange_mpc.InvalidActionError):
        venv.step(np.full((2, 2), np.nan))


def test_sb3_adapter_matches_the_single_env_and_resets_in_the_same_step() -> None:
    venv = make_vec_env(3, max_episode_steps=4)
    venv.seed(21)
    obs = venv.reset()
    assert obs.shape == (3, 8)
    for i in range(3):
        single = single_trajectory(21 + i, np.zeros((1, 2)))
        np.testing.assert_allclose(single[0], obs[i])
    for step in range(4):
        venv.step_async(np.zeros((3, 2), np.float32))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.dtype == np.float32
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"].shape == (8,) for info in infos)
    assert not np.array_equal(obs[0], infos[0]["terminal_observation"]), "already reset"


def test_ppo_learns_for_a_few_steps_on_the_native_vec_env() -> None:
    from stable_baselines3 import PPO

    venv = make_vec_env(4)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 2)


def test_subproc_vec_env_over_the_single_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # Worker processes import nothing: the "module:id" form registers the env there.
    venv = sb3_make_vec_env("lanechange_mpc:LaneChangeMPC-v0", n_envs=2, vec_env_cls=SubprocVecEnv, seed=0)
    obs = venv.reset()
    obs, rewards, dones, infos = venv.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 8)
    venv.close()


def test_pettingzoo_parallel_api() -> None:
    from pettingzoo.test import parallel_api_test

    parallel_api_test(lanechange_mpc.parallel_env(), num_cycles=60)
    env = lanechange_mpc.parallel_env()
    obs, infos = env.reset(seed=3)
    assert set(obs) == {"ev", "tv"} and env.observation_space("ev") is env.observation_space("ev")
    obs, rewards, terms, truncs, infos = env.step({"ev": np.zeros(2), "tv": np.zeros(2)})
    assert set(rewards) == {"ev", "tv"}
    with pytest.raises(lanechange_mpc.InvalidActionError):
        env.step({"ev": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"scenery": "paper"})
    with pytest.raises(lanechange_mpc.ConfigError, match="scenario_seed"):
        env.reset(options={"scenario_seed": 2**70})
    env.reset(seed=2**70)  # any int seeds numpy's generator, as in Gymnasium


def test_pettingzoo_and_single_env_give_the_same_scenario_for_the_same_seed() -> None:
    single = gym.make("LaneChangeMPC-v0")
    two_agents = lanechange_mpc.parallel_env()
    for seed in [0, 7, 12345]:
        single.reset(seed=seed)
        two_agents.reset(seed=seed)
        assert single.unwrapped._core.state() == two_agents._core.state(), f"seed {seed}"
