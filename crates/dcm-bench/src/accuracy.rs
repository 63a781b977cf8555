//! `dcm bench accuracy`: SPEC §2's accuracy table. `box_translate_rotate` solved at 2, 4 and 8
//! knots per phase, each plan played back feed-forward in rapier (2D and 3D), the RMSE per
//! degree of freedom next to the reference's.

use std::path::Path;

use dcm_sim::Backend;
use serde::Serialize;

use dcm_core::Scenario;
use dcm_server::sim::{Mode, SimOptions, sim_task};
use dcm_server::solve::{SolveOptions, pick_task};

/// SPEC §2 [ref]: knots per phase, RMSE x (m), z (m), φ (°), s per iteration.
pub const REFERENCE: [(usize, f64, f64, f64, f64); 3] =
    [(2, 0.034, 0.125, 8.42, 0.0025), (4, 0.027, 0.013, 0.92, 0.0047), (8, 0.023, 0.013, 1.32, 0.0087)];

/// One row: one knot count in one backend.
#[derive(Clone, Debug, Serialize)]
pub struct AccuracyRow {
    /// Knots per phase.
    pub knots_per_phase: usize,
    /// `2d` or `3d`.
    pub backend: String,
    /// RMSE x (m).
    pub rmse_x: f64,
    /// RMSE z (m).
    pub rmse_z: f64,
    /// RMSE φ (°).
    pub rmse_phi_deg: f64,
    /// Final pose error (m, °).
    pub final_error: (f64, f64),
    /// Solver iterations of the plan.
    pub iterations: usize,
    /// Solve time per iteration (s).
    pub s_per_iteration: f64,
    /// [ref] RMSE x, z, φ and s per iteration.
    pub reference: (f64, f64, f64, f64),
    /// Whether each of the three RMSEs is at or below the reference's.
    pub within_reference: bool,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct AccuracyReport {
    /// Scenario file.
    pub scenario: String,
    /// Rows.
    pub rows: Vec<AccuracyRow>,
}

/// Runs the table on `scenario` (with variants `knots_2` and `knots_8`).
pub fn run(scenario: &Path, backends: &[Backend]) -> Result<AccuracyReport, String> {
    let loaded = Scenario::load(scenario).map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for &(knots, rx, rz, rphi, rs) in &REFERENCE {
        let variant = match knots {
            4 => None,
            k => Some(format!("knots_{k}")),
        };
        for &backend in backends {
            let options = SimOptions {
                scenario: None,
                variant: variant.clone(),
                mode: Mode::Playback,
                backend,
                step: Some(1e-3),
                stiffness: None,
                partner_noise: None,
                seed: 1,
                object_impedance: true,
                solve: SolveOptions { max_iterations: 500, ..Default::default() },
                disturbances: Default::default(),
                control: Default::default(),
                mpc: Default::default(),
                record: None,
                replan: false,
                estimate: None,
                oracle: false,
            };
            let summary = sim_task(&super::reference_table_task(pick_task(&loaded, variant.as_deref())?), &options)?;
            let (iterations, ms) = summary.solve.unwrap_or((0, 0.0));
            let r = summary.rmse;
            rows.push(AccuracyRow {
                knots_per_phase: knots,
                backend: backend.name().into(),
                rmse_x: r.x,
                rmse_z: r.z,
                rmse_phi_deg: r.phi_deg,
                final_error: (summary.final_pose_error.position, summary.final_pose_error.angle_deg),
                iterations,
                s_per_iteration: ms / 1e3 / iterations.max(1) as f64,
                reference: (rx, rz, rphi, rs),
                within_reference: r.x <= rx && r.z <= rz && r.phi_deg <= rphi,
            });
        }
    }
    Ok(AccuracyReport { scenario: scenario.display().to_string(), rows })
}

/// The report as a table.
pub fn table(report: &AccuracyReport) -> String {
    let mut out = format!("Accuracy: open-loop playback of {} (1 ms steps)\n", report.scenario);
    out += "knots backend   RMSE x (m)  z (m)   φ (°)  its  s/iter    | [ref] x   z      φ     s/iter | within\n";
    for r in &report.rows {
        out += &format!(
            "{:>5} {:<7} {:>10.4} {:>7.4} {:>7.3} {:>4} {:>9.5} | {:>7.3} {:>6.3} {:>5.2} {:>7.4} | {}\n",
            r.knots_per_phase,
            r.backend,
            r.rmse_x,
            r.rmse_z,
            r.rmse_phi_deg,
            r.iterations,
            r.s_per_iteration,
            r.reference.0,
            r.reference.1,
            r.reference.2,
            r.reference.3,
            if r.within_reference { "yes" } else { "no" }
        );
    }
    out
}
