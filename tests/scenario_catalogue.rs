//! Every scenario of the catalogue (SPEC §8) exists, loads into valid tasks, and `dcm scenario
//! check` agrees.

mod common;

use common::{dcm, repo_root, toml_files};
use dcm_core::{Gravity, Scenario};

/// The names of SPEC §8, one file each.
const CATALOGUE: [&str; 15] = [
    "push_box_single_arm",
    "rotate_ball_bimanual",
    "throw_catch_ball",
    "box_translate_rotate",
    "dyadic_box_rotate_180",
    "dyadic_push_2m",
    "dyadic_translate_rotate",
    "partner_goal_swing",
    "hardware_box_90",
    "unsupported_rotation_90",
    "goal_change_150_to_m55",
    "cylinder_90_to_180",
    "cylinder_m45_to_90",
    "halt_moving_object",
    "halt_and_push",
];

fn load(name: &str) -> Scenario {
    let path = repo_root().join("examples/scenarios").join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn every_catalogue_scenario_exists_and_loads() {
    let files: Vec<String> = toml_files("examples/scenarios")
        .iter()
        .map(|p| p.file_stem().expect("stem").to_string_lossy().into_owned())
        .collect();
    let mut expected: Vec<String> = CATALOGUE.iter().map(|s| s.to_string()).collect();
    expected.sort();
    assert_eq!(files, expected, "examples/scenarios must hold exactly the catalogue");
    for name in CATALOGUE {
        let s = load(name);
        assert_eq!(s.name, name, "the name inside {name}.toml");
        for task in &s.tasks {
            task.validate().unwrap_or_else(|e| panic!("{}: {e}", task.full_name()));
        }
    }
}

#[test]
fn catalogue_values_are_those_of_the_spec() {
    let box_task = load("box_translate_rotate");
    let t = box_task.base();
    assert_eq!(t.knots_per_phase, 4);
    assert_eq!(t.gravity, Gravity::VerticalPlane);
    assert!((t.goal.pose.phi - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!(((t.goal.pose.x - t.start.pose.x).hypot(t.goal.pose.z - t.start.pose.z) - 0.5).abs() < 1e-5);
    assert_eq!(t.structure.as_ref().map(|s| s.contact_changes()), Some(vec![2, 2]));
    let knots: Vec<usize> = box_task.tasks.iter().map(|t| t.knots_per_phase).collect();
    assert_eq!(&knots[..3], &[4, 2, 8]);
    assert_eq!(
        box_task.variant("changes_4").and_then(|t| t.structure.as_ref()).map(|s| s.contact_changes()),
        Some(vec![8, 8])
    );

    // The hardware box's mass and inertia come from its URDF; the light variant recomputes
    // the inertia from the shape.
    let hw = load("hardware_box_90");
    assert_eq!(hw.base().object.mass, 10.0);
    assert!((hw.base().object.inertia - 0.449333).abs() < 1e-9);
    let light = hw.variant("robot_leads").expect("variant");
    assert_eq!(light.object.mass, 1.5);
    assert!((light.object.inertia - 1.5 * (0.36f64.powi(2) + 0.64f64.powi(2)) / 12.0).abs() < 1e-12);

    let swing = load("goal_change_150_to_m55");
    let task = swing.base();
    assert!((task.goal_at(0.0).phi.to_degrees() - 150.0).abs() < 1e-9);
    assert!((task.goal_at(7.0).phi.to_degrees() + 55.0).abs() < 1e-9);
    assert!((task.partner_at(7.0).expect("partner").goal.phi.to_degrees() + 55.0).abs() < 1e-9);

    let halt = load("halt_moving_object");
    assert_eq!(halt.base().start.velocity.x, -0.65);
    assert_eq!(halt.variant("fast").expect("variant").start.velocity.x, -0.88);
    let short = halt.variant("short_workspace").expect("variant").agent.workspace;
    let full = halt.base().agent.workspace;
    assert!(((full.x[1] - full.x[0]) - (short.x[1] - short.x[0]) - 0.2).abs() < 1e-12);
}

#[test]
fn dcm_scenario_check_accepts_the_catalogue() {
    let out = dcm(&["scenario", "check", "examples/scenarios"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.lines().filter(|l| l.starts_with("ok ")).count(), 15);
    assert!(stdout.contains("15 of 15 scenario files valid"));
}

#[test]
fn dcm_version_prints_the_crate_version() {
    let out = dcm(&["--version"]);
    assert!(out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), format!("dcm {}", env!("CARGO_PKG_VERSION")));
}
