#!/usr/bin/env bash
# The stable-baselines3 comparison runs reported in the README (background on this 2-core machine):
# PPO at 200k steps with seeds 0, 1, 2 (two at a time) and SAC at 200k steps with seeds 0, 1, 2 (all
# three at once: SAC's updates make it the slow one), each evaluated on the baseline
# evaluation's 100 seeded scenarios + the paper scenario. Logs in results/rl/<run>/log.txt, wall times in
# results/rl/<run>/run.json.
set -euo pipefail
cd "$(dirname "$0")/.."
run() {
    local name=$1; shift
    rm -rf "results/rl/$name"
    mkdir -p "results/rl/$name"
    .venv/bin/python -m lanechange_mpc.sb3_compare "$@" --out "results/rl/$name" > "results/rl/$name/log.txt" 2>&1
}
case "${1:-all}" in
    ppo) run ppo_seed0 --algo ppo --timesteps 200000 --seed 0 &
         run ppo_seed1 --algo ppo --timesteps 200000 --seed 1
         wait
         run ppo_seed2 --algo ppo --timesteps 200000 --seed 2 ;;
    sac) run sac_seed0 --algo sac --timesteps 200000 --seed 0 &
         run sac_seed1 --algo sac --timesteps 200000 --seed 1 &
         run sac_seed2 --algo sac --timesteps 200000 --seed 2
         wait ;;
    # RL against the reactive driver (docs/interaction.md): a PPO EV against the reactive TV, and a PPO
    # TV against a reactive EV.
    reactive) run ppo_ev_vs_reactive_tv --algo ppo --timesteps 200000 --seed 0 --tv-driver reactive_mpc
              run ppo_tv_vs_reactive_ev --algo ppo --timesteps 200000 --seed 0 --agent tv --ev-driver reactive_mpc ;;
    all) "$0" ppo; "$0" sac; "$0" reactive ;;
    *) echo "usage: $0 [ppo|sac|reactive|all]" >&2; exit 2 ;;
esac
