"""stable-baselines3 against the MPC baselines:
``python -m lanechange_mpc.sb3_compare --algo ppo|sac|dqn --timesteps T --seed S --out DIR [--agent ev|tv]
[--ev-driver NAME] [--tv-driver NAME] [--ev-mpc PRESET] [--checkpoint-every STEPS]``, or
``--resume DIR`` to continue a killed run from its last checkpoint to the same budget (one learning curve,
one run record).

The other vehicle is driven by ``--tv-driver`` (a learned EV; default the paper's TV-MPC, e.g.
``reactive_mpc`` for a TV that reacts) or ``--ev-driver`` (a learned TV; default the GRU-MPC EV): a PPO TV
trained against an EV driver is a red team that looks for that EV's weaknesses (docs/interaction.md).

Trains PPO (on the native Rust ``VecEnv``) or SAC on ``LaneChangeMPC-v0``, logs the learning curve
(``progress.csv``; TensorBoard too when installed), saves ``model.zip``, evaluates the agent on exactly the
scenarios of the baseline evaluation (seeds ``eval_seed ..`` plus the paper scenario) with the same metrics,
and writes one table with the RL agent next to the MPC baselines (``results.csv``/``results.md``), the
learning-curve plot and ``run.json`` (budget, seeds, wall times, versions).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from lanechange_mpc.training import (
    add_common_arguments,
    evaluate_and_record,
    evaluation_env,
    opponent_kwargs,
    parse_with_resume,
    plot_learning_curve,
    positive,
)

#: The action interface each algorithm learns on.
ACTION_OF = {"ppo": "continuous", "sac": "continuous", "dqn": "meta"}


#: Where a run keeps its latest checkpoint (model, replay buffer, state), inside its output folder.
CHECKPOINT_FOLDER = "checkpoint"


def train(
    algo: str,
    timesteps: int,
    seed: int,
    out: Path,
    agent: str,
    n_envs: int,
    env_kwargs: dict[str, Any] | None = None,
    checkpoint_every: int = 0,
    resume: bool = False,
    argv: list[str] | None = None,
) -> tuple[Any, float, list[int]]:
    """Trains ``algo`` on ``agent``'s vehicle for ``timesteps`` env steps in total; ``env_kwargs`` are
    further ``gymnasium.make`` keywords (the other vehicle's driver, ``sim_config``). Every
    ``checkpoint_every`` env steps (0: never) the model, the replay buffer and the run's ``argv`` go to
    ``out/checkpoint/``; ``resume`` continues from there to the same total, appending to the learning
    curve. Returns the model, the training wall time (summed over the segments) and the steps at which
    the run was resumed."""
    import torch
    from stable_baselines3 import DQN, PPO, SAC
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor

    from lanechange_mpc.sb3 import make_vec_env

    torch.set_num_threads(1)  # small networks: more threads only contend with the Rust environments
    kw = env_kwargs or {}
    classes = {"ppo": PPO, "sac": SAC, "dqn": DQN}
    if algo not in classes:
        raise ValueError(f"invalid --algo {algo!r}: expected one of {sorted(ACTION_OF)}")
    formats = ["csv"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        pass
    action = {"action": ACTION_OF[algo]} if algo == "dqn" else {}
    env = VecMonitor(make_vec_env(1 if algo == "sac" else n_envs, agent=agent, **action, **kw))
    folder = out / CHECKPOINT_FOLDER
    state: dict[str, Any] = {"argv": argv or [], "train_wall_time_s": 0.0, "resumed_at": []}
    if resume:
        state = json.loads((folder / "checkpoint.json").read_text())
        model = classes[algo].load(folder / "model_checkpoint.zip", env=env, device="cpu")
        if (folder / "replay_buffer_checkpoint.pkl").exists():
            model.load_replay_buffer(folder / "replay_buffer_checkpoint.pkl")
        state["resumed_at"].append(int(model.num_timesteps))
        _keep_progress_until(out, model.num_timesteps)
    elif algo == "ppo":
        model = ppo_model(env, seed, n_envs)
    elif algo == "sac":
        model = SAC("MlpPolicy", env, learning_starts=1000, seed=seed, device="cpu", verbose=0)
    else:
        # A discrete learner on the MPC-backed meta-actions (its choices are executed by the vehicle's
        # own GRU-MPC, safety constraint on).
        model = DQN("MlpPolicy", env, learning_starts=1000, train_freq=4, exploration_fraction=0.3, seed=seed, device="cpu", verbose=0)
    # A resumed segment draws new episodes (seed + number of resumptions) rather than replaying the first
    # segment's.
    env.seed(seed + len(state["resumed_at"]))
    model.set_logger(configure(str(out), formats))
    callback = _checkpointer(folder, checkpoint_every, state) if checkpoint_every > 0 else None
    started = time.perf_counter()
    remaining = max(0, timesteps - int(model.num_timesteps))
    model.learn(total_timesteps=remaining, reset_num_timesteps=not resume, callback=callback, progress_bar=_has_progress_bar())
    wall = state["train_wall_time_s"] + time.perf_counter() - started
    _merge_progress(out)
    model.save(out / "model.zip")
    return model, wall, list(state["resumed_at"])


def ppo_model(env: Any, seed: int, n_envs: int) -> Any:
    """The PPO learner of every run here: SB3's defaults, with rollouts of about 2048 steps over the
    ``n_envs`` environments and minibatches of 256."""
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, n_steps=max(64, 2048 // n_envs), batch_size=256, seed=seed, device="cpu", verbose=0)


def _checkpointer(folder: Path, every: int, state: dict[str, Any]) -> Any:
    """An SB3 callback that writes a checkpoint each time the run passes a multiple of ``every`` env
    steps: each file is written aside and renamed, the state file last, so a kill at any moment leaves
    the previous checkpoint or the new one, never half of one."""
    import os

    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        def _on_training_start(self) -> None:
            self._started = time.perf_counter()
            self._wall_before = state["train_wall_time_s"]
            self._next = (self.num_timesteps // every + 1) * every

        def _on_step(self) -> bool:
            if self.num_timesteps < self._next:
                return True
            self._next = (self.num_timesteps // every + 1) * every
            folder.mkdir(parents=True, exist_ok=True)
            self.model.save(folder / "model_checkpoint.tmp.zip")
            os.replace(folder / "model_checkpoint.tmp.zip", folder / "model_checkpoint.zip")
            if hasattr(self.model, "replay_buffer"):
                self.model.save_replay_buffer(folder / "replay_buffer_checkpoint.tmp.pkl")
                os.replace(folder / "replay_buffer_checkpoint.tmp.pkl", folder / "replay_buffer_checkpoint.pkl")
            record = dict(state, num_timesteps=int(self.num_timesteps), train_wall_time_s=self._wall_before + time.perf_counter() - self._started)
            (folder / "checkpoint.tmp.json").write_text(json.dumps(record, indent=2))
            os.replace(folder / "checkpoint.tmp.json", folder / "checkpoint.json")
            return True

    return Checkpoint()


#: The learning-curve rows of a run's earlier segments while a resumed segment writes ``progress.csv``.
_EARLIER_PROGRESS = "progress_before_resume.csv"


def _read_rows(path: Path) -> list[dict[str, str]]:
    import csv

    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _keep_progress_until(out: Path, steps: int) -> None:
    """Keeps the learning-curve rows up to the checkpoint at ``steps`` aside (the killed segment may have
    logged past it) for :func:`_merge_progress`."""
    rows = _read_rows(out / _EARLIER_PROGRESS) + _read_rows(out / "progress.csv")
    kept = [r for r in rows if r.get("time/total_timesteps") and float(r["time/total_timesteps"]) <= steps]
    _write_rows(out / _EARLIER_PROGRESS, kept)


def _merge_progress(out: Path) -> None:
    """One ``progress.csv`` for the whole run: the earlier segments' rows, then this segment's."""
    earlier = out / _EARLIER_PROGRESS
    if earlier.exists():
        _write_rows(out / "progress.csv", _read_rows(earlier) + _read_rows(out / "progress.csv"))
        earlier.unlink()


def _write_rows(path: Path, rows: list[dict[str, str]]) -> None:
    import csv

    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def _has_progress_bar() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(
        description="stable-baselines3 (PPO, SAC or DQN) trained on LaneChangeMPC-v0 and evaluated next to the MPC baselines.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--algo", choices=sorted(ACTION_OF), help="required unless --resume")
    parser.add_argument("--timesteps", type=positive(1), default=200_000)
    parser.add_argument("--n-envs", type=positive(1), default=8, help="native vectorised environments of PPO and DQN")
    add_common_arguments(parser, checkpoint_every=20_000)
    args = parse_with_resume(parser, argv, f"{CHECKPOINT_FOLDER}/checkpoint.json")
    env_kwargs = opponent_kwargs(args)
    try:  # a bad driver or preset is a usage error, found before any training
        evaluation_env(args.agent, ACTION_OF[args.algo], env_kwargs).close()
    except ValueError as e:
        parser.error(str(e))
    args.out.mkdir(parents=True, exist_ok=True)

    model, train_wall, resumed_at = train(
        args.algo, args.timesteps, args.seed, args.out, args.agent, args.n_envs, env_kwargs, args.checkpoint_every, args.resume is not None, args.argv
    )
    _plot_progress(args.out, f"{args.algo.upper()} on LaneChangeMPC-v0 (agent {args.agent}, seed {args.seed})")
    import stable_baselines3

    name = f"{args.algo}_{args.agent}"
    run = {
        "algo": args.algo,
        "agent": args.agent,
        "opponent": {k: v for k, v in env_kwargs.items() if k.endswith("_driver")},
        "sim_config": env_kwargs.get("sim_config"),
        "timesteps": args.timesteps,
        "trained_timesteps": int(model.num_timesteps),
        "resumed_at": resumed_at,
        "seed": args.seed,
        "n_envs": 1 if args.algo == "sac" else args.n_envs,
        "action": ACTION_OF[args.algo],
        "train_wall_time_s": train_wall,
        "versions": {"stable_baselines3": stable_baselines3.__version__},
    }
    run = evaluate_and_record(model, name, args, env_kwargs, ACTION_OF[args.algo], "run.json", run)
    # SB3 trains whole rollouts, so it may take more steps than the budget asked for.
    print(f"{name}: trained {run['trained_timesteps']} steps (budget {args.timesteps}) in {train_wall:.0f} s; wrote {args.out}")
    return run


def _plot_progress(out: Path, title: str) -> None:
    """The learning curve of SB3's ``progress.csv`` (rows with a finished episode)."""
    rows = [r for r in _read_rows(out / "progress.csv") if r.get("rollout/ep_rew_mean")]

    def column(key: str) -> list[float]:
        return [float(r[key]) for r in rows]

    plot_learning_curve(column("time/total_timesteps"), column("rollout/ep_rew_mean"), column("rollout/ep_len_mean"), out, title)


if __name__ == "__main__":
    main()
