"""The baseline evaluation and the stable-baselines3 comparison at tiny budgets: every documented file
and column exists."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

from lanechange_mpc import evaluate, sb3_compare

REPO = Path(__file__).resolve().parents[2]
CLI = REPO / "target" / "release" / "lanechange"
COLUMNS = [
    "driver",
    "episodes",
    "collision_rate",
    "off_road_rate",
    "mean_min_ellipse_value",
    "worst_min_ellipse_value",
    "mean_min_distance_m",
    "worst_min_distance_m",
    "mean_speed_m_s",
    "mean_time_lost_s",
    "mean_time_to_recover_s",
    "not_recovered_rate",
    "mean_abs_jerk",
    "mean_abs_steering_rate",
    "mean_solve_time_us",
    "p99_solve_time_us",
    "clarabel_stand_in_rate",
    "mpc_fallback_rate",
    "acceptable_cut_ins",
    "cut_in_completion_rate",
    "game_converged_rate",
    "mean_game_rounds",
    "prediction_rmse_1s_m",
    "prediction_rmse_2s_m",
    *(f"prediction_rmse_{phase}_{h}_m" for phase in ("before_onset", "after_onset", "steady") for h in ("0.5s", "1s", "2s")),
]


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == COLUMNS
    return rows


def test_python_evaluation_writes_every_file(tmp_path: Path) -> None:
    summaries = evaluate.main(["--episodes", "3", "--seed", "4", "--out", str(tmp_path)])
    rows = read_csv(tmp_path / "results.csv")
    assert [r["driver"] for r in rows] == ["gru_mpc", "cv_mpc", "oracle_mpc", "mpc"]
    assert all(r["episodes"] == "4" for r in rows), "3 seeded + the paper scenario"
    assert rows[2]["prediction_rmse_1s_m"] == "0.0000", "the oracle's prediction is the truth"
    assert rows[3]["prediction_rmse_1s_m"] == "", "no predictor without safety constraint"
    for name in ["results.md", "episodes.json", "distributions.png"]:
        assert (tmp_path / name).stat().st_size > 0
    assert len(summaries) == 4


def test_rust_cli_evaluation_matches_the_python_one(tmp_path: Path) -> None:
    subprocess.run([str(CLI), "evaluate", "--episodes", "3", "--seed", "4", "--out", str(tmp_path / "rust")], check=True, capture_output=True)
    evaluate.main(["--episodes", "3", "--seed", "4", "--out", str(tmp_path / "py")])
    rust = read_csv(tmp_path / "rust" / "results.csv")
    py = read_csv(tmp_path / "py" / "results.csv")
    timing = {"mean_solve_time_us", "p99_solve_time_us"}
    for r, p in zip(rust, py):
        assert {k: v for k, v in r.items() if k not in timing} == {k: v for k, v in p.items() if k not in timing}
    for name in ["results.md", "episodes.json", "min_distance_cdf.png", "min_ellipse_cdf.png"]:
        assert (tmp_path / "rust" / name).stat().st_size > 0
    # Every column of the tables is in the summaries too: the Python ones and the CLI's --json.
    summaries = evaluate.evaluate(["cv_mpc"], episodes=3, seed=4, progress=False)
    cli = json.loads(
        subprocess.run(
            [str(CLI), "evaluate", "--episodes", "3", "--seed", "4", "--drivers", "cv_mpc", "--json"], check=True, capture_output=True
        ).stdout
    )
    for summary in (summaries[0], cli[0]):
        assert set(COLUMNS) <= set(summary)
        for column in set(COLUMNS[1:]) - timing:
            value, cell = summary[column], py[1][column]
            assert (value is None) if cell == "" else abs(value - float(cell)) <= 5e-5, column


def test_ev_mpc_preset_reaches_the_drivers(tmp_path: Path) -> None:
    # Seed 30: a cut-in that the paper preset answers by steering, the defensive one by braking only.
    steering = {}
    for preset in ["paper", "defensive"]:
        results = evaluate.evaluate_drivers(["gru_mpc"], episodes=1, seed=30, include_paper=False, sim_config={"ev_mpc": preset}, progress=False)
        steering[preset] = results[0][1][0]["mean_abs_steering_rate"]
    assert steering["defensive"] < 1e-3 < steering["paper"], steering
    cli = subprocess.run(
        [str(CLI), "evaluate", "--episodes", "1", "--seed", "30", "--no-paper", "--drivers", "gru_mpc", "--ev-mpc", "defensive", "--json"],
        check=True,
        capture_output=True,
        text=True,
    )
    assert json.loads(cli.stdout)[0]["mean_abs_steering_rate"] == steering["defensive"]
    with pytest.raises(ValueError, match="defensive"):
        evaluate.evaluate_drivers(["gru_mpc"], episodes=1, sim_config={"ev_mpc": "reckless"}, progress=False)


def test_sb3_comparison_runs_end_to_end(tmp_path: Path) -> None:
    run = sb3_compare.main(["--algo", "ppo", "--timesteps", "256", "--n-envs", "2", "--seed", "1", "--eval-episodes", "2", "--out", str(tmp_path)])
    rows = read_csv(tmp_path / "results.csv")
    assert [r["driver"] for r in rows] == ["ppo_ev", "gru_mpc", "cv_mpc", "oracle_mpc", "mpc", "game_mpc", "gru_mpc_defensive"]
    for name in ["model.zip", "progress.csv", "run.json", "results.md"]:
        assert (tmp_path / name).stat().st_size > 0
    recorded = json.loads((tmp_path / "run.json").read_text())
    assert recorded["timesteps"] == 256 and recorded["seed"] == 1 and recorded["train_wall_time_s"] > 0
    assert run["summaries"][0]["driver"] == "ppo_ev"
    tv = sb3_compare.main(
        ["--algo", "sac", "--agent", "tv", "--timesteps", "64", "--seed", "1", "--eval-episodes", "1", "--out", str(tmp_path / "tv")]
    )
    assert [s["driver"] for s in tv["summaries"]] == ["sac_tv", "tv_mpc", "tv_reactive_mpc", "tv_game_mpc"]
    assert (tmp_path / "tv" / "results.md").read_text().startswith("Rows: the TV's driver"), "a learned TV's table says whose metrics it shows"
    assert not (tmp_path / "results.md").read_text().startswith("Rows:")
    dqn = sb3_compare.main(
        ["--algo", "dqn", "--timesteps", "200", "--n-envs", "2", "--seed", "1", "--eval-episodes", "1", "--out", str(tmp_path / "dqn")]
    )
    assert dqn["summaries"][0]["driver"] == "dqn_ev" and json.loads((tmp_path / "dqn" / "run.json").read_text())["action"] == "meta"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--episodes", "-3"], "--episodes"),
        (["--steps", "0"], "--steps"),
        (["--seed", str(2**64 - 1), "--episodes", "2"], "--seed"),
        (["--drivers", ""], "no driver"),
        (["--drivers", "foo", "--episodes", "0"], "unknown driver `foo`"),
        (["--drivers", "cv_mpc,external", "--episodes", "1"], "`external` has no actions"),
        (["--drivers", "cv_mpc,cv_mpc", "--episodes", "1"], "listed twice"),
        (["--predictor", "no_such_module:Thing"], "ModuleNotFoundError"),
        (["--predictor", "json:dumps"], "json:dumps is not a predictor"),
    ],
)
def test_bad_evaluation_arguments_are_usage_errors(argv, message, tmp_path, capsys) -> None:
    from lanechange_mpc.evaluate import main

    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_baselines_compared_with_an_agent_run_as_long_as_its_episodes():
    from lanechange_mpc.training import episode_steps, evaluate_agent

    assert (episode_steps("ev", {}), episode_steps("tv", {"ev_driver": "cv_mpc"})) == (50, 50)
    assert (episode_steps("ev", {"max_episode_steps": 20}), episode_steps("ev", {"max_episode_steps": 80})) == (20, 80)

    class Keep:
        def predict(self, obs, deterministic=True):
            return 0, None

    # The agent's episodes are as long as its training's: the keyword reaches the environment itself.
    metrics = evaluate_agent(Keep(), "ev", [0], include_paper=False, action="meta", env_kwargs={"max_episode_steps": 80})
    assert [m["steps"] for m in metrics] == [80]
