"""Writes the tables of the docs from the result files, so that every figure in a table is one a command
wrote. Each table lies between the markers `<!-- table NAME: begin -->` and `<!-- table NAME: end -->`
of its page and is replaced whole:

- docs/benchmarks.md, `benchmarks`: results/benchmarks/lanechange_bench.json (`lanechange bench --json`),
  its held-out twin lanechange_bench_seed10000.json (`--seed 10000`), python_bench.json (`python -m
  lanechange_mpc.bench --steps 20000 --rounds 3 --mpc --copies --out ...`) and batched_predictor.json
  (`python -m lanechange_mpc.bench --batched-predictor --steps 64000 --rounds 5 --out ...`), and for the
  thread-placement tables lanechange_bench_threads.json (`lanechange bench --json`, another host) and
  thread_placement.json (`python -m lanechange_mpc.bench --thread-placement --steps 20000 --rounds 10 --out ...`);
- docs/results.md: the evaluation tables from results/evaluation*/results.csv (`bash
  scripts/evaluations.sh`) and the RL table from results/rl/*/results.csv and run.json (`bash
  scripts/rl_runs.sh` and the DQN command of that page);
- docs/paper-scenario.md, `paper_scenario`: results/paper*/paper_scenario.json (`bash scripts/evaluations.sh`);
- docs/scale-out.md, `rllib_throughput` and `rllib_learning`: results/rl/rllib_*/result.json and results.csv
  (the `python -m lanechange_mpc.rllib_train` commands of that page);
- docs/interaction.md, `red_team`: results/red_team/summary.json (`python -m lanechange_mpc.red_team ...`),
  and `self_play`, `self_play_heldout`: results/self_play/summary.json (`python -m lanechange_mpc.self_play ...`, whose own
  table this is).

    .venv/bin/python scripts/doc_tables.py [--check]

`--check` only reports whether the pages are up to date (exit status 1 if not).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def load(name: str) -> Any:
    return json.loads((ROOT / "results" / name).read_text())


def us(value: float | None) -> str:
    return "-" if value is None else (f"{value:.1f} us" if value < 100 else f"{value:.0f} us")


def rate(value: float | None) -> str:
    return "-" if value is None else f"{value:,.0f}"


def rust_table(default: dict[str, Any], heldout: dict[str, Any]) -> list[str]:
    rows = [
        "| `lanechange bench --json` (medians; p99 in brackets) | seeds 0.. (condensed) | seeds 10000.. (condensed) | clarabel, seeds 0.. | clarabel / condensed |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, key in (("EV MPC call with safety, closed loop", "mpc_ev"), ("TV MPC call, closed loop", "mpc_tv")):
        rows.append(
            f"| {label} | {us(default[f'{key}_us'])} ({us(default[f'{key}_p99_us'])}) | "
            f"{us(heldout[f'{key}_us'])} ({us(heldout[f'{key}_p99_us'])}) | "
            f"{us(default[f'{key}_us_clarabel'])} ({us(default[f'{key}_p99_us_clarabel'])}) | "
            f"{default[f'{key}_us_clarabel'] / default[f'{key}_us']:.0f}x |"
        )
    for label, key in (("EV MPC call, paper-scenario cycle", "mpc_ev_paper"), ("TV MPC call, paper-scenario cycle", "mpc_tv_paper")):
        rows.append(
            f"| {label} | {us(default[f'{key}_us'])} | {us(heldout[f'{key}_us'])} | {us(default[f'{key}_us_clarabel'])} | "
            f"{default[f'{key}_us_clarabel'] / default[f'{key}_us']:.0f}x |"
        )
    rows += [
        f"| EV solver iterations per call, warm-started / cold | {default['mpc_ev_iterations_mean']:.2f} / "
        f"{default['mpc_ev_iterations_mean_cold']:.2f} | {heldout['mpc_ev_iterations_mean']:.2f} / "
        f"{heldout['mpc_ev_iterations_mean_cold']:.2f} | - | - |",
        f"| closed-loop calls reaching the interior point, EV / TV | {default['mpc_ev_interior_point_percent']:.2f} % / "
        f"{default['mpc_tv_interior_point_percent']:.2f} % | {heldout['mpc_ev_interior_point_percent']:.2f} % / "
        f"{heldout['mpc_tv_interior_point_percent']:.2f} % | - | - |",
        f"| simulation step, TV-MPC + fixed EV input | {us(default['sim_step_us'])} = {rate(default['sim_steps_per_s'])} steps/s | "
        f"{us(heldout['sim_step_us'])} | {us(default['sim_step_us_clarabel'])} | "
        f"{default['sim_step_us_clarabel'] / default['sim_step_us']:.0f}x |",
        f"| game step, `game_mpc` on both vehicles | {us(default['game_step_us'])} ({us(default['game_step_p99_us'])}) | "
        f"{us(heldout['game_step_us'])} ({us(heldout['game_step_p99_us'])}) | - | - |",
        f"| 64-env `BatchAgentEnv` step per env, 1 / 2 threads | {us(default['batch64_step_us_per_env_1_thread'])} / "
        f"{us(default['batch64_step_us_per_env_2_threads'])} ({default['batch64_speedup_2_over_1']:.2f}x) | "
        f"{us(heldout['batch64_step_us_per_env_1_thread'])} / {us(heldout['batch64_step_us_per_env_2_threads'])} "
        f"({heldout['batch64_speedup_2_over_1']:.2f}x) | - | - |",
        f"| the same 64 envs as two independent 32-env batches on two OS threads | "
        f"{us(default['batch64_step_us_per_env_two_independent_halves'])} "
        f"({default['batch64_speedup_two_independent_halves_over_1']:.2f}x) | "
        f"{us(heldout['batch64_step_us_per_env_two_independent_halves'])} "
        f"({heldout['batch64_speedup_two_independent_halves_over_1']:.2f}x) | - | - |",
        f"| GRU prediction (mirror-averaged), batch 1, `{default['gru_kernels']}` / portable kernels | "
        f"{us(default['gru_us'])} / {us(default['gru_portable_us'])} ({default['gru_portable_us'] / default['gru_us']:.1f}x) | "
        f"{us(heldout['gru_us'])} / {us(heldout['gru_portable_us'])} | - | - |",
        f"| GRU predictions, batch 64, per prediction, `{default['gru_kernels']}` / portable | "
        f"{us(default['gru_batch64_us_per_sample'])} / {us(default['gru_portable_batch64_us_per_sample'])} | "
        f"{us(heldout['gru_batch64_us_per_sample'])} / {us(heldout['gru_portable_batch64_us_per_sample'])} | - | - |",
    ]
    return rows


def python_tables(p: dict[str, Any]) -> list[str]:
    vector, minimal = p["vector_env_steps_per_s"], p["vector_env_minimal_info_steps_per_s"]
    highway = p.get("highway_env_steps_per_s")
    rows = [
        '| `python -m lanechange_mpc.bench` (steps/s, best of interleaved rounds) | `info="full"` (default) | `info="minimal"` |',
        "| --- | --- | --- |",
        f"| `env.step` through `gymnasium.make`, random actions | {rate(p['single_env_steps_per_s'])} | {rate(p['single_env_minimal_info_steps_per_s'])} |",
    ]
    for n in ("1", "2", "8", "64"):
        rows.append(f"| native vector env, {n} {'env' if n == '1' else 'envs'} | {rate(vector[n])} | {rate(minimal[n])} |")
    rows += [
        f"| SB3 `VecEnv`, 64 envs | {rate(p['sb3_vec_env64_steps_per_s'])} | {rate(p['sb3_vec_env64_minimal_info_steps_per_s'])} |",
        f"| 64-env vector env / single env | {p['vector64_over_single']:.2f}x | {p['vector64_minimal_over_single']:.2f}x |",
        f"| HighwayEnv `highway-v0`, closest configuration, same run | {rate(highway)} | - |",
    ]
    if highway:
        rows.append(f"| LaneChangeMPC single env / HighwayEnv | {p['single_over_highway_env']:.0f}x | - |")
    profile = p["step_profile"]
    rows += [
        "",
        "| one step, microseconds (best round) | TV-MPC, full info | TV-MPC, minimal | constant-speed TV, full | constant-speed TV, minimal |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, layer in (
        ("through `gymnasium.make`", "gymnasium_make"),
        ("`env.unwrapped.step`", "unwrapped"),
        ("the Rust core's `step_one` call", "core_step"),
        ("Python side (`gymnasium.make` - core)", "python_side"),
    ):
        cells = [f"{profile[f'{tv}_tv_{info}_{layer}_us']:.1f}" for tv in ("mpc", "constant_speed") for info in ("full", "minimal")]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    copies = p.get("state_copies")
    if copies:
        rows += [
            "",
            "| state copy, microseconds (best of 5) | step 0 | step 10 | step 49 | step 49 / step 0 |",
            "| --- | --- | --- | --- | --- |",
        ]
        for action in ("continuous", "meta"):
            for label, key in (
                ("`copy.deepcopy`", "deepcopy_us"),
                ("`get_state` + `set_state`", "get_set_state_us"),
                ("pickle round trip", "pickle_round_trip_us"),
            ):
                c = copies[action]
                rows.append(f"| {label}, {action} | {c['0'][key]:.0f} | {c['10'][key]:.0f} | {c['49'][key]:.0f} | {c['49'][key] / c['0'][key]:.2f} |")
        rows.append(
            f"| 5-action, 5-step rollout planner on meta-actions, per decision | {copies['rollout_planner_ms_per_decision'] * 1000:.0f} | - | - | - |"
        )
    mpc = p.get("mpc")
    if mpc:
        rows += [
            "",
            "| the Python face of the MPC (`mpc` key) | value |",
            "| --- | --- |",
            f"| `Mpc.solve` from Python vs the same Rust call | {mpc['solve_python_us']:.1f} vs {mpc['solve_rust_us']:.1f} us |",
            f"| `solve_batch` of 1024 problems, 1 vs 2 threads | {mpc['solve_batch_1024_ms']['1']:.1f} vs {mpc['solve_batch_1024_ms']['2']:.1f} ms "
            f"({mpc['solve_batch_speedup_2_over_1']:.2f}x) |",
            f"| 501-episode evaluation, numpy CV predictor vs built-in `cv_mpc` | {mpc['evaluation_501_numpy_cv_s']:.2f} vs "
            f"{mpc['evaluation_501_cv_mpc_s']:.2f} s ({mpc['evaluation_numpy_cv_over_cv_mpc']:.2f}x) |",
        ]
    return rows


def batched_predictor_table(p: dict[str, Any]) -> list[str]:
    rows = [
        "| shared numpy CV predictor (steps/s of a native vector env on the TV-MPC, best of interleaved rounds) | `predict` per request | `predict_batch` per step | ratio |",
        "| --- | --- | --- | --- |",
    ]
    measured = p["batched_predictor"]
    for n in ("8", "64"):
        row = measured[n]
        rows.append(f"| {n} envs | {rate(row['per_call_steps_per_s'])} | {rate(row['batched_steps_per_s'])} | {row['batched_over_per_call']:.2f}x |")
    e = measured["evaluation_501"]
    rows.append(f"| 501-episode evaluation, seconds | {e['per_call_s']:.2f} | {e['batched_s']:.2f} | {e['per_call_over_batched']:.2f}x |")
    return rows


def threads_table(b: dict[str, Any]) -> list[str]:
    """Thread placement, from one `lanechange bench --json` run: each ratio is over the 1-thread time."""

    def cell(key: str, ratio: str) -> str:
        return f"{us(b[key])} ({b[ratio]:.2f}x)"

    pause = f"{b['batch_pause_ms']:g} ms"
    return [
        "| thread placement (`lanechange bench --json`, per env / per prediction) | 1 thread | 2 threads placed by the scheduler | 2 threads pinned one per CPU |",
        "| --- | --- | --- | --- |",
        f"| 64-env `BatchAgentEnv` step | {us(b['batch64_step_us_per_env_1_thread'])} | "
        f"{cell('batch64_step_us_per_env_2_threads', 'batch64_speedup_2_over_1')} | "
        f"{cell('batch64_step_us_per_env_2_pinned_threads', 'batch64_speedup_2_pinned_over_1')} |",
        f"| the same, a {pause} pause before every step | {us(b['batch64_paused_step_us_per_env_1_thread'])} | "
        f"{cell('batch64_paused_step_us_per_env_2_threads', 'batch64_paused_speedup_2_over_1')} | "
        f"{cell('batch64_paused_step_us_per_env_2_pinned_threads', 'batch64_paused_speedup_2_pinned_over_1')} |",
        f"| the same 64 envs as two independent 32-env batches on two OS threads | - | "
        f"{cell('batch64_step_us_per_env_two_independent_halves', 'batch64_speedup_two_independent_halves_over_1')} | - |",
        f"| GRU predictions, batch 64, `{b['gru_kernels']}`, each batch after a {pause} pause | {us(b['gru_batch64_us_per_sample'])} | "
        f"{cell('gru_batch64_2_threads_us_per_sample', 'gru_batch64_speedup_2_over_1')} | "
        f"{cell('gru_batch64_2_pinned_threads_us_per_sample', 'gru_batch64_speedup_2_pinned_over_1')} |",
    ]


def python_placement_table(m: dict[str, Any]) -> list[str]:
    """The Python forms with the pool pinned and left to the scheduler (`python -m lanechange_mpc.bench --thread-placement`)."""
    pinned, free = m["pinned"], m["free"]
    assert pinned["pinned_cpus"], "the pinned column's pool was not pinned"
    return [
        "| `python -m lanechange_mpc.bench --thread-placement` (steps/s, best of alternating processes) | pool pinned one worker per CPU | left to the scheduler | pinned / scheduler |",
        "| --- | --- | --- | --- |",
        f"| `env.step` through `gymnasium.make` (runs no pool: its ratio is the host's noise) | {rate(pinned['single_env_steps_per_s'])} | "
        f"{rate(free['single_env_steps_per_s'])} | {m['single_env_pinned_over_free']:.2f}x |",
        f"| native vector env, 64 envs | {rate(pinned['vector64_steps_per_s'])} | {rate(free['vector64_steps_per_s'])} | "
        f"{m['vector64_pinned_over_free']:.2f}x |",
        f"| the same, a {m['pause_s'] * 1000:.0f} ms pause before every step | {rate(pinned['vector64_paused_steps_per_s'])} | "
        f"{rate(free['vector64_paused_steps_per_s'])} | {m['vector64_paused_pinned_over_free']:.2f}x |",
        f"| 64-env vector env / single env | {pinned['vector64_over_single']:.2f}x | {free['vector64_over_single']:.2f}x | - |",
    ]


def benchmark_tables() -> list[str]:
    default, heldout = load("benchmarks/lanechange_bench.json"), load("benchmarks/lanechange_bench_seed10000.json")
    threads, placement = load("benchmarks/lanechange_bench_threads.json"), load("benchmarks/thread_placement.json")["thread_placement"]
    # The two placement tables compare paused steps of the Rust batch and of the Python vector form: the
    # same pause, or their rows do not compare.
    if "batch_pause_ms" not in threads:
        raise SystemExit("results/benchmarks/lanechange_bench_threads.json records no batch_pause_ms: regenerate it with `lanechange bench --json`")
    if abs(placement["pause_s"] * 1e3 - threads["batch_pause_ms"]) > 1e-9:
        raise SystemExit(
            f"the thread-placement files paused differently: {threads['batch_pause_ms']} ms (lanechange bench) and "
            f"{placement['pause_s'] * 1e3} ms (python -m lanechange_mpc.bench --thread-placement)"
        )
    return [
        *rust_table(default, heldout),
        "",
        *python_tables(load("benchmarks/python_bench.json")),
        "",
        *batched_predictor_table(load("benchmarks/batched_predictor.json")),
        "",
        *threads_table(threads),
        "",
        *python_placement_table(placement),
    ]


def summaries(folder: str) -> dict[str, dict[str, str]]:
    """The rows of `results/<folder>/results.csv` (as `lanechange evaluate` writes it) by driver."""
    with (ROOT / "results" / folder / "results.csv").open(newline="") as f:
        return {row["driver"]: row for row in csv.DictReader(f)}


def fixed(value: str, digits: int) -> str:
    """A CSV number to `digits` decimals; `-` for an empty cell (a metric the driver has none of)."""
    return "-" if value == "" else f"{float(value):.{digits}f}"


def share(row: dict[str, str], column: str) -> str:
    """A rate of episodes to 3 decimals, from its episode count: the CSV's 4-decimal rate rounded once more
    can land on the wrong side of a half (a rate just above x.xxx5 is written x.xxx5, then rounded down)."""
    episodes = int(row["episodes"])
    return f"{round(float(row[column]) * episodes) / episodes:.3f}"


def evaluation_table(folder: str, unhedged_folder: str) -> list[str]:
    """The four baseline drivers of `folder` and the GRU-MPC without the onset hedge of `unhedged_folder`."""
    rows = [
        "| EV driver | collision rate | off-road rate | min. ellipse mean / worst | min. distance mean / worst [m] | mean speed [m/s] | mean abs. jerk [m/s^3] | prediction RMSE 1 s / 2 s [m] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    hedged, unhedged = summaries(folder), summaries(unhedged_folder)
    for label, row in (
        ("`gru_mpc`", hedged["gru_mpc"]),
        ("`cv_mpc`", hedged["cv_mpc"]),
        ("`oracle_mpc`", hedged["oracle_mpc"]),
        ("`mpc` (no safety constraint)", hedged["mpc"]),
        ("`gru_mpc`, `--no-onset-hedge`", unhedged["gru_mpc"]),
    ):
        rows.append(
            f"| {label} | {share(row, 'collision_rate')} | {share(row, 'off_road_rate')} | "
            f"{fixed(row['mean_min_ellipse_value'], 4)} / {fixed(row['worst_min_ellipse_value'], 2)} | "
            f"{fixed(row['mean_min_distance_m'], 3)} / {fixed(row['worst_min_distance_m'], 2)} | "
            f"{fixed(row['mean_speed_m_s'], 2)} | {fixed(row['mean_abs_jerk'], 2)} | "
            f"{fixed(row['prediction_rmse_1s_m'], 2)} / {fixed(row['prediction_rmse_2s_m'], 2)} |"
        )
    return rows


def prediction_phase_table() -> list[str]:
    rows = [
        "| EV driver (paper preset, seeds 0..499) | before onset 0.5 / 1 / 2 s | first second after onset 0.5 / 1 / 2 s | steady 0.5 / 1 / 2 s |",
        "| --- | --- | --- | --- |",
    ]
    for folder, suffix in (("evaluation", ""), ("evaluation_heldout", " (seeds 10000..10499)")):
        drivers = summaries(folder)
        for driver in ("gru_mpc", "cv_mpc"):
            cells = [
                " / ".join(fixed(drivers[driver][f"prediction_rmse_{phase}_{horizon}s_m"], 3) for horizon in ("0.5", "1", "2"))
                for phase in ("before_onset", "after_onset", "steady")
            ]
            rows.append(f"| `{driver}`{suffix} | {' | '.join(cells)} |")
    return rows


def rl_table() -> list[str]:
    """Each agent's row of its run's table, then the baselines of the first PPO run (the same 101 episodes)."""
    rows = [
        "| EV driver | collision rate | off-road rate | min. ellipse mean / worst | mean min. distance [m] | mean speed [m/s] | mean abs. jerk | mean abs. steering rate |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def row(label: str, r: dict[str, str]) -> str:
        return (
            f"| {label} | {share(r, 'collision_rate')} | {share(r, 'off_road_rate')} | "
            f"{fixed(r['mean_min_ellipse_value'], 2)} / {fixed(r['worst_min_ellipse_value'], 2)} | "
            f"{fixed(r['mean_min_distance_m'], 2)} | {fixed(r['mean_speed_m_s'], 2)} | {fixed(r['mean_abs_jerk'], 2)} | "
            f"{fixed(r['mean_abs_steering_rate'], 3)} |"
        )

    for folder, name in [
        *((f"ppo_seed{s}", f"PPO seed {s}") for s in range(3)),
        *((f"sac_seed{s}", f"SAC seed {s}") for s in range(3)),
        ("dqn_seed0", "DQN on meta-actions, seed 0"),
    ]:
        run = load(f"rl/{folder}/run.json")
        wall = run["train_wall_time_s"]
        duration = f"{wall / 60:.1f} min" if wall >= 60 else f"{wall:.0f} s"
        agent = next(iter(summaries(f"rl/{folder}").values()))
        rows.append(row(f"{name} ({run['timesteps'] // 1000}k steps, {duration})", agent))
    baselines = summaries("rl/ppo_seed0")
    for driver, label in (
        ("gru_mpc", "`gru_mpc`"),
        ("cv_mpc", "`cv_mpc`"),
        ("oracle_mpc", "`oracle_mpc`"),
        ("mpc", "`mpc` (no safety constraint)"),
        ("gru_mpc_defensive", "`gru_mpc`, defensive preset"),
        ("game_mpc", "`game_mpc` (the game EV)"),
    ):
        rows.append(row(f"{label} (same 101 episodes)", baselines[driver]))
    return rows


def red_team_table() -> list[str]:
    """The collision rates of results/red_team/summary.json (`python -m lanechange_mpc.red_team`)."""
    rows = [
        "| EV driver (preset) | PPO TV collisions, mean ± sd over 3 seeds | range | paper TV-MPC | reactive TV | game TV |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    names = {"gru_mpc": "GRU-MPC", "cv_mpc": "CV-MPC", "game_mpc": "game EV"}

    def percent(rate: float) -> str:
        return "0" if rate == 0 else f"{100 * rate:.1f} %"

    for ev in load("red_team/summary.json"):
        rates = [100 * r for r in ev["ppo_tv_collision_rates"]]
        preset = "hedged" if ev["ev"].startswith("hedged") else ev["ev_mpc"]
        rows.append(
            f"| {names[ev['ev_driver']]} ({preset}) | {statistics.mean(rates):.1f} ± {statistics.stdev(rates):.1f} % | "
            f"{min(rates):.1f} - {max(rates):.1f} % | {percent(ev['tv_mpc_collision_rate'])} | "
            f"{percent(ev['tv_reactive_mpc_collision_rate'])} | {percent(ev['tv_game_mpc_collision_rate'])} |"
        )
    return rows


def self_play_table(evaluation: str) -> list[str]:
    """The rounds of results/self_play/summary.json on the seeds of `evaluation`, as `python -m
    lanechange_mpc.self_play` writes them."""
    from lanechange_mpc.self_play import table

    return table(load("self_play/summary.json")[evaluation]).splitlines()


def paper_scenario_table() -> list[str]:
    rows = [
        "| EV driver (`--predictor`, options) | collision | closest footprint distance | smallest ellipse value | EV speed min / end | EV lowest y | TV final y |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for folder, label in (
        ("paper", "GRU (default: shipped model, onset hedge)"),
        ("paper_unhedged", "GRU, `--no-onset-hedge` (the paper's constraint)"),
        ("paper_cv", "constant velocity (`--predictor cv`)"),
        ("paper_oracle", "oracle (`--predictor oracle`)"),
        ("paper_defensive", "GRU, `--ev-mpc defensive`"),
    ):
        run = load(f"{folder}/paper_scenario.json")
        ev, tv = run["ev_states"], run["tv_states"]
        speeds = [state[3] for state in ev]
        rows.append(
            f"| {label} | {'yes' if run['collision'] else 'no'} | {run['min_distance_m']:.2f} m | {run['min_ellipse_value']:.3f} | "
            f"{min(speeds):.2f} / {speeds[-1]:.2f} m/s | {min(state[1] for state in ev):.3f} m | {tv[-1][1]:.3f} m |"
        )
    return rows


def rllib_runs(*names: str) -> list[tuple[dict[str, Any], dict[str, str]]]:
    """Each RLlib run's `result.json` (`python -m lanechange_mpc.rllib_train ... --out results/rl/<name>`) and
    its agent's row of the run's evaluation table."""
    runs = []
    for name in names:
        result = load(f"rl/{name}/result.json")
        agent = next(row for driver, row in summaries(f"rl/{name}").items() if driver.startswith("rllib_"))
        runs.append((result, agent))
    return runs


def rllib_label(result: dict[str, Any]) -> str:
    return f"{result['env_runners']} x {result['envs_per_runner']}"


def rllib_throughput_table() -> list[str]:
    """docs/scale-out.md: the 16,384-step runs' throughput by env runners."""
    rows = [
        "| env runners x sub-envs | env steps/s, training (sampling + learning) | env steps/s, sampling alone | train time [s] | load average |",
        "| --- | --- | --- | --- | --- |",
    ]
    for result, _ in rllib_runs("rllib_ppo_1x8_seed0", "rllib_ppo_2x8_seed0", "rllib_ppo_2x4_seed0"):
        low, high = min(result["load_average_1m"]), max(result["load_average_1m"])
        rows.append(
            f"| {rllib_label(result)} | {rate(result['env_steps_per_s'])} | {rate(result['sampling']['env_steps_per_s'])} | "
            f"{result['train_wall_time_s']:.1f} | {low:.1f}-{high:.1f} |"
        )
    return rows


def rllib_learning_table() -> list[str]:
    """docs/scale-out.md: each RLlib run's learning (first and last iteration) and its evaluation."""
    rows = [
        "| run | mean return | mean episode length [steps] | env steps/s training / sampling | evaluation |",
        "| --- | --- | --- | --- | --- |",
    ]
    names = ("rllib_ppo_1x8_100k_seed0", "rllib_ppo_2x8_100k_seed0", "rllib_ppo_1x8_seed0", "rllib_ppo_2x8_seed0", "rllib_ppo_2x4_seed0")
    for result, agent in rllib_runs(*names):
        first, last = result["iterations"][0], result["iterations"][-1]
        episodes = int(agent["episodes"])
        collisions, off_road = (round(float(agent[column]) * episodes) for column in ("collision_rate", "off_road_rate"))
        rows.append(
            f"| {rllib_label(result)}, {result['budget_timesteps']:,} steps | "
            f"{first['episode_return_mean']:.1f} -> {last['episode_return_mean']:.1f} | "
            f"{first['episode_len_mean']:.1f} -> {last['episode_len_mean']:.1f} | "
            f"{rate(result['env_steps_per_s'])} / {rate(result['sampling']['env_steps_per_s'])} | "
            f"{collisions}, {off_road}, {fixed(agent['mean_speed_m_s'], 2)} |"
        )
    return rows


#: Each page's tables by marker name.
PAGES: dict[str, dict[str, Callable[[], list[str]]]] = {
    "docs/benchmarks.md": {"benchmarks": benchmark_tables},
    "docs/results.md": {
        "evaluation_paper": lambda: evaluation_table("evaluation", "evaluation_unhedged_paper"),
        "evaluation_paper_heldout": lambda: evaluation_table("evaluation_heldout", "evaluation_unhedged_paper_heldout"),
        "evaluation_defensive": lambda: evaluation_table("evaluation_defensive", "evaluation_unhedged_defensive"),
        "evaluation_defensive_heldout": lambda: evaluation_table("evaluation_defensive_heldout", "evaluation_unhedged_defensive_heldout"),
        "prediction_phases": prediction_phase_table,
        "rl": rl_table,
    },
    "docs/paper-scenario.md": {"paper_scenario": paper_scenario_table},
    "docs/scale-out.md": {"rllib_throughput": rllib_throughput_table, "rllib_learning": rllib_learning_table},
    "docs/interaction.md": {
        "red_team": red_team_table,
        "self_play": lambda: self_play_table("evaluation"),
        "self_play_heldout": lambda: self_play_table("heldout"),
    },
}

MARKER = re.compile(r"<!-- table (\w+): begin -->\n.*?<!-- table \1: end -->", re.DOTALL)


def updated(page: str, tables: dict[str, Callable[[], list[str]]]) -> str:
    """`page` with each of its tables written afresh; an error for a table without markers or markers
    without a table."""
    found = MARKER.findall(page)
    if sorted(found) != sorted(tables):
        raise SystemExit(f"table markers {sorted(found)} do not match the tables {sorted(tables)}")

    def write(match: re.Match[str]) -> str:
        name = match.group(1)
        return "\n".join([f"<!-- table {name}: begin -->", *tables[name](), f"<!-- table {name}: end -->"])

    return MARKER.sub(write, page)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report whether the pages are up to date")
    args = parser.parse_args(argv)
    stale = []
    for name, tables in PAGES.items():
        path = ROOT / name
        page = path.read_text()
        new = updated(page, tables)
        if new != page:
            stale.append(name)
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print(f"{', '.join(stale)} out of date: run .venv/bin/python scripts/doc_tables.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
