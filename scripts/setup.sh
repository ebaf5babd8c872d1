#!/usr/bin/env bash
# Sets up LaneChangeMPC on a fresh machine, idempotently.
#   bash scripts/setup.sh            everything the tests need:
#     - the Rust workspace in release mode (binary target/release/lanechange),
#     - the project venv .venv (Python 3.11) with requirements-dev.txt (including torch==2.13.0, whose
#       libtorch the GRU trainer links),
#     - the trainer target/release/lanechange-train (tch, feature `train`),
#     - the Python package lanechange_mpc built by maturin into that venv;
#   bash scripts/setup.sh --runtime  only what the main job uses: the workspace, a venv with
#     requirements.txt (numpy, gymnasium, matplotlib, maturin: ~100 MB, no torch) and the package.
# Re-running reuses target/ and .venv; a changed requirements file is re-installed.
set -euo pipefail
cd "$(dirname "$0")/.."

MODE=full
[ "${1:-}" = "--runtime" ] && MODE=runtime

PYTHON="${PYTHON:-python3.11}"
command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }
command -v "$PYTHON" >/dev/null || { echo "$PYTHON not found: LaneChangeMPC needs CPython 3.11" >&2; exit 1; }

echo "==> cargo build --release (workspace)"
cargo build --release --locked

if [ ! -x .venv/bin/python ]; then
    echo "==> creating .venv"
    "$PYTHON" -m venv .venv
fi

# The stamp holds the digest of what was installed; the full set includes the runtime one.
requirements_digest() { cat requirements.txt "$@" | sha256sum | cut -d' ' -f1; }
stamp=.venv/.requirements.sha256
full=$(requirements_digest requirements-dev.txt)
runtime=$(requirements_digest)
installed=$(cat "$stamp" 2>/dev/null || true)
if [ "$MODE" = full ] && [ "$installed" != "$full" ]; then
    # torch's CUDA wheels (the only torch 2.13.0 on PyPI) make the full venv large; a full disk would
    # otherwise surface deep inside pip as an OSError. No pip cache: it would hold the wheels twice.
    free_gb=$(df -Pk . 2>/dev/null | awk 'NR == 2 { print int($4 / 1048576) }' || true)
    if [ -n "$free_gb" ] && [ "$free_gb" -lt 8 ]; then
        echo "warning: ${free_gb} GB free here; the test venv needs about 8 GB while it installs" >&2
    fi
    echo "==> pip install -r requirements-dev.txt"
    .venv/bin/python -m pip install --quiet --no-cache-dir --upgrade pip
    .venv/bin/python -m pip install --quiet --no-cache-dir -r requirements-dev.txt
    echo "$full" > "$stamp"
elif [ "$MODE" = runtime ] && [ "$installed" != "$full" ] && [ "$installed" != "$runtime" ]; then
    echo "==> pip install -r requirements.txt"
    .venv/bin/python -m pip install --quiet -r requirements.txt
    echo "$runtime" > "$stamp"
fi

if [ "$MODE" = full ]; then
    echo "==> cargo build --release --features train --bin lanechange-train (links the venv's libtorch)"
    PATH="$PWD/.venv/bin:$PATH" LIBTORCH_USE_PYTORCH=1 cargo build --release --locked -p lanechange --features train --bin lanechange-train
fi

echo "==> maturin develop --release (lanechange_mpc into .venv)"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" .venv/bin/maturin develop --release --locked --quiet
