#!/usr/bin/env bash
# Builds the Python package (python/) from the checkout into a fresh venv and runs its
# tests. The tests compare with the CLI, so the release binary must be built first
# (`cargo build --release`); CARGO_TARGET_DIR is the target folder both builds share.
#   bash scripts/python-test.sh [VENV]   (default: $CARGO_TARGET_DIR/python-venv, made anew)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$(pwd)/target}"
venv="${1:-$CARGO_TARGET_DIR/python-venv}"
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
start=$(date +%s)
"$venv/bin/pip" install -q ./python "pytest>=7"
echo "python package built and installed in $(($(date +%s) - start)) s"
"$venv/bin/python" -m pytest -q -rs -s python/tests
