#!/usr/bin/env bash
# The Python package's suite: builds the wheel with maturin, installs it with pip into a clean
# virtual environment (only the wheel and what it needs: does it import?), then into the test
# environment, and runs pytest on crates/dcm-py/tests against the `dcm` binary that
# `cargo test` built (the daemon tests start it). Everything lives under target/.
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
tools=target/py-tools
clean=target/py-clean
wheels=target/wheels/dev
rm -rf "$clean" "$wheels"
if [ ! -x "$tools/bin/pytest" ]; then
    "$python" -m venv "$tools"
fi
"$tools/bin/pip" install --quiet --disable-pip-version-check -r crates/dcm-py/requirements-test.txt
# The dev profile: the workspace's test build already compiled every dependency for it.
"$tools/bin/maturin" build --quiet -m crates/dcm-py/Cargo.toml -o "$wheels" --interpreter "$tools/bin/python"
wheel=$(ls "$wheels"/dcm-*.whl)
"$python" -m venv "$clean"
"$clean/bin/pip" install --quiet --disable-pip-version-check "$wheel"
"$clean/bin/python" -c "import dcm, numpy; print('clean venv:', dcm.__name__, dcm.__version__, 'with numpy', numpy.__version__)"
"$tools/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheel"
DCM_BIN=${DCM_BIN:-target/debug/dcm} "$tools/bin/python" -m pytest -q -p no:cacheprovider crates/dcm-py/tests
