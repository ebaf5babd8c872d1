"""The README's examples run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_gymnasium_rollout_example_writes_its_frames(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(REPO / "python_wrappers" / "examples" / "gymnasium_rollout.py"), "--out", str(tmp_path), "--episodes", "1"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "gru_mpc" in result.stdout and "random" in result.stdout
    assert (tmp_path / "gym_rollout_frames.png").stat().st_size > 0


def test_the_main_job_runs_after_set_up(tmp_path: Path) -> None:
    """`bash scripts/run.sh`, the README's first command, minus the set-up the test suite has done."""
    env = {**os.environ, "LANECHANGE_SKIP_SETUP": "1", "OUT": str(tmp_path), "MPLBACKEND": "Agg"}
    result = subprocess.run(["bash", str(REPO / "scripts" / "run.sh")], cwd=REPO, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    for name in [
        "paper_scenario.json",
        "paper_scenario.png",
        "evaluation_paper/results.md",
        "evaluation_defensive/results.md",
        "gym_rollout_frames.png",
    ]:
        assert (tmp_path / name).stat().st_size > 0, name


def test_own_predictor_example_trains_evaluates_and_plots(tmp_path: Path) -> None:
    """`python_wrappers/examples/own_predictor.py` on a small setting (1 epoch, 3 episodes per driver)."""
    result = subprocess.run(
        [sys.executable, str(REPO / "python_wrappers" / "examples" / "own_predictor.py"), "--epochs", "1", "--episodes", "3", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "mlp_mpc" in result.stdout and "test RMSE" in result.stdout
    rows = (tmp_path / "results.csv").read_text()
    assert all(name in rows for name in ("gru_mpc", "cv_mpc", "oracle_mpc", "mlp_mpc"))
    for name in ("data.npz", "mlp.pt", "episodes.json", "distributions.png", "comparison.png"):
        assert (tmp_path / name).stat().st_size > 0, name
