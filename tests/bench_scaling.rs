//! `dcm bench scaling`: four rows (1–4 contact changes per arm) with growing problem sizes,
//! the reference figures of SPEC §2 next to them, and a full solve per row.

mod common;

#[test]
fn the_scaling_table_has_four_growing_rows_next_to_the_reference() {
    let out = common::dcm(&["bench", "scaling", "--iterations", "3", "--repeats", "1", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rows = r["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 4);
    let variables: Vec<u64> = rows.iter().map(|row| row["variables"].as_u64().expect("variables")).collect();
    assert!(variables.windows(2).all(|w| w[1] > w[0]), "{variables:?}");
    // Each added change per arm adds the same number of phases, hence of variables.
    assert!(variables.windows(3).all(|w| w[2] - w[1] == w[1] - w[0]), "{variables:?}");
    let reference: Vec<u64> = rows.iter().map(|row| row["reference_variables"].as_u64().expect("ref")).collect();
    assert_eq!(reference, [510, 760, 1010, 1260]);
    for row in rows {
        assert!(row["ms_per_iteration"].as_f64().expect("ms") > 0.0);
        assert_eq!(row["iterations"], 3);
        assert!(row["full_status"].is_string() && row["full_iterations"].as_u64().expect("its") > 0);
    }
}
