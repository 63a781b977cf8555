//! `dcm bench holm`: its JSON report has every field the issue names, its figures are
//! consistent with the per-task outcomes, and the CasADi + IPOPT baseline really runs (the
//! bench installs it into `bench/.venv`).

mod common;

use serde_json::Value;

fn report(args: &[&str]) -> Value {
    let mut all = vec!["bench", "holm", "--json"];
    all.extend_from_slice(args);
    let out = common::dcm(&all);
    assert!(out.status.success(), "dcm bench holm failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON report")
}

#[test]
fn the_report_has_the_named_fields_and_consistent_figures() {
    let r = report(&["--per-object", "2", "--no-baseline", "--primitives", "Cnt2Sw,Cnt&Sw2Cnt"]);
    let rows = r["primitives"].as_array().expect("primitives");
    assert_eq!(rows.len(), 2);
    for row in rows {
        for field in [
            "name",
            "tasks",
            "variables",
            "success_rate",
            "median_ms",
            "p90_ms",
            "median_iterations",
            "casadi_success_rate",
            "casadi_median_ms",
            "speedup",
        ] {
            assert!(row.get(field).is_some(), "missing {field} in {row}");
        }
        assert_eq!(row["tasks"], 6);
        let outcomes = row["outcomes"].as_array().expect("outcomes");
        assert_eq!(outcomes.len(), 6);
        // The interior point solves every task of these primitives (as IPOPT does on the
        // same NLP): a bench whose tasks stop solving fails here.
        let solved = outcomes.iter().filter(|o| o["success"] == true).count();
        assert_eq!(solved, 6, "{}: {outcomes:?}", row["name"]);
        let rate = row["success_rate"].as_f64().expect("rate");
        assert!((rate - solved as f64 / 6.0).abs() < 1e-12);
        let median = row["median_ms"].as_f64().expect("median");
        let p90 = row["p90_ms"].as_f64().expect("p90");
        assert!(median > 0.0 && p90 >= median);
        for o in outcomes {
            let iterations = o["iterations"].as_u64().expect("iterations");
            assert!((5..200).contains(&iterations), "{o}");
            assert!(o["objective"].as_f64().is_some_and(f64::is_finite), "{o}");
        }
    }
    assert_eq!(rows[0]["name"], "Cnt2Sw");
    assert_eq!(rows[1]["name"], "Cnt&Sw2Cnt");
    // Without the baseline its columns are empty, not made up.
    assert!(rows[0]["casadi_median_ms"].is_null() && rows[0]["speedup"].is_null());
}

/// `--method sqp`: the SQP's figures, the interior point's on the same tasks beside them, and
/// every converged plan held to the independent checker.
#[test]
fn the_sqp_is_benched_beside_the_interior_point() {
    let r = report(&["--per-object", "2", "--no-baseline", "--primitives", "Cnt2Sw", "--method", "sqp"]);
    let row = &r["primitives"][0];
    assert_eq!((&row["name"], &row["method"]), (&Value::from("Cnt2Sw"), &Value::from("sqp")), "{row}");
    // Measured: the SQP solves all 6 (docs/nlp.md).
    assert_eq!(row["success_rate"], 1.0, "{row}");
    assert_eq!(row["interior_success_rate"], 1.0, "{row}");
    assert_eq!(row["checked_rate"], 1.0, "{row}");
    let outcomes = row["outcomes"].as_array().expect("outcomes");
    assert!(outcomes.iter().all(|o| o["checker_worst"].as_f64().is_some_and(|w| w <= 1e-6)), "{outcomes:?}");
    let (sqp, interior) = (row["median_ms"].as_f64().expect("ms"), row["interior_median_ms"].as_f64().expect("ms"));
    let ratio = row["time_ratio"].as_f64().expect("ratio");
    assert!((ratio - sqp / interior).abs() <= 1e-9 * ratio, "{row}");
    // The control case: every task solved in the control formulation (the smoothness cost
    // on), shifted by 10 ms and re-solved warm, its QPs kept from the cold solve (measured:
    // all 6 in 2 iterations, no Clarabel solver built).
    let warm: Vec<&Value> = outcomes.iter().map(|o| &o["warm"]).collect();
    assert_eq!(row["control_success_rate"], 1.0, "{row}");
    assert!(row["warm_object_smoothness"].as_f64().is_some_and(|w| w > 0.0), "{row}");
    assert_eq!(row["warm_tasks"], 6, "{row}");
    assert!(row["warm_within_three_rate"].as_f64().is_some_and(|r| r >= 0.5), "{row}");
    // The same shift in the reference formulation, reported beside it.
    assert_eq!(row["reference_warm_tasks"], 6, "{row}");
    assert!(outcomes.iter().all(|o| o["reference_warm"]["iterations"].as_u64().is_some()), "{outcomes:?}");
    assert!(warm.iter().all(|w| w["success"] == true), "{warm:?}");
    assert_eq!(row["warm_qp_builds"], 0, "{row}");
    assert!(row["warm_median_iterations"].as_f64().is_some_and(|i| i <= 3.0), "{row}");
    let cold = row["median_iterations"].as_f64().expect("iterations");
    assert!(row["warm_median_iterations"].as_f64().is_some_and(|i| i < cold), "{row}");
    assert!(row["warm_median_ms"].as_f64().is_some_and(|ms| ms > 0.0), "{row}");
    assert!(row["interior_warm_median_iterations"].as_f64().is_some(), "{row}");
}

#[test]
fn an_unknown_primitive_is_refused_by_name() {
    let out = common::dcm(&["bench", "holm", "--no-baseline", "--primitives", "Cnt2Jump"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("Cnt2Jump") && err.contains("Cnt&Sw2Cnt"), "{err}");
}

#[test]
fn the_casadi_baseline_solves_the_same_tasks() {
    let r = report(&["--per-object", "1", "--primitives", "Cnt2Cnt"]);
    assert!(r["baseline_error"].is_null(), "baseline: {}", r["baseline_error"]);
    let row = &r["primitives"][0];
    // The same NLP: the same number of variables on both sides.
    assert_eq!(row["casadi_variables"], row["variables"]);
    assert_eq!(row["casadi_outcomes"].as_array().expect("outcomes").len(), 3);
    assert!(row["casadi_success_rate"].as_f64().expect("rate") > 0.0);
    assert!(row["speedup"].as_f64().is_some_and(|s| s > 0.0));
}
