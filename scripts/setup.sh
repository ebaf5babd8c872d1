#!/usr/bin/env bash
# Sets up everything LaneChangeMPC needs on a fresh machine, idempotently:
#   - the Rust workspace in release mode (binary target/release/lanechange),
#   - the project venv .venv (Python 3.11) with the pinned tools of requirements-dev.txt (including
#     torch==2.13.0, whose libtorch the GRU trainer links),
#   - the trainer target/release/lanechange-train (tch, feature `train`),
#   - the Python package lanechange_mpc built by maturin into that venv.
# Re-running reuses target/ and .venv; a changed requirements file is re-installed.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3.11}"
command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }
command -v "$PYTHON" >/dev/null || { echo "$PYTHON not found: LaneChangeMPC needs CPython 3.11" >&2; exit 1; }

echo "==> cargo build --release (workspace)"
cargo build --release --locked

if [ ! -x .venv/bin/python ]; then
    echo "==> creating .venv"
    "$PYTHON" -m venv .venv
fi
stamp=.venv/.requirements-dev.sha256
want=$(sha256sum requirements-dev.txt | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "==> pip install -r requirements-dev.txt"
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet -r requirements-dev.txt
    echo "$want" > "$stamp"
fi

echo "==> cargo build --release --features train --bin lanechange-train (links the venv's libtorch)"
PATH="$PWD/.venv/bin:$PATH" LIBTORCH_USE_PYTORCH=1 cargo build --release --locked -p lanechange --features train --bin lanechange-train

echo "==> maturin develop --release (lanechange_mpc into .venv)"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" .venv/bin/maturin develop --release --locked --quiet
