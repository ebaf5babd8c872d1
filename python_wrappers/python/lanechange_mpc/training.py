"""What the training commands (:mod:`lanechange_mpc.sb3_compare`, :mod:`lanechange_mpc.rllib_train`)
share: their common command-line options and ``--resume``, the training environments' keywords, the
learned agent's evaluation on the baseline evaluation's scenarios next to the MPC baselines, the run
record and the learning-curve plot. Any policy with SB3's ``predict(obs, deterministic)`` can be
evaluated here."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import lanechange_mpc
from lanechange_mpc._core import DEFAULT_EPISODE_STEPS
from lanechange_mpc.env import LaneChangeEnv
from lanechange_mpc.evaluate import BASELINES, evaluate_drivers, terminal_table, write_results
from lanechange_mpc.policy_memory import PolicyMemory


def positive(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer of at least ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


def add_common_arguments(parser: argparse.ArgumentParser, checkpoint_every: int) -> None:
    """The options every training command has: seeds, the agent's vehicle and its opponent, the
    evaluation, the output folder and checkpoints (``checkpoint_every`` env steps by default)."""
    parser.add_argument("--seed", type=positive(0), default=0)
    parser.add_argument("--agent", choices=["ev", "tv"], default="ev", help="the vehicle the RL agent drives")
    parser.add_argument("--ev-driver", default=None, help="the EV's driver when the agent drives the TV (default gru_mpc)")
    parser.add_argument(
        "--tv-driver", default=None, help="the TV's driver when the agent drives the EV (default mpc; reactive_mpc: a TV that reacts)"
    )
    parser.add_argument("--ev-mpc", default=None, help="MPC preset of the EV's MPC drivers (default: the paper's)")
    parser.add_argument("--eval-episodes", type=positive(0), default=100, help="seeded evaluation episodes (+ the paper scenario)")
    parser.add_argument("--eval-seed", type=positive(0), default=0)
    parser.add_argument("--out", type=Path, help="output folder (required unless --resume)")
    parser.add_argument(
        "--checkpoint-every",
        type=positive(0),
        default=checkpoint_every,
        help="env steps between checkpoints in OUT/checkpoint (0: none while training)",
    )
    parser.add_argument("--resume", type=Path, default=None, help="continue the killed run in this folder from its last checkpoint (its own options)")


def parse_with_resume(parser: argparse.ArgumentParser, argv: list[str] | None, checkpoint_record: str) -> argparse.Namespace:
    """The command line; with ``--resume DIR`` the killed run's own command line (from the checkpoint
    record ``DIR/checkpoint_record``) with ``out`` and ``resume`` set to ``DIR``. ``args.argv`` is the
    command line the run records."""
    import sys

    given = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(given)
    if args.resume is not None:
        folder = args.resume
        record = folder / checkpoint_record
        if not record.exists():
            parser.error(f"argument --resume: no checkpoint in {folder} ({record} missing)")
        given = json.loads(record.read_text())["argv"]
        args = parser.parse_args(given)
        args.out, args.resume = folder, folder
    if args.algo is None or args.out is None:
        parser.error("the arguments --algo and --out are required (or --resume DIR)")
    # The agent's own vehicle has no driver: a driver named for it would be dropped without a word.
    own = "--ev-driver" if args.agent == "ev" else "--tv-driver"
    if (args.ev_driver if args.agent == "ev" else args.tv_driver) is not None:
        other = "--tv-driver" if args.agent == "ev" else "--ev-driver"
        parser.error(f"argument {own}: the agent drives the {args.agent.upper()}; {other} chooses its opponent's driver")
    args.ev_driver = args.ev_driver or "gru_mpc"
    args.tv_driver = args.tv_driver or "mpc"
    args.argv = given
    return args


def opponent_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The ``gymnasium.make`` keywords of the vehicle the agent does not drive: its driver and, with
    ``--ev-mpc``, the EV MPC preset."""
    kwargs: dict[str, Any] = {"ev_driver": args.ev_driver} if args.agent == "tv" else {"tv_driver": args.tv_driver}
    if args.ev_mpc is not None:
        kwargs["sim_config"] = {"ev_mpc": args.ev_mpc}
    return kwargs


def evaluation_env(agent: str, action: str, env_kwargs: dict[str, Any]) -> LaneChangeEnv:
    """The environment :func:`evaluate_agent` runs the agent in: built with the training's keywords by
    the class itself, so that ``max_episode_steps`` is the environment's own limit, as in the training's
    vector forms (``gymnasium.make`` would turn it into a ``TimeLimit`` over the default 50 steps)."""
    return LaneChangeEnv(agent=agent, action=action, **env_kwargs)


def episode_steps(agent: str, env_kwargs: dict[str, Any]) -> int:
    """The control periods the agent's evaluation episodes last at most (:func:`evaluation_env`): the
    baselines compared with it run as long."""
    env = evaluation_env(agent, "continuous", env_kwargs)
    env.close()
    return env.max_episode_steps


def evaluation_scenarios(seeds: list[int], include_paper: bool = True) -> list[dict[str, Any]]:
    """The reset options of the baseline evaluation's scenarios: the paper scenario first, then the
    episodes of ``seeds`` (what ``evaluate_drivers`` runs, in its order)."""
    return ([{"scenario": "paper"}] if include_paper else []) + [{"scenario_seed": s} for s in seeds]


def evaluate_agent(
    model: Any, agent: str, seeds: list[int], include_paper: bool = True, action: str = "continuous", env_kwargs: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Metrics of the trained agent on the baseline evaluation's scenarios (deterministic actions, a
    recurrent model's state carried through each episode: :class:`~lanechange_mpc.policy_memory.PolicyMemory`),
    with the training's ``env_kwargs``."""
    env = evaluation_env(agent, action, env_kwargs or {})
    memory = PolicyMemory(1)
    metrics = []
    for options in evaluation_scenarios(seeds, include_paper):
        obs, _ = env.reset(options=options)
        memory.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(memory.answer(model, obs, deterministic=True))
            done = terminated or truncated
        metrics.append(env.unwrapped.episode_metrics())
    return metrics


def baseline_results(
    agent: str,
    episodes: int,
    seed: int,
    ev_driver: str = "gru_mpc",
    tv_driver: str = "mpc",
    sim_config: dict[str, Any] | None = None,
    steps: int = DEFAULT_EPISODE_STEPS,
) -> list[tuple[str, list[dict[str, Any]]]]:
    """The MPC baselines on the scenarios :func:`evaluate_agent` uses (seeds ``seed ..`` + the paper
    scenario), ``steps`` control periods long (the learned agent's ``max_episode_steps``). For a learned
    EV: the four baseline EV drivers (paper preset), the game EV, and the defensive GRU-MPC, against
    ``tv_driver``, or the drivers but the defensive one with ``sim_config`` when one is given. For a
    learned TV: the paper's TV-MPC, the reactive TV and the game TV against the same ``ev_driver`` (rows
    ``tv_<driver>``; the metrics are the EV's, as in the learned TV's row)."""
    if agent == "ev":
        drivers = [*BASELINES, "game_mpc"]
        if sim_config is not None:
            return evaluate_drivers(drivers, episodes, seed, steps, tv_driver=tv_driver, sim_config=sim_config, progress=False)
        baselines = evaluate_drivers(drivers, episodes, seed, steps, tv_driver=tv_driver, progress=False)
        defensive = evaluate_drivers(["gru_mpc"], episodes, seed, steps, tv_driver=tv_driver, sim_config={"ev_mpc": "defensive"}, progress=False)
        return baselines + [("gru_mpc_defensive", m) for _, m in defensive]
    return [
        (f"tv_{tv}", m)
        for tv in ("mpc", "reactive_mpc", "game_mpc")
        for _, m in evaluate_drivers([ev_driver], episodes, seed, steps, tv_driver=tv, sim_config=sim_config, progress=False)
    ]


def compare_with_baselines(
    name: str, metrics: list[dict[str, Any]], agent: str, episodes: int, seed: int, out: Path, **baselines: Any
) -> list[dict[str, Any]]:
    """One table of the learned agent ``name`` (its per-episode ``metrics`` from :func:`evaluate_agent`)
    next to :func:`baseline_results` (``baselines``: its driver and config keywords): writes
    ``results.csv``, ``results.md``, ``episodes.json`` and the distribution plots into ``out`` and returns
    the summaries (the learned agent first). A learned TV's table says that its metrics are the EV's."""
    summaries = write_results([(name, metrics)] + baseline_results(agent, episodes, seed, **baselines), out)
    if agent == "tv":
        table = out / "results.md"
        table.write_text(f"{TV_AGENT_CAPTION}\n\n{table.read_text()}")
    return summaries


#: The caption of a learned TV's tables: every row drives the TV, every metric is measured on the EV.
TV_AGENT_CAPTION = (
    "Rows: the TV's driver (the learned TV, then tv_<driver> baselines) against the same EV driver; "
    "the metrics are the EV's (its collisions, distances, speed, comfort), except the off-road rate (either vehicle leaving the road), the cut-in columns (the TV's) and the game columns (either vehicle's game driver)."
)


def evaluate_and_record(
    policy: Any, name: str, args: argparse.Namespace, env_kwargs: dict[str, Any], action: str, record_file: str, record: dict[str, Any]
) -> dict[str, Any]:
    """Evaluates ``policy`` with the training's ``env_kwargs`` next to the baselines (the same opponent
    and preset, ``args.eval_*``), completes the run ``record`` (evaluation seeds and wall time, library
    versions, the summaries), writes it to ``args.out / record_file``, prints the key columns and returns
    the record."""
    import torch

    seeds = list(range(args.eval_seed, args.eval_seed + args.eval_episodes))
    started = time.perf_counter()
    metrics = evaluate_agent(policy, args.agent, seeds, action=action, env_kwargs=env_kwargs)
    eval_wall = time.perf_counter() - started
    summaries = compare_with_baselines(
        name,
        metrics,
        args.agent,
        args.eval_episodes,
        args.eval_seed,
        args.out,
        ev_driver=args.ev_driver,
        tv_driver=args.tv_driver,
        sim_config=env_kwargs.get("sim_config"),
        steps=episode_steps(args.agent, env_kwargs),
    )
    record = {
        **record,
        "eval_episodes": args.eval_episodes + 1,
        "eval_seeds": [args.eval_seed, args.eval_seed + args.eval_episodes - 1] if args.eval_episodes else [],
        "eval_wall_time_s": eval_wall,
        "versions": {
            **record.get("versions", {}),
            "lanechange_mpc": lanechange_mpc.__version__,
            "gymnasium": gym.__version__,
            "torch": torch.__version__,
            "numpy": np.__version__,
        },
        "summaries": summaries,
    }
    (args.out / record_file).write_text(json.dumps(record, indent=2))
    if args.agent == "tv":
        print(TV_AGENT_CAPTION)
    print(terminal_table(summaries))
    return record


def plot_learning_curve(steps: list[float], returns: list[float], lengths: list[float], out: Path, title: str) -> None:
    """``out/learning_curve.png``: the mean episode return and length against env steps (a note instead
    when no episode finished)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    if steps:
        ax.plot(steps, returns, marker="o" if len(steps) < 30 else None, label="mean episode return")
        ax2 = ax.twinx()
        ax2.plot(steps, lengths, color="grey", linestyle="--", label="mean episode length")
        ax2.set_ylabel("length [steps]")
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [line.get_label() for line in lines], loc="best", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no episode finished within the budget", ha="center", transform=ax.transAxes)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("return")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=110)
    plt.close(fig)
