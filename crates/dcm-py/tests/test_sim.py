"""dcm.sim: playback and execution of plans in rapier, as numpy arrays."""

from __future__ import annotations

import numpy as np
import pytest

import dcm
from conftest import scenario_path


@pytest.fixture(scope="module")
def turn() -> dcm.Plan:
    """unsupported_rotation_90: measured to execute to ~1 mm (tests/plan_cli.rs)."""
    return dcm.plan(scenario_path("unsupported_rotation_90"))


def test_playback_follows_the_plan(box_plan: dcm.Plan) -> None:
    trace = dcm.sim.playback(box_plan)
    m = len(trace.time)
    assert trace.mode == "playback" and m > 50
    assert trace.pose.shape == (m, 3) and trace.planned_pose.shape == (m, 3)
    assert trace.pose.dtype == np.float64
    assert set(trace.rmse) == {"x", "z", "phi_deg"}
    assert trace.peak_contact_force == pytest.approx(np.linalg.norm(box_plan.forces, axis=2)[box_plan.in_contact].max())
    assert trace.contact_kept is None and trace.force_rmse is None
    assert trace.measured_forces.shape == (0, 2, 2)
    assert "SimTrace(playback" in repr(trace)


def test_execution_with_impedance_hands_tracks_the_plan(turn: dcm.Plan) -> None:
    trace = dcm.sim.execute(turn)
    assert trace.mode == "execute"
    assert trace.rmse["x"] < 0.005 and trace.rmse["z"] < 0.005 and trace.rmse["phi_deg"] < 2.0, trace.rmse
    assert trace.contact_kept > 0.8 and trace.force_rmse >= 0.0
    c = len(trace.contact_time)
    assert c > 50
    for array in (trace.measured_forces, trace.planned_forces, trace.hand_positions):
        assert array.shape == (c, 2, 2) and array.dtype == np.float64
    position, angle = trace.final_error
    assert position < 0.02 and angle < 3.0
    assert trace.final_pose_error == {"position": position, "angle_deg": angle}
    # A noisy partner, seeded: the same seed gives the same run.
    a = dcm.sim.execute(turn, partner_noise=(2.0, 0.2), seed=7)
    b = dcm.sim.execute(turn, partner_noise=(2.0, 0.2), seed=7)
    np.testing.assert_array_equal(a.pose, b.pose)
    # As on the command line: one number is the force's deviation alone, and the seed is 1.
    force_only = dcm.sim.execute(turn, partner_noise=2.0)
    np.testing.assert_array_equal(force_only.pose, dcm.sim.execute(turn, partner_noise=(2.0, 0.0), seed=1).pose)
    with pytest.raises(dcm.InvalidArgument, match="^partner_noise: "):
        dcm.sim.execute(turn, partner_noise="loud")


def test_the_objects_own_impedance_can_be_switched_off() -> None:
    # cylinder_90_to_180 (with its goal switch): with the object's own impedance the cylinder
    # ends at its goal; without it (the hands alone) 13 cm and 21° off.
    plan = dcm.plan(scenario_path("cylinder_90_to_180"))
    with_it = dcm.sim.execute(plan)
    without = dcm.sim.execute(plan, object_impedance=False)
    assert with_it.final_error[0] < 0.02, with_it.final_error
    assert without.final_error[0] > 10.0 * with_it.final_error[0], (without.final_error, with_it.final_error)


def test_a_plan_read_from_json_needs_its_task(box: dcm.Scenario, box_plan: dcm.Plan) -> None:
    read = dcm.Plan.from_json(box_plan.to_json())
    with pytest.raises(dcm.InvalidArgument, match="^task: "):
        dcm.sim.playback(read)
    trace = dcm.sim.playback(read, box)
    np.testing.assert_allclose(trace.pose, dcm.sim.playback(box_plan).pose)


def test_bad_simulation_options_are_refused(box_plan: dcm.Plan) -> None:
    with pytest.raises(dcm.InvalidArgument, match="^backend: "):
        dcm.sim.playback(box_plan, backend="4d")
    with pytest.raises(dcm.InvalidArgument, match="^stiffness: "):
        dcm.sim.execute(box_plan, stiffness=-1.0)
    with pytest.raises(dcm.InvalidArgument, match="^partner_noise: .* has no partner"):
        dcm.sim.execute(box_plan, partner_noise=(1.0, 0.1))
    with pytest.raises(dcm.InvalidArgument, match="step"):
        dcm.sim.playback(box_plan, step=-1.0)
    # Another object's plan.
    with pytest.raises(dcm.InvalidArgument):
        dcm.sim.playback(box_plan, scenario_path("rotate_ball_bimanual"))


def test_an_impact_plan_executes_with_the_impact_settings() -> None:
    scenario = dcm.Scenario.load(scenario_path("halt_moving_object"))
    plan = dcm.plan(scenario)
    trace = dcm.sim.execute(plan)
    # The hand meets the box at its speed: the measured peak is the planned one, and the box
    # is where the plan leaves it.
    planned_peak = float(np.max(np.linalg.norm(plan.forces[:, 0, :], axis=1)))
    assert abs(trace.peak_contact_force - planned_peak) < 0.1 * planned_peak
    assert trace.peak_contact_force < 20.0
    assert trace.final_error[0] < 0.005
    # Coarser steps and a given stiffness are the caller's to choose.
    coarse = dcm.sim.execute(plan, step=0.001, stiffness=500.0)
    assert coarse.peak_contact_force > 0.0


def test_the_simulated_world_can_differ_from_the_plans_model(turn: dcm.Plan) -> None:
    # The hands' controller is not told: 30 % more mass, or a 20 N push for 0.2 s, and the
    # plan executed open loop strays (measured on the command line: φ RMSE 0.12° undisturbed,
    # 9.0° heavier, 57° pushed).
    nominal = dcm.sim.execute(turn)
    heavier = dcm.sim.execute(turn, mass_error=0.3)
    pushed = dcm.sim.execute(turn, push=(20.0, 0.3, 0.2))
    assert heavier.rmse["phi_deg"] > 10.0 * nominal.rmse["phi_deg"], (heavier.rmse, nominal.rmse)
    assert pushed.rmse["phi_deg"] > 10.0 * nominal.rmse["phi_deg"], (pushed.rmse, nominal.rmse)
    # A list of pushes is the same as one when it holds one.
    np.testing.assert_array_equal(dcm.sim.execute(turn, push=[(20.0, 0.3, 0.2)]).pose, pushed.pose)
    # Sensor noise is seeded.
    a = dcm.sim.execute(turn, sensor_noise=(2.0, 0.001, 0.2), seed=3)
    b = dcm.sim.execute(turn, sensor_noise=(2.0, 0.001, 0.2), seed=3)
    np.testing.assert_array_equal(a.pose, b.pose)
    assert not np.array_equal(a.pose, nominal.pose)
    with pytest.raises(dcm.InvalidArgument, match="^mass_error: "):
        dcm.sim.execute(turn, mass_error=-1.0)
    with pytest.raises(dcm.InvalidArgument, match="^push: "):
        dcm.sim.execute(turn, push=(20.0, 0.3, 0.0))
    with pytest.raises(dcm.InvalidArgument, match="^push: "):
        dcm.sim.execute(turn, push="hard")
    with pytest.raises(dcm.InvalidArgument, match="^sensor_noise: "):
        dcm.sim.execute(turn, sensor_noise=(-1.0, 0.0, 0.0))


def test_the_mpc_holds_the_plan_where_open_loop_loses_it(turn: dcm.Plan) -> None:
    # A 20 N push for 0.2 s mid-turn: open loop ends 70° off (measured on the command line:
    # 13.7 cm, 70.7°), the MPC re-solving the running segment every 10 ms within a degree
    # (0.3 cm, 0.1°).
    push = (20.0, 1.5, 0.2)
    open_loop = dcm.sim.execute(turn, push=push)
    # untimed: the MPC's outcome, whatever the machine's speed.
    mpc = dcm.sim.execute(turn, push=push, control="mpc", untimed=True)
    assert open_loop.control == "open-loop" and open_loop.mpc is None
    assert mpc.control == "mpc"
    assert mpc.rmse["phi_deg"] < 0.2 * open_loop.rmse["phi_deg"], (mpc.rmse, open_loop.rmse)
    stats = mpc.mpc["stats"]
    assert stats["ticks"] > 250 and stats["handovers"] == 5, stats
    assert mpc.mpc["tick_p50_ms"] > 0.0 and mpc.mpc["settings"]["period"] == pytest.approx(0.01)
    assert stats["overruns"] == 0, stats
    assert dcm.sim.execute(turn, control="mpc", control_rate=50.0).mpc["settings"]["period"] == pytest.approx(0.02)
    with pytest.raises(dcm.InvalidArgument, match="^control: "):
        dcm.sim.execute(turn, control="closed")
    with pytest.raises(dcm.InvalidArgument, match="^control_rate: "):
        dcm.sim.execute(turn, control="mpc", control_rate=0.0)
