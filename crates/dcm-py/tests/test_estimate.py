"""dcm.PartnerEstimator and the loop without an oracle (dcm.sim.execute(..., estimate=True))."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dcm
from conftest import scenario_path

K, D, GOAL = (40.0, 40.0, 4.0), (10.0, 10.0, 1.0), (0.2, 0.0, 0.5)


def samples(seconds: float, switch_at: float | None = None, new_goal: tuple = GOAL, seed: int = 3):
    """A box (1 kg, 0.36 x 0.64 m) moved along sines by hands whose force sensors read what
    moves it so, against a spring-damper partner, with the bench's noise (0.9 N, 0.27 N m on the
    hands' mean; 1 mm, 0.2 degrees on the pose)."""
    rng = np.random.default_rng(seed)
    mass, inertia, g = 1.0, (0.36**2 + 0.64**2) / 12.0, 9.81
    amplitude, omega = np.array([0.15, 0.1, 0.4]), np.array([1.3, 1.7, 1.1])
    for k in range(int(seconds * 100) + 1):
        t = k / 100.0
        goal = np.array(new_goal if switch_at is not None and t >= switch_at else GOAL)
        phase = omega * t + np.arange(3)
        y = np.array([0.0, 0.0, 0.3]) + amplitude * np.sin(phase)
        v = amplitude * omega * np.cos(phase)
        a = -amplitude * omega**2 * np.sin(phase)
        partner = np.array(K) * (goal - y) - np.array(D) * v
        hands = np.array([mass, mass, inertia]) * a + np.array([0.0, mass * g, 0.0]) - partner
        hands = hands + np.array([0.9, 0.9, 0.27]) * rng.standard_normal(3)
        pose = y + np.array([1e-3, 1e-3, math.radians(0.2)]) * rng.standard_normal(3)
        yield t, tuple(pose), tuple(v), tuple(hands)


@pytest.fixture(scope="module")
def task() -> dcm.Task:
    return dcm.Scenario.load(scenario_path("goal_change_150_to_m55")).task()


def test_the_estimator_finds_the_partner_and_a_change_of_mind(task: dcm.Task) -> None:
    estimator = dcm.PartnerEstimator(task)
    changes = []
    for sample in samples(8.0, switch_at=5.0, new_goal=(-0.1, 0.0, 0.5)):
        changes += estimator.update(*sample)["changes"]
    assert changes and all(c["dof"] == "x" for c in changes), changes
    assert 5.0 <= changes[0]["t"] <= 5.3, changes[0]["t"]
    x, z, phi = estimator.estimate()["dofs"]
    assert x["role"] == "leader" and x["goal_identified"], x
    assert x["goal"] == pytest.approx(-0.1, abs=0.03) and x["stiffness"] == pytest.approx(40.0, rel=0.1)
    assert phi["goal"] == pytest.approx(0.5, abs=math.radians(5.0)), phi
    assert estimator.stats["used"] > 790 and estimator.settings["cusum_threshold"] == 12.0


def test_bad_samples_are_rejected_with_their_reason(task: dcm.Task) -> None:
    estimator = dcm.PartnerEstimator(task)
    for sample in samples(1.0):
        estimator.update(*sample)
    rejected = estimator.update(1.01, (0.0, 0.0, 0.0), (0.0, float("nan"), 0.0), (0.0, 9.81, 0.0))["outcome"]
    assert rejected["status"] == "rejected" and rejected["kind"] == "invalid", rejected
    assert rejected["reason"].startswith("object.velocity.z: NaN"), rejected
    late = estimator.update(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 9.81, 0.0))["outcome"]
    assert (late["status"], late["kind"]) == ("rejected", "time_order"), late
    assert estimator.stats["invalid"] == 1 and estimator.stats["time_order"] == 1
    assert [r["kind"] for r in estimator.rejections] == ["invalid", "time_order"]
    with pytest.raises(dcm.InvalidArgument, match="cusum_treshold"):
        dcm.PartnerEstimator(task, settings={"cusum_treshold": 10.0})
    with pytest.raises(dcm.InvalidArgument, match="^estimate.period: "):
        dcm.PartnerEstimator(task, settings={"period": -1.0})


def test_the_loop_without_an_oracle_detects_the_hidden_switch(task: dcm.Task) -> None:
    # Told the task without its switch, the robot plans 150 degrees; the partner changes their
    # mind to -55 degrees at 6 s (measured: raised at 6.03 s; the first ask found no plan from
    # the turning object, the next, 0.5 s later, one for -54.9 +- 2.4 degrees).
    told = task.without_switches()
    assert task.switch_times == [6.0] and told.switch_times == []
    plan = dcm.plan(told)
    trace = dcm.sim.execute(plan, task, control="mpc", estimate=True, untimed=True)
    estimate = trace.mpc["estimate"]
    first = next(c for c in estimate["changes"] if c["dof"] == "phi")
    assert 6.0 <= first["t"] <= 6.3, first["t"]
    partner = [r for r in trace.mpc["replans"] if r["cause"]["kind"] == "partner"]
    assert partner and partner[0]["t"] >= first["t"], trace.mpc["replans"]
    assert any(r["outcome"] == "replanned" for r in partner), trace.mpc["replans"]
    assert math.degrees(trace.pose[-1][2]) == pytest.approx(-55.0, abs=5.0)
    with pytest.raises(dcm.InvalidArgument, match="^estimate: "):
        dcm.sim.execute(plan, task, estimate=True)
