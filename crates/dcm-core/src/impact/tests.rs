use std::path::PathBuf;

use proptest::prelude::*;

use super::*;
use crate::Scenario;
use crate::model::ImpactTask;
use dcm_nlp::{check_blocks, check_derivatives};

fn catalogue(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios").join(format!("{name}.toml"));
    Scenario::load(&path).expect("catalogue scenario")
}

fn task(name: &str, variant: Option<&str>) -> Task {
    let s = catalogue(name);
    match variant {
        Some(v) => s.variant(v).expect("variant").clone(),
        None => s.base().clone(),
    }
}

fn plan(t: &Task, method: ImpactMethod) -> ImpactPlan {
    plan_impact(t, &ImpactSettings::for_task(t, method)).expect("an impact task")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    /// Every block of both transcriptions, halt and push: AD Jacobian and Hessian of the
    /// Lagrangian against central differences, around the seed (so the declared Hessian
    /// pairs are checked too).
    #[test]
    fn derivatives_match_finite_differences(
        shift in proptest::collection::vec(-0.3f64..0.3, 11),
        weights in proptest::collection::vec(-2.0f64..2.0, 5),
    ) {
        for (name, variant) in [("halt_moving_object", None), ("halt_and_push", Some("target_0.6"))] {
            let t = task(name, variant);
            for method in ImpactMethod::ALL {
                let mut settings = ImpactSettings::for_task(&t, method);
                settings.knots = ImpactKnots { approach: 3, absorb: 3, push: 3 };
                let (p, seed) = problem_of(&t, &settings).expect("problem");
                let (lo, hi) = p.variable_bounds();
                let x: Vec<f64> = seed.iter().enumerate().map(|(j, v)| (v + shift[j % shift.len()]).clamp(lo[j], hi[j])).collect();
                let w: Vec<f64> = (0..p.num_constraints()).map(|i| weights[i % weights.len()]).collect();
                let mismatches = check_derivatives(&p, &x, &w, 1e-6, 1e-5).expect("finite");
                prop_assert!(mismatches.is_empty(), "{name} {}: {:?}", method.name(), mismatches.first());
                // Block by block, every pair of local variables (a pair left out shows here).
                let blocks = check_blocks(&p, &x, &w, 1e-6).expect("finite");
                let bad = blocks.iter().find(|b| b.jacobian_error > 1e-5 || b.hessian_error > 1e-4);
                prop_assert!(bad.is_none(), "{name} {}: {:?}", method.name(), bad);
            }
        }
    }
}

#[test]
fn an_aware_halt_is_a_consistent_plan() {
    for variant in [None, Some("fast"), Some("short_workspace"), Some("fast_short_workspace")] {
        let t = task("halt_moving_object", variant);
        let p = plan(&t, ImpactMethod::Aware);
        let label = t.full_name();
        assert!(p.converged(), "{label}: {}", p.result.message);
        p.plan.validate().expect("valid plan");
        let (ap, knots) = (p.approach, &p.plan.knots);
        let mass = t.object.mass;
        // Starts as the task says, ends at rest with no force.
        assert!(
            (knots[0].velocity.x - t.start.velocity.x).abs() < 1e-9 && (knots[0].pose.x - t.start.pose.x).abs() < 1e-9
        );
        let last = knots.last().expect("knots");
        assert!(last.velocity.x.abs() < 1e-6 && last.end_effectors[0].force.norm() < 1e-6, "{label}");
        // Free, then in contact; the end-effector in the workspace throughout, off the object
        // while free, on its face in contact; contact is made at the object's speed.
        let contact: Vec<bool> = knots.iter().map(|k| k.end_effectors[0].in_contact).collect();
        let make = contact.iter().position(|c| *c).expect("contact is made");
        assert!(contact[make..].iter().all(|c| *c) && make > 0, "{label}");
        for (i, k) in knots.iter().enumerate() {
            let e = &k.end_effectors[0];
            assert!(
                t.agent.workspace.contains(e.position) || (e.position.x - t.agent.workspace.x[0]).abs() < 1e-7,
                "{label} knot {i}"
            );
            let gap = (k.pose.x - ap.half_width) - e.position.x;
            if contact[i] {
                assert!(gap.abs() < 1e-7, "{label} knot {i}: gap {gap}");
                let alpha = p.alpha.expect("α")[usize::from(i >= make + ImpactKnots::for_task(&t).absorb)];
                let (k_, d_) = ImpactPlan::impedance(alpha, mass);
                assert_eq!((e.stiffness, e.damping), (Some(k_), Some(d_)), "{label} knot {i}");
                assert!(e.force.x >= -1e-9 && e.force.x <= mass * ap.max_acceleration + 1e-6);
            } else {
                assert!(gap >= -1e-7 && e.stiffness.is_none(), "{label} knot {i}: gap {gap}");
            }
        }
        assert!(p.impact_velocity.abs() < 0.02, "{label}: impact at {} m/s", p.impact_velocity);
        // The momentum the force takes out is the object's: M Δv = ∫f dt (forces are linear
        // between knots).
        let impulse: f64 = knots
            .windows(2)
            .map(|w| 0.5 * (w[0].end_effectors[0].force.x + w[1].end_effectors[0].force.x) * (w[1].t - w[0].t))
            .sum();
        assert!((impulse - mass * (last.velocity.x - knots[0].velocity.x)).abs() < 1e-4 * mass, "{label}: {impulse}");
        // Soft to absorb. (What α₊₁ a halt holds with is only the push-stiffness preference's:
        // the hold carries no force.)
        let [absorb, _] = p.alpha.expect("α");
        assert!(absorb < 10.0 && absorb > ap.alpha_bounds[0], "{label}: α₋₁ = {absorb}");
    }
}

#[test]
fn a_shorter_workspace_or_a_faster_object_needs_a_stiffer_absorption() {
    let alpha = |v: Option<&str>| {
        let p = plan(&task("halt_moving_object", v), ImpactMethod::Aware);
        assert!(p.converged(), "{v:?}: {}", p.result.message);
        p.alpha.expect("α")[0]
    };
    let (base, short, fast, both) =
        (alpha(None), alpha(Some("short_workspace")), alpha(Some("fast")), alpha(Some("fast_short_workspace")));
    assert!(base < short && base < fast && short < both && fast < both, "{base} {short} {fast} {both}");
}

#[test]
fn the_agnostic_baseline_stops_the_object_with_an_impulse() {
    let t = task("halt_moving_object", None);
    let (aware, agnostic) = (plan(&t, ImpactMethod::Aware), plan(&t, ImpactMethod::Agnostic));
    assert!(agnostic.converged(), "{}", agnostic.result.message);
    // Every constraint holds at the solution, the relaxed complementarity among them.
    assert!(agnostic.result.kkt.primal < 1e-6, "{}", agnostic.result.kkt.primal);
    agnostic.plan.validate().expect("valid plan");
    // In the plan: the complementarity at every knot (every force above 0.05 N is a contact
    // knot's), no stiffness anywhere, no transmission: the force jumps.
    let settings = ImpactSettings::default();
    for k in &agnostic.plan.knots {
        let e = &k.end_effectors[0];
        let gap = (k.pose.x - agnostic.approach.half_width) - e.position.x;
        assert!(gap >= -1e-7 && e.stiffness.is_none());
        assert!(e.force.x / t.object.mass * gap <= settings.complementarity * 1.01 + 1e-9);
    }
    assert!(
        agnostic.alpha.is_none() && agnostic.peak_force > 10.0 * aware.peak_force,
        "{} vs {}",
        agnostic.peak_force,
        aware.peak_force
    );
    assert!(agnostic.impact_velocity.abs() > 0.1, "it meets the object at {} m/s", agnostic.impact_velocity);
    let last = agnostic.plan.knots.last().expect("knots");
    assert!(last.velocity.x.abs() < 1e-6);
}

/// SPEC §6's sweep: α₋₁ falls as the workspace grows while α₊₁ stays at its bound; for a fixed
/// workspace closer targets give a lower peak force.
#[test]
fn the_halt_and_push_sweep_follows_the_reference_trends() {
    let run = |v: Option<&str>| {
        let p = plan(&task("halt_and_push", v), ImpactMethod::Aware);
        assert!(p.converged(), "{v:?}: {}", p.result.message);
        let last = p.plan.knots.last().expect("knots");
        let target = match task("halt_and_push", v).impact.expect("impact").objective {
            ImpactObjective::HaltAndPush { target } => target,
            ImpactObjective::Halt => unreachable!(),
        };
        assert!((last.pose.x - target).abs() < 1e-6 && last.velocity.x >= -1e-9, "{v:?}");
        p
    };
    let limits = [Some("limit_0.3"), Some("limit_0.4"), None, Some("limit_0.6")].map(run);
    for w in limits.windows(2) {
        let (a, b) = (w[0].alpha.expect("α"), w[1].alpha.expect("α"));
        assert!(b[0] < a[0] - 0.05, "α₋₁ {} then {}", a[0], b[0]);
    }
    let targets = [None, Some("target_0.7"), Some("target_0.6"), Some("target_0.5"), Some("target_0.4")].map(run);
    for w in targets.windows(2) {
        // Strictly (beyond the solver's tolerance), though by little once the push no longer
        // eats into the time budget (docs/impact.md).
        assert!(w[1].peak_force < w[0].peak_force - 1e-6, "peak {} then {}", w[0].peak_force, w[1].peak_force);
    }
    for p in limits.iter().chain(&targets) {
        assert!(p.alpha.expect("α")[1] > 0.999 * 20.0, "α₊₁ = {}", p.alpha.expect("α")[1]);
    }
}

#[test]
fn tasks_it_cannot_plan_get_a_typed_error_naming_the_field() {
    let field = |t: &Task| match plan_impact(t, &ImpactSettings::default()) {
        Err(ImpactError::Task(e)) => e.field,
        other => panic!("expected a task error, got {other:?}"),
    };
    let base = task("halt_moving_object", None);
    let mut t = task("box_translate_rotate", None);
    assert_eq!(field(&t), "impact");
    t = base.clone();
    t.start.velocity.x = 0.0;
    assert_eq!(field(&t), "start.velocity");
    t = base.clone();
    t.start.velocity.phi = 0.1;
    assert_eq!(field(&t), "start.velocity.phi_deg");
    t = base.clone();
    t.agent.workspace.z = [0.3, 0.5];
    assert_eq!(field(&t), "agent.workspace");
    t = base.clone();
    t.agent.workspace.x = [0.0, 1.5];
    assert_eq!(field(&t), "agent.workspace");
    t = base.clone();
    t.start.pose.phi = 0.5;
    assert_eq!(field(&t), "start.pose.phi_deg");
    t = base.clone();
    t.agent.end_effectors.push(t.agent.end_effectors[0].clone());
    assert_eq!(field(&t), "agent.end_effectors");
    t = task("halt_and_push", None);
    t.impact = Some(ImpactTask { objective: ImpactObjective::HaltAndPush { target: 1.5 }, alpha_bounds: [0.5, 20.0] });
    assert_eq!(field(&t), "impact.push_target");
    t = base.clone();
    t.time.max_total = 0.1;
    assert_eq!(field(&t), "time.max_total");
    let mut settings = ImpactSettings::default();
    settings.knots.absorb = 1;
    assert!(matches!(plan_impact(&base, &settings), Err(ImpactError::Setting { field: "knots.absorb", .. })));
    settings = ImpactSettings::default();
    settings.weights.force = f64::NAN;
    assert!(matches!(plan_impact(&base, &settings), Err(ImpactError::Setting { field: "weights.force", .. })));
}

#[test]
fn a_solve_that_does_not_converge_says_so() {
    let t = task("halt_moving_object", None);
    let mut settings = ImpactSettings::for_task(&t, ImpactMethod::Aware);
    settings.solver.max_iterations = 3;
    let p = plan_impact(&t, &settings).expect("set up");
    assert!(!p.converged());
    assert!(
        matches!(&p.plan.segments[0].origin, SegmentOrigin::Fallback { reason, .. } if reason.starts_with("MaxIterations"))
    );
}
