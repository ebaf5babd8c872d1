"""Native vectorised stepping, the SB3 adapter and the PettingZoo environment."""

from __future__ import annotations

from dataclasses import fields

import gymnasium as gym
import numpy as np
import pytest

import lanechange_mpc
from lanechange_mpc.sb3 import make_vec_env


def single_trajectory(seed: int, actions: np.ndarray) -> list[np.ndarray]:
    """Observations of a single ``LaneChangeMPC-v0`` reset with ``seed`` and driven by ``actions``."""
    env = gym.make("LaneChangeMPC-v0")
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a.astype(np.float32))
        out.append(obs)
        if terminated or truncated:
            break
    return out


def test_make_vec_sub_env_i_plays_the_episode_of_a_single_env_seeded_seed_plus_i() -> None:
    n = 4
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (n, 8) and obs.dtype == np.float32
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.3, 0.3, (12, n, 2))
    history = [obs]
    for a in actions:
        obs, rewards, terminated, truncated, infos = venv.step(a)
        assert rewards.shape == (n,) and infos["_distance_m"].shape == (n,)
        history.append(obs)
    for i in range(n):
        single = single_trajectory(5 + i, actions[:, i, :])
        for k, o in enumerate(single):
            np.testing.assert_allclose(o, history[k][i], atol=1e-6)
    # A seed list gives one seed per sub-environment (Gymnasium's convention), not just the first; the
    # reset info holds the single environment's, per sub-environment.
    obs_list, infos = venv.reset(seed=[9, 3, 5, 7])
    for i, seed in enumerate([9, 3, 5, 7]):
        np.testing.assert_allclose(obs_list[i], single_trajectory(seed, actions[:0, i, :])[0], atol=1e-6)
        _, info = gym.make("LaneChangeMPC-v0").reset(seed=seed)
        assert set(infos) == set(info) | {f"_{key}" for key in info}
        for key in info:
            assert infos[f"_{key}"][i] and np.array_equal(infos[key][i], info[key]), key
    with pytest.raises(ValueError, match="4 seeds"):
        venv.reset(seed=[1, 2])


def test_vector_infos_carry_the_single_env_keys() -> None:
    single = gym.make("LaneChangeMPC-v0")
    single.reset(seed=0)
    _, _, _, _, info = single.step(np.zeros(2, np.float32))
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    _, _, _, _, infos = venv.step(np.zeros((3, 2)))
    missing = {key for key, value in info.items() if value is not None} - set(infos)
    assert not missing, f"vector infos lack {missing}"
    assert infos["ev_state"].shape == (3, 4) and infos["tv_input"].shape == (3, 2)
    assert list(infos["tv_mpc"]["status"]) == ["solved"] * 3 and infos["tv_mpc"]["iterations"].shape == (3,)
    # The nested MPC statistics too: the two layouts are built by two functions, held together here.
    assert {key for key in infos["tv_mpc"] if not key.startswith("_")} == set(info["tv_mpc"])
    np.testing.assert_allclose(infos["ev_state"][0], info["ev_state"])


def _masks_everywhere(infos: dict, mask: np.ndarray) -> None:
    """Every key of a Gymnasium vector info, at every level of nesting, has its ``_key`` mask."""
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        np.testing.assert_array_equal(infos["_" + key], mask, err_msg=key)
        if isinstance(value, dict):
            _masks_everywhere(value, mask)
        else:
            assert len(value) == len(mask), key


def test_every_form_gives_the_single_env_info_in_its_layout_at_both_info_levels() -> None:
    actions = np.zeros((4, 2), np.float32)
    for level in ("full", "minimal"):
        single = gym.make("LaneChangeMPC-v0", info=level, max_episode_steps=2)
        single.reset(seed=3)
        expected = [single.step(actions[0])[4], single.step(actions[0])[4]]
        venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", info=level, max_episode_steps=2)
        venv.reset(seed=[3, 3])
        reset_keys = set(single.reset(seed=3)[1])
        for k in range(3):
            _, _, _, _, infos = venv.step(actions[:2])
            stepped = np.array([k < 2, k < 2])
            # The third step autoresets both: their entries are the reset's info, the step keys masked out.
            _masks_everywhere({key: v for key, v in infos.items() if k < 2 or key.lstrip("_") not in reset_keys}, stepped)
            if k == 2:
                assert all(infos[f"_{key}"].all() for key in reset_keys)
            if k < 2:
                assert {key for key in infos if not key.startswith("_")} == {key for key, v in expected[k].items() if v is not None}
                assert infos["collision"][1] == expected[k]["collision"]
        sb3 = make_vec_env(2, info=level, max_episode_steps=2)
        sb3.seed(3)
        sb3.reset()
        for k in range(2):
            sb3.step_async(actions[:2])
            _, _, dones, infos = sb3.step_wait()
            # SB3 seeds sub-environment i with seed + i: sub-environment 0 plays the single env's episode.
            info = {key: value for key, value in infos[0].items() if key not in ("TimeLimit.truncated", "terminal_observation")}
            assert info.keys() == expected[k].keys()
            assert info["collision"] == expected[k]["collision"] and infos[0]["TimeLimit.truncated"] == (k == 1)
            if level == "full":
                np.testing.assert_allclose(info["ev_state"], expected[k]["ev_state"])
                assert info["tv_mpc"] == expected[k]["tv_mpc"]
        assert dones.all() and "terminal_observation" in infos[0]
    assert set(expected[0]) == {"collision", "ev_off_road", "tv_off_road"}, "minimal: the outcome flags only"
    with pytest.raises(ValueError, match=r"`info`.*'full', 'minimal'"):
        gym.make("LaneChangeMPC-v0", info="some")


def test_vector_and_sb3_forms_render_validate_render_mode_and_refuse_use_after_close() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", render_mode="bogus")
    with pytest.raises(ValueError, match="render_mode"):
        make_vec_env(2, render_mode="bogus")
    venv = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", render_mode="rgb_array", render_width=64, render_height=32
    )
    venv.reset(seed=0)
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 3, "one frame per sub-environment, as Gymnasium's vector forms"
    assert all(f.shape == (32, 64, 3) and f.dtype == np.uint8 for f in frames)
    venv.close()
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        venv.reset(seed=0)

    sb3 = make_vec_env(2, render_mode="rgb_array", render_width=64, render_height=32)
    sb3.reset()
    images = sb3.get_images()
    assert len(images) == 2 and images[0].shape == (32, 64, 3)
    tiled = sb3.render()
    assert tiled.shape[2] == 3 and tiled.shape[0] * tiled.shape[1] == 2 * 32 * 64, "SB3 tiles get_images()"
    np.testing.assert_array_equal(sb3.env_method("render", indices=[1])[0], images[1])
    assert sb3.get_attr("agent") == ["ev", "ev"] and sb3.get_attr("render_mode") == ["rgb_array"] * 2
    with pytest.raises(AttributeError):
        sb3.env_method("teleport")
    sb3.close()
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        sb3.reset()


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
        single = single_trajectory(21 + i, np.zeros((0, 2)))
        np.testing.assert_allclose(single[0], obs[i])
    for _ in range(4):
        venv.step_async(np.zeros((3, 2), np.float32))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.dtype == np.float32
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"].shape == (8,) for info in infos)
    assert not np.array_equal(obs[0], infos[0]["terminal_observation"]), "already reset"


def test_ppo_learns_for_a_few_steps_on_the_native_vec_env() -> None:
    import torch
    from stable_baselines3 import PPO

    venv = make_vec_env(4)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=256)
    after = list(model.policy.parameters())
    assert model.num_timesteps == 256, "PPO collected its budget from the native VecEnv"
    assert any(not torch.equal(b, a) for b, a in zip(before, after)), "the gradient steps changed the policy"
    assert all(torch.isfinite(a).all() for a in after)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 2) and np.all(np.abs(action) <= 1.0)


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
    from pettingzoo.test import parallel_api_test, render_test
    from pettingzoo.utils.conversions import parallel_to_aec

    parallel_api_test(lanechange_mpc.parallel_env(), num_cycles=60)
    # As docs/environment.md gives it: render_test asks for "human" first, which this form does not draw.
    render_test(lambda render_mode=None: parallel_to_aec(lanechange_mpc.parallel_env(render_mode="rgb_array")))
    env = lanechange_mpc.parallel_env()
    obs, infos = env.reset(seed=3)
    assert set(obs) == {"ev", "tv"} and env.observation_space("ev") is env.observation_space("ev")
    obs, rewards, terms, truncs, infos = env.step({"ev": np.zeros(2), "tv": np.zeros(2)})
    assert set(rewards) == {"ev", "tv"}
    with pytest.raises(lanechange_mpc.InvalidActionError):
        env.step({"ev": np.zeros(2)})
    with pytest.raises(lanechange_mpc.InvalidActionError, match="not playing: \\['bogus'\\]"):
        env.step({"ev": np.zeros(2), "tv": np.zeros(2), "bogus": np.zeros(2)})
    from decimal import Decimal
    from fractions import Fraction

    env.step({"ev": [Decimal("0.1"), Fraction(1, 2)], "tv": np.zeros(2)})  # objects that are numbers convert
    for bad in (np.array([1j, 0]), np.array(["1", "0"]), np.array([True, False]), [None, 0.0], [1j, 0.0]):
        with pytest.raises(lanechange_mpc.InvalidActionError, match="action of 'ev' must be (real numbers|numbers|finite)"):
            env.step({"ev": bad, "tv": np.zeros(2)})
    for space in (env.observation_space, env.action_space):
        with pytest.raises(ValueError, match="invalid agent 'nobody'"):
            space("nobody")
    with pytest.raises(TypeError, match="add_driver takes a lanechange_mpc.MpcDriver"):
        env.add_driver("gru_mpc")
    meta = lanechange_mpc.parallel_env(action="meta")
    meta.reset(seed=0)
    with pytest.raises(lanechange_mpc.ConfigError, match=r"MpcPolicy\(env\) gives the meta-action baseline"):
        meta.baseline_action("tv", "game_mpc")
    single = gym.make("LaneChangeMPC-v0", action="meta").unwrapped
    single.reset(seed=0)
    with pytest.raises(lanechange_mpc.ConfigError, match=r"MpcPolicy\(env\) gives the meta-action baseline"):
        single.baseline_action("gru_mpc")
    with pytest.warns(UserWarning, match="unknown reset options"):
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
        a, b = single.unwrapped._core.vehicle_states(), two_agents._core.vehicle_states()
        assert (a["ev_state"], a["tv_state"]) == (b["ev_state"], b["tv_state"]), f"seed {seed}"


def test_every_form_draws_the_hud_and_keeps_the_frame_rate(tmp_path) -> None:
    from stable_baselines3.common.vec_env import VecVideoRecorder

    frames = {}
    for hud in (False, True):
        venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array", render_hud=hud)
        venv.reset(seed=0)
        venv.step(np.zeros((2, 2), np.float32))
        sb3 = make_vec_env(2, render_mode="rgb_array", render_hud=hud)
        sb3.seed(0)
        sb3.reset()
        sb3.step(np.zeros((2, 2), np.float32))
        zoo = lanechange_mpc.parallel_env(render_mode="rgb_array", render_hud=hud)
        zoo.reset(seed=0)
        zoo.step({"ev": np.zeros(2), "tv": np.zeros(2)})
        frames[hud] = (venv.render()[1], sb3.get_images()[1], zoo.render())
    for plain, with_hud in zip(frames[False], frames[True]):
        # The HUD's text sits in the top-left corner; the rest of the frame is the same drawing.
        assert not np.array_equal(plain[:60, :200], with_hud[:60, :200])
        np.testing.assert_array_equal(plain[100:], with_hud[100:])
    recorder = VecVideoRecorder(make_vec_env(1, render_mode="rgb_array"), str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=2)
    assert recorder.frames_per_sec == 5
    recorder.close()


def test_every_form_takes_the_same_keywords_and_names_them_all_on_a_typo() -> None:
    from lanechange_mpc._config import EnvOptions, FormOptions
    from lanechange_mpc.vector import LaneChangeVectorEnv

    forms = {
        "single": lambda **kw: gym.make("LaneChangeMPC-v0", **kw),
        "vector": lambda **kw: LaneChangeVectorEnv(2, **kw),
        "sb3": lambda **kw: make_vec_env(2, **kw),
        "pettingzoo": lambda **kw: lanechange_mpc.parallel_env(**kw),
    }
    every_name = [f.name for f in fields(FormOptions)] + [f.name for f in fields(EnvOptions) if not f.name.endswith("_driver")]
    for form, make in forms.items():
        with pytest.raises(TypeError, match="render_widht") as error:
            make(render_widht=64)
        for name in ["render_mode", *every_name]:
            assert f"'{name}'" in str(error.value), (form, name)
        env = make(render_mode="rgb_array", render_width=48, render_height=24, render_hud=True, timing_info=True, max_episode_steps=3)
        assert env.unwrapped.render_size == (48, 24) and env.unwrapped.render_hud, form
        with pytest.raises(lanechange_mpc.ConfigError, match="render_width"):
            make(render_mode="rgb_array", render_width=0)


def test_unseeded_sub_environments_play_different_episodes_and_seeded_ones_repeat() -> None:
    n = 4
    first_obs = []
    for _ in range(2):
        venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
        obs, _ = venv.reset()
        assert len({o.tobytes() for o in obs}) == n, "each sub-environment starts its own episode"
        first_obs.append(obs)
    assert not np.array_equal(*first_obs), "two unseeded vector envs draw fresh episodes"
    sb3_obs = make_vec_env(n).reset()
    assert len({o.tobytes() for o in sb3_obs}) == n
    # Seeded once, the unseeded resets after it play the episodes of single environments seeded s + i,
    # reset again: new ones, repeatable, as Gymnasium's sync vector env gives.
    single = []
    for i in range(n):
        env = gym.make("LaneChangeMPC-v0")
        env.reset(seed=3 + i)
        single.append([env.reset()[0], env.reset()[0]])
    sync = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="sync")
    sync.reset(seed=3)
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
    first = venv.reset(seed=3)[0]
    sb3 = make_vec_env(n)
    sb3.seed(3)
    sb3.reset()
    for k in range(2):
        expected = np.array([s[k] for s in single])
        np.testing.assert_array_equal(sync.reset()[0], expected)
        again = venv.reset()[0]
        np.testing.assert_array_equal(again, expected)
        assert not (again == first).all(axis=1).any(), "every sub-environment plays a new episode"
        np.testing.assert_array_equal(sb3.reset(), expected)
    # NumPy integer seeds are the same seeds.
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point")
    np.testing.assert_array_equal(venv.reset(seed=np.int64(5))[0], venv.reset(seed=5)[0])


def test_the_sb3_form_refuses_reset_options_and_actions_of_another_shape() -> None:
    venv = make_vec_env(3)
    with pytest.raises(ValueError, match="no reset options"):
        venv.set_options({"scenario": "paper"})
    venv.set_options(None)
    venv.reset()
    for bad in (np.zeros((2, 3)), np.zeros(6), np.zeros((3, 1, 2))):
        venv.step_async(bad)
        with pytest.raises(lanechange_mpc.InvalidActionError):
            venv.step_wait()
    one = make_vec_env(1)
    one.reset()
    one.step_async(np.zeros(2))
    assert one.step_wait()[0].shape == (1, 8), "one environment's action may come without the batch axis"


def test_vector_info_steps_are_int64() -> None:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    infos = venv.step(np.zeros((2, 2)))[4]
    assert infos["step"].dtype == np.int64


def test_sb3_and_pettingzoo_reset_infos_are_the_single_envs() -> None:
    _, single = gym.make("LaneChangeMPC-v0").reset(seed=4)
    venv = make_vec_env(2, max_episode_steps=3)
    venv.seed(4)
    venv.reset()
    assert set(venv.reset_infos[0]) == set(single)
    assert all(np.array_equal(venv.reset_infos[0][key], single[key]) for key in single)
    for _ in range(3):
        venv.step_async(np.zeros((2, 2), np.float32))
        obs, _, dones, _ = venv.step_wait()
    assert dones.all()
    for i in range(2):
        # The new episode's start: its observation's ego_y and ego_v.
        info = venv.reset_infos[i]
        assert info["step"] == 0 and obs[i][0] == np.float32(info["ev_state"][1]) and obs[i][2] == np.float32(info["ev_state"][3])
    _, infos = lanechange_mpc.parallel_env().reset(seed=4)
    for agent in ("ev", "tv"):
        assert all(np.array_equal(infos[agent][key], single[key]) for key in ("ev_state", "tv_state", "time_s", "step"))


@pytest.mark.parametrize("info", ["full", "minimal"])
def test_the_autoreset_step_infos_are_the_reset_infos_as_in_gymnasiums_sync_vector_env(info: str) -> None:
    n = 3
    ours = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=2, info=info)
    sync = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="sync", max_episode_steps=2, info=info)
    for venv in (ours, sync):
        venv.reset(seed=7)
    actions = np.zeros((n, 2))
    for _ in range(3):
        a, b = ours.step(actions), sync.step(actions)
    # The third step autoresets every sub-environment (the new episodes come from the Rust streams, so
    # they differ from the sync env's: the keys, masks and meaning agree).
    obs, infos, expected = a[0], a[4], b[4]
    assert set(expected) <= set(infos)
    # Keys of the steps that none took here are present, masked out everywhere.
    assert all(not infos[f"_{key}"].any() for key in set(infos) - set(expected) if not key.startswith("_"))
    for key in expected:
        if not key.startswith("_"):
            np.testing.assert_array_equal(infos[f"_{key}"], expected[f"_{key}"], err_msg=key)
    for i in range(n):
        assert infos["step"][i] == 0 and infos["time_s"][i] == 0.0 and infos["ev_driver"][i] == expected["ev_driver"][i]
        assert obs[i][0] == np.float32(infos["ev_state"][i][1]), "the reset info is the new episode's"


@pytest.mark.parametrize("info", ["full", "minimal"])
def test_a_step_that_resets_some_sub_environments_gives_each_its_own_info(info: str) -> None:
    n = 4
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", info=info)
    venv.reset(seed=3)
    core = venv.unwrapped._open_core()
    rng = np.random.default_rng(0)
    mixed_steps = 0
    for _ in range(80):
        # Hard steering ends episodes (off the road) at different steps in different sub-environments.
        _, _, _, _, infos = venv.step(rng.uniform(-1, 1, (n, 2)))
        reset = ~infos["_collision"]
        mixed_steps += bool(reset.any() and not reset.all())
        for i in range(n):
            if reset[i]:
                (states,) = core.vehicle_states([i])
                assert infos["_ev_state"][i] and infos["_ev_driver"][i] and infos["_step"][i]
                assert infos["step"][i] == 0 and infos["time_s"][i] == 0.0
                assert infos["ev_driver"][i] == states["ev_driver"] and infos["tv_driver"][i] == states["tv_driver"]
                np.testing.assert_array_equal(infos["ev_state"][i], states["ev_state"])
                np.testing.assert_array_equal(infos["tv_state"][i], states["tv_state"])
            else:
                assert "ev_driver" not in infos or not infos["_ev_driver"][i]
                assert ("ev_state" in infos and infos["_ev_state"][i]) == (info == "full")
        if info == "full":
            assert infos["_ev_state"].all() and np.array_equal(infos["_distance_m"], ~reset)
    assert mixed_steps > 0, "some step reset only some sub-environments"


def test_every_batched_form_refuses_a_step_before_its_first_reset() -> None:
    # Each would otherwise start episodes the caller never saw (all the same one), as no single env does.
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="no episode has started"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2)))
    sb3 = make_vec_env(2)
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="no episode has started"):
        sb3.step(np.zeros((2, 2), np.float32))
    sb3.reset()
    sb3.step(np.zeros((2, 2), np.float32))


def test_the_pettingzoo_agents_own_their_infos_and_bad_calls_are_refused_by_name() -> None:
    env = lanechange_mpc.parallel_env()
    assert env.observation_names == gym.make("LaneChangeMPC-v0").unwrapped.observation_names
    _, infos = env.reset(seed=0)
    infos["ev"]["ev_state"][1] = -999.0
    assert infos["tv"]["ev_state"][1] != -999.0, "each agent's reset info is its own"
    _, _, _, _, infos = env.step({"ev": np.zeros(2), "tv": np.zeros(2)})
    infos["ev"]["stage_costs"][1] = -1.0
    assert infos["tv"]["stage_costs"][1] != -1.0 and infos["ev"].keys() == infos["tv"].keys()
    for bad in ([np.zeros(2), np.zeros(2)], None, np.zeros((2, 2))):
        with pytest.raises(lanechange_mpc.InvalidActionError, match=r"a dict \{agent: action\}"):
            env.step(bad)
    state = env.get_state()
    state["agents"] = ["ev"]
    with pytest.raises(lanechange_mpc.ConfigError, match="`agents`"):
        lanechange_mpc.parallel_env().set_state(state)
    env.close()
    assert env.agents == [], "a closed environment has no agent playing"
