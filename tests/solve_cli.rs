//! `dcm solve`: refuses what it cannot solve with a clear reason, and reports a solve that did
//! not converge as such (non-zero exit, no plan) rather than printing a plan.

mod common;

use common::dcm;

#[test]
fn bad_structures_are_refused_with_the_reason() {
    for (structure, expected) in [
        ("left=CXC,right=CCC", "neither C (contact) nor F (free)"),
        ("left=CFC", "1 rows for 2 end-effectors"),
        ("left=CFC,right=CC", "same, non-zero number of phases"),
        ("left=CFC,middle=CCC", "unknown end-effector `middle`"),
    ] {
        let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--structure", structure]);
        assert_eq!(out.status.code(), Some(1), "{structure}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{structure}: {stderr}");
    }
}

#[test]
fn scenarios_it_cannot_solve_are_refused() {
    let out = dcm(&["solve", "examples/scenarios/halt_moving_object.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("impact-aware"));
    let out = dcm(&["solve", "examples/scenarios/dyadic_box_rotate_180.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no [structure]"));
    let out = dcm(&["solve", "tests/scenarios/malformed/nan_mass.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("object.mass"));
}

#[test]
fn a_solve_that_stops_early_says_so_and_gives_no_plan() {
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--max-iterations", "2", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(summary["status"], "MaxIterations");
    assert_eq!(summary["iterations"], 2);
    assert!(summary.get("plan").is_none());
    assert_eq!(summary["problem"], "whole-path");
    assert!(summary["variables"].as_u64().expect("variables") > 100);
}

#[test]
fn a_converged_solve_prints_a_plan_that_passes_the_checker() {
    let out = dcm(&["solve", "tests/scenarios/solvable/bimanual_hold.toml", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(summary["status"], "Converged");
    assert_eq!(summary["problem"], "Cnt&Cnt");
    let worst = summary["checker_worst"][1].as_f64().expect("checker figure");
    assert!(worst <= 1e-6, "{summary}");
    let plan: dcm_core::Plan = serde_json::from_value(summary["plan"].clone()).expect("plan");
    plan.validate().expect("valid plan");
    assert_eq!(plan.phases.len(), 2);
    assert!(plan.knots.iter().all(|k| k.end_effectors.iter().all(|e| e.in_contact)));
}

#[test]
fn box_translate_rotate_whole_path_converges_with_the_interior_point() {
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--json"]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(summary["method"], "interior-point");
    check_box_translate_rotate(&out, &summary);
}

/// With the block-convexified Hessian: with the exact one the SQP has not converged here since
/// the pose integration gained its h² term (a curvature in the phase durations; docs/nlp.md).
#[test]
fn the_sqp_still_solves_the_bimanual_hold() {
    let out = dcm(&[
        "solve",
        "tests/scenarios/solvable/bimanual_hold.toml",
        "--method",
        "sqp",
        "--hessian",
        "block",
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(out.status.success(), "{}", summary["message"]);
    assert_eq!(summary["method"], "sqp");
    assert_eq!(summary["status"], "Converged");
    assert!(summary["checker_worst"][1].as_f64().expect("checker figure") <= 1e-6, "{}", summary["checker_worst"]);
}

#[test]
fn an_unknown_variant_is_refused_with_the_ones_there_are() {
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--variant", "changes_9"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("changes_9") && err.contains("changes_4"), "{err}");
}

fn check_box_translate_rotate(out: &std::process::Output, summary: &serde_json::Value) {
    assert!(out.status.success(), "{}", summary["message"]);
    assert_eq!(summary["status"], "Converged");
    assert_eq!(summary["problem"], "whole-path");
    assert!(summary["checker_worst"][1].as_f64().expect("checker figure") <= 1e-6, "{}", summary["checker_worst"]);
    let plan: dcm_core::Plan = serde_json::from_value(summary["plan"].clone()).expect("plan");
    assert_eq!(plan.phases.len(), 5);
    // It ends near the goal: 0.5 m diagonal and 90°.
    let last = plan.knots.last().expect("knots");
    assert!((last.pose.x - 0.353553).hypot(last.pose.z - 0.353553) < 0.05, "{:?}", last.pose);
    assert!((last.pose.phi - std::f64::consts::FRAC_PI_2).abs() < 0.1, "{:?}", last.pose);
}

#[test]
fn an_absurd_structure_is_refused() {
    let row = "C".repeat(5000);
    let structure = format!("left={row},right={row}");
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--structure", &structure]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("between 1 and 200 phases"));
}

#[test]
fn scenarios_with_switches_are_left_to_replanning() {
    let out = dcm(&["solve", "examples/scenarios/goal_change_150_to_m55.toml", "--structure", "left=CC,right=CC"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("switches are handled by replanning"));
}

#[test]
fn plot_writes_the_hybrid_plan_figure() {
    let path = std::env::temp_dir().join(format!("dcm-plot-{}.png", std::process::id()));
    let file = path.display().to_string();
    let out = dcm(&["solve", "tests/scenarios/solvable/bimanual_hold.toml", "--plot", &file]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&path).expect("plot written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file");
    assert!(bytes.len() > 10_000, "a drawn figure, not an empty image ({} bytes)", bytes.len());
    let _ = std::fs::remove_file(&path);
    // A solve that does not converge draws nothing.
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--max-iterations", "2", "--plot", &file]);
    assert_eq!(out.status.code(), Some(1));
    assert!(!path.exists());
}

/// `dcm solve --check-derivatives --json`: every block of a whole path and of both impact
/// transcriptions, each with its Jacobian and Hessian errors, all small, and the largest named.
#[test]
fn the_derivative_check_lists_every_block_and_passes() {
    for (scenario, at_least, prefix) in [
        ("examples/scenarios/box_translate_rotate.toml", 100, "dynamics/"),
        ("examples/scenarios/halt_moving_object.toml", 100, "impact_aware/"),
    ] {
        let out = dcm(&["solve", scenario, "--check-derivatives", "--json"]);
        assert!(out.status.success(), "{scenario}: {}", String::from_utf8_lossy(&out.stderr));
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        let blocks = report["blocks"].as_array().expect("blocks");
        assert!(blocks.len() >= at_least, "{scenario}: {} blocks", blocks.len());
        assert!(blocks.iter().any(|b| b["name"].as_str().is_some_and(|n| n.starts_with(prefix))), "{scenario}");
        let max = report["max_error"].as_f64().expect("max_error");
        let largest = blocks
            .iter()
            .map(|b| b["jacobian_error"].as_f64().expect("number").max(b["hessian_error"].as_f64().expect("number")))
            .fold(0.0, f64::max);
        assert_eq!(max, largest, "{scenario}: max_error is the largest block error");
        assert!(max < 1e-6, "{scenario}: {max:e} in {}", report["worst_block"]);
    }
    let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--check-derivatives", "--out", "x.json"]);
    assert_eq!(out.status.code(), Some(2), "a check writes no plan");
}

/// `--trace`: one entry per iteration, with each method's own figures, and the table in words.
#[test]
fn the_trace_shows_every_iteration() {
    let out = dcm(&["solve", "tests/scenarios/solvable/bimanual_hold.toml", "--trace", "--json"]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let trace = summary["trace"].as_array().expect("a trace");
    assert_eq!(trace.len() as u64, summary["iterations"].as_u64().expect("iterations"));
    assert!(trace.iter().enumerate().all(|(k, it)| it["iteration"] == k as u64), "{}", summary["trace"]);
    assert!(trace[0]["method"]["InteriorPoint"]["barrier"].as_f64().is_some_and(|mu| mu > 0.0), "{}", trace[0]);
    let last = trace.last().expect("an iteration");
    assert!(last["kkt"]["primal"].as_f64().is_some_and(|v| v <= 1e-6), "{last}");
    let out = dcm(&["solve", "tests/scenarios/solvable/bimanual_hold.toml", "--method", "sqp", "--trace"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("iter    objective"), "{text}");
    assert!(text.lines().filter(|l| l.contains(" qp ")).count() >= 2, "{text}");
    let plain = dcm(&["solve", "tests/scenarios/solvable/bimanual_hold.toml", "--json"]);
    let plain: serde_json::Value = serde_json::from_slice(&plain.stdout).expect("JSON");
    assert!(plain.get("trace").is_none(), "no trace unless asked");
}

/// The SQP with the exact Hessian on a whole path with two regrasps: the variables its QP holds
/// at a bound join the augmentation that makes the QP convex, and it reaches the interior
/// point's optimum (before, it crept there linearly and stopped at the iteration limit).
#[test]
fn the_sqp_solves_a_whole_path_to_the_interior_points_optimum() {
    let solve = |method: &str| {
        let out = dcm(&["solve", "examples/scenarios/box_translate_rotate.toml", "--method", method, "--json"]);
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        assert!(out.status.success(), "{method}: {}", summary["message"]);
        summary
    };
    let (sqp, interior) = (solve("sqp"), solve("interior-point"));
    assert_eq!(sqp["status"], "Converged");
    assert!(sqp["checker_worst"][1].as_f64().is_some_and(|v| v <= 1e-6), "{}", sqp["checker_worst"]);
    // The same optimum: the same phase durations (s) and contact angles (degrees).
    let numbers = |s: &serde_json::Value, key: &str| -> Vec<f64> {
        let flat =
            s[key].as_array().into_iter().flatten().flat_map(|v| v.as_array().cloned().unwrap_or(vec![v.clone()]));
        flat.map(|v| v.as_f64().unwrap_or(f64::NAN)).collect()
    };
    // (A contact angle is weakly determined where the force on it is small: 0.01°.)
    for (key, within) in [("phase_durations", 1e-4), ("contact_angles_deg", 1e-2)] {
        let (a, b) = (numbers(&sqp, key), numbers(&interior, key));
        assert!(!a.is_empty() && a.len() == b.len(), "{key}: {a:?} {b:?}");
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < within), "{key}: {a:?} against {b:?}");
    }
}

/// `dcm bench paths`: each task solved by both methods in turn, its row naming both methods'
/// status, iterations and median time, and the ratio of the two; the summary over the rows.
#[test]
fn bench_paths_solves_each_task_by_both_methods() {
    let only = "partner_goal_swing/goal_90,push_box_single_arm";
    let out = dcm(&["bench", "paths", "--only", only, "--repeats", "1", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rows = report["paths"].as_array().expect("paths");
    let names: Vec<&str> = rows.iter().map(|r| r["task"].as_str().expect("task")).collect();
    assert_eq!(names, ["partner_goal_swing/goal_90", "push_box_single_arm"]);
    assert_eq!((&rows[0]["scenario"], &rows[0]["variant"]), (&"partner_goal_swing".into(), &"goal_90".into()));
    assert!(rows[1]["variant"].is_null());
    for row in rows {
        for method in ["interior", "sqp"] {
            let run = &row[method];
            assert_eq!(run["status"], "Converged", "{method}: {row}");
            assert!(run["iterations"].as_u64().is_some_and(|i| i > 0), "{row}");
            assert!(run["checker_worst"].as_f64().is_some_and(|v| v <= 1e-6), "{method}: {row}");
        }
        let (interior, sqp) =
            (row["interior"]["median_ms"].as_f64().expect("ms"), row["sqp"]["median_ms"].as_f64().expect("ms"));
        let ratio = row["time_ratio"].as_f64().expect("ratio");
        assert!(interior > 0.0 && (ratio - sqp / interior).abs() <= 1e-12 * ratio, "{row}");
    }
    let summary = &report["summary"];
    assert_eq!(summary["paths"], 2);
    assert_eq!(summary["sqp_converged_rate"], 1.0);
    let largest = rows.iter().map(|r| r["time_ratio"].as_f64().expect("ratio")).fold(0.0, f64::max);
    assert_eq!(summary["max_time_ratio"].as_f64(), Some(largest));
}

#[test]
fn bench_paths_refuses_a_task_it_does_not_have() {
    let out = dcm(&["bench", "paths", "--only", "partner_goal_swing/goal_45"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--only") && stderr.contains("partner_goal_swing/goal_45"), "{stderr}");
    // A scenario without a structure is not a whole-path task.
    let out = dcm(&["bench", "paths", "examples/scenarios/dyadic_box_rotate_180.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("[structure]"));
}
