"""Red-teaming the EV drivers: ``python -m lanechange_mpc.red_team --timesteps T --seeds 0 1 2 --out DIR``.

For every EV driver (and MPC preset) a PPO TV is trained against it with
:mod:`lanechange_mpc.sb3_compare` (``--agent tv``, the TV's own reward, the same budget and seeds for
every EV) and evaluated on the baseline scenarios; the table reports the collision rate the learned TV
reaches per EV (mean and spread over the seeds) next to the paper's TV-MPC, the reactive TV and the game
TV against the same EV: how robust each EV is to a TV that learns to exploit it. Runs already in ``DIR`` (their
``run.json``) are kept, so a killed sweep continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from lanechange_mpc import sb3_compare

#: The EVs under attack: ``(row name, EV driver, EV MPC preset)``. Not the oracle: it simulates the TV's
#: own driver ahead, and a learned TV's future is not the simulation's to know.
EV_DRIVERS = (
    ("gru_mpc_paper", "gru_mpc", "paper"),
    ("cv_mpc_paper", "cv_mpc", "paper"),
    ("gru_mpc_defensive", "gru_mpc", "defensive"),
    ("cv_mpc_defensive", "cv_mpc", "defensive"),
    ("hedged_gru_mpc", "gru_mpc", "hedged"),
    ("game_mpc_defensive", "game_mpc", "defensive"),
)


def run_one(name: str, ev_driver: str, preset: str, seed: int, timesteps: int, eval_episodes: int, out: Path) -> dict[str, Any]:
    """One PPO TV against ``ev_driver``; reuses a finished run's ``run.json``."""
    folder = out / name / f"seed{seed}"
    record = folder / "run.json"
    if record.exists():
        return json.loads(record.read_text())
    argv = ["--algo", "ppo", "--agent", "tv", "--ev-driver", ev_driver, "--ev-mpc", preset, "--timesteps", str(timesteps)]
    argv += ["--seed", str(seed), "--eval-episodes", str(eval_episodes), "--out", str(folder)]
    return sb3_compare.main(argv)


def baseline_collision_rate(run: dict[str, Any], tv_driver: str) -> float:
    """The collision rate of the baseline TV ``tv_driver`` against the run's EV on the run's evaluation
    scenarios: from its table, or, for a run recorded before that baseline was in the tables, evaluated
    here (the baselines are deterministic, so this is the row the run would have had)."""
    summary = next((s for s in run["summaries"] if s["driver"] == f"tv_{tv_driver}"), None)
    if summary is not None:
        return summary["collision_rate"]
    from lanechange_mpc.evaluate import evaluate
    from lanechange_mpc.training import episode_steps

    # A run of no seeded episodes evaluated the paper scenario alone.
    first, last = run["eval_seeds"] or [0, -1]
    ev = run["opponent"]["ev_driver"]
    steps = episode_steps("tv", {"ev_driver": ev, "sim_config": run["sim_config"]})
    (row,) = evaluate([ev], episodes=last - first + 1, seed=first, steps=steps, tv_driver=tv_driver, sim_config=run["sim_config"], progress=False)
    return row["collision_rate"]


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of :func:`main`'s rows."""
    header = (
        "| EV driver | PPO TV collisions % (mean ± sd) | min - max % | paper TV-MPC % | reactive TV % | game TV % |\n"
        "| --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for r in rows:
        rates = [100 * c for c in r["ppo_tv_collision_rates"]]
        spread = statistics.stdev(rates) if len(rates) > 1 else 0.0
        lines.append(
            f"| {r['ev']} | {statistics.mean(rates):.1f} ± {spread:.1f} | {min(rates):.1f} - {max(rates):.1f} | "
            f"{100 * r['tv_mpc_collision_rate']:.1f} | {100 * r['tv_reactive_mpc_collision_rate']:.1f} | "
            f"{100 * r['tv_game_mpc_collision_rate']:.1f} |"
        )
    return header + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=40_000, help="PPO budget per run (env steps)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-episodes", type=int, default=100, help="seeded evaluation episodes (+ the paper scenario)")
    parser.add_argument("--drivers", nargs="+", default=[name for name, _, _ in EV_DRIVERS], help="rows of EV_DRIVERS to attack")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    known = {name: (driver, preset) for name, driver, preset in EV_DRIVERS}
    unknown = [d for d in args.drivers if d not in known]
    if unknown:
        parser.error(f"argument --drivers: unknown {unknown}; expected some of {list(known)}")
    rows = []
    for name in args.drivers:
        driver, preset = known[name]
        runs = [run_one(name, driver, preset, seed, args.timesteps, args.eval_episodes, args.out) for seed in args.seeds]
        by_driver = [{s["driver"]: s for s in run["summaries"]} for run in runs]
        rows.append(
            {
                "ev": name,
                "ev_driver": driver,
                "ev_mpc": preset,
                "seeds": args.seeds,
                "timesteps": args.timesteps,
                "ppo_tv_collision_rates": [d["ppo_tv"]["collision_rate"] for d in by_driver],
                **{f"tv_{tv}_collision_rate": baseline_collision_rate(runs[0], tv) for tv in ("mpc", "reactive_mpc", "game_mpc")},
            }
        )
        (args.out / "summary.json").write_text(json.dumps(rows, indent=2))
        (args.out / "results.md").write_text(table(rows))
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
