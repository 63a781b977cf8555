#!/usr/bin/env bash
# Runs every test of dcm: unit and property tests of each crate, and the end-to-end tests in
# tests/ (which drive the real `dcm` binary).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets
