//! SPEC §6 end to end: `dcm bench impact --json` compares pure compliance, the impact-agnostic
//! and the impact-aware plan in dcm-sim with the documented keys, and `dcm plan` / `dcm sim`
//! take an impact scenario.

mod common;

use common::dcm;

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn bench_impact_json_has_the_documented_keys_and_the_aware_plan_is_the_gentlest() {
    let report = json(&dcm(&["bench", "impact", "--json", "--repeat", "1"]));
    let halt = report["halt"].as_array().expect("halt rows");
    // Four tasks (0.65 and 0.88 m/s, each with the shorter workspace) × three methods.
    assert_eq!(halt.len(), 12);
    for row in halt {
        for key in ["speed", "method", "peak_force", "contact_duration", "halted", "plan_ms"] {
            assert!(row.get(key).is_some(), "{key} missing in {row}");
        }
    }
    for task in halt.chunks(3) {
        let methods: Vec<&str> = task.iter().filter_map(|r| r["method"].as_str()).collect();
        assert_eq!(methods, ["compliance", "impact_agnostic", "impact_aware"]);
        let peak = |i: usize| task[i]["peak_force"].as_f64().expect("number");
        assert!(peak(2) * 10.0 <= peak(0) && peak(2) < peak(1), "{task:?}");
        assert_eq!(task[2]["halted"], true, "{task:?}");
        assert!(task[0]["plan_ms"].is_null() && task[2]["plan_ms"].as_f64().expect("timed") > 0.0);
    }
    let sweep = report["sweep"].as_array().expect("sweep rows");
    assert_eq!(sweep.len(), 8);
    for row in sweep {
        for key in
            ["workspace_limit", "target", "alpha_absorb", "alpha_push", "peak_force", "contact_duration", "plan_ms"]
        {
            assert!(row[key].is_number(), "{key} missing in {row}");
        }
        assert_eq!(row["converged"], true, "{row}");
    }
    let out = dcm(&["bench", "impact", "--repeat", "0"]);
    assert!(!out.status.success());
}

#[test]
fn dcm_plan_and_dcm_sim_take_an_impact_scenario() {
    let plan = json(&dcm(&["plan", "examples/scenarios/halt_moving_object.toml", "--variant", "fast", "--json"]));
    assert_eq!(plan["status"], "OK");
    assert_eq!(plan["segments"][0]["primitive"], "impact_aware");
    let sim = json(&dcm(&["sim", "examples/scenarios/halt_moving_object.toml", "--mode", "execute", "--json"]));
    let (peak, planned) = (
        sim["peak_contact_force"].as_f64().expect("peak"),
        sim["planned_peak_contact_force"].as_f64().expect("planned"),
    );
    assert!(peak < 20.0 && (peak - planned).abs() < 0.1 * planned, "{peak} vs {planned}");
    assert!(sim["plan_source"].as_str().expect("source").contains("impact-aware"));
    // `dcm solve` is for fixed structures and says where impact tasks go.
    let out = dcm(&["solve", "examples/scenarios/halt_moving_object.toml"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("dcm plan"));
}
