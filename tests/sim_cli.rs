//! `dcm sim` and `dcm bench accuracy` end to end: plans solved, written, simulated in both
//! backends and both modes; plans that cannot be simulated refused with the reason.

mod common;

use common::dcm;

const BOX: &str = "examples/scenarios/box_translate_rotate.toml";

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dcm-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir.join(name)
}

/// The box plan, solved once per test binary and written with `dcm solve --out`.
fn box_plan() -> std::path::PathBuf {
    static PLAN: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    PLAN.get_or_init(|| {
        let path = scratch("box.json");
        let out = dcm(&["solve", BOX, "--out", path.to_str().expect("path")]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        path
    })
    .clone()
}

#[test]
fn playback_of_a_scenario_meets_the_reference_accuracy_in_both_backends() {
    for backend in ["2d", "3d"] {
        let summary = json(&dcm(&["sim", BOX, "--backend", backend, "--json"]));
        assert_eq!(summary["mode"], "playback");
        assert_eq!(summary["backend"], backend);
        let rmse = &summary["rmse"];
        let (x, z, phi) = (
            rmse["x"].as_f64().expect("present"),
            rmse["z"].as_f64().expect("present"),
            rmse["phi_deg"].as_f64().expect("present"),
        );
        assert!(x <= 0.027 && z <= 0.013 && phi <= 0.92, "{backend}: {rmse}");
        assert!(summary["peak_contact_force"].as_f64().expect("present") > 0.0);
        assert!(summary["final_pose_error"]["position"].as_f64().is_some());
        assert!(!summary["trace"].as_array().expect("present").is_empty());
    }
}

#[test]
fn a_plan_file_is_executed_with_contacts_and_plotted() {
    let plan = box_plan();
    let png = scratch("execute.png");
    let out = dcm(&[
        "sim",
        plan.to_str().expect("present"),
        "--scenario",
        BOX,
        "--mode",
        "execute",
        "--json",
        "--plot",
        png.to_str().expect("present"),
    ]);
    let summary = json(&out);
    assert_eq!(summary["mode"], "execute");
    assert_eq!(summary["plan_source"], plan.display().to_string());
    for key in ["peak_contact_force", "contact_kept", "force_rmse"] {
        assert!(summary[key].as_f64().is_some_and(f64::is_finite), "{key}: {summary}");
    }
    // The hands touch the object: contact forces were measured.
    assert!(summary["peak_contact_force"].as_f64().expect("present") > 1.0, "{summary}");
    assert_eq!(summary["warnings"].as_array().map(Vec::len), Some(0), "the plan's own task: {summary}");
    assert!(std::fs::metadata(&png).expect("plot written").len() > 10_000);
}

/// cylinder_90_to_180 planned by the bilevel planner (with its goal switch): with the object's
/// own impedance the cylinder ends at its goal (measured: 0.1 cm, 0.02°); with
/// `--no-object-impedance`, the hands alone, 13 cm and 21° off.
#[test]
fn the_objects_own_impedance_can_be_switched_off() {
    const CYLINDER: &str = "examples/scenarios/cylinder_90_to_180.toml";
    let plan = scratch("cylinder.json");
    let out = dcm(&["plan", CYLINDER, "--out", plan.to_str().expect("path")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let run = |extra: &[&str]| {
        let mut args = vec!["sim", plan.to_str().expect("path"), "--scenario", CYLINDER, "--mode", "execute", "--json"];
        args.extend_from_slice(extra);
        let summary = json(&dcm(&args));
        summary["final_pose_error"]["position"].as_f64().expect("position error")
    };
    let (with, without) = (run(&[]), run(&["--no-object-impedance"]));
    assert!(with < 0.02, "with the object's impedance the cylinder ends {with} m off");
    assert!(without > 10.0 * with, "without it {without} m, with it {with} m");
}

#[test]
fn plans_that_cannot_be_simulated_are_refused_with_the_reason() {
    let plan = box_plan();
    let text = std::fs::read_to_string(&plan).expect("plan");
    let value: serde_json::Value = serde_json::from_str(&text).expect("plan JSON");

    // A plan for another object.
    let out =
        dcm(&["sim", plan.to_str().expect("present"), "--scenario", "examples/scenarios/rotate_ball_bimanual.toml"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("the plan is for object"), "{stderr}");

    // An empty plan.
    let mut empty = value.clone();
    empty["knots"] = serde_json::json!([]);
    let path = scratch("empty.json");
    std::fs::write(&path, empty.to_string()).expect("present");
    let out = dcm(&["sim", path.to_str().expect("present"), "--scenario", BOX]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no knots") || stderr.contains("empty"), "{stderr}");

    // NaN in a plan file: JSON has no NaN, so the file does not parse, and the error says where.
    let nan = text.replacen("\"x\": 0.0", "\"x\": NaN", 1);
    assert_ne!(nan, text, "the plan has a zero x to replace");
    let path = scratch("nan.json");
    std::fs::write(&path, nan).expect("present");
    let out = dcm(&["sim", path.to_str().expect("present"), "--scenario", BOX]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("plan JSON") && stderr.contains("line"), "{stderr}");

    // A number too large for a float is refused too.
    let huge = text.replacen("\"x\": 0.0", "\"x\": 1e999", 1);
    let path = scratch("huge.json");
    std::fs::write(&path, huge).expect("present");
    let out = dcm(&["sim", path.to_str().expect("present"), "--scenario", BOX]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("plan JSON"));

    // A plan file without the scenario it was made for.
    let out = dcm(&["sim", plan.to_str().expect("present")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scenario"));

    // Settings out of range.
    for (flag, field) in [("--step=0", "step"), ("--stiffness=-1", "stiffness"), ("--step=NaN", "step")] {
        let out = dcm(&["sim", plan.to_str().expect("present"), "--scenario", BOX, "--mode", "execute", flag]);
        assert_eq!(out.status.code(), Some(1), "{flag}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(field), "{flag}: {stderr}");
    }
    let out = dcm(&["sim", BOX, "--partner-noise", "1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no partner"));
}

#[test]
fn bench_accuracy_prints_the_table_with_the_reference() {
    let report = json(&dcm(&["bench", "accuracy", "--backend", "2d", "--json"]));
    let rows = report["rows"].as_array().expect("rows");
    let knots: Vec<u64> = rows.iter().map(|r| r["knots_per_phase"].as_u64().expect("present")).collect();
    assert_eq!(knots, [2, 4, 8]);
    let four = &rows[1];
    assert_eq!(four["within_reference"], true, "{four}");
    assert_eq!(four["reference"][0].as_f64(), Some(0.027));
}

/// `dcm sim` of a scenario without a structure says what is missing without suggesting a flag
/// `dcm sim` does not have.
#[test]
fn a_scenario_without_a_structure_is_refused_without_a_flag_sim_lacks() {
    let out = dcm(&["sim", "examples/scenarios/dyadic_box_rotate_180.toml"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no [structure]") && !stderr.contains("--structure"), "{stderr}");
}

/// A plan simulated against another task of the same object (here a variant of its scenario)
/// runs, and says so: on stderr and in the JSON's `warnings`.
#[test]
fn a_plan_simulated_against_another_task_says_so() {
    let plan = box_plan();
    let out = dcm(&["sim", plan.to_str().expect("path"), "--scenario", BOX, "--variant", "knots_8", "--json"]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let summary = json(&out);
    let warnings = summary["warnings"].as_array().expect("warnings");
    assert_eq!(warnings.len(), 1, "{summary}");
    let warning = warnings[0].as_str().expect("text");
    assert!(warning.contains("box_translate_rotate") && warning.contains("knots_8"), "{warning}");
    assert!(stderr.contains("warning:") && stderr.contains("knots_8"), "{stderr}");
}

/// `dcm sim --mode execute` with the world differing from the plan's model: a heavier box
/// pushed aside strays from the plan, the summary says what was hidden from the controller;
/// disturbances that are not, or on a playback, are refused naming the option.
#[test]
fn execution_under_model_errors_and_a_push_strays_and_says_why() {
    let plan = box_plan();
    let plan = plan.to_str().expect("path");
    let run = |extra: &[&str]| {
        // Untimed: the outcome of the algorithm, not of how fast this machine runs a debug build.
        let mut args = vec!["sim", plan, "--scenario", BOX, "--mode", "execute", "--untimed", "--json"];
        args.extend_from_slice(extra);
        json(&dcm(&args))
    };
    let nominal = run(&[]);
    let disturbed = run(&["--mass-error", "0.3", "--push", "20,0.5,0.2"]);
    assert!(nominal["disturbances"].is_null(), "{}", nominal["disturbances"]);
    // The collider is the hull of the planner's spline, within a tenth of a millimetre of it.
    let deviation = nominal["collider_deviation_m"].as_f64().expect("execution reports it");
    assert!((0.0..1e-4).contains(&deviation), "{deviation}");
    let d = &disturbed["disturbances"];
    assert_eq!(d["mass_error"], 0.3);
    assert_eq!(d["pushes"][0]["force"]["x"], 20.0);
    assert_eq!((d["pushes"][0]["start"].as_f64(), d["pushes"][0]["duration"].as_f64()), (Some(0.5), Some(0.2)));
    // Measured: final position error 0.5 mm undisturbed, 0.38 m disturbed.
    let error = |s: &serde_json::Value| s["final_pose_error"]["position"].as_f64().expect("error");
    assert!(error(&disturbed) > 0.05 && error(&nominal) < 0.01, "{} against {}", error(&disturbed), error(&nominal));
    for (args, expected) in [
        (vec!["--mode", "execute", "--mass-error", "-1"], "--mass-error: must be a finite ratio above −1"),
        (vec!["--mode", "execute", "--push", "20,0.5"], "--push: three numbers"),
        (vec!["--mode", "execute", "--push", "-20,0.5,0"], "--push: must be a positive time"),
        (vec!["--mode", "execute", "--sensor-noise", "2,0.001,nan"], "--sensor-noise: "),
        (
            vec!["--friction-error", "-0.2"],
            "--friction-error: model errors, pushes and sensor noise act on an execution",
        ),
    ] {
        let mut all = vec!["sim", plan, "--scenario", BOX];
        all.extend_from_slice(&args);
        let out = dcm(&all);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}

/// `--control mpc`: the plan's segments re-solved every tick from the measured state. Under
/// the same hidden mass error and push the open-loop tracker ends 0.38 m off, the MPC ends
/// within centimetres (measured: 5.6 cm, 0.2°, the object nearly at rest at the plan's end; 2.7
/// cm, 2.1° but still moving at 0.2 m/s with `end_velocity` 1; undisturbed 1.4 mm), says how
/// its ticks went and records them with its predictions; the MPC drives an execution only,
/// and names `--control` when refused.
#[test]
fn the_mpc_brings_the_disturbed_execution_back_to_the_plan() {
    let plan = box_plan();
    let plan = plan.to_str().expect("path");
    let run = |extra: &[&str]| {
        // Untimed: the outcome of the algorithm, not of how fast this machine runs a debug build.
        let mut args = vec!["sim", plan, "--scenario", BOX, "--mode", "execute", "--untimed", "--json"];
        args.extend_from_slice(extra);
        json(&dcm(&args))
    };
    let disturbance = ["--mass-error", "0.3", "--push", "20,0.5,0.2"];
    let open_loop = run(&disturbance);
    let mut args = disturbance.to_vec();
    args.extend(["--control", "mpc"]);
    let mpc = run(&args);
    assert_eq!((open_loop["control"].as_str(), mpc["control"].as_str()), (Some("open-loop"), Some("mpc")));
    assert!(open_loop["mpc"].is_null());
    let error = |s: &serde_json::Value| s["final_pose_error"]["position"].as_f64().expect("error");
    assert!(
        error(&mpc) < 0.1 && error(&open_loop) > 0.2,
        "MPC {} against open loop {}",
        error(&mpc),
        error(&open_loop)
    );
    let stats = &mpc["mpc"]["stats"];
    let ticks = stats["ticks"].as_u64().expect("ticks");
    // A tick every 10 ms over the 0.85 s plan, but the last phase's end.
    assert!((70..=86).contains(&ticks), "{ticks} ticks");
    assert_eq!(stats["handovers"], 4, "five phases, handed over one by one");
    assert!(mpc["mpc"]["tick_p50_ms"].as_f64().is_some_and(|ms| ms > 0.0));
    let recording = std::env::temp_dir().join(format!("dcm-sim-mpc-{}.mcap", std::process::id()));
    let nominal = run(&["--control", "mpc", "--record", recording.to_str().expect("path")]);
    assert!(error(&nominal) < 0.01, "{}", error(&nominal));
    // Every tick in the JSON and on `/dcm/mpc/ticks`, a prediction per used tick.
    let ticks = nominal["ticks"].as_array().expect("ticks").len() as u64;
    let used = nominal["ticks"]
        .as_array()
        .expect("ticks")
        .iter()
        .filter(|t| t["status"] == "solved" || t["status"] == "iterated")
        .count() as u64;
    let inspected = json(&dcm(&["inspect", recording.to_str().expect("path"), "--json"]));
    let messages = |topic: &str| {
        inspected["channels"]
            .as_array()
            .expect("channels")
            .iter()
            .find(|c| c["topic"] == topic)
            .and_then(|c| c["messages"].as_u64())
    };
    assert_eq!((messages("/dcm/mpc/ticks"), messages("/dcm/mpc/prediction")), (Some(ticks), Some(used)), "{inspected}");
    assert!(messages("/dcm/sim/object").is_some() && messages("/dcm/object").is_some(), "{inspected}");
    let _ = std::fs::remove_file(&recording);
    // A 30 N push for 0.2 s takes the box 15 cm off the plan's path: the plan is lost, and the
    // planner is asked for a new one from the measured state (measured: replanned at 0.62 s in
    // 10 ms, ending 1 mm and 0.5° from the goal at 1.02 s; without replanning the MPC ends
    // 14 cm off at the plan's end).
    let pushed = ["--control", "mpc", "--push", "30,0.4,0.2"];
    let replanned = run(&pushed);
    let replans = replanned["mpc"]["replans"].as_array().expect("replans");
    assert!(replans.iter().any(|r| r["outcome"] == "replanned"), "{replans:?}");
    assert!(replans.iter().all(|r| r["cause"]["kind"] == "lost"), "{replans:?}");
    let mut without = pushed.to_vec();
    without.push("--no-replan");
    let kept = run(&without);
    assert!(kept["mpc"]["replans"].as_array().expect("replans").is_empty());
    assert!(error(&replanned) < 0.05 && error(&kept) > 0.1, "replanned {} against {}", error(&replanned), error(&kept));
    for (args, expected) in [
        (vec!["--control", "mpc"], "--control: the MPC drives the hands of an execution"),
        (vec!["--mode", "execute", "--control", "mpc", "--control-rate", "0"], "--control-rate: "),
    ] {
        let mut all = vec!["sim", plan, "--scenario", BOX];
        all.extend_from_slice(&args);
        let out = dcm(&all);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}

/// `dcm sim SCENARIO --estimate`: the robot is told `goal_change_150_to_m55` without its switch
/// and finds the partner's change of mind out from its sensors; the JSON says when it was
/// detected, what was estimated and replanned for, and how far from the task's last goal the
/// box ended; the recording has the estimate as a channel. The estimator needs the MPC's loop,
/// and is not run beside the oracle.
#[test]
fn the_estimator_finds_a_hidden_switch_out_and_the_robot_replans_for_it() {
    let recording = std::env::temp_dir().join(format!("dcm-sim-estimate-{}.mcap", std::process::id()));
    let scenario = "examples/scenarios/goal_change_150_to_m55.toml";
    let out =
        dcm(&["sim", scenario, "--estimate", "--untimed", "--json", "--record", recording.to_str().expect("path")]);
    let r = json(&out);
    assert_eq!((r["mode"].as_str(), r["control"].as_str()), (Some("execute"), Some("mpc")), "{r}");
    assert_eq!(r["hidden_switches"].as_array().map(Vec::len), Some(1), "{}", r["hidden_switches"]);
    let estimate = &r["mpc"]["estimate"];
    let changes = estimate["changes"].as_array().expect("changes");
    let detected = changes.iter().find(|c| c["dof"] == "phi").and_then(|c| c["t"].as_f64()).expect("a change in φ");
    assert!((6.0..=6.3).contains(&detected), "detected at {detected}");
    // The first ask may find no plan from the turning object; one of them replans.
    let replan = r["mpc"]["replans"]
        .as_array()
        .expect("replans")
        .iter()
        .find(|p| p["cause"]["kind"] == "partner" && p["outcome"] == "replanned")
        .expect("a replan for the partner")
        .clone();
    assert!(replan["cause"]["reasons"][0].as_str().is_some_and(|w| w.contains("goal in phi")), "{replan}");
    assert!(
        estimate["last"]["phi"].is_null() && estimate["last"]["dofs"][2]["role"] == "leader",
        "{}",
        estimate["last"]
    );
    let end = &r["final_goal_error"];
    assert!(
        end["position"].as_f64().is_some_and(|p| p < 0.05) && end["angle_deg"].as_f64().is_some_and(|a| a < 5.0),
        "{end}"
    );
    let inspected = json(&dcm(&["inspect", recording.to_str().expect("path"), "--json"]));
    let estimates = inspected["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .find(|c| c["topic"] == "/dcm/estimate")
        .and_then(|c| c["messages"].as_u64());
    assert!(estimates.is_some_and(|n| n > 900), "{inspected}");
    let _ = std::fs::remove_file(&recording);
    for (args, expected) in [
        (vec!["--estimate", "--mode", "playback"], "--estimate: "),
        (
            vec!["--estimate", "--control", "open-loop", "--mode", "execute"],
            "--estimate: the estimator runs in the MPC",
        ),
        (vec!["--oracle", "--mode", "playback"], "--oracle: "),
    ] {
        let mut all = vec!["sim", scenario];
        all.extend_from_slice(&args);
        let out = dcm(&all);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    let out = dcm(&["sim", scenario, "--estimate", "--oracle"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--oracle"));
}
