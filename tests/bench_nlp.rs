//! `dcm bench nlp --json` reports every problem of the collection with the documented keys.

mod common;

use common::dcm;

#[test]
fn bench_nlp_json_has_the_documented_keys_and_every_problem_converges() {
    let out = dcm(&["bench", "nlp", "--json", "--repeats", "1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let problems = report["problems"].as_array().expect("problems");
    assert!(problems.len() >= 16);
    let names: Vec<&str> = problems.iter().filter_map(|p| p["name"].as_str()).collect();
    for required in ["HS6", "HS7", "HS14", "HS21", "HS35", "HS39", "HS40", "HS43", "HS71", "HS76", "HS100"] {
        assert!(names.contains(&required), "{required} missing from {names:?}");
    }
    for p in problems {
        for key in ["name", "status", "iterations", "objective", "reference_objective", "median_ms"] {
            assert!(!p[key].is_null(), "{key} missing in {p}");
        }
        assert_eq!(p["status"], "Converged", "{p}");
        let error =
            (p["objective"].as_f64().expect("number") - p["reference_objective"].as_f64().expect("number")).abs();
        assert!(error <= 1e-6 * p["reference_objective"].as_f64().expect("number").abs().max(1.0), "{p}");
    }
}

#[test]
fn bench_nlp_rejects_a_bad_repeat_count() {
    let out = dcm(&["bench", "nlp", "--repeats", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("repeats"));
}
