#!/usr/bin/env bash
# The stable-baselines3 comparison runs reported in the README (background, ~45 min on this machine):
# PPO at 200k steps with seeds 0, 1, 2 (two at a time), and SAC at 5k steps with seed 0 (SAC runs at
# ~10-20 steps/s here, so 200k steps would take hours), each evaluated on the baseline evaluation's 100
# seeded scenarios + the paper scenario. Logs in results/rl/<run>/log.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
run() {
    local name=$1; shift
    mkdir -p "results/rl/$name"
    .venv/bin/python -m lanechange_mpc.sb3_compare "$@" --out "results/rl/$name" > "results/rl/$name/log.txt" 2>&1
}
case "${1:-all}" in
    ppo) run ppo_seed0 --algo ppo --timesteps 200000 --seed 0 &
         run ppo_seed1 --algo ppo --timesteps 200000 --seed 1
         wait
         run ppo_seed2 --algo ppo --timesteps 200000 --seed 2 ;;
    sac) run sac_seed0 --algo sac --timesteps 5000 --seed 0 ;;
    all) "$0" ppo; "$0" sac ;;
esac
