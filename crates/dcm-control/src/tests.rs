//! The MPC against its own model: ticks fed the plan's state (a world that is the model) keep
//! to the plan; a displaced state is planned back; the observer finds a missing wrench; bad
//! settings and ticks are refused by name.

use dcm_core::nlp::{Method, Settings};
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions, solved_segments};
use dcm_core::{Plan, Scenario, State, Task};

use crate::*;

/// `box_translate_rotate` solved as `dcm solve` solves it: the task and its plan.
fn planned() -> (Task, Plan) {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
    let scenario = Scenario::load(&path).expect("catalogue scenario");
    let task = scenario.base().clone();
    let spec = SegmentSpec::from_task(&task, task.structure.as_ref().expect("structure")).expect("spec");
    let options = TranscriptionOptions {
        knots_per_phase: task.knots_per_phase,
        max_knot_interval: None,
        ..TranscriptionOptions::for_task(&task)
    };
    let segment = Segment::new(spec, options).expect("segment");
    let settings = Settings::builder().method(Method::Sqp).max_iterations(300).build().expect("settings");
    let solution = segment.solve(&Seed::Interpolated, &settings).expect("solve");
    assert!(solution.result.status.is_success(), "{}", solution.result.message);
    (task, solution.plan.expect("plan"))
}

fn mpc_for(task: &Task, plan: &Plan, settings: MpcSettings) -> Mpc {
    let segments = solved_segments(task, plan).expect("segments");
    Mpc::new(plan, &segments, settings, &Settings { method: Method::Sqp, ..Settings::default() }).expect("mpc")
}

/// No deadline: a test's figures do not depend on the machine's load.
fn untimed() -> MpcSettings {
    MpcSettings::default().untimed()
}

fn state_at(plan: &Plan, t: f64) -> State {
    let s = plan.at(t).expect("within the plan");
    State { pose: s.pose, velocity: s.velocity }
}

/// In a world that is the model (each tick measures the plan's own state), every tick solves,
/// the predictions end where the plan's windows do, the phases are handed over one by one, and
/// the MPC is done at the plan's end.
#[test]
fn in_the_model_s_world_the_mpc_keeps_to_the_plan() {
    let (task, plan) = planned();
    let mut mpc = mpc_for(&task, &plan, untimed());
    let (t0, t1) = plan.span().expect("span");
    let ticks = ((t1 - t0) / 0.01).round() as usize;
    let mut worst_end = (0.0f64, 0.0f64);
    for k in 0..ticks {
        let t = t0 + k as f64 * 0.01;
        let report = mpc.tick(t, state_at(&plan, t), None).expect("tick");
        assert!(matches!(report.status, TickStatus::Solved | TickStatus::Iterated), "{t}: {report:?}");
        worst_end = (worst_end.0.max(report.end_error.0), worst_end.1.max(report.end_error.1));
        assert!(!report.lost, "{t}: {report:?}");
    }
    assert!(worst_end.0 < 0.01 && worst_end.1 < 2f64.to_radians(), "predictions end {worst_end:?} off the plan");
    assert_eq!(mpc.stats().handovers, plan.phases.len() - 1);
    assert_eq!(mpc.stats().ticks, ticks);
    // The reference is the plan's shape: near it at every tick's time.
    let reference = mpc.reference();
    let (a, b) = reference.span().expect("span");
    let t = 0.5 * (a + b);
    let (r, p) = (reference.at(t).expect("t").pose, plan.at(t).expect("t").pose);
    assert!((r.x - p.x).abs() < 0.01 && (r.phi - p.phi).abs() < 2f64.to_radians(), "{r:?} against {p:?}");
    let done = mpc.tick(t1 + 0.02, state_at(&plan, t1), None).expect("tick");
    assert_eq!(done.status, TickStatus::Done);
    assert!(mpc.is_done());
}

/// Displaced 2 cm along x mid-phase, the prediction starts where the object is and goes back
/// to the plan: it ends near the window's end, not 2 cm off it.
#[test]
fn a_displaced_object_is_planned_back_to_the_plan() {
    let (task, plan) = planned();
    let mut mpc = mpc_for(&task, &plan, untimed());
    for k in 0..5 {
        let t = k as f64 * 0.01;
        mpc.tick(t, state_at(&plan, t), None).expect("tick");
    }
    let t = 0.05;
    let mut displaced = state_at(&plan, t);
    displaced.pose.x += 0.02;
    let report = mpc.tick(t, displaced, None).expect("tick");
    assert!(matches!(report.status, TickStatus::Solved | TickStatus::Iterated), "{report:?}");
    assert!((report.prediction_error[0] - 0.02).abs() < 2e-3, "{:?}", report.prediction_error);
    let prediction = mpc.prediction().expect("a prediction");
    assert!((prediction.knots[0].pose.x - displaced.pose.x).abs() < 1e-9, "it starts where the object is");
    assert!(report.end_error.0 < 0.01, "it ends {} m off the window's end", report.end_error.0);
}

/// The observer: when the hands' measured wrench falls 4 N short along x of what the object's
/// motion (the plan's) takes, the estimate goes to the missing 4 N, and the solves take it.
#[test]
fn the_observer_estimates_the_wrench_the_model_misses() {
    let (task, plan) = planned();
    let mut mpc = mpc_for(&task, &plan, untimed());
    let gravity = task.gravity.acceleration();
    let m = task.object.mass;
    let mut last = [0.0; 3];
    for k in 0..12 {
        let t = k as f64 * 0.01;
        // The hands' wrench that makes the plan's motion, less 4 N along x: m a + m g − 4.
        let (a, b) = (state_at(&plan, (t - 0.01).max(0.0)), state_at(&plan, t));
        let accel = if k == 0 {
            [0.0; 3]
        } else {
            std::array::from_fn(|d| (b.velocity.to_array()[d] - a.velocity.to_array()[d]) / 0.01)
        };
        let hands = [m * accel[0] - 4.0, m * (accel[1] + gravity), task.object.inertia * accel[2]];
        let report = mpc.tick(t, b, Some(hands)).expect("tick");
        last = report.estimated_wrench;
    }
    assert!((last[0] - 4.0).abs() < 0.2 && last[1].abs() < 0.2 && last[2].abs() < 0.05, "estimate {last:?}");
}

#[test]
fn settings_and_ticks_that_are_not_are_refused_by_name() {
    for (settings, field) in [
        (MpcSettings { period: 0.0, ..MpcSettings::default() }, "mpc.period"),
        (MpcSettings { horizon: 0, ..MpcSettings::default() }, "mpc.horizon"),
        (MpcSettings { knots_per_phase: Some(1), ..MpcSettings::default() }, "mpc.knots_per_phase"),
        (MpcSettings { iterations: 0, ..MpcSettings::default() }, "mpc.iterations"),
        (MpcSettings { budget: f64::NAN, ..MpcSettings::default() }, "mpc.budget"),
        (MpcSettings { disturbance_gain: 1.5, ..MpcSettings::default() }, "mpc.disturbance_gain"),
        (MpcSettings { tube: [-1.0; 6], ..MpcSettings::default() }, "mpc.tube"),
        (MpcSettings { plan_tracking: f64::INFINITY, ..MpcSettings::default() }, "mpc.plan_tracking"),
        (MpcSettings { tolerance: 0.0, ..MpcSettings::default() }, "mpc.tolerance"),
        (MpcSettings { end_velocity: -1.0, ..MpcSettings::default() }, "mpc.end_velocity"),
    ] {
        match settings.validate() {
            Err(MpcError::Setting { field: named, .. }) => assert_eq!(named, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    let (task, plan) = planned();
    let mut mpc = mpc_for(&task, &plan, untimed());
    mpc.tick(0.1, state_at(&plan, 0.1), None).expect("tick");
    let mut nan = state_at(&plan, 0.1);
    nan.velocity.phi = f64::NAN;
    assert!(matches!(mpc.tick(0.11, nan, None), Err(MpcError::Tick(_))));
    assert!(matches!(mpc.tick(0.05, state_at(&plan, 0.05), None), Err(MpcError::Tick(_))), "time goes on");
    assert!(matches!(mpc.tick(0.12, state_at(&plan, 0.12), Some([f64::NAN; 3])), Err(MpcError::Tick(_))));
    let none = Mpc::new(&plan, &[], untimed(), &Settings::default());
    assert!(matches!(none, Err(MpcError::Segment { .. })));
}
