#!/usr/bin/env bash
# Every test: set up, then the Rust workspace tests (release: the MPC tests solve many QPs) and the
# Python suite in the project venv.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "==> style: cargo fmt --check, cargo clippy -D warnings, ruff check, ruff format --check, stubtest, the docs' result tables"
cargo fmt --all --check
cargo clippy --release --locked --workspace --all-targets --quiet -- -D warnings
.venv/bin/ruff check python_wrappers tests scripts
.venv/bin/ruff format --check python_wrappers tests scripts
.venv/bin/python -m mypy.stubtest --ignore-disjoint-bases --concise lanechange_mpc._core
.venv/bin/python scripts/doc_tables.py --check
echo "==> cargo test --release --workspace"
cargo test --release --locked --workspace --exclude lanechange-python
echo "==> cargo test --release -p lanechange-predictor --features train (tch against the pure-Rust GRU)"
PATH="$PWD/.venv/bin:$PATH" LIBTORCH_USE_PYTORCH=1 cargo test --release --locked -p lanechange-predictor --features train
echo "==> pytest"
.venv/bin/python -m pytest -q
