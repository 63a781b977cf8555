//! `dcm bench scaling`: variables and time per SQP iteration of the whole-path TO on
//! `box_translate_rotate` with 1–4 contact changes per arm, next to SPEC §2's table.

use std::path::Path;

use dcm_core::Scenario;
use dcm_core::nlp::Settings;
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions};
use serde::Serialize;

use super::median;

/// SPEC §2 [ref]: variables and ms per iteration at 1, 2, 3, 4 changes per arm.
pub const REFERENCE: [(usize, usize, f64); 4] = [(1, 510, 4.7), (2, 760, 6.6), (3, 1010, 9.1), (4, 1260, 11.7)];

/// One row.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingRow {
    /// Contact changes per arm.
    pub changes: usize,
    /// Phases.
    pub phases: usize,
    /// NLP variables.
    pub variables: usize,
    /// Constraint rows.
    pub constraints: usize,
    /// Median wall time per SQP iteration over the repeats (ms).
    pub ms_per_iteration: f64,
    /// Median time per iteration in the linear algebra (ms): the KKT factorisations of the
    /// interior point, or the QP solves of the SQP.
    pub qp_ms_per_iteration: f64,
    /// Iterations timed per repeat.
    pub iterations: usize,
    /// The solver's status after those iterations (the timing does not need convergence).
    pub status: String,
    /// A full solve (up to 500 iterations): its status, iterations and time (ms).
    pub full_status: String,
    /// Iterations of the full solve.
    pub full_iterations: usize,
    /// Wall time of the full solve (ms).
    pub full_ms: f64,
    /// [ref] variables.
    pub reference_variables: usize,
    /// [ref] ms per iteration.
    pub reference_ms_per_iteration: f64,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingReport {
    /// Scenario file.
    pub scenario: String,
    /// Intervals per phase.
    pub knots_per_phase: usize,
    /// One row per number of changes.
    pub rows: Vec<ScalingRow>,
    /// Least-squares slope of ms per iteration against variables (ms per 100 variables), and
    /// the largest relative deviation of a row from that line through the origin-free fit.
    pub slope_ms_per_100_variables: f64,
    /// Largest |fit − measured| / measured over the rows.
    pub linear_fit_deviation: f64,
}

/// Runs the bench: `iterations` SQP iterations per repeat from the interpolated seed.
pub fn run(scenario: &Path, iterations: usize, repeats: usize) -> Result<ScalingReport, String> {
    let scenario = Scenario::load(scenario).map_err(|e| e.to_string())?;
    let names = [None, Some("changes_2"), Some("changes_3"), Some("changes_4")];
    let settings = Settings::builder().max_iterations(iterations).build().map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let task = super::reference_table_task(match name {
            None => scenario.base(),
            Some(n) => scenario.variant(n).ok_or_else(|| format!("the scenario has no variant `{n}`"))?,
        });
        let task = &task;
        let structure = task.structure.as_ref().ok_or("the scenario has no structure of the motion")?;
        let spec = SegmentSpec::from_task(task, structure).map_err(|e| e.to_string())?;
        let options = TranscriptionOptions { knots_per_phase: task.knots_per_phase, ..Default::default() };
        let segment = Segment::new(spec, options).map_err(|e| e.to_string())?;
        let (mut per_iteration, mut qp_per_iteration) = (Vec::new(), Vec::new());
        let mut status = String::new();
        let mut timed = 0;
        for _ in 0..repeats.max(1) {
            let solution = segment.solve(&Seed::Interpolated, &settings).map_err(|e| e.to_string())?;
            let r = &solution.result;
            timed = r.iteration_count().max(1);
            per_iteration.push(r.solve_ms / timed as f64);
            qp_per_iteration.push(r.step_ms() / timed as f64);
            status = r.status.name().to_string();
        }
        let full_settings = Settings::builder().max_iterations(500).build().map_err(|e| e.to_string())?;
        let full = segment.solve(&Seed::Interpolated, &full_settings).map_err(|e| e.to_string())?.result;
        let (_, reference_variables, reference_ms) = REFERENCE[i];
        rows.push(ScalingRow {
            changes: i + 1,
            phases: structure.phase_count(),
            variables: segment.variables(),
            constraints: segment.problem().num_constraints(),
            ms_per_iteration: median(per_iteration),
            qp_ms_per_iteration: median(qp_per_iteration),
            iterations: timed,
            status,
            full_status: full.status.name().to_string(),
            full_iterations: full.iteration_count(),
            full_ms: full.solve_ms,
            reference_variables,
            reference_ms_per_iteration: reference_ms,
        });
    }
    let (slope, intercept) = fit(&rows);
    let deviation = rows
        .iter()
        .map(|r| ((intercept + slope * r.variables as f64) - r.ms_per_iteration).abs() / r.ms_per_iteration)
        .fold(0.0, f64::max);
    Ok(ScalingReport {
        scenario: scenario.name.clone(),
        knots_per_phase: scenario.base().knots_per_phase,
        rows,
        slope_ms_per_100_variables: 100.0 * slope,
        linear_fit_deviation: deviation,
    })
}

/// Least-squares line ms = a + b·variables.
fn fit(rows: &[ScalingRow]) -> (f64, f64) {
    let n = rows.len() as f64;
    let mx = rows.iter().map(|r| r.variables as f64).sum::<f64>() / n;
    let my = rows.iter().map(|r| r.ms_per_iteration).sum::<f64>() / n;
    let sxy: f64 = rows.iter().map(|r| (r.variables as f64 - mx) * (r.ms_per_iteration - my)).sum();
    let sxx: f64 = rows.iter().map(|r| (r.variables as f64 - mx).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (slope, my - slope * mx)
}

/// The report as a table, with the reference columns.
pub fn table(report: &ScalingReport) -> String {
    let mut out = format!(
        "Scaling: {} at {} intervals per phase (whole-path TO)\n{:>7} {:>6} {:>9} {:>11} {:>9} {:>10} | {:>10} {:>9} {:>9} | {:>10} {:>9}\n",
        report.scenario,
        report.knots_per_phase,
        "changes",
        "phases",
        "variables",
        "constraints",
        "ms/iter",
        "KKT ms",
        "full solve",
        "iter",
        "ms",
        "[ref] vars",
        "[ref] ms"
    );
    for r in &report.rows {
        out.push_str(&format!(
            "{:>7} {:>6} {:>9} {:>11} {:>9.2} {:>10.2} | {:>10} {:>9} {:>9.1} | {:>10} {:>9.1}\n",
            r.changes,
            r.phases,
            r.variables,
            r.constraints,
            r.ms_per_iteration,
            r.qp_ms_per_iteration,
            r.full_status,
            r.full_iterations,
            r.full_ms,
            r.reference_variables,
            r.reference_ms_per_iteration
        ));
    }
    out.push_str(&format!(
        "ms/iter: median over the repeats of {} timed iterations; linear fit: {:.2} ms per 100 variables, largest deviation from the line {:.0}%\n",
        report.rows.first().map_or(0, |r| r.iterations),
        report.slope_ms_per_100_variables,
        100.0 * report.linear_fit_deviation
    ));
    out
}
