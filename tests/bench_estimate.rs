//! `dcm bench estimate`: the cases' and the summary's JSON contract, on one random partner.

mod common;

#[test]
fn the_estimate_bench_reports_its_cases_and_summary() {
    let out = common::dcm(&[
        "bench",
        "estimate",
        "--partners",
        "1",
        "--noise-only",
        "0",
        "--only",
        "random_partner_00",
        "--untimed",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let cases = r["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 1);
    let case = &cases[0];
    assert_eq!((case["name"].as_str(), case["kind"].as_str()), (Some("random_partner_00"), Some("random")));
    let switch = &case["switches"][0];
    for field in ["at", "goal", "stiffness", "identifiable", "detection_latency_s", "goal_error_m", "goal_error_deg"] {
        assert!(switch.get(field).is_some(), "a switch without `{field}`: {switch}");
    }
    // A leader's switch, raised within the detection window.
    assert_eq!(switch["identifiable"], true, "{switch}");
    assert!(switch["detection_latency_s"].as_f64().is_some_and(|l| (0.0..2.0).contains(&l)), "{switch}");
    assert!(case["success"].is_boolean() && case["oracle_success"].is_boolean(), "{case}");
    let summary = &r["summary"];
    for field in [
        "detection_latency_s_median",
        "detection_latency_s_p90",
        "false_alarms_per_10_min",
        "goal_error_deg_median",
        "goal_error_m_median",
        "stiffness_rel_error_median",
        "success_rate",
        "oracle_success_rate",
    ] {
        assert!(summary.get(field).is_some(), "summary without `{field}`: {summary}");
    }
    assert_eq!(summary["identifiable"], 1);
    let out = common::dcm(&["bench", "estimate", "--only", "no_such_case"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--only: no case `no_such_case`"));
}
