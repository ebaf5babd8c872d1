"""LaneChangeMPC-v0 through Gymnasium: registration, checkers, determinism, errors, rendering."""

from __future__ import annotations

import json
import subprocess
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lanechange_mpc
from lanechange_mpc.env import LaneChangeEnv
from lanechange_mpc.policies import MpcPolicy

REPO = Path(__file__).resolve().parents[2]
CLI = REPO / "target" / "release" / "lanechange"


@pytest.mark.parametrize("limit", [7, 80])
def test_episodes_truncate_at_max_episode_steps_and_a_restored_state_too(limit: int) -> None:
    env = LaneChangeEnv(tv_driver="constant_speed", max_episode_steps=limit)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(limit)]
    assert flags == [(False, False)] * (limit - 1) + [(False, True)]
    # A state restored into the unwrapped env truncates at the right step, TimeLimit or not.
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(2))
    state = env.unwrapped.get_state()
    for _ in range(limit - 5):
        env.step(np.zeros(2))
    env.unwrapped.set_state(state)
    flags = [env.step(np.zeros(2))[3] for _ in range(limit - 3)]
    assert flags == [False] * (limit - 4) + [True]


def test_registration_works_with_and_without_import_and_is_idempotent() -> None:
    env = gym.make("lanechange_mpc:LaneChangeMPC-v0")
    # The environment truncates itself (Rust), so no TimeLimit whose count a restored state would miss.
    assert env.spec.max_episode_steps is None and env.unwrapped.max_episode_steps == 50
    assert "TimeLimit<" not in str(env)
    lanechange_mpc.register_envs()
    lanechange_mpc.register_envs()
    assert gym.make("LaneChangeMPC-v0").action_space == gym.spaces.Box(-1, 1, (2,), np.float32)


def test_gymnasium_makes_max_episode_steps_warns_and_a_registered_limit_reaches_the_environment(recwarn: pytest.WarningsRecorder) -> None:
    # gymnasium.make keeps the keyword for its TimeLimit; the environment's own limit stays 50.
    longer = gym.make("LaneChangeMPC-v0", tv_driver="constant_speed", max_episode_steps=80)
    with pytest.warns(UserWarning, match=r"TimeLimit\(80\).*end at step 50.*LaneChangeEnv\(max_episode_steps=80\)"):
        longer.reset(seed=0)
    steps = 1
    while not any(longer.step(np.zeros(2))[2:4]):
        steps += 1
    assert steps == 50
    # The warning points at the caller's reset, here; Gymnasium's "sync" vector env makes its
    # sub-environments so too.
    with pytest.warns(UserWarning, match=r"TimeLimit\(60\)") as caught:
        gym.make("LaneChangeMPC-v0", max_episode_steps=60).reset(seed=0)
    assert caught[0].filename == __file__
    with pytest.warns(UserWarning, match=r"TimeLimit\(70\)"):
        gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="sync", max_episode_steps=70).reset(seed=0)
    # A registered id's kwargs reach the environment's constructor: its episodes are 80 steps long.
    gym.register("LaneChangeMPC-test-long-v0", entry_point="lanechange_mpc.env:LaneChangeEnv", kwargs={"max_episode_steps": 80})
    try:
        registered = gym.make("LaneChangeMPC-test-long-v0", tv_driver="constant_speed")
        recwarn.clear()
        registered.reset(seed=0)
        gym.make("LaneChangeMPC-v0").reset(seed=0)
        gym.make("LaneChangeMPC-v0", max_episode_steps=50).reset(seed=0)
        gym.make("LaneChangeMPC-v0", max_episode_steps=20).reset(seed=0)  # a shorter TimeLimit truncates
        assert not [w for w in recwarn if "TimeLimit" in str(w.message)], "no warning without a longer TimeLimit"
        steps = 1
        while not any(registered.step(np.zeros(2))[2:4]):
            steps += 1
        assert steps == 80
    finally:
        del gym.registry["LaneChangeMPC-test-long-v0"]


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"agent": "tv"}, {"observation": "history+prediction"}, {"tv_driver": "reactive_mpc"}, {"agent": "tv", "ev_driver": "game_mpc"}],
)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(kwargs: dict) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("LaneChangeMPC-v0", **kwargs).unwrapped)
        sb3_check_env(gym.make("LaneChangeMPC-v0", **kwargs))


def test_observation_sizes_and_bounds() -> None:
    sizes = {"kinematics": 8, "history": 68, "prediction": 28, "history+prediction": 88}
    for observation, n in sizes.items():
        env = gym.make("LaneChangeMPC-v0", observation=observation)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (n,) and obs.dtype == np.float32
        assert env.observation_space.contains(obs)
        assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))


def rollout(env: gym.Env, seed: int, steps: int = 30) -> list:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append((obs, reward, terminated, info["distance_m"]))
        if terminated or truncated:
            break
    return out


def test_same_seed_same_episode_and_frames() -> None:
    a = rollout(gym.make("LaneChangeMPC-v0"), 7)
    b = rollout(gym.make("LaneChangeMPC-v0"), 7)
    assert len(a) == len(b)
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    c = rollout(gym.make("LaneChangeMPC-v0"), 8)
    assert not np.array_equal(a[0], c[0])
    frames = []
    for _ in range(2):
        env = gym.make("LaneChangeMPC-v0", render_mode="rgb_array")
        env.reset(seed=3)
        env.step(np.zeros(2, np.float32))
        frames.append(env.render())
    assert frames[0].shape == (200, 640, 3) and frames[0].dtype == np.uint8
    np.testing.assert_array_equal(frames[0], frames[1])


def test_paper_scenario_through_python_matches_the_cli_json(tmp_path: Path) -> None:
    subprocess.run([str(CLI), "paper", "--out", str(tmp_path)], check=True, capture_output=True)
    expected = json.loads((tmp_path / "paper_scenario.json").read_text())
    env = gym.make("LaneChangeMPC-v0")
    policy = MpcPolicy(env, "gru_mpc")
    obs, info = env.reset(options={"scenario": "paper"})
    assert info["ev_state"] == expected["ev_states"][0]
    for k in range(11):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        np.testing.assert_allclose(info["ev_state"], expected["ev_states"][k + 1], atol=1e-5)
        np.testing.assert_allclose(info["tv_state"], expected["tv_states"][k + 1], atol=1e-5)
        assert not terminated


@pytest.mark.parametrize("ev_driver", ["reactive_mpc", "gru_mpc", "mpc"])
def test_a_gru_mpc_tv_cutting_in_on_the_paper_scenario_hits_the_ev_within_8_steps(ev_driver: str) -> None:
    # docs/environment.md: its ellipse constraint keeps the EV's predicted centre out, not the corner of
    # its own footprint turned steeply across the lane; the paper's TV-MPC, the default, does not hit
    # the GRU-MPC EV.
    def first_collision(tv_driver: str) -> int | None:
        env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=ev_driver)
        policy = MpcPolicy(env, tv_driver)
        obs, _ = env.reset(options={"scenario": "paper"})
        for step in range(1, 51):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            if info["collision"]:
                return step
            if terminated or truncated:
                return None
        return None

    assert (first_collision("gru_mpc") or 99) <= 8
    if ev_driver == "gru_mpc":
        assert first_collision("mpc") is None


def test_an_mpc_policys_default_is_the_driver_the_vehicle_has_without_an_agent() -> None:
    # The TV's is the paper's TV-MPC: an agent TV driven by it is the environment's own TV, step for step.
    learned_tv = gym.make("LaneChangeMPC-v0", agent="tv")
    policy = MpcPolicy(learned_tv)
    assert (policy.driver, MpcPolicy(gym.make("LaneChangeMPC-v0")).driver) == ("mpc", "gru_mpc")
    own_tv = gym.make("LaneChangeMPC-v0")
    obs, _ = learned_tv.reset(options={"scenario": "paper"})
    own_tv.reset(options={"scenario": "paper"})
    for _ in range(11):
        obs, *_, info = learned_tv.step(policy.predict(obs)[0])
        own_info = own_tv.step(own_tv.unwrapped.baseline_action("gru_mpc"))[-1]
        np.testing.assert_allclose(info["tv_state"], own_info["tv_state"], atol=1e-9)
        np.testing.assert_allclose(info["ev_state"], own_info["ev_state"], atol=1e-9)


def test_reward_is_scaled_negative_stage_cost_and_collision_terminates() -> None:
    # A slow TV 14 m ahead moves into the EV's lane on the paper's path while the agent floors it (a cut-in
    # the gap acceptance would forbid, so it is switched off).
    cut_in = {
        "gap": [14.0, 14.0],
        "tv_speed": [5.0, 5.0],
        "merge_probability": 1.0,
        "lane_change_start": [0.0, 0.0],
        "lane_change_duration": [2.0, 2.0],
        "gap_acceptance": None,
    }
    env = gym.make("LaneChangeMPC-v0", tv_driver="scripted", sim_config={"scenario": cut_in})
    env.reset(seed=0)
    full_throttle_straight = np.array([1.0, 0.0], dtype=np.float32)
    rewards = []
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(full_throttle_straight)
        assert isinstance(reward, float) and isinstance(terminated, bool)
        rewards.append((reward, info))
        if terminated:
            break
    assert terminated and info["collision"]
    reward, info = rewards[-1]
    assert reward == pytest.approx(-0.01 * info["stage_costs"][0] - 100.0)
    first_reward, first_info = rewards[0]
    v, y = first_info["ev_state"][3], first_info["ev_state"][1]
    # Stage cost with the paper's Q = diag(0, 0.1, 0.001, 1), R = diag(3, 0.5): a = 6 m/s^2, delta = 0.
    psi = first_info["ev_state"][2]
    y_ref = obs[3]
    expected = 0.1 * (y - y_ref) ** 2 + 0.001 * psi**2 + (v - 20.0) ** 2 + 3 * 36.0
    assert first_reward == pytest.approx(-0.01 * expected, rel=1e-6)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(full_throttle_straight)


@pytest.mark.parametrize(
    "bad",
    [
        [np.nan, 0.0],
        [0.0, np.inf],
        [0.0],
        [[0.0, 0.0]],
        "left",
        np.array([np.nan, 0.0], np.float32),
        np.array([0.0, -np.inf]),
        np.zeros(3, np.float32),
        np.array([np.nan, 0.0, 0.0, 0.0])[::2],
        np.array([np.nan, 0.0], np.float16),
    ],
)
def test_bad_actions_raise_invalid_action_error_and_change_nothing(bad) -> None:
    env = gym.make("LaneChangeMPC-v0")
    env.reset(seed=1)
    before = env.unwrapped._core.vehicle_states()
    with pytest.raises(lanechange_mpc.InvalidActionError):
        env.step(bad)
    assert env.unwrapped._core.vehicle_states() == before
    env.step(np.zeros(2, np.float32))


def test_every_action_form_steps_alike() -> None:
    """float32, float64, a list, a non-contiguous view and float16 of the same action: the same step."""
    a = np.array([0.3, -0.2, 9.0, 9.0])
    results = []
    for action in (a[:2].astype(np.float32), a[:2], [0.3, -0.2], np.array([0.3, 9.0, -0.2, 9.0])[::2], a[:2].astype(np.float16)):
        env = gym.make("LaneChangeMPC-v0")
        env.reset(seed=4)
        results.append(env.step(action)[0])
    for obs in results[2:4]:
        np.testing.assert_array_equal(obs, results[1])
    np.testing.assert_allclose(results[0], results[1], atol=1e-6)
    np.testing.assert_allclose(results[4], results[1], atol=1e-3)


def test_invalid_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="ev_mpc.horizon"):
        gym.make("LaneChangeMPC-v0", sim_config={"ev_mpc": {"horizon": 0}})
    with pytest.raises(ValueError, match="road.lanes|lanes"):
        gym.make("LaneChangeMPC-v0", sim_config={"road": {"lanes": 4}})
    with pytest.raises(ValueError, match="observation"):
        gym.make("LaneChangeMPC-v0", observation="pixels")
    with pytest.raises(ValueError, match="agent"):
        gym.make("LaneChangeMPC-v0", agent="both")
    with pytest.raises(ValueError, match="driver"):
        gym.make("LaneChangeMPC-v0", tv_driver="teleport")
    with pytest.raises(ValueError, match="tv_driver"):
        gym.make("LaneChangeMPC-v0", tv_driver="external")
    with pytest.raises(ValueError, match="reward.scale"):
        gym.make("LaneChangeMPC-v0", reward_scale=-1.0)
    with pytest.raises(TypeError):
        gym.make("LaneChangeMPC-v0", max_speed=3)
    with pytest.raises(TypeError, match="valid"):
        LaneChangeEnv(max_episode_step=5)
    with pytest.raises(ValueError, match="max_episode_steps"):
        LaneChangeEnv(max_episode_steps=0)
    with pytest.raises(TypeError):
        LaneChangeEnv("ev", "gru_mpc")  # keywords only after `agent`
    with pytest.raises(ValueError, match="scenario"):
        gym.make("LaneChangeMPC-v0").reset(options={"scenario": "moon"})
    assert issubclass(lanechange_mpc.ConfigError, ValueError)
    # NaN or infinity anywhere in sim_config: the error names the field, not the JSON encoder.
    with pytest.raises(lanechange_mpc.ConfigError, match=r"sim_config\.ev_mpc\.weights\.state\[1\]"):
        gym.make("LaneChangeMPC-v0", sim_config={"ev_mpc": {"weights": {"state": [0.0, float("nan"), 0.0, 1.0]}}})
    with pytest.raises(lanechange_mpc.ConfigError, match=r"sim_config\.control_period_s"):
        gym.make("LaneChangeMPC-v0", sim_config={"control_period_s": float("inf")})
    # A field of the wrong type is described in JSON's and Python's words, without a position in text the
    # caller never wrote.
    for value, expected in [(-1, "a non-negative integer"), (2.5, "a non-negative integer"), ("x", "a non-negative integer")]:
        with pytest.raises(lanechange_mpc.ConfigError, match=r"ev_mpc\.horizon") as raised:
            gym.make("LaneChangeMPC-v0", sim_config={"ev_mpc": {"horizon": value}})
        assert expected in str(raised.value) and "usize" not in str(raised.value) and "line 1" not in str(raised.value)
    with pytest.raises(lanechange_mpc.ConfigError, match="expected a number"):
        gym.make("LaneChangeMPC-v0", sim_config={"control_period_s": "fast"})


def test_keywords_take_numpy_numbers_and_refuse_values_of_other_types() -> None:
    env = LaneChangeEnv(max_episode_steps=np.int64(7), reward_scale=np.float32(2.0), sim_config={"control_period_s": np.float64(0.2)})
    env.reset(seed=0)
    assert env.unwrapped._open_core().config_difference(LaneChangeEnv(max_episode_steps=7, reward_scale=2.0)._open_core()) is None
    for keyword, value in [
        ("render_width", 100.7),
        ("render_width", "300"),
        ("render_hud", "no"),
        ("timing_info", 1),
        ("max_episode_steps", 7.0),
        ("collision_penalty", "1"),
    ]:
        with pytest.raises(TypeError, match=f"`{keyword}`"):
            LaneChangeEnv(**{keyword: value})
    with pytest.raises(lanechange_mpc.ConfigError, match="`render_height`"):
        LaneChangeEnv(render_mode="rgb_array", render_height=lanechange_mpc._core.MIN_RENDER_SIDE - 1)
    with pytest.raises(lanechange_mpc.ConfigError, match="`timing_info`"):
        LaneChangeEnv(timing_info=True, info="minimal")
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`sim_config\.ev_mpc\.horizon`"):
        LaneChangeEnv(sim_config={"ev_mpc": {"horizon": object()}})


def test_a_refused_reset_leaves_the_episode_and_the_random_stream_as_they_were() -> None:
    env, twin = LaneChangeEnv(), LaneChangeEnv()
    for e in (env, twin):
        e.reset(seed=4)
        e.step(np.zeros(2, np.float32))
    for options, error, message in [
        ({"scenario": "bogus"}, lanechange_mpc.ConfigError, "`scenario`"),
        ({"scenario": 3}, lanechange_mpc.ConfigError, "`scenario`"),
        ({"scenario": "paper", "scenario_seed": 4}, lanechange_mpc.ConfigError, "`scenario_seed`"),
        ({"scenario_seed": -1}, lanechange_mpc.ConfigError, "`scenario_seed`"),
        ({"speed": 3}, ValueError, "unknown reset options"),
        ([("scenario", "paper")], TypeError, "options"),
    ]:
        with pytest.raises(error, match=message):
            env.reset(seed=9, options=options)
    with pytest.raises(TypeError, match="`seed`"):
        env.reset(seed=1.5)
    np.testing.assert_array_equal(env.step(np.zeros(2, np.float32))[0], twin.step(np.zeros(2, np.float32))[0])
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])
    np.testing.assert_array_equal(env.reset(seed=np.int64(6))[0], twin.reset(seed=6)[0])


def test_asking_a_baseline_twice_gives_one_answer_and_changes_nothing() -> None:
    asked_once, asked_twice = LaneChangeEnv(), LaneChangeEnv()
    for e in (asked_once, asked_twice):
        e.reset(seed=1)
    for _ in range(30):
        action = asked_once.baseline_action("gru_mpc")
        # Asked again, also after another driver: one answer, and the step maps it back exactly.
        again = [asked_twice.baseline_action(d) for d in ("gru_mpc", "cv_mpc", "gru_mpc")][::2]
        assert all(a.tobytes() == action.tobytes() for a in again)
        once, twice = asked_once.step(action), asked_twice.step(again[-1])
        np.testing.assert_array_equal(once[0], twice[0])
        if once[2] or once[3]:
            break


def test_a_full_circle_is_observed_as_the_heading_it_ends_at() -> None:
    env = LaneChangeEnv()
    _, info = env.reset(seed=8)
    assert info["ev_state"][1] < 3.0, "the EV starts in the lowest lane, so a left circle stays on the road"
    psi, turned, previous = env.observation_names.index("ego_psi"), 0.0, 0.0
    for k in range(50):
        # Slow down, then turn left at full lock.
        obs, _, terminated, _, info = env.step(np.array([-1.0, 0.0] if k < 7 else [0.05, 1.0], np.float32))
        heading = info["ev_state"][2]
        assert -np.pi < heading <= np.pi and obs[psi] == np.float32(heading)
        turned += (heading - previous) % (2 * np.pi) if heading != previous else 0.0
        previous = heading
        assert not terminated
    assert turned > 1.5 * np.pi, f"the heading went past pi: {turned} rad"


def test_mpc_status_is_spelled_as_in_the_cli() -> None:
    env = gym.make("LaneChangeMPC-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["tv_mpc"]["status"] == "solved"
    assert info["tv_mpc"]["backend"] == "condensed"
    assert info["tv_mpc"]["clarabel_stand_ins"] == 0


def test_step_before_reset_raises() -> None:
    env = gym.make("LaneChangeMPC-v0", disable_env_checker=True).unwrapped
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2, np.float32))


def test_agent_tv_drives_against_the_gru_mpc_ev() -> None:
    env = gym.make("LaneChangeMPC-v0", agent="tv")
    obs, info = env.reset(seed=2)
    assert info["ev_driver"] == "gru_mpc" and info["tv_driver"] == "external"
    assert {"ev_state", "tv_state", "time_s"} <= set(info), "reset infos use the step infos' keys"
    obs, reward, *_, info = env.step(np.zeros(2, np.float32))
    assert info["ev_mpc"]["status"] == "solved" and info["tv_mpc"] is None
    assert obs[0] == pytest.approx(info["tv_state"][1], abs=1e-5), "ego-centric: ego = the TV"


def test_ansi_and_human_render_modes() -> None:
    env = gym.make("LaneChangeMPC-v0", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.startswith("t=") and "EV x=" in text
    env = gym.make("LaneChangeMPC-v0", render_mode="human", render_width=160, render_height=64)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    # The window (matplotlib, headless Agg here) shows exactly the rgb_array frame of the same state.
    shown = env.unwrapped._image.get_array()
    np.testing.assert_array_equal(np.asarray(shown), env.unwrapped._core.render_rgb(160, 64))
    env.close()


def test_record_video_writes_a_file(tmp_path: Path) -> None:
    from gymnasium.wrappers import RecordVideo

    folder = tmp_path / "videos"
    env = RecordVideo(gym.make("LaneChangeMPC-v0", render_mode="rgb_array"), str(folder), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(2, np.float32))
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_gymnasiums_vector_record_video_records_the_native_vector_env(tmp_path: Path) -> None:
    # Gymnasium's vector wrappers take `render()` to be one frame per sub-environment and tile them.
    from gymnasium.wrappers.vector import RecordVideo

    folder = tmp_path / "videos"
    venv = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", render_mode="rgb_array", render_width=64, render_height=32
    )
    env = RecordVideo(venv, str(folder), episode_trigger=lambda e: True, video_length=5, disable_logger=True)
    env.reset(seed=0)
    for _ in range(6):
        env.step(np.zeros((3, 2), np.float32))
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_baseline_policies_run_in_evaluate_policy() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("LaneChangeMPC-v0"))
    env.reset(seed=11)
    for driver in ["gru_mpc", "cv_mpc", "oracle_mpc"]:
        mean, std = evaluate_policy(MpcPolicy(env, driver), env, n_eval_episodes=2)
        assert np.isfinite(mean) and np.isfinite(std)
    policy = MpcPolicy(env, "cv_mpc")
    obs, _ = env.reset(seed=1)
    single, _ = policy.predict(obs)
    one, _ = policy.predict(obs[None])
    assert single.shape == (2,) and one.shape == (1, 2) and np.array_equal(one[0], single)
    with pytest.raises(ValueError, match="batch of one; got shape \\(5, 8\\)"):
        policy.predict(np.stack([obs] * 5))


def test_default_config_round_trips_through_sim_config() -> None:
    config = lanechange_mpc.default_config()
    assert config["control_period_s"] == 0.2 and config["ev_mpc"]["horizon"] == 10
    assert config["ev_mpc"]["solver"]["backend"] == "condensed" and config["road"]["lane_count"] == 3
    default, explicit = gym.make("LaneChangeMPC-v0"), gym.make("LaneChangeMPC-v0", sim_config=config)
    a, b = default.reset(seed=4), explicit.reset(seed=4)
    np.testing.assert_array_equal(a[0], b[0])
    for _ in range(5):
        x, y = default.step(np.zeros(2, np.float32)), explicit.step(np.zeros(2, np.float32))
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1] == y[1]


def test_the_hud_shows_time_speeds_drivers_and_reward() -> None:
    from lanechange_mpc._config import hud_lines

    env = gym.make("LaneChangeMPC-v0", render_mode="rgb_array", render_hud=True, render_width=320, render_height=120)
    env.reset(seed=3)
    plain = gym.make("LaneChangeMPC-v0", render_mode="rgb_array", render_width=320, render_height=120)
    plain.reset(seed=3)
    env.step(np.zeros(2, dtype=np.float32))
    _, reward, *_ = plain.step(np.zeros(2, dtype=np.float32))
    framed, bare = env.render(), plain.render()
    assert framed.shape == bare.shape == (120, 320, 3)
    corner = (slice(0, 40), slice(0, 120))
    assert (framed[corner] != bare[corner]).any() and (framed[60:, 200:] == bare[60:, 200:]).all()
    lines = hud_lines(env.unwrapped._core.vehicle_states(), ["ev"], [reward])
    assert lines[0] == "t = 0.2 s" and lines[1].startswith("EV ") and lines[1].endswith("agent")
    assert lines[2].endswith("mpc") and lines[3] == f"reward (EV) {reward:+.3f}"
    with pytest.raises(lanechange_mpc.ConfigError, match="hud"):
        env.unwrapped._core.render_rgb(64, 32, ["x"] * 17)


def test_full_braking_stops_the_agents_vehicle_and_its_observation_shows_the_speed() -> None:
    env = LaneChangeEnv(max_episode_steps=60)  # gymnasium.make would take the keyword for its TimeLimit
    env.reset(seed=0)
    xs = []
    for _ in range(60):
        obs, _, terminated, _, info = env.step(np.array([-1.0, 0.0], np.float32))
        x, _, _, v = info["ev_state"]
        assert v >= 0.0 and obs[2] == np.float32(v), (info["ev_state"], obs[2])
        xs.append(x)
        assert not terminated
    assert v == 0.0 and xs[-1] == xs[-10], "stopped, and it stays where it stopped"
    assert all(b >= a for a, b in zip(xs, xs[1:])), "never backwards"
