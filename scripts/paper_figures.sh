#!/usr/bin/env bash
# The paper's three figures from scratch (about a minute after set-up):
#   Fig. 1  OUT/fig1_training_rmse.png   training RMSE per iteration of the paper's GRU stack (paper data)
#   Fig. 2  OUT/fig2_test_rmse_hist.png  per-sample test RMSE histogram of that run (2649 test samples)
#   Fig. 3  OUT/fig3_scenario.png        the two-vehicle scenario, EV-MPC with a GRU trained here from
#                                        scratch on the paper data (the seq2seq variant; predictions dotted)
# plus each run's metrics.json and the scenario's JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/paper_figures}"
bash scripts/setup.sh > /dev/null
target/release/lanechange train-predictor --data paper --model paper --epochs 30 --seed 0 --out "$OUT/paper_stack"
target/release/lanechange train-predictor --data paper --model seq2seq --epochs 30 --seed 0 --out "$OUT/seq2seq"
target/release/lanechange paper --predictor gru --model "$OUT/seq2seq/model.safetensors" --out "$OUT/scenario"
cp "$OUT/paper_stack/training_curve.png" "$OUT/fig1_training_rmse.png"
cp "$OUT/paper_stack/test_rmse_hist.png" "$OUT/fig2_test_rmse_hist.png"
cp "$OUT/scenario/paper_scenario.png" "$OUT/fig3_scenario.png"
echo "wrote $OUT/fig1_training_rmse.png, $OUT/fig2_test_rmse_hist.png, $OUT/fig3_scenario.png"
