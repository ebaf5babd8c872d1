"""RLlib training (``lanechange_mpc.rllib_train``) end to end on a local Ray with 2 CPUs and one env
runner at a tiny budget: the env runners step the native Rust vector env with distinct seeds, the run
writes every documented file and key, the checkpoint restores (``Algorithm.from_checkpoint``) to the same
policy and keeps training, the restored policy evaluates to the recorded metrics, SAC runs too, and bad
command lines stop with argparse errors before Ray starts."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import ray
from conftest import kill_when_written

import lanechange_mpc
from lanechange_mpc import rllib_train
from lanechange_mpc.env import LaneChangeEnv
from lanechange_mpc.training import evaluate_agent
from lanechange_mpc.vector import LaneChangeVectorEnv

RESULT_KEYS = {
    "command",
    "algo",
    "agent",
    "budget_timesteps",
    "resumed_at",
    "seed",
    "env_runners",
    "envs_per_runner",
    "vectorization",
    "runner_envs",
    "address",
    "cluster_cpus",
    "env_steps_sampled",
    "env_steps_per_s",
    "sampling",
    "iterations",
    "episode_return_first",
    "episode_return_last",
    "setup_wall_time_s",
    "train_wall_time_s",
    "eval_wall_time_s",
    "eval_episodes",
    "eval_seeds",
    "checkpoint",
    "load_average_1m",
    "versions",
    "summaries",
}
ITERATION_KEYS = {
    "iteration",
    "env_steps_sampled_lifetime",
    "env_steps_sampled",
    "episode_return_mean",
    "episode_len_mean",
    "episodes_completed",
    "wall_time_s",
}
BASELINES = ["gru_mpc", "cv_mpc", "oracle_mpc", "mpc", "game_mpc", "gru_mpc_defensive"]
PPO_ARGS = [
    "--algo",
    "ppo",
    "--timesteps",
    "256",
    "--env-runners",
    "1",
    "--envs-per-runner",
    "2",
    "--eval-episodes",
    "1",
    "--seed",
    "3",
    "--num-cpus",
    "2",
    "--sampling-steps",
    "64",
]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """The CLI's own path: it starts a local Ray (2 CPUs), trains, checkpoints, stops Ray, evaluates."""
    assert not ray.is_initialized()
    out = tmp_path_factory.mktemp("rllib_ppo")
    result = rllib_train.main([*PPO_ARGS, "--out", str(out)])
    assert not ray.is_initialized(), "the run shuts down the Ray it started"
    return result, out


@pytest.fixture(scope="module")
def ray_session(ppo_run: tuple[dict, Path]):
    """A local Ray for restoring checkpoints and for runs that join a running Ray."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ppo_run_writes_every_documented_file_and_key(ppo_run: tuple[dict, Path]) -> None:
    result, out = ppo_run
    recorded = json.loads((out / "result.json").read_text())
    assert set(recorded) == RESULT_KEYS
    assert recorded["budget_timesteps"] == 256 and recorded["seed"] == 3 and recorded["algo"] == "ppo"
    assert recorded["env_steps_sampled"] >= 256 and recorded["env_steps_per_s"] > 0
    assert recorded["runner_envs"] == ["lanechange_mpc.vector.LaneChangeVectorEnv x 2"], "each runner steps the native Rust vector env"
    assert len(recorded["sampling"]["repeats"]) == 3 and all(r["env_steps"] >= 64 for r in recorded["sampling"]["repeats"])
    assert recorded["sampling"]["env_steps_per_s"] > 0
    assert recorded["iterations"] and all(set(it) == ITERATION_KEYS for it in recorded["iterations"])
    assert recorded["iterations"][-1]["env_steps_sampled_lifetime"] == recorded["env_steps_sampled"]
    assert recorded["episode_return_first"] is not None, "random early policies end episodes quickly"
    assert set(recorded["versions"]) == {"ray", "gymnasium", "torch", "numpy", "lanechange_mpc"}
    assert recorded["versions"]["ray"] == ray.__version__ and recorded["versions"]["gymnasium"] == gym.__version__
    assert recorded["command"][:3] == ["python", "-m", "lanechange_mpc.rllib_train"] and "--timesteps" in recorded["command"]
    assert (out / recorded["checkpoint"] / "rllib_checkpoint.json").is_file()
    for name in ["learning_curve.png", "results.md", "episodes.json", "distributions.png"]:
        assert (out / name).stat().st_size > 0, name
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["driver"] for r in rows] == ["rllib_ppo_ev", *BASELINES]
    assert all(r["episodes"] == "2" for r in rows), "1 seeded episode + the paper scenario, the same for every driver"
    assert result["summaries"][0]["driver"] == "rllib_ppo_ev"


def test_creator_gives_the_native_vector_env_with_distinct_seeds_per_runner() -> None:
    env = rllib_train.make_rllib_env({"num_envs": 3, "agent": "ev"})
    assert isinstance(env.unwrapped, LaneChangeVectorEnv) and env.num_envs == 3
    obs, _ = env.reset(seed=5)
    single = gym.make(lanechange_mpc.ENV_ID)
    for i in range(3):
        np.testing.assert_array_equal(obs[i], single.reset(seed=5 * 3 + i)[0])
    # Runner seeds s and s + 1 (RLlib's seed + worker index) share no sub-environment seed.
    other, _ = rllib_train.make_rllib_env({"num_envs": 3}).reset(seed=6)
    assert not any(np.array_equal(a, b) for a in obs for b in other)
    assert isinstance(rllib_train.make_rllib_env({}).unwrapped, LaneChangeEnv)
    # Ray's registry holds the creator by reference: its pickle names the function, no Rust object.
    payload = ray.cloudpickle.dumps(rllib_train.make_rllib_env)
    assert len(payload) < 200 and b"make_rllib_env" in payload


def test_checkpoint_restores_the_policy_and_keeps_training(ppo_run: tuple[dict, Path], ray_session: None) -> None:
    result, out = ppo_run
    checkpoint = out / "checkpoint"
    algo = rllib_train.restore_algorithm(checkpoint)
    try:
        restored = rllib_train.RLModulePolicy(algo.get_module(), algo.get_module().action_space)
        saved = rllib_train.policy_from_checkpoint(checkpoint)
        obs = gym.make(lanechange_mpc.ENV_ID).observation_space.sample()
        np.testing.assert_array_equal(restored.predict(obs)[0], saved.predict(obs)[0])
        # The restored policy drives the recorded evaluation episodes (deterministic) exactly again.
        episodes = json.loads((out / "episodes.json").read_text())
        name, metrics = episodes[0]
        assert name == "rllib_ppo_ev"
        again = evaluate_agent(restored, "ev", [0])
        assert [m["min_distance_m"] for m in again] == [m["min_distance_m"] for m in metrics]
        history, _ = rllib_train.train(algo, result["env_steps_sampled"] + 1, log=False)
        assert history[-1]["env_steps_sampled_lifetime"] > result["env_steps_sampled"], "the lifetime counter continues"
    finally:
        algo.stop()


def test_sac_runs_in_a_running_ray_with_a_relative_out(ray_session: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = rllib_train.main(
        [
            "--algo",
            "sac",
            "--timesteps",
            "64",
            "--env-runners",
            "1",
            "--envs-per-runner",
            "2",
            "--eval-episodes",
            "0",
            "--seed",
            "1",
            "--sampling-steps",
            "0",
            "--out",
            "sac",
        ]
    )
    assert ray.is_initialized(), "a Ray the run did not start stays up"
    assert result["env_steps_sampled"] >= 64 and result["sampling"] is None and result["eval_seeds"] == []
    assert [s["driver"] for s in result["summaries"]] == ["rllib_sac_ev", *BASELINES]
    action, _ = rllib_train.policy_from_checkpoint(tmp_path / "sac" / "checkpoint").predict(np.zeros(8, np.float32))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "dqn"], "invalid choice"),
        (["--algo", "ppo", "--timesteps", "0"], "--timesteps: must be at least 1"),
        (["--algo", "ppo", "--timesteps", "ten"], "--timesteps: expected an integer"),
        (["--algo", "ppo", "--envs-per-runner", "0"], "--envs-per-runner: must be at least 1"),
        (["--algo", "ppo", "--envs-per-runner", "100000"], "--envs-per-runner: at most"),
        (["--algo", "ppo", "--env-runners", "3", "--num-cpus", "2"], "3 env runners need 3 CPUs, the local Ray has 2"),
        (["--algo", "ppo", "--address", "auto", "--num-cpus", "2"], "--num-cpus: only for a local Ray"),
        (["--algo", "ppo", "--seed", "-1"], "--seed: must be at least 0"),
        (["--algo", "ppo", "--seed", str(2**31)], "--seed: at most"),
        # A driver for the agent's own vehicle would be dropped without a word.
        (["--algo", "ppo", "--ev-driver", "game_mpc"], "--ev-driver: the agent drives the EV; --tv-driver chooses"),
        (["--algo", "ppo", "--agent", "tv", "--tv-driver", "reactive_mpc"], "--tv-driver: the agent drives the TV; --ev-driver"),
    ],
)
def test_bad_command_lines_stop_with_a_clear_error(args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ray_was_up = ray.is_initialized()
    with pytest.raises(SystemExit) as exit_info:
        rllib_train.main([*args, "--out", str(tmp_path / "never")])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "never").exists() and ray.is_initialized() == ray_was_up, "nothing written, no Ray started"


def test_an_unreachable_cluster_address_fails_fast_with_a_clear_message() -> None:
    from lanechange_mpc.rllib_train import check_reachable

    with pytest.raises(SystemExit, match="no Ray head node reachable within 1 s"):
        check_reachable("127.0.0.1:9", timeout_s=1.0)  # port 9 (discard): nothing listens here
    with pytest.raises(SystemExit, match="HOST:PORT"):
        check_reachable("nowhere")
    check_reachable("auto")  # left to Ray


def test_a_killed_env_runner_is_restarted_and_training_reaches_its_budget(ray_session: None) -> None:
    import os
    import signal
    import time

    rllib_train.register()
    algo = rllib_train.build_config("ppo", 512, 1, 2, 0, {"agent": "ev", "action": "continuous"}).build_algo()
    try:
        first, _ = rllib_train.train(algo, 1, log=False)
        (pid,) = algo.env_runner_group.foreach_env_runner(lambda runner: os.getpid(), local_env_runner=False)
        os.kill(pid, signal.SIGKILL)
        history, _ = rllib_train.train(algo, 512, log=False, history=first)
        assert history[-1]["env_steps_sampled_lifetime"] >= 512
        restarted: list[int] = []
        for _ in range(120):  # the restarted runner rejoins the group once a health probe has seen it
            algo.env_runner_group.probe_unhealthy_env_runners()
            restarted = algo.env_runner_group.foreach_env_runner(lambda runner: os.getpid(), local_env_runner=False)
            if restarted:
                break
            time.sleep(0.5)
        assert restarted and restarted[0] != pid, "a new env-runner process took over"
    finally:
        algo.stop()


def test_a_killed_run_resumes_from_its_checkpoint_to_its_budget(tmp_path: Path) -> None:
    import sys

    out = tmp_path / "run"
    argv = ["--algo", "ppo", "--timesteps", "4096", "--env-runners", "1", "--envs-per-runner", "2", "--eval-episodes", "1"]
    argv += ["--num-cpus", "2", "--sampling-steps", "0", "--checkpoint-every", "256", "--out", str(out)]
    state = out / rllib_train.CHECKPOINT_STATE
    kill_when_written([sys.executable, "-m", "lanechange_mpc.rllib_train", *argv], state)
    killed_at = json.loads(state.read_text())["history"][-1]["env_steps_sampled_lifetime"]
    assert 0 < killed_at < 4096 and not (out / "result.json").exists()
    was_up = ray.is_initialized()
    if was_up:
        ray.shutdown()
    try:
        result = rllib_train.main(["--resume", str(out)])
    finally:
        if was_up:
            ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    assert result["resumed_at"] == [killed_at] and result["env_steps_sampled"] >= 4096
    steps = [h["env_steps_sampled_lifetime"] for h in result["iterations"]]
    assert steps == sorted(steps) and steps[0] <= killed_at < steps[-1], "one learning curve across the kill"
    assert result["command"][3:] == argv


def test_ppo_trains_on_meta_actions(ray_session: None) -> None:
    # Its categorical policy builds without the state-independent log std, an option of Gaussian policies only.
    rllib_train.register()
    algo = rllib_train.build_config("ppo", 256, 0, 2, 0, {"agent": "ev", "action": "meta"}).build_algo()
    try:
        history, _ = rllib_train.train(algo, 256, log=False)
        assert history[-1]["env_steps_sampled_lifetime"] >= 256
    finally:
        algo.stop()
