#!/usr/bin/env bash
# The main job: set up, run the paper scenario (summary + out/paper_scenario.{json,png}), then a short
# seeded evaluation of the constant-velocity-MPC EV against the lane-changing TV-MPC.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT="${OUT:-out}"
target/release/lanechange paper --out "$OUT"
target/release/lanechange evaluate --ev cv_mpc --tv mpc --episodes 50 --seed 0
