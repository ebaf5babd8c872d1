"""Shared pytest set-up: a headless matplotlib backend and the package import."""

import os

# Headless: render_mode="human" draws with matplotlib's Agg backend.
os.environ.setdefault("MPLBACKEND", "Agg")

from pathlib import Path

#: The repository root and the release CLI that the tests call.
REPO = Path(__file__).resolve().parents[2]
CLI = REPO / "target" / "release" / "lanechange"


def cli() -> str:
    """The release ``lanechange`` binary (built by the test command's set-up)."""
    return str(CLI)
