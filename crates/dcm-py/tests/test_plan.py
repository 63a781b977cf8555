"""The in-process planner and solver, and plans: numpy arrays (shapes, dtypes, values), JSON
and MCAP forms, interpolation, the plot, and the errors."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
import pytest

import dcm
from conftest import ROOT, scenario_path


def test_a_plans_arrays_have_their_shapes_and_dtypes(box_plan: dcm.Plan) -> None:
    n, k = len(box_plan), len(box_plan.end_effectors)
    assert box_plan.end_effectors == ["left", "right"] and n > 10
    expected = {
        "time": ((n,), np.float64),
        "pose": ((n, 3), np.float64),
        "velocity": ((n, 3), np.float64),
        "end_effector_positions": ((n, k, 2), np.float64),
        "forces": ((n, k, 2), np.float64),
        "in_contact": ((n, k), np.bool_),
        "contact_angles": ((n, k), np.float64),
        "stiffness": ((n, k), np.float64),
        "damping": ((n, k), np.float64),
    }
    for name, (shape, dtype) in expected.items():
        array = getattr(box_plan, name)
        assert isinstance(array, np.ndarray), name
        assert array.shape == shape and array.dtype == dtype, (name, array.shape, array.dtype)
    assert np.all(np.diff(box_plan.time) > 0)
    # Velocities are the poses' rates; hands in contact sit on the object, free ones off it.
    assert box_plan.velocity.shape == box_plan.pose.shape
    positions = box_plan.end_effector_positions
    centre = box_plan.pose[:, None, :2]
    assert np.all(np.linalg.norm(positions - centre, axis=2)[box_plan.in_contact] < 0.5)
    # Values agree with each other: free hands apply no force and have no contact angle.
    free = ~box_plan.in_contact
    assert np.all(box_plan.forces[free] == 0.0)
    assert np.all(np.isnan(box_plan.contact_angles[free]))
    assert np.all(np.isfinite(box_plan.contact_angles[box_plan.in_contact]))
    assert free.any(), "the box's plan regrasps: some hand is free somewhere"
    # The plan reaches the goal.
    assert box_plan.pose[-1] == pytest.approx([0.353553, 0.353553, math.pi / 2], abs=0.05)


def test_a_plan_says_how_it_was_made(box_plan: dcm.Plan) -> None:
    assert box_plan.status == "OK" and box_plan.task == "box_translate_rotate"
    report = box_plan.report
    assert report["status"] == "OK" and report["reached_goal"] is True
    assert report["total_ms"] > 0 and len(report["segments"]) == len(box_plan.segments)
    assert box_plan.session_id is None and box_plan.execution is None
    segments = box_plan.segments
    assert segments[0]["start"] == pytest.approx(box_plan.span[0])
    assert all(s["solver"] is None or s["solver"]["iterations"] > 0 for s in segments)
    assert {"primitive", "start", "end", "fallback", "reason", "solver"} <= set(segments[0])
    phases = box_plan.phases
    assert sum(p["duration"] for p in phases) == pytest.approx(box_plan.duration)
    assert set(box_plan.structure) == {"left", "right"}
    assert all(len(row) == len(phases) for row in box_plan.structure.values())
    assert "Plan(" in repr(box_plan)


def test_a_plan_is_interpolated_between_knots(box_plan: dcm.Plan) -> None:
    start, end = box_plan.span
    sample = box_plan.at(start)
    # Named as the plan's own array is (and `positions`, as before).
    np.testing.assert_allclose(sample["end_effector_positions"], box_plan.end_effector_positions[0])
    assert sample["positions"] == sample["end_effector_positions"]
    assert sample["pose"] == pytest.approx(box_plan.pose[0].tolist())
    middle = box_plan.at(0.5 * (start + end))
    assert set(middle) == {"t", "pose", "velocity", "end_effector_positions", "positions", "forces", "in_contact"}
    assert len(middle["positions"]) == 2 and len(middle["in_contact"]) == 2
    with pytest.raises(dcm.InvalidArgument, match="^t: "):
        box_plan.at(end + 10.0)


def test_a_plan_round_trips_through_json_exactly(box_plan: dcm.Plan) -> None:
    again = dcm.Plan.from_json(box_plan.to_json())
    for name in ["time", "pose", "velocity", "end_effector_positions", "forces", "in_contact"]:
        np.testing.assert_array_equal(getattr(again, name), getattr(box_plan, name))
    assert again.report is None and again.segments == box_plan.segments
    with pytest.raises(dcm.InvalidArgument, match="^plan: "):
        dcm.Plan.from_json('{"format_version": 1}')


def test_a_plan_is_written_as_mcap(box_plan: dcm.Plan, tmp_path: Path) -> None:
    path = box_plan.to_mcap(tmp_path / "plan.mcap")
    data = Path(path).read_bytes()
    assert data.startswith(b"\x89MCAP0\r\n") and data.endswith(b"\x89MCAP0\r\n")
    assert b"foxglove.SceneUpdate" in data and b"dcm.planner.v1.SolverStatistics" in data
    with pytest.raises(dcm.InvalidArgument, match="^path: "):
        box_plan.to_mcap(tmp_path / "no" / "such" / "dir" / "plan.mcap")


def test_the_plot_is_drawn_and_saved(box_plan: dcm.Plan, tmp_path: Path) -> None:
    figure = box_plan.plot(tmp_path / "plan.png")
    assert (tmp_path / "plan.png").read_bytes().startswith(b"\x89PNG")
    assert len(figure.axes) >= 3


def test_segments_are_reported_as_they_are_solved(box: dcm.Scenario) -> None:
    seen = []
    plan = dcm.plan(box, on_segment=seen.append)
    assert [s["index"] for s in seen] == list(range(len(plan.segments)))
    assert {"index", "primitive", "transition", "status", "iterations", "solve_ms", "ready_ms", "duration", "fallback", "exact_goal"} == set(seen[0])
    # The callback's segment is the report's: the same names, the same values.
    assert seen == plan.report["segments"]


def test_an_exception_in_the_callback_stops_planning_and_is_raised(box: dcm.Scenario) -> None:
    calls = []

    def stop(segment):
        calls.append(segment)
        raise KeyboardInterrupt("enough")

    with pytest.raises(KeyboardInterrupt, match="enough"):
        dcm.plan(box, on_segment=stop)
    assert len(calls) == 1


def test_planning_errors_map_to_their_exceptions(box: dcm.Scenario) -> None:
    weak = dcm.Scenario.from_toml(box.to_toml().replace("max_force = 50.0", "max_force = 1.0"), source="weak.toml")
    with pytest.raises(dcm.Infeasible) as raised:
        dcm.plan(weak)
    assert raised.value.status == "INFEASIBLE" and "no structure of the motion reaches" in raised.value.message
    with pytest.raises(dcm.DeadlineExceeded) as late:
        dcm.plan(dcm.Scenario.load(scenario_path("dyadic_box_rotate_180")), deadline=1e-4)
    assert late.value.status == "DEADLINE_EXCEEDED"
    with pytest.raises(dcm.InvalidArgument, match="^deadline: "):
        dcm.plan(box, deadline=-1.0)
    with pytest.raises(dcm.InvalidArgument, match="^task: "):
        dcm.plan(42)
    with pytest.raises(dcm.InvalidArgument, match="^variant: "):
        dcm.plan(box.task(), variant="knots_2")


def test_an_impact_task_gets_an_impact_aware_plan_with_its_stiffness() -> None:
    plan = dcm.plan(scenario_path("halt_moving_object"), variant="fast")
    assert plan.segments[0]["primitive"] == "impact_aware"
    contact = plan.in_contact[:, 0]
    assert not contact[0] and contact[-1]
    # K = α² M in contact, none set in the free approach; the object ends at rest.
    assert np.all(np.isnan(plan.stiffness[~contact, 0]))
    assert np.all((plan.stiffness[contact, 0] >= 0.5**2 * 20.0 - 1e-9) & (plan.stiffness[contact, 0] <= 20.0**2 * 20.0 + 1e-6))
    assert abs(plan.velocity[0, 0] + 0.88) < 1e-9 and abs(plan.velocity[-1, 0]) < 1e-6
    assert np.max(np.linalg.norm(plan.forces[:, 0, :], axis=1)) < 40.0


def test_a_path_and_a_variant_are_planned_too() -> None:
    plan = dcm.plan(str(scenario_path("box_translate_rotate")), variant="knots_2")
    assert plan.task == "box_translate_rotate/knots_2"


def test_the_gil_is_released_while_planning() -> None:
    scenario = dcm.Scenario.load(scenario_path("dyadic_box_rotate_180"))
    done = threading.Event()
    planner = threading.Thread(target=lambda: (dcm.plan(scenario), done.set()))
    counted = 0
    planner.start()
    while not done.is_set() and planner.is_alive():
        counted += 1
    planner.join()
    # While the plan is made in Rust this thread keeps running Python.
    assert done.is_set() and counted > 1000, counted


def test_a_fixed_structure_is_solved(box: dcm.Scenario) -> None:
    plan = dcm.solve(box)
    report = plan.report
    assert plan.status == "OK" and report["status"] == "OK" and report["made_by"] == "solve"
    assert report["solve"]["status"] in ("Converged", "Acceptable") and report["solve"]["iterations"] > 0
    assert report["segments"][0]["status"] == report["solve"]["status"] and report["segments"][0]["primitive"] == "whole-path"
    # left = [1, 0, 1, 1, 1], right = [1, 1, 1, 0, 1]: each hand lands once.
    assert report["contact_changes"] == 2 and report["reached_goal"] is True
    assert plan.structure["left"] == [True, False, True, True, True]
    # The same structure given as a string and as a dict of rows.
    as_text = dcm.solve(box, "left=CFC,right=CCC", knots_per_phase=2)
    as_dict = dcm.solve(box, {"left": "CFC", "right": [1, 1, 1]}, knots_per_phase=2)
    assert as_text.structure == as_dict.structure == {"left": [True, False, True], "right": [True, True, True]}
    np.testing.assert_allclose(as_text.pose, as_dict.pose)


def test_solver_errors_map_to_their_exceptions(box: dcm.Scenario) -> None:
    with pytest.raises(dcm.Infeasible) as raised:
        dcm.solve(box, max_iterations=1)
    assert "did not converge" in raised.value.message
    assert raised.value.plan is None or raised.value.plan.status == "INFEASIBLE"
    with pytest.raises(dcm.InvalidArgument, match="structure"):
        dcm.solve(box, "left=CXC,right=CCC")
    with pytest.raises(dcm.InvalidArgument, match="structure"):
        dcm.solve(box, "left=CFC")
    with pytest.raises(dcm.InvalidArgument, match="max_iterations"):
        dcm.solve(box, max_iterations=0)
    with pytest.raises(dcm.InvalidArgument, match="has no \\[structure\\]"):
        dcm.solve(scenario_path("unsupported_rotation_90"))


def test_a_verified_plan_reports_its_execution_and_the_verdict() -> None:
    # Two variants of the swing: each either meets the tolerances (no reason) or says which it missed.
    for variant in (None, "goal_60"):
        plan = dcm.plan(scenario_path("partner_goal_swing"), variant=variant, verify=True)
        v = plan.report["verification"]
        within = (
            v["final_position_error_m"] <= 0.02
            and v["final_angle_error_deg"] <= 2.0
            and v["contact_kept"] >= 0.95
            and v["peak_force"] <= 1.5 * v["planned_peak_force"] + 10.0
        )
        assert v["verified"] is within, v
        assert (v["reason"] is None) is within, v
        assert set(v["rmse"]) == {"x", "z", "phi_deg"}
    assert dcm.plan(scenario_path("partner_goal_swing")).report["verification"] is None


def test_the_method_and_hessian_are_named_as_on_the_command_line() -> None:
    hold = ROOT / "tests" / "scenarios" / "solvable" / "bimanual_hold.toml"
    plan = dcm.solve(hold, method="sqp", hessian="block")
    assert plan.report["solve"]["method"] == "sqp" and plan.report["solve"]["status"] == "Converged", plan.report
    assert dcm.solve(hold, method="interior-point").report["solve"]["method"] == "interior-point"
    assert dcm.solve(hold, sqp=True, hessian="block").report["solve"]["method"] == "sqp"
    # `trace`, as `--trace`: every iteration, with each method's own figures.
    traced = dcm.solve(hold, method="sqp", trace=True).report["solve"]
    assert [it["iteration"] for it in traced["trace"]] == list(range(traced["iterations"]))
    assert all("Sqp" in it["method"] and it["kkt"]["primal"] >= 0 for it in traced["trace"])
    assert "trace" not in plan.report["solve"]
    for bad, field in [({"method": "newton"}, "method"), ({"hessian": "diagonal"}, "hessian"), ({"method": "interior-point", "sqp": True}, "method")]:
        with pytest.raises(dcm.InvalidArgument, match=field):
            dcm.solve(hold, **bad)


def test_the_planner_solves_its_segments_by_the_method_asked(box: dcm.Scenario, box_plan: dcm.Plan) -> None:
    # As `dcm plan --method sqp`: every segment solved by the SQP, the goal reached.
    sqp = dcm.plan(box, method="sqp")
    assert sqp.status == "OK" and sqp.report["reached_goal"] is True, sqp.report
    iterations = lambda plan: [s["solver"]["iterations"] for s in plan.segments if s["solver"] is not None]  # noqa: E731
    assert iterations(sqp) and all(i > 0 for i in iterations(sqp))
    # The SQP takes its own path: not the interior point's iterations (measured: 5, 14, 22, 5 against 31, 24, 31, 35).
    assert iterations(sqp) != iterations(box_plan), (iterations(sqp), iterations(box_plan))
    with pytest.raises(dcm.InvalidArgument, match="^method: "):
        dcm.plan(box, method="newton")
