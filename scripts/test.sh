#!/usr/bin/env bash
# Runs every test of dcm: unit and property tests of each crate, the end-to-end tests in tests/
# (which drive the real `dcm` binary), and the Python package's suite (scripts/test-python.sh:
# the wheel built with maturin, installed into a fresh virtual environment, pytest). Ends with
# one line totalling them all.
set -euo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --workspace --all-targets 2>&1 | tee "$log" || status=$?
bash scripts/test-python.sh 2>&1 | tee -a "$log" || status=$?
# cargo: "test result: ok. 12 passed; 0 failed; …"; pytest: "43 passed in 1.8s" or "2 failed, 41 passed in …".
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     / passed in [0-9.]+s/ || / failed in [0-9.]+s/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
