#!/usr/bin/env bash
# The main job: set up, run the paper scenario (summary + out/paper_scenario.{json,png}), a short seeded
# evaluation of the GRU-MPC EV against the lane-changing TV-MPC, and a short Gymnasium rollout
# (GRU-MPC baseline vs a random policy; out/gym_rollout_frames.png).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT="${OUT:-out}"
target/release/lanechange paper --out "$OUT"
target/release/lanechange evaluate --ev gru_mpc --tv mpc --episodes 50 --seed 0
.venv/bin/python python_wrappers/examples/gymnasium_rollout.py --out "$OUT" --episodes 5
