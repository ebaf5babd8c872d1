"""Self-play: a PPO EV and a PPO TV trained in turn against each other (iterated best response).

``python -m lanechange_mpc.self_play --rounds 6 --timesteps 40000 --seeds 0 1 2 --out DIR``

Round 1 trains the first learner (``--first``, default the EV) against the other vehicle's built-in
MPC driver (the paper's TV-MPC, or the GRU-MPC EV), as ``sb3_compare`` does; every later round trains
the other side's learner against the latest policy of this one, frozen, on
:class:`lanechange_mpc.opponent.OpponentVecEnv` (each side keeps training its own model from round to
round; PPO trains whole rollouts of about 2048 steps, so a round's budget is rounded up to a multiple of
them). Every learner has its own vehicle's reward. After each round the latest pair is evaluated on
the baseline evaluation's scenarios (seeds ``eval_seed ..`` + the paper scenario) and on held-out ones
(seeds ``heldout_seed ..`` + the paper scenario), with deterministic actions, and so is each learned
vehicle against the MPC driver of the other, so that a policy that only beats its current opponent
shows. Rounds already in ``DIR`` (a round's ``round.json`` and ``model.zip``) are kept, so a killed
sweep continues where it stopped, as it would have gone on: each round seeds its learner afresh.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from lanechange_mpc.opponent import OTHER_AGENT, OpponentVecEnv
from lanechange_mpc.policy_memory import PolicyMemory
from lanechange_mpc.training import evaluate_agent, evaluation_scenarios, positive

#: The built-in driver each vehicle has where no learned policy drives it yet, and in the evaluations
#: against an MPC.
MPC_DRIVER = {"ev": "gru_mpc", "tv": "mpc"}

#: The rows of a round's evaluation: the learned pair, the learned EV against the TV's MPC driver, and
#: the EV's MPC driver against the learned TV.
PAIR_ROW = "ppo_ev_vs_ppo_tv"
AGAINST_MPC_ROW = {"ev": f"ppo_ev_vs_tv_{MPC_DRIVER['tv']}", "tv": f"{MPC_DRIVER['ev']}_vs_ppo_tv"}


def other_driver_keyword(agent: str) -> str:
    """The ``gymnasium.make`` keyword of the other vehicle's driver."""
    return f"{OTHER_AGENT[agent]}_driver"


def evaluate_pair(
    ev_policy: Any, tv_policy: Any, seeds: list[int], include_paper: bool = True
) -> tuple[list[dict[str, Any]], list[float], list[float]]:
    """Both learned policies against each other on the baseline evaluation's scenarios (deterministic
    actions, recurrent states carried: :class:`~lanechange_mpc.policy_memory.PolicyMemory`): the
    episodes' metrics (those of ``evaluate``, the EV's), and the EV's and TV's returns."""
    from lanechange_mpc.pettingzoo import LaneChangeParallelEnv

    env = LaneChangeParallelEnv()
    policies = {"ev": ev_policy, "tv": tv_policy}
    memories = {a: PolicyMemory(1) for a in policies}
    metrics, returns = [], {"ev": [], "tv": []}
    for options in evaluation_scenarios(seeds, include_paper):
        obs, _ = env.reset(options=options)
        for memory in memories.values():
            memory.reset()
        total = {"ev": 0.0, "tv": 0.0}
        while env.agents:
            actions = {a: memories[a].answer(policies[a], obs[a], deterministic=True) for a in env.agents}
            obs, rewards, _, _, _ = env.step(actions)
            for a, r in rewards.items():
                total[a] += r
        metrics.append(env.episode_metrics())
        for a in total:
            returns[a].append(total[a])
    env.close()
    return metrics, returns["ev"], returns["tv"]


def train_round(model: Any, agent: str, opponent: Any, timesteps: int, n_envs: int, seed: int, folder: Path) -> tuple[Any, float]:
    """``timesteps`` more PPO steps of ``agent``'s learner (a new one when ``model`` is ``None``) against
    ``opponent`` (a policy, or ``None`` for the other vehicle's MPC driver); logs ``folder/progress.csv``
    and saves ``folder/model.zip``. Returns the model and the wall time."""
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor

    from lanechange_mpc.sb3 import make_vec_env
    from lanechange_mpc.sb3_compare import ppo_model

    torch.set_num_threads(1)
    if opponent is None:
        env = make_vec_env(n_envs, agent=agent, **{other_driver_keyword(agent): MPC_DRIVER[OTHER_AGENT[agent]]})
    else:
        env = OpponentVecEnv(n_envs, opponent, agent=agent)
    env = VecMonitor(env)
    if model is None:
        model = ppo_model(env, seed, n_envs)  # seeds the generators and the environments
    else:
        # A continued learner draws from generators seeded for this round, so that a round trained after
        # a resume (its model loaded from the round before) goes as it would have in one sweep.
        model.set_env(env)
        model.set_random_seed(seed)
    folder.mkdir(parents=True, exist_ok=True)
    model.set_logger(configure(str(folder), ["csv"]))
    started = time.perf_counter()
    model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
    wall = time.perf_counter() - started
    model.save(folder / "model.zip")
    env.close()
    return model, wall


def evaluate_round(policies: dict[str, Any], seeds: list[int], folder: Path) -> dict[str, Any]:
    """The latest pair against each other and each learned vehicle against the other's MPC driver; writes
    ``folder/results.*`` and returns the summaries by row and the pair's mean returns."""
    from lanechange_mpc.evaluate import write_results

    rows: list[tuple[str, list[dict[str, Any]]]] = []
    returns: dict[str, float | None] = {"ev": None, "tv": None}
    if policies["ev"] is not None and policies["tv"] is not None:
        metrics, ev_returns, tv_returns = evaluate_pair(policies["ev"], policies["tv"], seeds)
        rows.append((PAIR_ROW, metrics))
        returns = {"ev": float(np.mean(ev_returns)), "tv": float(np.mean(tv_returns))}
    for agent, policy in policies.items():
        if policy is not None:
            kwargs = {other_driver_keyword(agent): MPC_DRIVER[OTHER_AGENT[agent]]}
            rows.append((AGAINST_MPC_ROW[agent], evaluate_agent(policy, agent, seeds, env_kwargs=kwargs)))
    summaries = write_results(rows, folder)
    return {"summaries": {s["driver"]: s for s in summaries}, "pair_mean_return": returns}


#: The table's columns: (header, row of the round's summaries, summary key, as a percentage).
COLUMNS = (
    ("pair: collisions", PAIR_ROW, "collision_rate", True),
    ("pair: off-road", PAIR_ROW, "off_road_rate", True),
    ("pair: TV cut-ins completed", PAIR_ROW, "cut_in_completion_rate", True),
    ("PPO EV vs TV-MPC: collisions", AGAINST_MPC_ROW["ev"], "collision_rate", True),
    ("GRU-MPC vs PPO TV: collisions", AGAINST_MPC_ROW["tv"], "collision_rate", True),
)


def table(summary: list[dict[str, Any]]) -> str:
    """The Markdown table of :func:`main`'s summary: each column's mean ± sd over the seeds."""

    def cell(values: list[float | None], percent: bool) -> str:
        present = [v for v in values if v is not None]
        if not present:
            return "-"
        scale = 100 if percent else 1
        # One seed has no spread to show.
        spread = f" ± {statistics.stdev(present) * scale:.1f}" if len(present) > 1 else ""
        return f"{statistics.mean(present) * scale:.1f}{spread}" + (" %" if percent else "")

    headers = ["round", "trained", *(c[0] for c in COLUMNS), "pair: EV return", "pair: TV return"]
    lines = ["| " + " | ".join(headers) + " |", "|" + " --- |" * len(headers)]
    for r in summary:
        cells = [str(r["round"]), r["trained"].upper()]
        cells += [cell(r[f"{row}.{key}"], percent) for _, row, key, percent in COLUMNS]
        cells += [cell(r["pair_mean_return"][agent], False) for agent in ("ev", "tv")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The names of the two evaluations of every round: on the baseline evaluation's seeds and on the
#: held-out ones (``--eval-seed``, ``--heldout-seed``).
EVALUATION, HELDOUT = "evaluation", "heldout"


def evaluation_ranges(args: argparse.Namespace) -> dict[str, int]:
    """The first seed of each evaluation's scenarios."""
    return {EVALUATION: args.eval_seed, HELDOUT: args.heldout_seed}


def scenarios_heading(seeds: list[int]) -> str:
    """What an evaluation of the seeds ``[first, last]`` plays (none when ``last < first``)."""
    first, last = seeds
    return f"Seeds {first}..{last} and the paper scenario" if last >= first else "The paper scenario"


def summarise(per_seed: list[list[dict[str, Any]]], seeds: list[int], evaluation: str) -> list[dict[str, Any]]:
    """Per round, the table's values in ``evaluation`` for every seed (``per_seed``: each seed's round
    records)."""
    summary = []
    for k, first in enumerate(per_seed[0]):
        records = [rounds[k]["evaluations"][evaluation] for rounds in per_seed]
        columns = {f"{row}.{key}": [r["summaries"].get(row, {}).get(key) for r in records] for _, row, key, _ in COLUMNS}
        returns = {a: [r["pair_mean_return"][a] for r in records] for a in ("ev", "tv")}
        summary.append(
            {
                "round": k + 1,
                "trained": first["trained"],
                "seeds": seeds,
                "eval_seeds": [first["eval_seeds"][evaluation], first["eval_seeds"][evaluation] + first["eval_episodes"] - 2],
                "timesteps_per_round": first["timesteps"],
                **columns,
                "pair_mean_return": returns,
            }
        )
    return summary


def claim_folder(args: argparse.Namespace) -> None:
    """Writes the sweep's settings to ``args.out/sweep.json``, or, when the folder already has them, exits
    unless they are these: rounds trained with other settings are not this sweep's to resume (more
    rounds or seeds are)."""
    settings = {
        "first": args.first,
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "eval_episodes": args.eval_episodes + 1,
        "eval_seeds": evaluation_ranges(args),
    }
    record = args.out / "sweep.json"
    if record.exists():
        kept = json.loads(record.read_text())
        if kept != settings:
            raise SystemExit(f"{args.out} holds a sweep of other settings ({kept}, not {settings}): give another --out")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(settings, indent=2))


def run_seed(seed: int, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every round of one seed; rounds already in ``args.out`` are loaded instead of trained."""
    from stable_baselines3 import PPO

    ranges = {name: list(range(first, first + args.eval_episodes)) for name, first in evaluation_ranges(args).items()}
    models: dict[str, Any] = {"ev": None, "tv": None}
    records = []
    for k in range(1, args.rounds + 1):
        agent = args.first if k % 2 == 1 else OTHER_AGENT[args.first]
        folder = args.out / f"seed{seed}" / f"round{k}_{agent}"
        record_file = folder / "round.json"
        if record_file.exists() and (folder / "model.zip").exists():
            models[agent] = PPO.load(folder / "model.zip", device="cpu")
            records.append(json.loads(record_file.read_text()))
            print(f"seed {seed} round {k}: kept from {folder}", flush=True)
            continue
        opponent = models[OTHER_AGENT[agent]]
        models[agent], wall = train_round(models[agent], agent, opponent, args.timesteps, args.n_envs, seed + 1000 * (k - 1), folder)
        started = time.perf_counter()
        evaluations = {name: evaluate_round(models, seeds, folder / name) for name, seeds in ranges.items()}
        record = {
            "round": k,
            "trained": agent,
            "opponent": f"round{k - 1}_{OTHER_AGENT[agent]}" if opponent is not None else MPC_DRIVER[OTHER_AGENT[agent]],
            "seed": seed,
            "timesteps": args.timesteps,
            "trained_timesteps": int(models[agent].num_timesteps),
            "n_envs": args.n_envs,
            "train_wall_time_s": wall,
            "eval_wall_time_s": time.perf_counter() - started,
            "eval_episodes": args.eval_episodes + 1,
            "eval_seeds": evaluation_ranges(args),
            "evaluations": evaluations,
        }
        # Written aside and renamed: a sweep killed meanwhile leaves no half record to resume from.
        record_file.with_suffix(".tmp").write_text(json.dumps(record, indent=2))
        os.replace(record_file.with_suffix(".tmp"), record_file)
        records.append(record)
        collisions = ", ".join(f"{row} {100 * s['collision_rate']:.1f} %" for row, s in evaluations[EVALUATION]["summaries"].items())
        print(f"seed {seed} round {k}: the {agent.upper()} trained against {record['opponent']}; collisions: {collisions}", flush=True)
    return records


def main(argv: list[str] | None = None) -> dict[str, list[dict[str, Any]]]:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0] + " " + __doc__.split("\n\n")[2].replace("\n", " "),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--rounds", type=positive(1), default=6, help="training rounds, alternating the vehicles")
    parser.add_argument(
        "--timesteps", type=positive(1), default=40_000, help="PPO steps per round (env steps; rounded up to whole rollouts of about 2048 steps)"
    )
    parser.add_argument("--first", choices=["ev", "tv"], default="ev", help="the vehicle trained in round 1 (against the other's MPC)")
    parser.add_argument("--n-envs", type=positive(1), default=8, help="environments per learner")
    parser.add_argument(
        "--seeds",
        type=positive(0),
        nargs="+",
        default=[0, 1, 2],
        help="one sweep per seed (PPO's and the training episodes'); the table gives mean ± sd over them",
    )
    parser.add_argument("--eval-episodes", type=positive(0), default=100, help="seeded evaluation episodes (+ the paper scenario)")
    parser.add_argument("--eval-seed", type=positive(0), default=0, help="first seed of the evaluation scenarios")
    parser.add_argument("--heldout-seed", type=positive(0), default=10_000, help="first seed of the held-out evaluation's scenarios")
    parser.add_argument("--out", type=Path, required=True, help="output folder; finished rounds found there are kept")
    args = parser.parse_args(argv)
    claim_folder(args)
    per_seed = [run_seed(seed, args) for seed in args.seeds]
    summary = {name: summarise(per_seed, args.seeds, name) for name in evaluation_ranges(args)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    tables = "\n".join(f"{scenarios_heading(rows[0]['eval_seeds'])}:\n\n{table(rows)}" for rows in summary.values())
    (args.out / "results.md").write_text(tables)
    print(tables)
    return summary


if __name__ == "__main__":
    main()
