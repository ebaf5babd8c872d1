#!/usr/bin/env bash
# Regenerates every committed baseline result (docs/results.md, docs/paper-scenario.md): the paper
# scenario with each predictor, and the 4-driver evaluations with each MPC preset on the README's seeds
# 0..499 and on the held-out seeds 10000..10499 (never used to tune anything), plus the paper's
# unhedged constraint for comparison. ~1 min here. Needs `bash scripts/setup.sh --runtime` first.
#   bash scripts/evaluations.sh [OUT]     (default OUT=results)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-results}"
CLI=target/release/lanechange
PY=.venv/bin/python

$CLI paper --out "$OUT/paper"
$CLI paper --predictor cv --out "$OUT/paper_cv"
$CLI paper --predictor oracle --out "$OUT/paper_oracle"
$CLI paper --ev-mpc defensive --out "$OUT/paper_defensive"
$CLI paper --no-onset-hedge --out "$OUT/paper_unhedged"

for seed in 0 10000; do
    suffix=$([ "$seed" = 0 ] && echo "" || echo "_heldout")
    $PY -m lanechange_mpc.evaluate --episodes 500 --seed "$seed" --ev-mpc paper --out "$OUT/evaluation$suffix"
    $PY -m lanechange_mpc.evaluate --episodes 500 --seed "$seed" --ev-mpc defensive --out "$OUT/evaluation_defensive$suffix"
    # The paper's constraint without the onset hedge, GRU-MPC only.
    for preset in paper defensive; do
        $CLI evaluate --episodes 500 --seed "$seed" --ev-mpc "$preset" --no-onset-hedge --drivers gru_mpc --out "$OUT/evaluation_unhedged_$preset$suffix"
    done
done
$PY -m lanechange_mpc.evaluate --episodes 500 --seed 0 --ev-mpc comfort --out "$OUT/evaluation_comfort"
$CLI evaluate --episodes 500 --drivers gru_mpc,cv_mpc,oracle_mpc --ev-mpc defensive \
    --config results/evaluation_defensive_all_cut_ins/sim_config.json --out "$OUT/evaluation_defensive_all_cut_ins"
