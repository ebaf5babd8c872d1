"""Shared pytest set-up: a headless matplotlib backend and the package import."""

import os

# Headless: render_mode="human" draws with matplotlib's Agg backend.
os.environ.setdefault("MPLBACKEND", "Agg")
