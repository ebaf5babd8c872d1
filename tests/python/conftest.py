import os

# Headless: render_mode="human" draws with matplotlib's Agg backend.
os.environ.setdefault("MPLBACKEND", "Agg")
