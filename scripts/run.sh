#!/usr/bin/env bash
# The main job: set up what it needs (`setup.sh --runtime`: no torch, no RL libraries), run the paper
# scenario (summary + out/paper_scenario.{json,png}), a short seeded evaluation of the GRU-MPC and
# CV-MPC EVs against the lane-changing TV-MPC with the paper's and the defensive MPC preset
# (out/evaluation*/), and a short Gymnasium rollout (GRU-MPC baseline vs a random policy;
# out/gym_rollout_frames.png).
set -euo pipefail
cd "$(dirname "$0")/.."
# LANECHANGE_SKIP_SETUP=1: the set-up has been done (the test suite runs this script that way).
[ "${LANECHANGE_SKIP_SETUP:-0}" = 1 ] || bash scripts/setup.sh --runtime
OUT="${OUT:-out}"
target/release/lanechange paper --out "$OUT"
for preset in paper defensive; do
    target/release/lanechange evaluate --drivers gru_mpc,cv_mpc --ev-mpc "$preset" --episodes 50 --seed 0 --out "$OUT/evaluation_$preset"
done
.venv/bin/python python_wrappers/examples/gymnasium_rollout.py --out "$OUT" --episodes 5
