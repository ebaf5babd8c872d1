"""MPC-backed meta-actions (``action="meta"``): a ``Discrete(5)`` space whose choices change the
reference of the agent vehicle's own GRU-MPC, which drives with its safety constraint."""

from __future__ import annotations

import json
import subprocess
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lanechange_mpc
from lanechange_mpc.sb3 import make_vec_env

CLI = Path(__file__).resolve().parents[2] / "target" / "release" / "lanechange"


def test_meta_env_passes_gymnasium_and_sb3_checkers_without_warnings() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("LaneChangeMPC-v0", action="meta")
    assert env.action_space == gym.spaces.Discrete(5)
    assert env.unwrapped.action_names == ["keep", "lane_left", "lane_right", "faster", "slower"]
    check_env(env.unwrapped, skip_render_check=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make("LaneChangeMPC-v0", action="meta"))
    assert not caught, [str(w.message) for w in caught]


def test_keep_through_the_paper_scenario_is_the_gru_mpc_baseline_and_collision_free(tmp_path: Path) -> None:
    subprocess.run([str(CLI), "paper", "--out", str(tmp_path)], check=True, capture_output=True)
    expected = json.loads((tmp_path / "paper_scenario.json").read_text())
    env = gym.make("LaneChangeMPC-v0", action="meta")
    env.reset(options={"scenario": "paper"})
    for k in range(11):
        _, _, terminated, _, info = env.step(0)
        assert not info["collision"] and not terminated
        np.testing.assert_allclose(info["ev_state"], expected["ev_states"][k + 1], atol=1e-9)
    assert expected["min_ellipse_value"] >= 1.0, "keep stays outside the safety ellipse"


def test_each_meta_action_moves_the_reference_as_documented() -> None:
    env = gym.make("LaneChangeMPC-v0", action="meta")
    env.reset(options={"scenario": "paper"})
    lane_width = 5.25
    env.step(1)  # lane left: the middle lane (y = 7.875) -> the top lane (y = 13.125)
    for _ in range(20):
        _, _, terminated, _, info = env.step(0)
        assert not terminated
    assert abs(info["ev_state"][1] - 2.5 * lane_width) < 0.3, info["ev_state"]
    for _ in range(3):
        env.step(3)  # faster: +2 m/s each
    for _ in range(25):
        _, _, _, _, info = env.step(0)
    # Approaching the new 26 m/s reference from 20 (the MPC's speed weight closes the gap within ~5 s).
    assert 25.0 < info["ev_state"][3] < 26.0 + 1e-6, info["ev_state"]
    for bad in (5, -1, np.int64(7), True, 1.5):
        with pytest.raises(lanechange_mpc.InvalidActionError):
            env.step(bad)
    with pytest.raises(lanechange_mpc.InvalidActionError):
        env.step(np.array([0.3, 0.1]))


def test_meta_actions_in_the_vector_sb3_and_pettingzoo_forms() -> None:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", action="meta")
    assert venv.single_action_space == gym.spaces.Discrete(5)
    venv.reset(seed=0)
    _, rewards, _, _, infos = venv.step(np.array([0, 1, 3]))
    assert rewards.shape == (3,) and infos["ev_mpc"]["status"][0] == "solved"
    with pytest.raises(lanechange_mpc.InvalidActionError):
        venv.step(np.array([0, 7, 1]))
    sb3 = make_vec_env(2, action="meta")
    sb3.reset()
    obs, rewards, dones, _ = sb3.step(np.array([2, 4]))
    assert obs.shape == (2, 8) and sb3.action_space == gym.spaces.Discrete(5)
    par = lanechange_mpc.parallel_env(action="meta")
    par.reset(seed=1)
    assert par.action_space("tv") == gym.spaces.Discrete(5)
    _, rewards, _, _, _ = par.step({"ev": 0, "tv": 0})
    assert set(rewards) == {"ev", "tv"}


def test_a_meta_agent_for_the_tv_uses_the_tv_mpc() -> None:
    env = gym.make("LaneChangeMPC-v0", agent="tv", action="meta")
    env.reset(seed=2)
    _, _, _, _, info = env.step(0)
    assert info["ev_mpc"]["status"] == "solved", "the EV's GRU-MPC still drives the EV"
    assert info["tv_mpc"]["status"] == "solved", "the TV agent's meta-actions are executed by its own MPC"
