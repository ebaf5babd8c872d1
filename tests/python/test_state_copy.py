"""State copies: ``get_state``/``set_state``, ``pickle`` and ``copy.deepcopy`` of every environment form
continue bit for bit like the original (planners and Ray/multiprocessing users rely on them)."""

from __future__ import annotations

import copy
import pickle
import re
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import lanechange_mpc
from lanechange_mpc.env import LaneChangeEnv
from lanechange_mpc.policies import MpcPolicy
from lanechange_mpc.predictors import ConstantVelocity
from lanechange_mpc.sb3 import make_vec_env


def copies(env: Any, make: Callable[[], Any]) -> dict[str, Any]:
    """The three ways of copying ``env``: its state snapshot set on a fresh env, pickle, deepcopy.
    ``set_state`` restores the environment itself (``env.unwrapped``), not Gymnasium's wrappers around it,
    so that copy is the unwrapped one."""
    fresh = getattr(make(), "unwrapped", None) or make()
    fresh.set_state(getattr(env, "unwrapped", env).get_state())
    return {"set_state": fresh, "pickle": pickle.loads(pickle.dumps(env)), "deepcopy": copy.deepcopy(env)}


def assert_same(a: Any, b: Any, where: str) -> None:
    """Equal observations, rewards, flags and infos (nested dicts and arrays compared exactly)."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)) and not isinstance(a, str):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} vs {b!r}"


def run_single(env: Any, steps: int) -> list[Any]:
    """``steps`` steps of ``env`` driven by a CV-MPC baseline (a driver with state), resetting at the end
    of an episode (the next episode comes from the copied random stream)."""
    policy = MpcPolicy(env, "cv_mpc")
    out = []
    for _ in range(steps):
        action, _ = policy.predict(None)
        result = env.step(action)
        out.append(result)
        if result[2] or result[3]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("time_limit", [12, 1000])
def test_single_env_copies_continue_bit_for_bit_across_baselines_time_limit_and_resets(time_limit: int) -> None:
    # The step limit is the environment's own (Rust), so every copy, set_state's included, truncates at it.
    make = lambda: LaneChangeEnv(observation="history+prediction", max_episode_steps=time_limit)  # noqa: E731
    env = make()
    env.reset(seed=3)
    run_single(env, 6)
    twins = copies(env, make)
    expected = run_single(env, 20)
    for how, twin in twins.items():
        assert_same(run_single(twin, 20), expected, how)


def test_vector_sb3_and_pettingzoo_copies_continue_bit_for_bit() -> None:
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (25, 3, 2)).astype(np.float32)

    make_vector = lambda: gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=8)  # noqa: E731
    venv = make_vector()
    venv.reset(seed=1)
    for a in actions[:5]:
        venv.step(a)
    twins = copies(venv, make_vector)
    expected = [venv.step(a) for a in actions[5:]]
    for how, twin in twins.items():
        assert_same([twin.step(a) for a in actions[5:]], expected, f"vector {how}")

    make_sb3 = lambda: make_vec_env(3, max_episode_steps=8)  # noqa: E731
    sb3 = make_sb3()
    sb3.seed(4)
    sb3.reset()
    for a in actions[:5]:
        sb3.step(a)
    twins = copies(sb3, make_sb3)
    expected = [sb3.step(a) for a in actions[5:]]
    for how, twin in twins.items():
        assert_same([twin.step(a) for a in actions[5:]], expected, f"sb3 {how}")

    par = lanechange_mpc.parallel_env()
    par.reset(seed=6)
    for a in actions[:3]:
        par.step({"ev": a[0], "tv": a[1]})
    twins = copies(par, lanechange_mpc.parallel_env)

    def run(p: Any) -> list[Any]:
        return [p.step({"ev": a[0], "tv": a[1]}) for a in actions[3:9]]

    expected = run(par)
    for how, twin in twins.items():
        assert_same(run(twin), expected, f"pettingzoo {how}")


@pytest.mark.parametrize("action", ["continuous", "meta"])
@pytest.mark.parametrize("copier", ["pickle", "deepcopy"])
def test_copied_spaces_are_equal_their_own_and_sample_on_from_the_same_generator_state(action: str, copier: str) -> None:
    env = gym.make("LaneChangeMPC-v0", action=action)
    env.reset(seed=2)
    env.action_space.seed(9)
    env.action_space.sample()  # a used generator travels with the space
    copy_of = {"pickle": lambda e: pickle.loads(pickle.dumps(e)), "deepcopy": copy.deepcopy}[copier]
    for _ in range(2):  # pickling: the second unpickling copies the space the first one built
        twin = copy_of(env).unwrapped
        original = env.unwrapped
        for name in ("action_space", "observation_space"):
            space, copied = getattr(original, name), getattr(twin, name)
            assert copied == space and copied is not space, name
        assert twin.observation_space._np_random is None  # never used, so none was made
        draws = [twin.action_space.sample() for _ in range(5)]
        state = original.action_space.np_random.bit_generator.state
        assert_same(draws, [original.action_space.sample() for _ in range(5)], f"{action} samples")
        original.action_space.np_random.bit_generator.state = state  # the next round pickles this state


def test_a_vector_copy_samples_from_its_own_generators() -> None:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", action="meta")
    venv.reset(seed=0)
    venv.action_space.seed(1)
    expected = copy.deepcopy(venv).action_space
    twin = copy.deepcopy(venv)
    assert twin.action_space is not venv.action_space and twin.single_action_space is not venv.single_action_space
    twin.action_space.seed(123)  # reseeding the copy leaves the original's stream as it was
    assert_same([venv.action_space.sample() for _ in range(3)], [expected.sample() for _ in range(3)], "vector samples")


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("drivers", None, "`drivers` is None"),
        ("drivers", ["x"], "lanechange_mpc.MpcDriver"),
        ("_np_random", "x", "`_np_random` is 'x', expected Generator or None"),
        ("_needs_reset", "yes", "`_needs_reset`"),
        ("_last_reward", "abc", "`_last_reward`"),
    ],
)
def test_a_snapshot_with_python_attributes_of_the_wrong_kind_is_refused_and_changes_nothing(key: str, value: Any, message: str) -> None:
    source = LaneChangeEnv()
    source.reset(seed=0)
    state = source.get_state()
    state[key] = value
    env = LaneChangeEnv()
    env.reset(seed=1)
    before = env.get_state()
    with pytest.raises(lanechange_mpc.ConfigError, match=re.escape(message)):
        env.set_state(state)
    assert env.get_state()["core"].get_state() == before["core"].get_state()
    copy.deepcopy(env).reset(seed=0)  # still usable


@pytest.mark.parametrize("drivers", ["no lists", "one list", "too many lists"])
def test_a_vector_snapshot_needs_a_driver_list_per_sub_environment(drivers: str) -> None:
    predictor = lanechange_mpc.MpcDriver(ConstantVelocity())
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", tv_driver=predictor)
    venv.reset(seed=0)
    state = venv.get_state()
    state["drivers"] = {"no lists": [], "one list": state["drivers"][:1], "too many lists": state["drivers"] * 2}[drivers]
    with pytest.raises(lanechange_mpc.ConfigError, match="`drivers`"):
        venv.set_state(state)
    copy.deepcopy(venv).step(np.zeros((3, 2)))  # left as it was


def test_a_closed_env_has_no_state_and_a_bad_state_names_the_problem() -> None:
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.close()
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        venv.get_state()
    env = gym.make("LaneChangeMPC-v0").unwrapped
    state = env.get_state()
    state["core"] = '{"config": 3}'
    with pytest.raises(lanechange_mpc.ConfigError, match="environment state"):
        env.set_state(state)


def test_in_process_copies_copy_the_rust_state() -> None:
    """``get_state`` and ``copy.deepcopy`` copy the Rust environment; pickling (bytes) and drivers with
    Python predictors go through the full-state snapshot."""
    env = gym.make("LaneChangeMPC-v0", action="meta")
    env.reset(seed=0)
    for _ in range(12):
        env.step(1)
    state = env.unwrapped.get_state()
    assert isinstance(state["core"], lanechange_mpc._core.AgentEnv)
    twin = copy.deepcopy(env)
    restored = pickle.loads(pickle.dumps(state))  # a state holding a Rust core pickles as its record
    fresh = gym.make("LaneChangeMPC-v0", action="meta").unwrapped
    fresh.set_state(restored)
    for action in [0, 3, 2, 0, 0]:
        expected = env.step(action)
        assert_same(twin.step(action), expected, "deepcopy")
        assert_same(fresh.step(action), expected, "pickled state")
    with pytest.raises(lanechange_mpc.ConfigError, match="snapshot of a single environment, this is a Gymnasium vector environment"):
        gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point").set_state(state)


class CountingConstantVelocity:
    """The constant-velocity prediction in numpy, counting its calls: a restore that replayed the episode
    would call it again."""

    name = "counting_cv"

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, request: Any) -> np.ndarray:
        self.calls += 1
        x, y = request.position
        d = np.arange(1, request.steps + 1) * request.step_dt_s * request.speed
        return np.stack([x + d * np.cos(request.heading), y + d * np.sin(request.heading)], axis=1)


def _tv_driver(name: str) -> Any:
    if name == "own":
        return lanechange_mpc.MpcDriver(CountingConstantVelocity())
    if name == "own_reactive":
        return lanechange_mpc.MpcDriver(CountingConstantVelocity(), reactive=True)
    return name


@pytest.mark.filterwarnings("ignore:a TimeLimit")  # the longer TimeLimit is the point: the core must truncate
@pytest.mark.parametrize("action", ["continuous", "meta"])
@pytest.mark.parametrize("driver", ["mpc", "gru_mpc", "reactive_mpc", "game_mpc", "scripted", "own", "own_reactive"])
def test_every_copy_of_every_driver_continues_bit_for_bit_from_steps_0_10_and_49_without_replaying(driver: str, action: str) -> None:
    def make() -> Any:
        return gym.make("LaneChangeMPC-v0", tv_driver=_tv_driver(driver), action=action, max_episode_steps=56)

    def act(k: int) -> Any:
        return [0, 3, 1, 0, 4, 2][k % 6] if action == "meta" else np.array([0.3 * np.sin(0.7 * k), 0.05 * np.cos(0.37 * k)], np.float32)

    def run(env: Any, steps: range) -> list[Any]:
        """The steps, resetting when an episode ends (the next one comes from the copied random stream)."""
        out = []
        for k in steps:
            out.append(env.step(act(k)))
            if out[-1][2] or out[-1][3]:
                out.append(env.reset())
        return out

    for at in (0, 10, 49):
        env = make()
        env.reset(seed=5)
        run(env, range(at))
        own = env.unwrapped._drivers[0].predictor if env.unwrapped._drivers else None
        calls = own.calls if own is not None else 0
        twins = copies(env, make)
        if own is not None:
            assert own.calls == calls, f"{driver} at {at}: a copy called the predictor (replayed the episode)"
            for twin in twins.values():
                twin_own = getattr(twin, "unwrapped", twin)._drivers[0].predictor
                assert twin_own is not own and twin_own.calls == calls, "each copy has its own predictor"
        expected = run(env, range(at, at + 9))
        for how, twin in twins.items():
            assert_same(run(twin, range(at, at + 9)), expected, f"{driver} {action} {how} at step {at}")


def _set_numbers(item: Any, value: float) -> None:
    """Every number of a JSON list or object (a plan's input, whichever form it is written in) set to ``value``."""
    for key in range(len(item)) if isinstance(item, list) else list(item):
        item[key] = value


def test_a_tampered_truncated_or_old_snapshot_is_refused_with_a_clear_error() -> None:
    env = gym.make("LaneChangeMPC-v0", tv_driver=_tv_driver("own")).unwrapped
    env.reset(seed=2)
    for _ in range(4):
        env.step(np.zeros(2, np.float32))
    state = env.get_state()
    assert isinstance(state["core"], bytes), "with a Python predictor the snapshot is the core's binary state"
    import json

    # The readable JSON form of the same state, edited.
    core = json.loads(env._core.get_state())
    for edit, message in [
        (lambda c: c.update(version=2), "state.version"),
        (lambda c: c["sim"]["tv"]["history"].pop(), "state.tv.history"),
        (lambda c: c["sim"]["tv"].update(driver="stateless"), "mpc state"),
        # The plan the TV-MPC applies should its next call fail, with an input no bound allows.
        (lambda c: _set_numbers(c["sim"]["tv"]["driver"]["mpc"]["mpc"]["previous_plan"]["inputs"][0], 1e300), "previous_plan.inputs"),
        # An older layout: its version is named, not the field it lacks.
        (lambda c: (c.update(version=6), c["sim"]["ev"].pop("driver_name")), "reads snapshots of version 8, got 6"),
    ]:
        tampered = json.loads(json.dumps(core))
        edit(tampered)
        with pytest.raises(lanechange_mpc.ConfigError, match=message):
            env.set_state(dict(state, core=json.dumps(tampered)))
    text = json.dumps(core)
    with pytest.raises(lanechange_mpc.ConfigError, match="environment state"):
        env.set_state(dict(state, core=text[: len(text) // 2]))
    with pytest.raises(lanechange_mpc.ConfigError, match="text after its JSON value"):
        env.set_state(dict(state, core=text + " and more"))
    # The binary form: truncated, trailing bytes, foreign bytes, any changed byte after the magic, the
    # header's kind and version included (a CRC-32 detects every change of up to 32 consecutive bits),
    # another kind of snapshot.
    binary = state["core"]
    changed = [binary[:i] + bytes([binary[i] ^ (1 << (i % 8))]) + binary[i + 1 :] for i in [*range(6, 11), *range(11, len(binary), 97)]]
    for bad, message in [
        (binary[: len(binary) // 2], "truncated"),
        (binary + b"\0", "checksum"),
        (b"pickle me", "header"),
        *((c, "checksum") for c in changed),
    ]:
        with pytest.raises(lanechange_mpc.ConfigError, match=message):
            env.set_state(dict(state, core=bad))
    batch_bytes = lanechange_mpc._core.BatchEnv(lanechange_mpc._core.default_agent_config_json(), 2, "next_step").get_state_bytes()
    with pytest.raises(lanechange_mpc.ConfigError, match="a batch's snapshot, a single environment's is needed"):
        env.set_state(dict(state, core=batch_bytes))
    with pytest.raises(lanechange_mpc.ConfigError, match=f"version {lanechange_mpc._form.STATE_VERSION}, got version 2"):
        env.set_state(dict(state, version=2))
    with pytest.raises(lanechange_mpc.ConfigError, match="environment state"):
        env.set_state({key: value for key, value in state.items() if key != "drivers"})
    env.step(np.zeros(2, np.float32))  # a refused snapshot left the environment as it was


def test_a_snapshot_of_an_environment_configured_otherwise_is_refused_naming_the_field() -> None:
    target = gym.make("LaneChangeMPC-v0").unwrapped
    target.reset(seed=3)
    for options, field in [
        ({"observation": "history"}, "observation.history"),
        ({"agent": "tv"}, "agents[0]"),
        ({"max_episode_steps": 5}, "max_episode_steps"),
    ]:
        source = LaneChangeEnv(**options)
        source.reset(seed=3)
        with pytest.raises(lanechange_mpc.ConfigError, match=re.escape(f"`{field}` differs")):
            target.set_state(source.get_state())
    state = target.get_state()
    del state["_last_reward"]
    with pytest.raises(lanechange_mpc.ConfigError, match="lacks"):
        target.set_state(state)
    vector = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(lanechange_mpc.ConfigError, match="`num_envs` differs"):
        vector.set_state(gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point").get_state())
    # Refused snapshots left the environment as it was: it continues like an untouched twin.
    twin = gym.make("LaneChangeMPC-v0").unwrapped
    twin.reset(seed=3)
    assert_same(target.step(np.zeros(2, np.float32)), twin.step(np.zeros(2, np.float32)), "after refusals")


def test_a_restored_state_takes_the_timing_setting_of_the_environment_it_is_restored_into() -> None:
    timed, plain = LaneChangeEnv(timing_info=True), LaneChangeEnv()
    timed.reset(seed=0)
    plain.reset(seed=0)
    for target, source, expect in [(plain, timed, False), (timed, plain, True)]:
        state = source.get_state()
        for snapshot in (state, pickle.loads(pickle.dumps(state))):
            target.set_state(snapshot)
            info = target.step(np.zeros(2, np.float32))[4]
            assert ("solve_time_us" in info["tv_mpc"]) == expect


def test_a_snapshot_of_another_form_is_refused_naming_both() -> None:
    sb3 = make_vec_env(2)
    sb3.reset()
    vector = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point")
    vector.reset(seed=0)
    with pytest.raises(lanechange_mpc.ConfigError, match="snapshot of a SB3 VecEnv, this is a Gymnasium vector environment"):
        vector.set_state(sb3.get_state())
    # The cores' JSON snapshots, each given to the other kind: named as the binary form's header names them.
    single = gym.make("LaneChangeMPC-v0").unwrapped
    single.reset(seed=0)
    single_json, batch_json = single._open_core().get_state(), vector._open_core().get_state()
    with pytest.raises(lanechange_mpc.ConfigError, match="this is a batch's snapshot, a single environment's is needed"):
        lanechange_mpc._core.AgentEnv.from_state(batch_json, False, [])
    with pytest.raises(lanechange_mpc.ConfigError, match="this is a single environment's snapshot, a batch's is needed"):
        lanechange_mpc._core.BatchEnv.from_state(single_json, False, [])
