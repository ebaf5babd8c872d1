"""RLlib training on one machine or a Ray cluster:
``python -m lanechange_mpc.rllib_train --algo ppo|sac --timesteps T --env-runners K --envs-per-runner M
--eval-episodes E --seed S [--address ADDR] --out DIR``. Trains PPO or SAC with RLlib's new API stack on ``LaneChangeMPC-v0``. The environment is registered with
``ray.tune.registry.register_env`` through :func:`make_rllib_env`, a module-level creator that builds the
Rust environment inside each env runner from a plain config dict (nothing Rust is pickled into Ray's
registry), and every one of the K env runners steps its M sub-environments through the package's native
Rust vector env (:class:`lanechange_mpc.vector.LaneChangeVectorEnv`, RLlib's
``gym_env_vectorize_mode="vector_entry_point"``): one call into Rust per step of all M, no Python copies.
``--address`` joins an existing cluster (``ray.init(address=...)``); otherwise a local Ray uses this
machine's CPUs (or ``--num-cpus``). Writes ``DIR/result.json`` (env steps sampled, env steps/s, the
per-iteration returns, budget, seed, versions, wall times, the command), the RLlib checkpoint
``DIR/checkpoint/``, ``DIR/learning_curve.png``, and - through :mod:`lanechange_mpc.training`'s
evaluation (shared with ``sb3_compare``) - ``DIR/results.csv``/``results.md``/``episodes.json``: the policy restored from the
checkpoint, evaluated deterministically on the baseline evaluation's scenarios next to the MPC baselines.
See ``docs/scale-out.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import lanechange_mpc
from lanechange_mpc import _core
from lanechange_mpc._config import OBSERVATIONS
from lanechange_mpc.training import add_common_arguments, evaluate_and_record, opponent_kwargs, parse_with_resume, plot_learning_curve, positive
from lanechange_mpc.vector import LaneChangeVectorEnv

#: The name of the environment in Ray's registry (see :func:`make_rllib_env`).
RLLIB_ENV = "LaneChangeMPC-rllib-v0"
ALGOS = ("ppo", "sac")
#: Each env runner reserves this many CPUs (its M sub-environments step on its own thread).
CPUS_PER_ENV_RUNNER = 1
#: Where an algorithm checkpoint keeps the trained RLModule (RLlib's component layout).
MODULE_IN_CHECKPOINT = ("learner_group", "learner", "rl_module", "default_policy")


class RunnerSeeding(gym.vector.VectorWrapper):
    """Distinct first episodes for every sub-environment of every env runner.

    RLlib seeds env runner ``k`` with ``seed + k`` (one integer per runner). The native vector env
    would give its sub-environment ``i`` the seed ``(seed + k) + i``, so runners ``k`` and ``k + 1`` would
    share ``M - 1`` sub-environment seeds, and with them the random stream of every later episode. This
    wrapper resets sub-environment ``i`` of the runner seeded ``s`` with ``s * M + i`` instead (runner
    ``k`` of a run seeded 0: ``k*M .. k*M + M - 1``). Nothing else is wrapped: ``step`` goes straight to
    the Rust batch.
    """

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if isinstance(seed, (int, np.integer)):
            seed = [int(seed) * self.num_envs + i for i in range(self.num_envs)]
        return self.env.reset(seed=seed, options=options)


def make_rllib_env(env_config: dict[str, Any]) -> gym.Env | gym.vector.VectorEnv:
    """The creator registered with Ray: ``env_config`` holds the ``gymnasium.make`` keyword arguments of
    ``LaneChangeMPC-v0`` (``agent``, ``action``, ``observation``, ...). RLlib calls it inside each env
    runner; with ``num_envs`` (its vector entry point) it returns the native Rust vector env of that
    many sub-environments, otherwise one ``gymnasium.make`` environment."""
    kwargs = {key: value for key, value in dict(env_config).items() if key != "num_envs"}
    if "num_envs" in env_config:
        return RunnerSeeding(LaneChangeVectorEnv(num_envs=int(env_config["num_envs"]), **kwargs))
    return gym.make(lanechange_mpc.ENV_ID, **kwargs)


def register() -> None:
    """Register :func:`make_rllib_env` as :data:`RLLIB_ENV` (idempotent); needs ``ray.init`` first for a
    cluster, where Ray copies the registry to every node."""
    from ray.tune.registry import register_env

    register_env(RLLIB_ENV, make_rllib_env)


def build_config(algo: str, timesteps: int, env_runners: int, envs_per_runner: int, seed: int, env_config: dict[str, Any]) -> Any:
    """The RLlib ``AlgorithmConfig`` (new API stack). PPO mirrors ``sb3_compare``'s PPO (SB3's defaults:
    separate 64x64 tanh policy and value networks, a state-independent log std, lr 3e-4, GAE lambda
    0.95, clip 0.2, 10 epochs, no KL term, no value-loss clip, gradient norm 0.5; 2048-step batches of
    256-sample minibatches); SAC uses RLlib's defaults with SB3's learning rates (3e-4) and
    ``sb3_compare``'s 1000 steps before learning starts."""
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    if algo == "ppo":
        from ray.rllib.algorithms.ppo import PPOConfig

        batch = max(envs_per_runner * max(env_runners, 1), min(2048, timesteps))
        config = (
            PPOConfig()
            .training(
                lr=3e-4,
                gamma=0.99,
                lambda_=0.95,
                clip_param=0.2,
                num_epochs=10,
                minibatch_size=min(256, batch),
                train_batch_size_per_learner=batch,
                use_kl_loss=False,
                entropy_coeff=0.0,
                vf_loss_coeff=0.5,
                vf_clip_param=1e9,
                grad_clip=0.5,
            )
            # A state-independent log std is a Gaussian's: the meta-actions' categorical has none.
            .rl_module(
                model_config=DefaultModelConfig(
                    fcnet_hiddens=[64, 64],
                    fcnet_activation="tanh",
                    vf_share_layers=False,
                    free_log_std=env_config.get("action", "continuous") != "meta",
                )
            )
        )
    elif algo == "sac":
        from ray.rllib.algorithms.sac import SACConfig

        config = SACConfig().training(
            actor_lr=3e-4,
            critic_lr=3e-4,
            alpha_lr=3e-4,
            num_steps_sampled_before_learning_starts=min(1000, timesteps // 2),
        )
    else:
        raise ValueError(f"invalid algo {algo!r}: expected one of {ALGOS}")
    return (
        config.api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .framework("torch")
        .environment(RLLIB_ENV, env_config=env_config)
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=envs_per_runner,
            gym_env_vectorize_mode="vector_entry_point",
            num_cpus_per_env_runner=CPUS_PER_ENV_RUNNER,
        )
        # A killed or crashed env runner is restarted and sampling goes on (RLlib's env-runner fault
        # tolerance); the learner waits for it instead of failing the run.
        .fault_tolerance(restart_failed_env_runners=True, max_num_env_runner_restarts=100)
        .debugging(seed=seed)
    )


def _iteration_record(result: dict[str, Any], started: float) -> dict[str, Any]:
    runners = result.get("env_runners", {})

    def number(value: Any) -> float | None:
        return float(value) if value is not None and math.isfinite(float(value)) else None

    return {
        "iteration": int(result["training_iteration"]),
        "env_steps_sampled_lifetime": int(runners.get("num_env_steps_sampled_lifetime", 0)),
        "env_steps_sampled": int(runners.get("num_env_steps_sampled", 0)),
        "episode_return_mean": number(runners.get("episode_return_mean")),
        "episode_len_mean": number(runners.get("episode_len_mean")),
        "episodes_completed": int(runners.get("num_episodes", 0)),
        "wall_time_s": time.perf_counter() - started,
    }


def train(
    algo: Any, timesteps: int, log: bool = True, history: list[dict[str, Any]] | None = None, on_iteration: Any = None
) -> tuple[list[dict[str, Any]], float]:
    """Calls ``algo.train()`` until ``timesteps`` env steps are sampled (the last iteration may overshoot
    by up to one batch); returns the per-iteration records and the wall time (sampling + learning).
    ``history`` continues a resumed run (its step counts go on from the last record); ``on_iteration(history)``
    runs after every iteration (checkpoints)."""
    history = list(history or [])
    offset = history[-1]["env_steps_sampled_lifetime"] if history else 0
    started = time.perf_counter()
    while not history or history[-1]["env_steps_sampled_lifetime"] < timesteps:
        record = _iteration_record(algo.train(), started)
        if record["env_steps_sampled_lifetime"] < offset:  # a restored algorithm counts from 0 again
            record["env_steps_sampled_lifetime"] += offset
        history.append(record)
        if log:
            ret = "-" if record["episode_return_mean"] is None else f"{record['episode_return_mean']:.2f}"
            print(
                f"iteration {record['iteration']}: {record['env_steps_sampled_lifetime']} env steps, mean return {ret}, {record['wall_time_s']:.1f} s",
                flush=True,
            )
        if on_iteration is not None:
            on_iteration(history)
    return history, time.perf_counter() - started


#: A run's latest checkpoint (the algorithm) and what resuming it needs (its options, history, wall time).
CHECKPOINT = "checkpoint"
CHECKPOINT_STATE = "checkpoint_state.json"


def _next_multiple(history: list[dict[str, Any]], every: int) -> int:
    """The first multiple of ``every`` env steps after the run's last record."""
    steps = history[-1]["env_steps_sampled_lifetime"] if history else 0
    return (steps // every + 1) * every if every else 0


def save_checkpoint(algo: Any, out: Path, state: dict[str, Any]) -> None:
    """Saves ``algo`` to ``out/checkpoint`` and ``state`` next to it; the previous checkpoint is replaced
    only once the new one is complete, so a kill at any moment leaves one."""
    import shutil

    fresh, old = out / (CHECKPOINT + ".tmp"), out / (CHECKPOINT + ".old")
    shutil.rmtree(fresh, ignore_errors=True)
    algo.save_to_path(str(fresh.resolve()))
    if (out / CHECKPOINT).exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(out / CHECKPOINT, old)
    os.replace(fresh, out / CHECKPOINT)
    shutil.rmtree(old, ignore_errors=True)
    (out / (CHECKPOINT_STATE + ".tmp")).write_text(json.dumps(state, indent=2))
    os.replace(out / (CHECKPOINT_STATE + ".tmp"), out / CHECKPOINT_STATE)


def runner_envs(algo: Any) -> list[str]:
    """What every sampling env runner steps: the class of its unwrapped env and its number of sub-envs
    (``lanechange_mpc.vector.LaneChangeVectorEnv x M`` when the native Rust vector env is in use)."""
    remote = algo.env_runner_group.num_remote_env_runners() > 0
    return algo.env_runner_group.foreach_env_runner(_describe_env, local_env_runner=not remote)


def _describe_env(runner: Any) -> str:
    env = runner.env.unwrapped
    return f"{type(env).__module__}.{type(env).__qualname__} x {runner.env.num_envs}"


def sampling_throughput(algo: Any, steps_per_runner: int, repeats: int = 3) -> dict[str, Any]:
    """Sampling alone, measured from the driver: every env runner samples ``steps_per_runner`` env steps
    with the current policy (exploring), all at once, as in a training iteration but without the learner
    (RLlib's own sampling timer is an exponential average, not a per-iteration time); ``repeats`` times,
    the median reported (other jobs on the machine make single measurements noisy)."""

    def sample(runner: Any) -> int:
        return sum(len(episode) for episode in runner.sample(num_timesteps=steps_per_runner, explore=True))

    remote = algo.env_runner_group.num_remote_env_runners() > 0
    runs = []
    for _ in range(repeats):
        started = time.perf_counter()
        counts = algo.env_runner_group.foreach_env_runner(sample, local_env_runner=not remote)
        wall = time.perf_counter() - started
        runs.append({"env_steps": int(sum(counts)), "wall_time_s": wall, "env_steps_per_s": sum(counts) / wall})
    return {"steps_per_runner": steps_per_runner, "repeats": runs, "env_steps_per_s": float(np.median([r["env_steps_per_s"] for r in runs]))}


class RLModulePolicy:
    """A trained RLModule behind SB3's ``predict(obs, deterministic)`` interface, so that
    :func:`lanechange_mpc.training.evaluate_agent` evaluates it. The deterministic action is the mode
    of the module's inference distribution, mapped onto the action space as RLlib's module-to-env
    connector does (``unsquash_action``: ``[-1, 1]`` onto the bounds, then clipped); a meta-action (a
    ``Discrete`` space) is the most likely index."""

    def __init__(self, module: Any, action_space: gym.spaces.Box | gym.spaces.Discrete) -> None:
        import torch

        self.module, self.action_space, self._torch = module, action_space, torch
        self._dist = module.get_inference_action_dist_cls()
        module.eval()

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        from ray.rllib.core.columns import Columns
        from ray.rllib.utils.spaces.space_utils import unsquash_action

        torch = self._torch
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.as_tensor(np.asarray(obs, dtype=np.float32)[None])})
            dist = self._dist.from_logits(out[Columns.ACTION_DIST_INPUTS])
            action = (dist.to_deterministic() if deterministic else dist).sample()[0].numpy()
        if isinstance(self.action_space, gym.spaces.Discrete):
            return np.asarray(action, dtype=np.int64), None
        return np.asarray(unsquash_action(action, self.action_space), dtype=np.float32), None


def policy_from_checkpoint(checkpoint: Path) -> RLModulePolicy:
    """The trained policy of an algorithm checkpoint (its RLModule alone: no Ray, no env runners)."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    module = RLModule.from_checkpoint(str(Path(checkpoint).resolve().joinpath(*MODULE_IN_CHECKPOINT)))
    return RLModulePolicy(module, module.action_space)


def restore_algorithm(checkpoint: Path) -> Any:
    """``Algorithm.from_checkpoint`` of a run's checkpoint in the current Ray session (the env is
    registered first: a new session's registry does not have it); the algorithm continues training
    where the run stopped."""
    from ray.rllib.algorithms.algorithm import Algorithm

    register()
    return Algorithm.from_checkpoint(str(Path(checkpoint).resolve()))


#: Seconds to wait for a cluster's head node before giving up (Ray itself retries forever).
CONNECT_TIMEOUT_S = 10.0


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fails with a clear ``SystemExit`` unless ``HOST:PORT`` accepts a TCP connection within
    ``timeout_s``; ``auto`` and ``ray://`` addresses are left to Ray."""
    import socket

    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise SystemExit(f"--address {address!r}: expected HOST:PORT (e.g. 10.0.0.2:6379), 'auto' or a ray:// URL")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise SystemExit(
            f"--address {address}: no Ray head node reachable within {timeout_s:.0f} s ({e}); start one with `ray start --head --port={port}`"
        ) from e


def env_config_of(args: argparse.Namespace) -> dict[str, Any]:
    """The ``gymnasium.make`` keywords of the training environments: the agent's vehicle, action and
    observation, the other vehicle's driver and the EV MPC preset."""
    return {"agent": args.agent, "action": args.action, **_evaluation_kwargs(args)}


def _evaluation_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {"observation": args.observation, **opponent_kwargs(args)}


def parse_args(argv: list[str] | None) -> tuple[argparse.Namespace, argparse.ArgumentParser]:
    """The command line, checked (bad values stop with an argparse error before Ray starts)."""
    parser = argparse.ArgumentParser(
        description="RLlib training (PPO or SAC, new API stack) on LaneChangeMPC-v0, on one machine or a Ray cluster, "
        "evaluated next to the MPC baselines. See docs/scale-out.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--algo", choices=ALGOS, help="required unless --resume")
    parser.add_argument("--timesteps", type=positive(1), default=100_000, help="env steps to sample (whole iterations)")
    parser.add_argument("--env-runners", type=positive(0), default=1, help="RLlib env runners (0: sample in the driver)")
    parser.add_argument("--envs-per-runner", type=positive(1), default=8, help="native Rust sub-environments per env runner")
    parser.add_argument("--action", choices=["continuous", "meta"], default="continuous", help="the agent's action interface (meta: PPO only)")
    parser.add_argument("--observation", choices=OBSERVATIONS, default="kinematics", help="the agent's observation")
    parser.add_argument("--address", default=None, help="join this Ray cluster (e.g. auto or HEAD:6379) instead of starting a local Ray")
    parser.add_argument(
        "--sampling-steps",
        type=positive(0),
        default=2048,
        help="env steps per env runner of the sampling-only throughput measurement after training, 3 times (0: skip)",
    )
    parser.add_argument("--num-cpus", type=positive(1), default=None, help="CPUs of the local Ray (default: this machine's); not with --address")
    add_common_arguments(parser, checkpoint_every=20_000)
    args = parse_with_resume(parser, argv, CHECKPOINT_STATE)
    if args.resume is not None and not (args.out / CHECKPOINT).exists():
        parser.error(f"argument --resume: no checkpoint in {args.out}")
    if args.envs_per_runner > _core.MAX_NUM_ENVS:
        parser.error(f"argument --envs-per-runner: at most {_core.MAX_NUM_ENVS}, got {args.envs_per_runner}")
    # RLlib seeds numpy's global generator with seed + runner index (< 2**32); see RunnerSeeding.
    if args.seed + args.env_runners >= 2**31:
        parser.error(f"argument --seed: at most {2**31 - 1 - args.env_runners} with {args.env_runners} env runners, got {args.seed}")
    if args.action == "meta" and args.algo != "ppo":
        parser.error(f"argument --action: meta-actions are discrete; {args.algo} needs continuous actions")
    if args.address is not None and args.num_cpus is not None:
        parser.error("argument --num-cpus: only for a local Ray; a cluster (--address) has its own CPUs")
    if args.address is None:
        cpus = args.num_cpus or os.cpu_count() or 1
        if args.env_runners * CPUS_PER_ENV_RUNNER > cpus:
            parser.error(
                f"argument --env-runners: {args.env_runners} env runners need {args.env_runners * CPUS_PER_ENV_RUNNER} CPUs, the local Ray has {cpus}"
            )
    return args, parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args, parser = parse_args(argv)
    import ray
    import torch

    load_before = os.getloadavg()[0]
    started_ray = not ray.is_initialized()
    if started_ray:
        if args.address is not None:
            check_reachable(args.address)
            ray.init(address=args.address, log_to_driver=False)
        else:
            # address="local": a new Ray of our own, even where `ray start` left a cluster running.
            ray.init(address="local", num_cpus=args.num_cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False)
    try:
        cluster_cpus = ray.cluster_resources().get("CPU", 0)
        if args.env_runners * CPUS_PER_ENV_RUNNER > cluster_cpus:
            parser.error(
                f"argument --env-runners: {args.env_runners} env runners need {args.env_runners * CPUS_PER_ENV_RUNNER} CPUs, the Ray cluster has {cluster_cpus:g}"
            )
        args.out.mkdir(parents=True, exist_ok=True)
        # Small networks: more learner threads only contend with the env runners (as in sb3_compare).
        torch.set_num_threads(1)
        register()
        env_config = env_config_of(args)
        config = build_config(args.algo, args.timesteps, args.env_runners, args.envs_per_runner, args.seed, env_config)
        setup_started = time.perf_counter()
        algo = config.build_algo()
        state: dict[str, Any] = {"argv": args.argv, "history": [], "train_wall_time_s": 0.0, "resumed_at": []}
        if args.resume is not None:
            state = json.loads((args.out / CHECKPOINT_STATE).read_text())
            algo.restore_from_path(str((args.out / CHECKPOINT).resolve()))
            state["resumed_at"].append(state["history"][-1]["env_steps_sampled_lifetime"] if state["history"] else 0)
        setup_wall = time.perf_counter() - setup_started
        envs = runner_envs(algo)
        wall_before = state["train_wall_time_s"]
        segment_started = time.perf_counter()

        def checkpoint_when_due(history: list[dict[str, Any]]) -> None:
            # Due when the run has passed a multiple of --checkpoint-every since the last record saved.
            steps = history[-1]["env_steps_sampled_lifetime"]
            saved = state["history"]
            if args.checkpoint_every and steps >= _next_multiple(saved, args.checkpoint_every) and steps < args.timesteps:
                state["history"] = list(history)
                save_checkpoint(algo, args.out, dict(state, train_wall_time_s=wall_before + time.perf_counter() - segment_started))

        history, segment_wall = train(algo, args.timesteps, history=state["history"], on_iteration=checkpoint_when_due)
        train_wall = wall_before + segment_wall
        load_after = os.getloadavg()[0]
        checkpoint = args.out / CHECKPOINT
        save_checkpoint(algo, args.out, dict(state, history=history, train_wall_time_s=train_wall))
        sampling = sampling_throughput(algo, args.sampling_steps) if args.sampling_steps else None
        algo.stop()
    finally:
        if started_ray:
            ray.shutdown()

    finished = [h for h in history if h["episode_return_mean"] is not None]
    plot_learning_curve(
        [h["env_steps_sampled_lifetime"] for h in finished],
        [h["episode_return_mean"] for h in finished],
        [h["episode_len_mean"] for h in finished],
        args.out,
        f"RLlib {args.algo.upper()} on LaneChangeMPC-v0 ({args.env_runners} x {args.envs_per_runner} envs, seed {args.seed})",
    )
    steps = history[-1]["env_steps_sampled_lifetime"]
    returns = [h["episode_return_mean"] for h in finished]
    result = {
        "command": ["python", "-m", "lanechange_mpc.rllib_train", *args.argv],
        "algo": args.algo,
        "agent": args.agent,
        "budget_timesteps": args.timesteps,
        "resumed_at": state["resumed_at"],
        "seed": args.seed,
        "env_runners": args.env_runners,
        "envs_per_runner": args.envs_per_runner,
        "vectorization": "native Rust vector env per env runner (gym_env_vectorize_mode=vector_entry_point)",
        "runner_envs": envs,
        "address": args.address,
        "cluster_cpus": cluster_cpus,
        "env_steps_sampled": steps,
        # Training throughput: env steps sampled / wall time of all train() calls (sampling + learning).
        "env_steps_per_s": steps / train_wall,
        # Sampling alone, after training (sampling_throughput); null with --sampling-steps 0.
        "sampling": sampling,
        "iterations": history,
        "episode_return_first": returns[0] if returns else None,
        "episode_return_last": returns[-1] if returns else None,
        "setup_wall_time_s": setup_wall,
        "train_wall_time_s": train_wall,
        "checkpoint": CHECKPOINT,
        # This machine's 1-minute load average before and after training (other jobs share its CPUs).
        "load_average_1m": [load_before, load_after],
        "versions": {"ray": ray.__version__},
    }
    name = f"rllib_{args.algo}_{args.agent}"
    result = evaluate_and_record(policy_from_checkpoint(checkpoint), name, args, _evaluation_kwargs(args), args.action, "result.json", result)
    print(f"{name}: {steps} env steps in {train_wall:.1f} s ({steps / train_wall:.0f} steps/s); wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
