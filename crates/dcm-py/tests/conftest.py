"""Fixtures of the dcm Python tests: the repository's scenarios, and a real `dcm serve` daemon
(the binary in $DCM_BIN, built by the suite) on a service of its own."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

import dcm

ROOT = Path(__file__).resolve().parents[3]
SCENARIOS = ROOT / "examples" / "scenarios"
MALFORMED = ROOT / "tests" / "scenarios" / "malformed"


def scenario_path(name: str) -> Path:
    return SCENARIOS / f"{name}.toml"


@pytest.fixture(scope="session")
def box() -> dcm.Scenario:
    """The catalogue's 0.36 × 0.64 m box, translated and turned 90° (one regrasp per hand)."""
    return dcm.Scenario.load(scenario_path("box_translate_rotate"))


@pytest.fixture(scope="session")
def box_plan(box: dcm.Scenario) -> dcm.Plan:
    return dcm.plan(box)


@pytest.fixture(scope="session")
def dcm_binary() -> Path:
    candidates = [os.environ.get("DCM_BIN"), ROOT / "target" / "debug" / "dcm", ROOT / "target" / "release" / "dcm"]
    for c in candidates:
        if c and Path(c).is_file():
            return Path(c)
    pytest.fail("no dcm binary: build it (cargo build -p dcm-cli) or set DCM_BIN")


@pytest.fixture(scope="session")
def daemon(dcm_binary: Path):
    """A daemon serving its own service for this test session; stopped with SIGTERM after."""
    service = f"dcm/pytest-{os.getpid()}"
    process = subprocess.Popen(
        [str(dcm_binary), "serve", "--service", service, "--workers", "2"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    client = None
    while client is None:
        try:
            client = dcm.Client(service)
        except dcm.Unavailable:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                pytest.fail(f"the daemon did not start: {process.stderr.read() if process.stderr else ''}")
            time.sleep(0.05)
    yield service
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=60) == 0
