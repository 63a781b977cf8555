"""Scenarios and tasks: loaded from files, built in code, and refused with the field named."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import dcm
from conftest import MALFORMED, scenario_path


def test_a_scenario_loads_with_its_variants_and_tasks(box: dcm.Scenario) -> None:
    assert box.name == "box_translate_rotate"
    assert "0.36" in box.description
    assert box.source.name == "box_translate_rotate.toml"
    assert box.variants == ["knots_2", "knots_8", "changes_2", "changes_3", "changes_4"]
    tasks = box.tasks()
    assert [t.name for t in tasks][:2] == ["box_translate_rotate", "box_translate_rotate/knots_2"]
    assert tasks[1].variant == "knots_2" and tasks[0].variant is None
    task = box.task()
    assert task.end_effectors == ["left", "right"]
    assert task.mass == pytest.approx(1.0)
    assert task.start == pytest.approx((0.0, 0.0, 0.0))
    assert task.goal == pytest.approx((0.353553, 0.353553, math.pi / 2))
    assert not task.has_partner
    assert task.structure is not None and [side for side, _ in task.structure] == ["left", "right"]
    assert "[structure]" in box.to_toml() and task.to_toml() == box.to_toml()
    assert "Scenario(" in repr(box) and "Task(" in repr(task)


def test_scenario_text_reads_like_a_file(box: dcm.Scenario) -> None:
    again = dcm.Scenario.from_toml(box.to_toml(), source="copy.toml")
    assert again.name == box.name and again.variants == box.variants


@pytest.mark.parametrize(
    "file, field",
    [("nan_mass.toml", "object.mass"), ("negative_inertia.toml", "object.inertia"), ("unknown_field.toml", None), ("syntax_error.toml", None)],
)
def test_a_malformed_scenario_is_invalid_argument_naming_file_and_field(file: str, field: str) -> None:
    path = MALFORMED / file
    with pytest.raises(dcm.InvalidArgument) as raised:
        dcm.Scenario.load(path)
    assert raised.value.status == "INVALID_ARGUMENT"
    assert file in raised.value.message
    if field:
        assert field in raised.value.message


def test_a_missing_file_and_an_unknown_variant_are_refused(box: dcm.Scenario) -> None:
    with pytest.raises(dcm.InvalidArgument, match="cannot read"):
        dcm.Scenario.load(scenario_path("no_such_scenario"))
    with pytest.raises(dcm.InvalidArgument, match="variant: .* has no variant `nope`"):
        box.task("nope")


def build_box(**changes):
    parts = dict(
        name="built_box",
        object=dcm.Object.rectangle(0.36, 0.64, mass=1.0, friction=0.5),
        agent=dcm.Agent(end_effectors=("left", "right"), max_force=50.0),
        workspace=dcm.Workspace(x=(-1.0, 1.5), z=(-1.0, 1.5)),
        start=dcm.Start(pose=dcm.Pose(0.0, 0.0, 0.0), contacts_deg={"left": 180.0, "right": 0.0}),
        goal=dcm.Pose.deg(0.353553, 0.353553, 90.0),
        time=dcm.Time(max_total=40.0, max_contact_phase=0.2, max_free_phase=0.2),
        structure={"left": "CFCCC", "right": [1, 1, 1, 0, 1]},
        knots_per_phase=4,
    )
    parts.update(changes)
    return dcm.Task(**parts)


def test_a_task_built_in_code_equals_the_same_task_from_a_file(box: dcm.Scenario) -> None:
    built = build_box()
    from_file = box.task()
    assert built.name == "built_box"
    assert built.goal == pytest.approx(from_file.goal)
    assert built.structure == from_file.structure
    assert built.end_effectors == from_file.end_effectors
    # And it plans to the same goal.
    plan = dcm.plan(built)
    assert plan.report["reached_goal"] is True
    assert plan.pose[-1] == pytest.approx([0.353553, 0.353553, math.pi / 2], abs=0.05)


def test_a_task_from_plain_dicts_with_a_partner_and_a_corridor() -> None:
    task = dcm.Task(
        name="dicts",
        object={"mass": 2.0, "friction": 0.8, "shape": {"type": "circle", "radius": 0.2}},
        agent={"end_effectors": ["left"], "max_force": 40.0, "workspace": {"x": [-1, 1], "z": [-1, 1]}},
        start={"pose": {"x": 0.0, "z": 0.0, "phi": 0.0}, "contacts_deg": {"left": 270.0}},
        goal={"pose": {"x": 0.2, "z": 0.0, "phi_deg": 0.0}},
        partner=dcm.Partner(stiffness=(30.0, 30.0, 0.0), damping=(10.0, 10.0, 0.0), goal=dcm.Pose(0.2, 0.0)),
        corridor=dcm.Corridor(half_width=0.2, angle_margin_deg=45.0),
        description="a disc pushed with a partner",
    )
    assert task.has_partner and task.end_effectors == ["left"] and task.mass == pytest.approx(2.0)
    assert "[corridor]" in task.to_toml()
    polygon = dcm.Object.polygon([(0.0, 0.0), (0.3, 0.0), (0.0, 0.3)], mass=1.0).to_scenario()
    assert polygon["shape"]["type"] == "polygon" and len(polygon["shape"]["vertices"]) == 3
    urdf = dcm.Object.urdf("box.urdf", "y", link="base").to_scenario()
    assert urdf["shape"] == {"type": "urdf", "file": "box.urdf", "axis": "y", "link": "base"}
    goal = dcm.Goal(pose=dcm.Pose(1.0, 0.0), constraint=True).to_scenario()
    assert goal == {"pose": {"x": 1.0, "z": 0.0, "phi": 0.0}, "constraint": True}
    assert dcm.Pose.deg(0.0, 0.0, 90.0).phi == pytest.approx(math.pi / 2)


def test_every_builder_field_reaches_the_task() -> None:
    task = dcm.Task(
        name="every_field",
        object=dcm.Object.circle(0.2, mass=1.0, friction=0.6, inertia=0.03),
        agent=dcm.Agent(end_effectors=("left", "right"), max_force=40.0, max_acceleration=20.0, free_margin=0.02),
        workspace=dcm.Workspace(x=(-1.0, 1.0), z=(-1.0, 1.0)),
        start=dcm.Start(pose=dcm.Pose(0.0, 0.0), contacts={"left": math.pi, "right": 0.0}, velocity=dcm.Pose(0.0, 0.0)),
        goal=dcm.Goal(pose=dcm.Pose(0.1, 0.0, 0.5), velocity=dcm.Pose(0.0, 0.0)),
        partner=dcm.Partner(stiffness=(30, 30, 1), damping=(10, 10, 1), goal=dcm.Pose(0.1, 0.0), goal_velocity=dcm.Pose(0.0, 0.0)),
        time=dcm.Time(max_total=10.0, max_contact_phase=1.0, max_free_phase=1.0, min_phase=0.1),
        gravity=False,
    )
    text = task.to_toml()
    for key in ("inertia", "max_acceleration", "free_margin", "contacts", "velocity", "goal_velocity", "min_phase"):
        assert key in text, key
    assert task.goal == pytest.approx((0.1, 0.0, 0.5))


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"object": dcm.Object.rectangle(0.36, 0.64, mass=float("nan"))}, "object.mass"),
        ({"agent": dcm.Agent(max_force=-1.0)}, "agent.max_force"),
        ({"structure": {"left": "CXC", "right": "CCC"}}, "structure.left"),
        ({"goal": {"pose": {"x": 0.0, "z": 0.0, "phi": 0.0, "psi": 1.0}}}, "psi"),
        ({"object": object()}, "object"),
    ],
)
def test_a_bad_task_built_in_code_names_the_field(changes, field: str) -> None:
    with pytest.raises(dcm.InvalidArgument) as raised:
        build_box(**changes)
    assert field in str(raised.value), str(raised.value)


def test_a_bad_task_built_in_code_names_the_field_without_a_place_in_generated_text() -> None:
    with pytest.raises(dcm.InvalidArgument) as raised:
        build_box(agent=dcm.Agent(max_force=-1.0))
    message = str(raised.value)
    assert "agent.max_force" in message and "<dcm.Task built_box>" in message, message
    assert not re.search(r">:\d+", message), f"a line of the generated TOML: {message}"


def test_a_goal_may_be_three_numbers_a_tuple_a_list_or_a_numpy_array() -> None:
    reference = build_box().goal
    for goal in [(0.353553, 0.353553, math.pi / 2), [0.353553, 0.353553, math.pi / 2], np.array([0.353553, 0.353553, math.pi / 2])]:
        assert build_box(goal=goal).goal == pytest.approx(reference), repr(goal)
    built = build_box(workspace=dcm.Workspace(x=np.array([-1.0, 1.5]), z=np.array([-1.0, 1.5])))
    assert built.goal == pytest.approx(reference)


@pytest.mark.parametrize(
    "make, field, problem",
    [
        (lambda: dcm.Workspace(x=1.5), "Workspace.x", "a pair (min, max)"),
        (lambda: dcm.Workspace(x=(-1.0, 1.0)), "Workspace.z", "missing"),
        (lambda: dcm.Pose("0.4", 0.1), "Pose.x", "must be a number"),
        (lambda: dcm.Pose(0.4, True), "Pose.z", "must be a number"),
        (lambda: dcm.Pose.deg(0.0, 0.0, "90"), "Pose.phi_deg", "must be a number"),
        (lambda: dcm.Partner(stiffness=(1.0, 2.0), damping=(1.0, 1.0, 1.0)), "Partner.stiffness", "3 numbers"),
        (lambda: dcm.Start(), "Start.pose", "missing"),
        (lambda: dcm.Agent(end_effectors="left"), "Agent.end_effectors", "a list of names"),
    ],
)
def test_a_builder_given_the_wrong_thing_says_which_field(make, field: str, problem: str) -> None:
    with pytest.raises(dcm.InvalidArgument) as raised:
        make()
    assert field in str(raised.value) and problem in str(raised.value), str(raised.value)
