#!/usr/bin/env bash
# Builds the release wheel and the release `dcm` binary, installs the wheel into target/py-bench,
# and runs the Python-against-Rust planning benchmark (crates/dcm-py/bench/plan_overhead.py).
# Arguments go to the harness (e.g. --repeat 30 --json).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
venv=target/py-bench
cargo build --release -p dcm-cli --bin dcm
[ -x "$venv/bin/maturin" ] || { "$python" -m venv "$venv"; "$venv/bin/pip" install --quiet maturin==1.16.0; }
rm -rf target/wheels/release
"$venv/bin/maturin" build --quiet --release -m crates/dcm-py/Cargo.toml -o target/wheels/release --interpreter "$venv/bin/python"
"$venv/bin/pip" install --quiet --force-reinstall target/wheels/release/dcm-*.whl
"$venv/bin/python" crates/dcm-py/bench/plan_overhead.py --dcm target/release/dcm "$@"
