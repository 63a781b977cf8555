use super::*;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn halting() -> Scenario {
    Scenario::load(&root().join("examples/scenarios/halt_moving_object.toml")).expect("scenario")
}

/// SPEC §6's acceptance in dcm-sim: at 0.65 m/s, and at 0.88 m/s, and with the workspace 20 cm
/// shorter, the impact-aware plan halts the object inside the workspace and keeps contact with
/// a peak force of at most a tenth of pure compliance's, and below the agnostic plan's.
#[test]
fn the_impact_aware_plan_halts_the_object_softly_in_simulation() {
    for task in halting().tasks() {
        let rows = compare(task, 1).expect("comparison");
        let of = |m: &str| rows.iter().find(|r| r.method == m).expect("method").clone();
        let (compliance, agnostic, aware) = (of("compliance"), of("impact_agnostic"), of("impact_aware"));
        let label = task.full_name();
        assert_eq!(aware.converged, Some(true), "{label}");
        assert!(
            aware.peak_force <= compliance.peak_force / 10.0,
            "{label}: {} vs {}",
            aware.peak_force,
            compliance.peak_force
        );
        assert!(aware.peak_force < agnostic.peak_force, "{label}: {} vs {}", aware.peak_force, agnostic.peak_force);
        assert!(aware.halted && aware.kept_contact, "{label}: {aware:?}");
        // The force is spread over the absorption, not an impulse.
        assert!(aware.contact_duration > 1.0 && compliance.contact_duration < 0.2, "{label}");
        // Compliance alone bounces the object back out.
        assert!(
            !compliance.halted && compliance.final_velocity > 0.02 && !compliance.kept_contact,
            "{label}: {compliance:?}"
        );
        // What was simulated is what was planned: the measured peak is the planned one.
        let planned = aware.planned_peak_force.expect("planned");
        assert!((aware.peak_force - planned).abs() < 0.2 * planned, "{label}: {} vs {planned}", aware.peak_force);
    }
}

/// The sweep's row says what the halt-and-push plan does: converged, stiffnesses within the
/// task's bounds, a force and a contact, the target and workspace limit of the task; and the
/// table names what it compares.
#[test]
fn a_sweep_row_reports_the_plan_it_made() {
    let scenario = Scenario::load(&root().join("examples/scenarios/halt_and_push.toml")).expect("scenario");
    let task = scenario.base();
    let row = sweep_row(task, 1).expect("row");
    let impact = task.impact.as_ref().expect("an impact task");
    let [lo, hi] = impact.alpha_bounds;
    assert!(row.converged, "{row:?}");
    for alpha in [row.alpha_absorb, row.alpha_push] {
        assert!((lo - 1e-9..=hi + 1e-9).contains(&alpha), "α = {alpha} outside [{lo}, {hi}]");
    }
    assert!(row.peak_force > 0.0 && row.contact_duration > 0.0 && row.plan_ms > 0.0, "{row:?}");
    match impact.objective {
        dcm_core::ImpactObjective::HaltAndPush { target } => assert_eq!(row.target, target),
        other => panic!("halt_and_push is a push, not {other:?}"),
    }
    let ws = task.agent.workspace;
    assert!(row.workspace_limit > 0.0 && row.workspace_limit <= (ws.x[1] - ws.x[0]).max(ws.z[1] - ws.z[0]) + 1e-9);
    let report = ImpactReport { repeat: 1, halt: compare(halting().base(), 1).expect("comparison"), sweep: vec![row] };
    let methods: Vec<&str> = report.halt.iter().map(|r| r.method.as_str()).collect();
    assert_eq!(methods, ["compliance", "impact_agnostic", "impact_aware"]);
    let text = table(&report);
    assert!(text.contains("aware / compliance") && text.contains("halt_and_push"), "{text}");
}

#[test]
fn a_task_that_is_not_an_impact_task_is_refused_by_name() {
    let other = Scenario::load(&root().join("examples/scenarios/box_translate_rotate.toml")).expect("scenario");
    let e = compare(other.base(), 1).expect_err("not an impact task");
    assert!(e.contains("box_translate_rotate") && e.contains("impact"), "{e}");
    assert!(run(&root().join("examples/scenarios/halt_moving_object.toml"), &root().join("no/such.toml"), 1).is_err());
    assert!(
        run(
            &root().join("examples/scenarios/halt_moving_object.toml"),
            &root().join("examples/scenarios/halt_and_push.toml"),
            0
        )
        .is_err()
    );
}
