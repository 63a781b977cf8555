//! `dcm bench mpc`: the cases' JSON contract, and what the push case shows.

mod common;

#[test]
fn the_mpc_bench_reports_every_case_and_the_mpc_holds_the_pushed_box() {
    // Untimed: a debug build's ticks overrun the 5 ms deadline, and how many do depends on the
    // machine (the MPC ended 10 cm off on a slower one); the algorithm is what is tested here.
    let out = common::dcm(&[
        "bench",
        "mpc",
        "--only",
        "box_translate_rotate",
        "--disturbance",
        "nominal,push",
        "--untimed",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let cases = r["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 4, "two disturbances × two controllers");
    for case in cases {
        for field in
            ["task", "disturbance", "controller", "success", "rmse", "peak_force", "tick_p50_ms", "tick_p99_ms"]
        {
            assert!(case.get(field).is_some(), "a case without `{field}`: {case}");
        }
        assert_eq!(case["task"], "box_translate_rotate");
        assert!(case["peak_force"].as_f64().expect("peak force") > 0.0);
        let mpc = case["controller"] == "mpc";
        assert_eq!(case["tick_p99_ms"].is_number(), mpc, "{case}");
        assert!(["x", "z", "phi_deg"].iter().all(|dof| case["rmse"][dof].is_number()), "{case}");
    }
    let end = |controller: &str| {
        let case =
            cases.iter().find(|c| c["disturbance"] == "push" && c["controller"] == controller).expect("the push case");
        case["final_position_error_m"].as_f64().expect("final position error")
    };
    // The push throws the box off open loop (47 cm when measured); the MPC brings it back.
    assert!(end("open-loop") > 0.05, "open loop ends {} m off", end("open-loop"));
    assert!(end("mpc") < 0.05, "the MPC ends {} m off", end("mpc"));
    let summary = &r["summary"];
    for field in ["mpc_success_rate", "open_loop_success_rate", "tick_p99_ms"] {
        assert!(summary[field].is_number(), "summary without `{field}`: {summary}");
    }
    assert_eq!(summary["cases"], 2);
    assert_eq!(summary["untimed"], true);
    assert_eq!(summary["overruns"], 0, "untimed ticks cannot overrun");
}

#[test]
fn the_mpc_bench_refuses_an_unknown_task_or_disturbance_by_name() {
    let out = common::dcm(&["bench", "mpc", "--only", "no_such_task"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--only") && err.contains("no_such_task"), "{err}");
    let out = common::dcm(&["bench", "mpc", "--disturbance", "earthquake"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--disturbance") && err.contains("earthquake"), "{err}");
}
