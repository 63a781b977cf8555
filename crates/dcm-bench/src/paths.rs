//! `dcm bench paths`: every catalogue task `dcm solve` takes (a `[structure]`, no impact), with
//! its variants, solved whole-path by the interior point and by the SQP over Clarabel, the two
//! in turn on each repeat so that a change in the machine's load falls on both: medians, the
//! iterations and objectives, and the SQP's time over the interior point's.

use std::path::PathBuf;

use dcm_core::{Scenario, Task};
use dcm_server::solve::{SolveOptions, SolveSummary, solve_task};
use serde::Serialize;

use super::median;
use crate::execution::scenario_files;

/// One method's solves of one task.
#[derive(Clone, Debug, Serialize)]
pub struct MethodRun {
    /// Status of the first solve (`Converged`, `MaxIterations`, …); the solves are
    /// deterministic, and a repeat that ends otherwise is reported in `statuses_differ`.
    pub status: String,
    /// Iterations of the first solve.
    pub iterations: usize,
    /// The NLP's objective where the first solve ended.
    pub objective: f64,
    /// Median solve time over the repeats (ms): the NLP method's own, set-up of the
    /// transcription excluded.
    pub median_ms: f64,
    /// Largest violation the independent checker found in the plan (when it converged).
    pub checker_worst: Option<f64>,
    /// Whether a repeat ended with another status or iteration count than the first.
    pub statuses_differ: bool,
}

/// One task: both methods.
#[derive(Clone, Debug, Serialize)]
pub struct PathRow {
    /// The task, `scenario` or `scenario/variant` (as `--only` names it).
    pub task: String,
    /// Scenario name.
    pub scenario: String,
    /// Variant, if not the base task.
    pub variant: Option<String>,
    /// Decision variables of the whole-path NLP.
    pub variables: usize,
    /// Its constraint rows.
    pub constraints: usize,
    /// The interior point's solves.
    pub interior: MethodRun,
    /// The SQP's solves.
    pub sqp: MethodRun,
    /// SQP median time / interior-point median time.
    pub time_ratio: f64,
}

/// What the rows add up to.
#[derive(Clone, Debug, Serialize)]
pub struct PathsSummary {
    /// Tasks solved.
    pub paths: usize,
    /// Solves per method and task (the medians' sample).
    pub repeats: usize,
    /// Share of the tasks whose SQP solve converged.
    pub sqp_converged_rate: f64,
    /// Share of the tasks whose interior-point solve converged.
    pub interior_converged_rate: f64,
    /// The largest SQP / interior-point time ratio, and its task.
    pub max_time_ratio: f64,
    /// The task of `max_time_ratio`.
    pub max_time_ratio_path: String,
    /// The median of the tasks' time ratios.
    pub median_time_ratio: f64,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct PathsReport {
    /// One row per task.
    pub paths: Vec<PathRow>,
    /// The summary.
    pub summary: PathsSummary,
}

/// Solves every task of `scenarios` (files or directories) that has a structure and no
/// impact, `repeats` times per method, the methods alternating; `only` keeps the tasks named
/// `scenario` or `scenario/variant`.
pub fn run(
    scenarios: &[PathBuf],
    only: &[String],
    repeats: usize,
    max_iterations: usize,
) -> Result<PathsReport, String> {
    if repeats == 0 {
        return Err("--repeats: must be at least 1, got 0".into());
    }
    let mut tasks: Vec<Task> = Vec::new();
    for file in scenario_files(scenarios)? {
        let scenario = Scenario::load(&file).map_err(|e| e.to_string())?;
        tasks.extend(scenario.tasks().iter().filter(|t| t.impact.is_none() && t.structure.is_some()).cloned());
    }
    if !only.is_empty() {
        if let Some(missing) = only.iter().find(|o| !tasks.iter().any(|t| t.full_name() == **o)) {
            return Err(format!("--only: no task `{missing}` with a structure among the scenarios given"));
        }
        tasks.retain(|t| only.contains(&t.full_name()));
    }
    if tasks.is_empty() {
        return Err("no task with a [structure] and no impact among the scenarios given".into());
    }
    let mut rows = Vec::new();
    for task in &tasks {
        let options = |sqp| SolveOptions { max_iterations, sqp, ..Default::default() };
        let (mut interior, mut sqp): (Vec<SolveSummary>, Vec<SolveSummary>) = (Vec::new(), Vec::new());
        for _ in 0..repeats {
            interior.push(solve_task(task, &options(false)).map_err(|e| e.to_string())?);
            sqp.push(solve_task(task, &options(true)).map_err(|e| e.to_string())?);
        }
        let (variables, constraints) = (interior[0].variables, interior[0].constraints);
        let (interior, sqp) = (method_run(&interior), method_run(&sqp));
        rows.push(PathRow {
            task: task.full_name(),
            scenario: task.name.clone(),
            variant: task.variant.clone(),
            variables,
            constraints,
            time_ratio: sqp.median_ms / interior.median_ms,
            interior,
            sqp,
        });
    }
    let converged = |pick: fn(&PathRow) -> &MethodRun| {
        rows.iter().filter(|r| pick(r).status == "Converged").count() as f64 / rows.len() as f64
    };
    let worst = rows.iter().max_by(|a, b| a.time_ratio.total_cmp(&b.time_ratio)).expect("at least one task");
    let summary = PathsSummary {
        paths: rows.len(),
        repeats,
        sqp_converged_rate: converged(|r| &r.sqp),
        interior_converged_rate: converged(|r| &r.interior),
        max_time_ratio: worst.time_ratio,
        max_time_ratio_path: worst.task.clone(),
        median_time_ratio: median(rows.iter().map(|r| r.time_ratio).collect()),
    };
    Ok(PathsReport { paths: rows, summary })
}

fn method_run(solves: &[SolveSummary]) -> MethodRun {
    let first = &solves[0];
    MethodRun {
        status: first.status.name().to_string(),
        iterations: first.iterations,
        objective: first.objective,
        median_ms: median(solves.iter().map(|s| s.solve_ms).collect()),
        checker_worst: first.checker_worst.as_ref().map(|(_, v)| *v),
        statuses_differ: solves.iter().any(|s| s.status != first.status || s.iterations != first.iterations),
    }
}

/// The report as a table.
pub fn table(report: &PathsReport) -> String {
    let mut out = format!(
        "Whole paths, interior point and SQP in turn, median of {} solves each\n{:<32} {:>5} | {:<10} {:>4} {:>9} {:>10} | {:<10} {:>4} {:>9} {:>10} | {:>6}\n",
        report.summary.repeats,
        "task",
        "vars",
        "IP status",
        "iter",
        "ms",
        "objective",
        "SQP status",
        "iter",
        "ms",
        "objective",
        "ratio"
    );
    for row in &report.paths {
        let (i, s) = (&row.interior, &row.sqp);
        out += &format!(
            "{:<32} {:>5} | {:<10} {:>4} {:>9.1} {:>10.6} | {:<10} {:>4} {:>9.1} {:>10.6} | {:>5.2}×\n",
            row.task,
            row.variables,
            i.status,
            i.iterations,
            i.median_ms,
            i.objective,
            s.status,
            s.iterations,
            s.median_ms,
            s.objective,
            row.time_ratio
        );
    }
    let summary = &report.summary;
    out += &format!(
        "SQP converged on {:.0} % of {} tasks (interior point {:.0} %); time ratio median {:.2}×, largest {:.2}× ({})\n",
        100.0 * summary.sqp_converged_rate,
        summary.paths,
        100.0 * summary.interior_converged_rate,
        summary.median_time_ratio,
        summary.max_time_ratio,
        summary.max_time_ratio_path
    );
    out
}
