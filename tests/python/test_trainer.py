"""`lanechange train-predictor` end to end at a tiny budget: every documented output exists."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CLI = REPO / "target" / "release" / "lanechange"


def test_train_predictor_writes_weights_metrics_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = subprocess.run(
        [str(CLI), "train-predictor", "--data", "paper", "--model", "seq2seq", "--epochs", "1", "--hidden", "8", "--seed", "3", "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    for name in ["model.safetensors", "metrics.json", "training_curve.png", "test_rmse_hist.png"]:
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["train_samples"] == 3973 and metrics["test_samples"] == 2649
    assert len(metrics["train_rmse"]) == metrics["iterations"] == 31
    assert len(metrics["test_rmse_per_sample"]) == 2649
    assert set(metrics["test_rmse_at_s"]) == {"1", "2", "3"}
    assert metrics["cv_test_rmse"] > 0 and set(metrics["cv_test_rmse_at_s"]) == {"1", "2", "3"}
    # The trained file is usable by the pure-Rust predictor.
    history = tmp_path / "history.json"
    history.write_text(json.dumps({"history": [[2.0 * i, 7.875] for i in range(30)]}))
    predicted = subprocess.run(
        [str(CLI), "predict", "--history", str(history), "--model", str(out / "model.safetensors")], capture_output=True, text=True, check=True
    )
    assert len(json.loads(predicted.stdout)["future"]) == 30


def test_train_predictor_rejects_bad_arguments(tmp_path: Path) -> None:
    result = subprocess.run([str(CLI), "train-predictor", "--data", "nonsense", "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert result.returncode != 0
    assert "nonsense" in result.stderr


def test_training_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    runs = []
    for name in ["a", "b"]:
        out = tmp_path / name
        args = [
            str(CLI),
            "train-predictor",
            "--data",
            "paper",
            "--model",
            "seq2seq",
            "--epochs",
            "2",
            "--hidden",
            "8",
            "--seed",
            "5",
            "--out",
            str(out),
        ]
        subprocess.run(args, capture_output=True, check=True)
        runs.append((out / "model.safetensors").read_bytes())
    assert runs[0] == runs[1]
