//! Partner awareness (issue 4): the partner's policy changes the plan. On `dyadic_push_2m` the
//! four force fields (x, z, diagonal, φ) give plans whose contact locations or timings differ;
//! on `dyadic_translate_rotate` a leading partner leaves the agent less force effort than a
//! follower.

mod common;

use dcm_core::Scenario;
use dcm_core::model::Task;
use dcm_core::nlp::Settings;
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions};
use dcm_core::{Plan, Structure};

fn structure(task: &Task, rows: &[(&str, &str)]) -> Structure {
    let text: Vec<String> = rows.iter().map(|(side, row)| format!("{side}={row}")).collect();
    dcm_server::solve::parse_structure(&text.join(","), &task.agent.sides()).expect("structure")
}

/// Solves one task of a scenario (the base with `None`) for `rows`; the plan must converge
/// and pass the independent checker.
fn plan(file: &str, variant: Option<&str>, rows: &[(&str, &str)]) -> Plan {
    let scenario = Scenario::load(&common::repo_root().join(file)).expect("scenario");
    let task = match variant {
        None => scenario.base(),
        Some(v) => scenario.variant(v).expect("variant"),
    };
    let structure = structure(task, rows);
    let spec = SegmentSpec::from_task(task, &structure).expect("spec");
    let options = TranscriptionOptions { knots_per_phase: task.knots_per_phase, ..Default::default() };
    let segment = Segment::new(spec.clone(), options).expect("segment");
    let settings = Settings::builder().max_iterations(500).build().expect("settings");
    let solution = segment.solve(&Seed::Interpolated, &settings).expect("solve");
    let r = &solution.result;
    assert!(r.status.is_success(), "{}: {:?} {}", task.full_name(), r.status, r.message);
    let plan = solution.plan.expect("a converged solve has a plan");
    let report = dcm_core::transcription::check_plan(&plan, &spec);
    assert!(report.passes(1e-6), "{}: {report:?}", task.full_name());
    plan
}

/// Contact angles of every contact run, and phase durations.
fn signature(plan: &Plan) -> (Vec<f64>, Vec<f64>) {
    let mut angles = Vec::new();
    for e in 0..plan.end_effectors.len() {
        let mut last = None;
        for k in &plan.knots {
            let a = k.end_effectors[e].contact_angle;
            if a.is_some() && a != last {
                angles.push(a.unwrap_or_default());
            }
            last = a;
        }
    }
    (angles, plan.phases.iter().map(|p| p.duration).collect())
}

/// Largest difference in a contact angle (rad, wrapped: 2π apart is the same place) or a
/// phase duration (s); infinite when the plans have different numbers of either.
fn differ(a: &(Vec<f64>, Vec<f64>), b: &(Vec<f64>, Vec<f64>)) -> f64 {
    let largest = |x: &[f64], y: &[f64], d: &dyn Fn(f64, f64) -> f64| {
        if x.len() != y.len() {
            return f64::INFINITY;
        }
        x.iter().zip(y).map(|(p, q)| d(*p, *q)).fold(0.0, f64::max)
    };
    let angle =
        |p: f64, q: f64| (p - q + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    largest(&a.0, &b.0, &|p, q| angle(p, q).abs()).max(largest(&a.1, &b.1, &|p, q| (p - q).abs()))
}

#[test]
fn the_four_partner_fields_of_dyadic_push_give_different_plans() {
    let file = "examples/scenarios/dyadic_push_2m.toml";
    let rows = [("left", "CCFC")];
    let policies = [None, Some("field_z"), Some("field_diagonal"), Some("field_phi")];
    let signatures: Vec<_> = policies.iter().map(|v| signature(&plan(file, *v, &rows))).collect();
    for i in 0..signatures.len() {
        for j in i + 1..signatures.len() {
            let d = differ(&signatures[i], &signatures[j]);
            println!(
                "{:?} vs {:?}: largest difference in contact angle (rad) or duration (s) {d:.3}",
                policies[i], policies[j]
            );
            assert!(d > 1e-3, "{:?} and {:?} give the same contacts and timings", policies[i], policies[j]);
        }
    }
}

#[test]
fn a_leading_partner_leaves_the_agent_less_effort_than_a_follower() {
    let file = "examples/scenarios/dyadic_translate_rotate.toml";
    let rows = [("left", "CCC"), ("right", "CFC")];
    let leader = plan(file, None, &rows).force_effort();
    let follower = plan(file, Some("follower"), &rows).force_effort();
    println!("force effort: leader {leader:.2} N·s, follower {follower:.2} N·s");
    assert!(leader < follower, "leader {leader} vs follower {follower}");
    // The other two policies differ from the leader's plan as well.
    let base = signature(&plan(file, None, &rows));
    for v in ["translation_only", "rotation_only", "follower"] {
        let d = differ(&base, &signature(&plan(file, Some(v), &rows)));
        assert!(d > 1e-3, "{v} gives the leader's contacts and timings");
    }
}
