"""The README's examples run."""

from __future__ import annotations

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
