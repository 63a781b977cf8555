//! # dcm-bench
//!
//! Every `dcm bench …`: benchmarks that report medians and ratios (never assertions), their
//! task sets ([`tasks`]: the HOLM bench's seeded goals and partner) and baselines (CasADi +
//! IPOPT in [`holm`]). It sits above dcm-server's application layer and nothing the planner
//! needs at run time lives here.

pub mod accuracy;
pub mod bilevel;
pub mod estimate;
pub mod execution;
pub mod holm;
pub mod holm_export;
pub mod impact;
pub mod ipc;
pub mod mpc;
pub mod paths;
pub mod plan;
pub mod scaling;
pub mod tasks;

use std::time::Instant;

use dcm_core::nlp::{Settings, Solver, Sqp, hock_schittkowski};
use serde::Serialize;

/// One row of `dcm bench nlp`.
#[derive(Debug, Serialize)]
pub struct NlpRow {
    /// Problem name, e.g. `HS71`.
    pub name: String,
    /// Variables.
    pub variables: usize,
    /// Constraint rows.
    pub constraints: usize,
    /// Final status.
    pub status: String,
    /// SQP iterations.
    pub iterations: usize,
    /// Final objective.
    pub objective: f64,
    /// Published optimum.
    pub reference_objective: f64,
    /// |objective − reference| / max(1, |reference|).
    pub objective_error: f64,
    /// Final max KKT residual.
    pub kkt: f64,
    /// Median wall time of a solve with a fresh solver (ms): problem set-up excluded, Clarabel
    /// set-up included.
    pub median_ms: f64,
    /// Median wall time re-solving with the same solver, its QP updated in place (ms).
    pub median_reuse_ms: f64,
    /// Share of the solve spent in QP solves.
    pub qp_share: f64,
    /// Share of the solve spent evaluating derivatives (gradient, Jacobian, Hessian).
    pub derivatives_share: f64,
    /// Share of the solve spent making the QP convex (factorisations searching ρ and δ).
    pub convexification_share: f64,
}

/// The report of `dcm bench nlp`.
#[derive(Debug, Serialize)]
pub struct NlpReport {
    /// Repetitions per problem.
    pub repeats: usize,
    /// One row per problem.
    pub problems: Vec<NlpRow>,
}

/// The task as SPEC §2's accuracy and scaling tables pose it: the reference formulation (no
/// corridor, no carrying limits or duration cost) with every phase at most 0.2 s, 50 ms between
/// knots at 4 per phase. The tables are about open-loop playback, and over longer intervals the
/// plan's integration between knots departs from the physics faster than feed-forward forces
/// can follow (docs/sim.md).
pub(crate) fn reference_table_task(task: &dcm_core::Task) -> dcm_core::Task {
    let mut task = task.clone();
    task.corridor = None;
    task.carrying = None;
    task.time.max_contact_phase = 0.2;
    task.time.max_free_phase = 0.2;
    task
}

/// The value at rank `q·(n − 1)` (rounded) of the sorted values; NaN for none.
pub(crate) fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = (q * (v.len() - 1) as f64).round() as usize;
    v[rank.min(v.len() - 1)]
}

pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs the NLP collection `repeats` times per problem.
pub fn nlp(repeats: usize) -> NlpReport {
    let repeats = repeats.max(1);
    let mut problems = Vec::new();
    for t in hock_schittkowski::collection() {
        let mut fresh = Vec::with_capacity(repeats);
        let mut last = None;
        for _ in 0..repeats {
            let start = Instant::now();
            let result = Sqp::new(&t.problem, Settings::default()).solve();
            fresh.push(start.elapsed().as_secs_f64() * 1e3);
            last = Some(result);
        }
        let mut solver = Sqp::new(&t.problem, Settings::default());
        let _ = solver.solve();
        let reuse: Vec<f64> = (0..repeats)
            .map(|_| {
                let start = Instant::now();
                let _ = solver.solve();
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        let Some(r) = last else { continue };
        problems.push(NlpRow {
            name: t.name.to_string(),
            variables: t.problem.num_variables(),
            constraints: t.problem.num_constraints(),
            status: r.status.name().to_string(),
            iterations: r.iteration_count(),
            objective: r.objective,
            reference_objective: t.reference_objective,
            objective_error: (r.objective - t.reference_objective).abs() / t.reference_objective.abs().max(1.0),
            kkt: r.kkt.max(),
            median_ms: median(fresh),
            median_reuse_ms: median(reuse),
            qp_share: r.step_ms() / r.solve_ms,
            derivatives_share: r.derivatives_ms() / r.solve_ms,
            convexification_share: r.convexification_ms() / r.solve_ms,
        });
    }
    NlpReport { repeats, problems }
}

/// The report as a table.
pub fn nlp_table(report: &NlpReport) -> String {
    let mut out = format!(
        "{:<16} {:>4} {:>4}  {:<10} {:>5}  {:>16} {:>16} {:>8} {:>8}  {:>9} {:>9}  {:>5} {:>5}\n",
        "problem",
        "n",
        "m",
        "status",
        "iter",
        "objective",
        "published",
        "rel.err",
        "KKT",
        "median ms",
        "reuse ms",
        "QP",
        "deriv"
    );
    for p in &report.problems {
        out.push_str(&format!(
            "{:<16} {:>4} {:>4}  {:<10} {:>5}  {:>16.9e} {:>16.9e} {:>8.1e} {:>8.1e}  {:>9.3} {:>9.3}  {:>4.0}% {:>4.0}% {:>4.0}%\n",
            p.name,
            p.variables,
            p.constraints,
            p.status,
            p.iterations,
            p.objective,
            p.reference_objective,
            p.objective_error,
            p.kkt,
            p.median_ms,
            p.median_reuse_ms,
            100.0 * p.qp_share,
            100.0 * p.derivatives_share,
            100.0 * p.convexification_share
        ));
    }
    let converged = report.problems.iter().filter(|p| p.status == "Converged").count();
    out.push_str(&format!(
        "{converged} of {} converged; medians over {} runs; QP, deriv, cvx: shares of the solve time in QP solves, derivative evaluation, and making the QP convex\n",
        report.problems.len(),
        report.repeats
    ));
    out
}
