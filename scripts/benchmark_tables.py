"""Writes the tables of docs/benchmarks.md from the benchmark files, so that every figure there is one a
command wrote: results/benchmarks/lanechange_bench.json (`lanechange bench --json`), its held-out twin
lanechange_bench_seed10000.json (`--seed 10000`), python_bench.json (`python -m lanechange_mpc.bench
--steps 20000 --rounds 3 --mpc --copies --out ...`) and batched_predictor.json (`python -m
lanechange_mpc.bench --batched-predictor --steps 64000 --rounds 5 --out ...`). The tables replace what lies between the markers
`<!-- tables: begin -->` and `<!-- tables: end -->`.

    .venv/bin/python scripts/benchmark_tables.py [--check]

`--check` only reports whether the page is up to date (exit status 1 if not).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "benchmarks.md"
BEGIN, END = "<!-- tables: begin -->", "<!-- tables: end -->"


def load(name: str) -> dict[str, Any]:
    return json.loads((ROOT / "results" / "benchmarks" / name).read_text())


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


def tables() -> str:
    default, heldout, python = load("lanechange_bench.json"), load("lanechange_bench_seed10000.json"), load("python_bench.json")
    return "\n".join([*rust_table(default, heldout), "", *python_tables(python), "", *batched_predictor_table(load("batched_predictor.json"))])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report whether docs/benchmarks.md is up to date")
    args = parser.parse_args(argv)
    page = PAGE.read_text()
    head, rest = page.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    updated = f"{head}{BEGIN}\n{tables()}\n{END}{tail}"
    if args.check:
        if updated != page:
            print("docs/benchmarks.md is out of date: run .venv/bin/python scripts/benchmark_tables.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(updated)
    return 0


if __name__ == "__main__":
    sys.exit(main())
