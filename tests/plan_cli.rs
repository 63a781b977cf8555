//! `dcm plan`: the bilevel planner end to end — a structure found by the graph search, its
//! segments solved in order, the goal reached; a goal no structure reaches reported as such.

mod common;

use common::dcm;

fn json(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn the_planner_finds_a_structure_and_reaches_the_goal() {
    for (scenario, changes) in [("box_translate_rotate", 1), ("dyadic_box_rotate_180", 2)] {
        let out = dcm(&["plan", &format!("examples/scenarios/{scenario}.toml"), "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let s = json(&out);
        assert_eq!(s["status"], "OK", "{scenario}: {}", s["reason"]);
        assert!(s["contact_changes"].as_u64().expect("changes") >= changes, "{scenario}: {}", s["contact_changes"]);
        assert_eq!(s["fallbacks"], 0, "{scenario}");
        let (pose, goal) = (&s["final_pose"], &s["goal"]);
        let at = |v: &serde_json::Value, i: usize| v[i].as_f64().expect("number");
        assert!((at(pose, 0) - at(goal, 0)).hypot(at(pose, 1) - at(goal, 1)) < 0.05, "{scenario}: {pose} vs {goal}");
        assert!((at(pose, 2) - at(goal, 2)).abs() < 2f64.to_radians(), "{scenario}: {pose} vs {goal}");
        let plan: dcm_core::Plan = serde_json::from_value(s["plan"].clone()).expect("plan");
        plan.validate().expect("valid plan");
        assert_eq!(plan.segments.len(), s["segments"].as_array().expect("segments").len());
        // Segments follow each other in time.
        assert!(plan.segments.windows(2).all(|w| (w[0].end - w[1].start).abs() < 1e-9), "{scenario}");
    }
}

#[test]
fn progress_lines_come_one_per_segment_then_the_summary() {
    let out = dcm(&["plan", "examples/scenarios/box_translate_rotate.toml"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let segments = text.lines().filter(|l| l.starts_with("segment")).count();
    assert!(segments >= 3, "{text}");
    assert!(text.contains("box_translate_rotate: OK") && text.contains("first segment after"), "{text}");
}

#[test]
fn a_goal_no_structure_reaches_is_infeasible_with_the_reason() {
    // Hands limited to 1 N cannot hold the 1 kg box in any grip: no discrete state is
    // feasible, and the planner says so instead of inventing a plan.
    let text = std::fs::read_to_string(common::repo_root().join("examples/scenarios/box_translate_rotate.toml"))
        .expect("scenario")
        .replace("max_force = 50.0", "max_force = 1.0");
    let path = std::env::temp_dir().join(format!("dcm-plan-weak-{}.toml", std::process::id()));
    std::fs::write(&path, text).expect("write");
    let out = dcm(&["plan", path.to_str().expect("path"), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let s = json(&out);
    assert_eq!(s["status"], "INFEASIBLE");
    assert!(s["reason"].as_str().expect("reason").contains("no structure of the motion reaches"), "{}", s["reason"]);
    assert!(s["plan"].is_null(), "{}", s["plan"]);
}

#[test]
fn a_switching_goal_is_replanned_mid_motion_and_reached() {
    for scenario in ["goal_change_150_to_m55", "cylinder_90_to_180", "cylinder_m45_to_90"] {
        let out = dcm(&["plan", &format!("examples/scenarios/{scenario}.toml"), "--json"]);
        let s = json(&out);
        assert!(out.status.success(), "{scenario}: {} {}", s["status"], s["reason"]);
        let replans = s["replans"].as_array().expect("replans");
        assert_eq!(replans.len(), 1, "{scenario}");
        let r = &replans[0];
        assert_eq!(r["status"], "OK", "{scenario}");
        // The new plan takes over where the segment running at the switch ends: a segment
        // boundary of the final plan.
        let plan: dcm_core::Plan = serde_json::from_value(s["plan"].clone()).expect("plan");
        let from = r["from"].as_f64().expect("from");
        assert!(plan.segments.iter().any(|seg| (seg.end - from).abs() < 1e-9), "{scenario}: {from}");
        assert!(r["first_segment_ms"].as_f64().expect("latency") > 0.0);
        assert_eq!(s["reached_goal"], true, "{scenario}: {} vs {}", s["final_pose"], s["goal"]);
        assert!(
            (s["goal"][2].as_f64().expect("goal") - r["goal_deg"].as_f64().expect("deg").to_radians()).abs() < 1e-9
        );
    }
}

#[test]
fn the_planner_solves_its_segments_by_the_sqp_when_asked() {
    let out = dcm(&["plan", "examples/scenarios/box_translate_rotate.toml", "--method", "sqp", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = json(&out);
    assert_eq!(s["status"], "OK", "{}", s["reason"]);
    assert_eq!(s["fallbacks"], 0);
    let (pose, goal) = (&s["final_pose"], &s["goal"]);
    assert!(
        (pose[2].as_f64().expect("φ") - goal[2].as_f64().expect("φ")).abs() < 2f64.to_radians(),
        "{pose} vs {goal}"
    );
    // The bilevel bench names the method its segments were solved by.
    let out = dcm(&["bench", "bilevel", "--per-group", "1", "--method", "sqp", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&out);
    assert_eq!(r["method"], "sqp");
    assert!(r["groups"].as_array().expect("groups").iter().all(|g| g["success_rate"] == 1.0), "{r}");
    // A method that is not one is refused by its flag.
    let out = dcm(&["plan", "examples/scenarios/box_translate_rotate.toml", "--method", "newton"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--method"));
}

#[test]
fn bench_bilevel_reports_the_five_groups_and_the_goal_change() {
    let out = dcm(&["bench", "bilevel", "--per-group", "2", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&out);
    let groups = r["groups"].as_array().expect("groups");
    let names: Vec<&str> = groups.iter().map(|g| g["group"].as_str().expect("name")).collect();
    assert_eq!(names, ["i", "ii", "iii", "iv", "v"]);
    for g in groups {
        assert_eq!(g["tasks"], 2);
        for key in ["success_rate", "graph_size", "first_segment_ms", "per_segment_ms", "full_path_ms"] {
            assert!(g[key].as_f64().is_some_and(f64::is_finite), "{key}: {g}");
        }
        let rate = g["success_rate"].as_f64().expect("rate");
        assert!((0.0..=1.0).contains(&rate));
        // Failures are explained, one line per failed task.
        let failed = g["failures"].as_array().expect("failures").len();
        assert_eq!(failed, ((1.0 - rate) * 2.0).round() as usize, "{g}");
    }
    // Bigger rotations need more contact changes.
    let changes = |i: usize| groups[i]["contact_changes"].as_f64().expect("changes");
    assert!(changes(0) <= changes(4), "{} vs {}", changes(0), changes(4));
    let c = &r["goal_change"];
    for key in ["first_segment_ms", "rest_ms"] {
        assert!(c[key].as_f64().is_some_and(f64::is_finite), "{key}: {c}");
    }
    assert_eq!(c["reached_goal"], true);
}

/// A plan from the bilevel planner survives physics: executed in dcm-sim with impedance hands
/// and real contacts, the object follows it. Measured: `box_translate_rotate` RMSE x 1.1 cm,
/// z 0.3 cm, φ 2.4°, contact kept 89 % of the time the plan pushes, peak 74.2 N against 74.7 N
/// planned; `unsupported_rotation_90` (the box held on one hand from below while it turns away)
/// 1.0 mm, 0.5 mm, 0.37°, contact kept 94 %, peak 14.0 N against 14.1 N.
#[test]
fn a_planned_path_executes_in_simulation() {
    for scenario in ["box_translate_rotate", "unsupported_rotation_90"] {
        let scenario_path = format!("examples/scenarios/{scenario}.toml");
        let path = std::env::temp_dir().join(format!("dcm-plan-exec-{scenario}-{}.json", std::process::id()));
        let out = dcm(&["plan", &scenario_path, "--out", path.to_str().expect("path")]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let out =
            dcm(&["sim", path.to_str().expect("path"), "--scenario", &scenario_path, "--mode", "execute", "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let s = json(&out);
        let rmse = &s["rmse"];
        let get = |k: &str| rmse[k].as_f64().expect("rmse");
        assert!(get("x") < 0.03 && get("z") < 0.02 && get("phi_deg") < 5.0, "{scenario}: {rmse}");
        assert!(s["contact_kept"].as_f64().expect("kept") > 0.8, "{scenario}: {}", s["contact_kept"]);
        let (peak, planned) = (
            s["peak_contact_force"].as_f64().expect("peak"),
            s["planned_peak_contact_force"].as_f64().expect("planned"),
        );
        assert!(peak < 1.5 * planned, "{scenario}: {peak} vs {planned}");
        let _ = std::fs::remove_file(&path);
    }
}

/// `dcm plan --verify` executes the plan in dcm-sim and reports the executed figures beside
/// the planned ones; the exit code follows the verdict, and a verdict of no says why.
#[test]
fn a_verified_plan_reports_its_execution_and_the_verdict() {
    for variant in [None, Some("goal_60")] {
        let mut args = vec!["plan", "examples/scenarios/partner_goal_swing.toml", "--verify", "--json"];
        if let Some(v) = variant {
            args.extend(["--variant", v]);
        }
        let out = dcm(&args);
        let s = json(&out);
        let v = &s["verification"];
        let verified = v["verified"].as_bool().expect("verified");
        assert_eq!(out.status.success(), s["status"] == "OK" && verified, "{variant:?}: {v}");
        let (d, a) =
            (v["final_position_error_m"].as_f64().expect("m"), v["final_angle_error_deg"].as_f64().expect("°"));
        let kept = v["contact_kept"].as_f64().expect("kept");
        let (peak, planned) = (v["peak_force"].as_f64().expect("N"), v["planned_peak_force"].as_f64().expect("N"));
        let within = d <= 0.02 && a <= 2.0 && kept >= 0.95 && peak <= 1.5 * planned + 10.0;
        assert_eq!(verified, within, "{variant:?}: {v}");
        assert_eq!(v["reason"].is_null(), verified, "{variant:?}: {v}");
        for field in ["max_deviation_m", "duration_s", "planned_final_position_error_m", "sim_ms"] {
            assert!(v[field].as_f64().is_some_and(f64::is_finite), "{field}: {v}");
        }
        for dof in ["x", "z", "phi_deg"] {
            assert!(v["rmse"][dof].as_f64().is_some_and(|e| e >= 0.0), "{dof}: {v}");
        }
    }
}

/// `dcm bench execution`: one row per non-impact task with the contract's fields, an ok that
/// follows the tolerances, an ok rate that counts them; a one-arm task is planned and executed
/// to its goal, and so is a 330° turn the partner drives; an unknown `--only` name is an error.
#[test]
fn bench_execution_plans_executes_and_judges_every_task() {
    let only = "partner_goal_swing,push_box_single_arm,dyadic_box_rotate_180";
    let out = dcm(&["bench", "execution", "--only", only, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&out);
    let rows = r["scenarios"].as_array().expect("rows");
    assert_eq!(rows.len(), 6, "three swing variants, the push and two turns");
    for row in rows {
        for field in ["scenario", "variant", "status", "max_deviation_m", "duration_s", "rmse", "peak_force"] {
            assert!(row.get(field).is_some(), "{field} missing: {row}");
        }
        for field in ["planned_peak_force", "contact_kept", "final_position_error_m", "final_angle_error_deg", "ok"] {
            assert!(row.get(field).is_some(), "{field} missing: {row}");
        }
        let ok = row["ok"].as_bool().expect("ok");
        // The one-arm push is planned (over one hand's slots), not refused; a plan that does
        // not reach the goal says why and is not executed.
        assert_ne!(row["status"], "INVALID_ARGUMENT", "{row}");
        if row["peak_force"].is_null() {
            assert!(row["status"] != "OK" && row["reason"].is_string() && !ok, "{row}");
            continue;
        }
        let f = |k: &str| row[k].as_f64().expect(k);
        let within = f("final_position_error_m") <= 0.02
            && f("final_angle_error_deg") <= 2.0
            && f("contact_kept") >= 0.95
            && f("peak_force") <= 1.5 * f("planned_peak_force") + 10.0;
        assert_eq!(ok, row["status"] == "OK" && within, "{row}");
        assert!(f("duration_s") <= f("max_total_s") + 1e-6 || row["status"] != "OK", "{row}");
    }
    // The lone pusher pushes, glides and brakes in front on the goal: planned OK, and executed
    // to it within the tolerances, in one segment with a landing and no fallback.
    let push = rows.iter().find(|r| r["scenario"] == "push_box_single_arm").expect("the push's row");
    assert!(push["status"] == "OK" && push["ok"] == true, "{push}");
    assert!(push["contact_changes"].as_u64().is_some_and(|n| n >= 1) && push["fallbacks"] == 0, "{push}");
    // The partner pulls towards 330° with more torque than one hand holds: the object turns on
    // while a hand is off, and the landing holds it where it gets to.
    let turn = rows.iter().find(|r| r["variant"] == "rotate_330").expect("the 330° turn's row");
    assert!(turn["status"] == "OK" && turn["ok"] == true && turn["fallbacks"] == 0, "{turn}");
    let ok = rows.iter().filter(|r| r["ok"] == true).count();
    assert_eq!(r["summary"]["scenarios"], 6);
    assert!((r["summary"]["ok_rate"].as_f64().expect("rate") - ok as f64 / 6.0).abs() < 1e-12);

    let out = dcm(&["bench", "execution", "--only", "no_such_scenario"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_such_scenario"));
}

/// `dcm plan --deadline`: seconds in (0, 1e6] as in Python (0 is refused, no flag is none), and
/// a plan not done by then stops DEADLINE_EXCEEDED (exit 1).
#[test]
fn a_deadline_is_seconds_and_stops_a_plan_that_takes_longer() {
    let scenario = "examples/scenarios/dyadic_box_rotate_180.toml";
    let out = dcm(&["plan", scenario, "--deadline", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("(0, 1e6]"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = dcm(&["plan", scenario, "--deadline", "0.000001", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(summary["status"], "DEADLINE_EXCEEDED", "{summary}");
}
