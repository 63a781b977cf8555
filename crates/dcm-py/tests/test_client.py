"""dcm.Client against a real `dcm serve` process: Plan (with segments streamed), Replan,
Cancel, Health, execution in the daemon's dcm-sim, and the errors of bad requests."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dcm
from conftest import scenario_path


def test_health(daemon: str) -> None:
    client = dcm.Client(daemon)
    health = client.health()
    assert health["protocol_version"] == dcm.PROTOCOL_VERSION and health["workers"] == 2
    assert health["software_version"] == dcm.__version__
    assert client.service == daemon and daemon in repr(client)


def test_a_plan_from_the_daemon_equals_the_one_made_here(daemon: str, box: dcm.Scenario, box_plan: dcm.Plan) -> None:
    client = dcm.Client(daemon)
    plan = client.plan(box)
    assert plan.status == "OK" and plan.session_id is not None
    assert plan.report["reached_goal"] is True and plan.report["total_ms"] > 0
    assert plan.report["made_by"] == "daemon" and plan.report["worker_ms"] >= plan.report["total_ms"]
    # The same planner on the same task: the same plan, decoded from the wire, and the same
    # report: one schema, the same outcome, segments and figures (all but the timings).
    np.testing.assert_allclose(plan.pose, box_plan.pose, atol=1e-9)
    here, there = box_plan.report, plan.report
    assert set(here) == set(there), set(here) ^ set(there)
    timings = {"solve_ms", "ready_ms", "first_segment_ms", "total_ms", "worker_ms", "made_by"}
    for key in set(here) - timings - {"segments"}:
        assert here[key] == there[key], (key, here[key], there[key])
    assert [set(s) for s in here["segments"]] == [set(s) for s in there["segments"]]
    for a, b in zip(here["segments"], there["segments"], strict=True):
        assert {k: v for k, v in a.items() if k not in timings} == {k: v for k, v in b.items() if k not in timings}
    np.testing.assert_array_equal(plan.in_contact, box_plan.in_contact)
    # Its task is known, so it simulates here too.
    assert dcm.sim.playback(plan).rmse["x"] >= 0.0


def test_the_report_has_one_schema_in_process_through_the_daemon_and_from_solve(daemon: str, box: dcm.Scenario, box_plan: dcm.Plan) -> None:
    reports = {"planner": box_plan.report, "daemon": dcm.Client(daemon).plan(box).report, "solve": dcm.solve(box).report}
    keys = {made_by: set(r) for made_by, r in reports.items()}
    assert keys["planner"] == keys["daemon"] == keys["solve"], keys
    segment_keys = {made_by: {frozenset(s) for s in r["segments"]} for made_by, r in reports.items()}
    assert segment_keys["planner"] == segment_keys["daemon"] == segment_keys["solve"], segment_keys
    for made_by, r in reports.items():
        assert r["made_by"] == made_by and r["status"] == "OK" and r["reason"] is None
        assert r["task"] == "box_translate_rotate" and len(r["goal"]) == 3 and len(r["final_pose"]) == 3
    assert (reports["solve"]["solve"] is not None, reports["planner"]["solve"], reports["daemon"]["solve"]) == (True, None, None)


def test_segments_stream_in_as_an_iterator(daemon: str, box: dcm.Scenario) -> None:
    stream = dcm.Client(daemon).segments(box)
    assert isinstance(stream, dcm.SegmentStream) and stream.reply is None
    segments = list(stream)
    assert [s.index for s in segments] == list(range(len(segments))) and len(segments) >= 3
    first = segments[0]
    assert first.primitive and first.status in ("Converged", "Acceptable") and first.iterations > 0 and first.solve_ms > 0
    assert first.solver_status == first.status and isinstance(first.exact_goal, bool)
    assert first.ready_ms > 0 and first.duration > 0 and first.fallback is False
    assert first.transition and "Segment(" in repr(first)
    assert isinstance(first.plan, dcm.Plan) and len(first.plan) > 1
    reply = stream.reply
    assert isinstance(reply, dcm.Plan) and len(reply.segments) == len(segments)
    # A streamed segment says what the reply's report says of it, under the same names.
    for streamed, reported in zip(segments, reply.report["segments"], strict=True):
        for key, value in reported.items():
            assert getattr(streamed, key) == value, (key, getattr(streamed, key), value)
    assert next(iter(stream), None) is None


def test_replan_and_cancel(daemon: str, box: dcm.Scenario) -> None:
    client = dcm.Client(daemon)
    plan = client.plan(box)
    goal = (0.353553, 0.353553, 0.0)
    replanned = client.replan(plan.session_id, 0.5, goal)
    assert replanned.session_id == plan.session_id
    assert replanned.pose[-1] == pytest.approx(list(goal), abs=0.05)
    assert replanned.report["goal"] == pytest.approx(list(goal))
    # A goal given as an object with x, z and phi, and new partner parameters.
    again = client.replan(plan.session_id, 0.5, dcm.Pose(0.353553, 0.353553, math.pi / 2),
                          partner={"goal": (0.35, 0.35, 0.0), "stiffness": [0, 0, 0], "damping": [0, 0, 0]})
    assert again.status == "OK"
    # The same with a goal as a dict and the partner as a builder.
    builder = dcm.Partner(stiffness=(0, 0, 0), damping=(0, 0, 0), goal=dcm.Pose(0.35, 0.35, 0.0))
    third = client.replan(plan.session_id, 0.5, {"x": 0.353553, "z": 0.353553, "phi": math.pi / 2}, partner=builder, deadline=30.0)
    np.testing.assert_allclose(third.pose, again.pose)
    with pytest.raises(dcm.InvalidArgument, match="partner.goal_velocty: not a partner parameter"):
        client.replan(plan.session_id, 0.5, goal, partner={"goal_velocty": (0, 0, 0)})
    with pytest.raises(dcm.InvalidArgument, match="goal.psi: not a field of a pose"):
        client.replan(plan.session_id, 0.5, {"x": 0, "z": 0, "phi": 0, "psi": 1})
    assert client.cancel(plan.session_id) is False  # nothing in flight


def test_the_daemon_executes_a_plan_when_asked(daemon: str) -> None:
    plan = dcm.Client(daemon).plan(scenario_path("unsupported_rotation_90"), simulate=True)
    execution = plan.execution
    assert execution["error"] is None
    assert execution["rmse_x"] < 0.005 and execution["contact_kept"] > 0.8 and execution["samples"] > 100
    # Grouped as dcm.sim.execute and `dcm sim --json` give them.
    assert execution["rmse"] == {"x": execution["rmse_x"], "z": execution["rmse_z"], "phi_deg": execution["rmse_phi_deg"]}
    assert execution["final_pose_error"] == {
        "position": execution["final_position_error"],
        "angle_deg": execution["final_angle_error_deg"],
    }


def test_the_daemon_plans_an_impact_task_with_its_stiffness_and_executes_it(daemon: str) -> None:
    client = dcm.Client(daemon)
    plan = client.plan(scenario_path("halt_moving_object"), variant="short_workspace", simulate=True)
    assert plan.segments[0]["primitive"] == "impact_aware"
    here = dcm.plan(scenario_path("halt_moving_object"), variant="short_workspace")
    np.testing.assert_allclose(plan.stiffness, here.stiffness, rtol=1e-9, atol=1e-9)
    # Executed with the impact settings: the box meets the hand at the hand's speed.
    execution = plan.execution
    assert execution["error"] is None and execution["peak_contact_force"] < 2.0 * execution["planned_peak_contact_force"]
    with pytest.raises(dcm.InvalidArgument, match="cannot be replanned"):
        client.replan(plan.session_id, 0.5, (0.3, 0.0, 0.0))


def test_bad_requests_raise_the_replys_exception(daemon: str, box: dcm.Scenario) -> None:
    client = dcm.Client(daemon)
    nan = dcm.Scenario.from_toml(box.to_toml(), source="x.toml")
    with pytest.raises(dcm.InvalidArgument, match="variant"):
        client.plan(nan, variant="no_such")
    weak = dcm.Scenario.from_toml(box.to_toml().replace("max_force = 50.0", "max_force = 1.0"))
    with pytest.raises(dcm.Infeasible, match="no structure"):
        client.plan(weak)
    with pytest.raises(dcm.DeadlineExceeded):
        client.plan(scenario_path("dyadic_box_rotate_180"), deadline=1e-4)
    with pytest.raises(dcm.InvalidArgument, match="replan.session_id"):
        client.replan(10**12, 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(dcm.InvalidArgument, match="goal.x: must be finite"):
        client.replan(1, 0.0, (float("nan"), 0.0, 0.0))
    with pytest.raises(dcm.InvalidArgument, match="cancel.session_id"):
        client.cancel(10**12)
    with pytest.raises(dcm.InvalidArgument, match="^timeout: "):
        dcm.Client(daemon, timeout=0.0)
    with pytest.raises(dcm.InvalidArgument, match="^timeout: "):
        dcm.Client(daemon, timeout=1e20)
    with pytest.raises(dcm.InvalidArgument, match="^deadline: "):
        client.plan(box, deadline=0.0)
    # No answer within the client's own timeout is DEADLINE_EXCEEDED.
    with pytest.raises(dcm.DeadlineExceeded, match="no answer"):
        dcm.Client(daemon, timeout=0.001).plan(scenario_path("dyadic_box_rotate_180"))
    # The daemon keeps serving.
    assert client.health()["requests_served"] > 0


def test_no_daemon_is_unavailable() -> None:
    with pytest.raises(dcm.Unavailable, match="no daemon serves"):
        dcm.Client("dcm/pytest/nobody-serves-this")


def long_task(knots_per_phase: int) -> dcm.Scenario:
    """dyadic_box_rotate_180 with finer phases: the same eight segments, each slower to solve,
    so that an interrupt lands while there is planning left whatever the machine's speed."""
    text = scenario_path("dyadic_box_rotate_180").read_text()
    return dcm.Scenario.from_toml(f"knots_per_phase = {knots_per_phase}\n" + text, source="long.toml")


def test_ctrl_c_interrupts_a_wait_on_the_daemon_and_planning_here(daemon: str) -> None:
    import os
    import signal
    import threading

    def interrupt(delay: float) -> threading.Timer:
        timer = threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT))
        timer.start()
        return timer

    # In-process: Ctrl-C as the first segment comes in (not at a fixed time, which a fast
    # machine beats) stops planning at the next segment, long before the last one. The signal
    # is sent from another thread once the callback has handed back to the planner.
    long = long_task(16)
    segments = len(dcm.plan(long).segments)
    seen: list = []
    first = threading.Event()

    def on_segment(segment: dict) -> None:
        seen.append(segment)
        first.set()

    def interrupt_after_the_first_segment() -> None:
        first.wait(60.0)
        os.kill(os.getpid(), signal.SIGINT)

    watcher = threading.Thread(target=interrupt_after_the_first_segment)
    watcher.start()
    with pytest.raises(KeyboardInterrupt):
        dcm.plan(long, on_segment=on_segment)
    watcher.join()
    assert 1 <= len(seen) < segments, (len(seen), segments)
    # Waiting on the daemon: the wait ends while the daemon is still planning (this task takes
    # it seconds, the interrupt comes after 0.1 s).
    client = dcm.Client(daemon)
    timer = interrupt(0.1)
    with pytest.raises(KeyboardInterrupt):
        client.plan(long_task(32))
    timer.join()
    assert client.health()["busy_workers"] >= 1
