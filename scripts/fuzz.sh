#!/usr/bin/env bash
# Runs one fuzz target for SECONDS (default 600): bash scripts/fuzz.sh decode_request|decode_plan|parse_scenario [SECONDS]
# Needs a nightly toolchain and cargo-fuzz (cargo install cargo-fuzz). The scenario target starts
# from the catalogue and the malformed scenarios; corpora and crashes stay under fuzz/ (ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
target=${1:?target: decode_request, decode_plan or parse_scenario}
seconds=${2:-600}
corpus=fuzz/corpus/$target
mkdir -p "$corpus"
if [ "$target" = parse_scenario ]; then
    cp examples/scenarios/*.toml tests/scenarios/malformed/*.toml tests/scenarios/solvable/*.toml "$corpus"/
fi
cd fuzz
cargo +nightly fuzz run "$target" "corpus/$target" -- -max_total_time="$seconds" -rss_limit_mb=4096
