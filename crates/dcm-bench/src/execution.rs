//! `dcm bench execution`: every catalogue scenario and variant (except the impact ones, which
//! have `dcm bench impact`) planned by the bilevel planner as `dcm plan` plans it, then executed
//! in dcm-sim as `dcm plan --verify` executes it (crate::verify): one executor, one set of
//! defaults, forces measured from rapier's contacts.

use std::path::PathBuf;
use std::time::Instant;

use dcm_core::{Scenario, Task};
use dcm_search::PlannerSettings;
use dcm_sim::Rmse;
use serde::Serialize;

use dcm_server::verify::{Tolerances, Verification, verify};

/// One task planned and executed.
#[derive(Clone, Debug, Serialize)]
pub struct ExecutionRow {
    /// Scenario name.
    pub scenario: String,
    /// Variant, if any.
    pub variant: Option<String>,
    /// The planner's status (`OK`, `INFEASIBLE`, `INCOMPLETE`, …), or `INVALID_ARGUMENT` when
    /// the planner refused the task.
    pub status: String,
    /// Why not OK, or why the execution missed its tolerances.
    pub reason: Option<String>,
    /// Largest distance of the executed object from the straight start–goal way (m).
    pub max_deviation_m: Option<f64>,
    /// Largest distance of the planned object from that way (m).
    pub planned_max_deviation_m: Option<f64>,
    /// Plan duration (s).
    pub duration_s: Option<f64>,
    /// The task's bound on the whole motion (s).
    pub max_total_s: f64,
    /// Executed RMSE per DoF against the plan.
    pub rmse: Option<Rmse>,
    /// Largest measured contact force (N), over a 10 ms window.
    pub peak_force: Option<f64>,
    /// Largest contact force of any one simulation step (N).
    pub peak_step_force: Option<f64>,
    /// Largest planned contact force (N).
    pub planned_peak_force: Option<f64>,
    /// Share of the planned pushing time with a measured contact.
    pub contact_kept: Option<f64>,
    /// Executed final position against the goal (m).
    pub final_position_error_m: Option<f64>,
    /// Executed final orientation against the goal (degrees).
    pub final_angle_error_deg: Option<f64>,
    /// Segments, contact changes and fallback segments of the plan.
    pub segments: usize,
    /// Contact changes.
    pub contact_changes: usize,
    /// Fallback segments.
    pub fallbacks: usize,
    /// Planning time (ms).
    pub plan_ms: f64,
    /// Simulation time (ms).
    pub sim_ms: Option<f64>,
    /// Planned OK and verified in execution.
    pub ok: bool,
}

/// The summary line.
#[derive(Clone, Debug, Serialize)]
pub struct ExecutionSummary {
    /// Tasks run.
    pub scenarios: usize,
    /// Share of them that are ok.
    pub ok_rate: f64,
    /// The tolerances every row is held to.
    pub tolerances: Tolerances,
    /// Whether every task was planned with the default corridor and carrying limits
    /// (`--carrying`).
    pub carried: bool,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct ExecutionReport {
    /// One row per task.
    pub scenarios: Vec<ExecutionRow>,
    /// Totals.
    pub summary: ExecutionSummary,
}

/// The catalogue's scenario files in `dir` (sorted), or the files given.
pub(crate) fn scenario_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let entries = std::fs::read_dir(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    Ok(files)
}

/// Plans `task` and executes the plan.
pub fn run_task(task: &Task, tolerances: &Tolerances) -> ExecutionRow {
    let started = Instant::now();
    let planned = dcm_server::planning::plan_with(task, PlannerSettings::for_task(task), &mut |_, _| {});
    let plan_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut row = ExecutionRow {
        scenario: task.name.clone(),
        variant: task.variant.clone(),
        status: String::new(),
        reason: None,
        max_deviation_m: None,
        planned_max_deviation_m: None,
        duration_s: None,
        max_total_s: task.time.max_total,
        rmse: None,
        peak_force: None,
        peak_step_force: None,
        planned_peak_force: None,
        contact_kept: None,
        final_position_error_m: None,
        final_angle_error_deg: None,
        segments: 0,
        contact_changes: 0,
        fallbacks: 0,
        plan_ms,
        sim_ms: None,
        ok: false,
    };
    let summary = match planned {
        Ok(planned) => planned.report,
        Err(e) => {
            row.status = "INVALID_ARGUMENT".into();
            row.reason = Some(e.to_string());
            return row;
        }
    };
    (row.status, row.reason) = (summary.status.name().to_string(), summary.reason.clone());
    (row.segments, row.contact_changes, row.fallbacks) =
        (summary.segments.len(), summary.contact_changes, summary.fallbacks);
    let Some(plan) = summary.plan.as_ref() else { return row };
    match verify(task, plan, tolerances) {
        Ok(v) => fill(&mut row, v),
        Err(e) => add_reason(&mut row, e),
    }
    row
}

/// Adds `why` to the row's reason (after the planner's, if any).
fn add_reason(row: &mut ExecutionRow, why: String) {
    row.reason = Some(match row.reason.take() {
        Some(r) => format!("{r}; {why}"),
        None => why,
    });
}

fn fill(row: &mut ExecutionRow, v: Verification) {
    row.max_deviation_m = Some(v.max_deviation_m);
    row.planned_max_deviation_m = Some(v.planned_max_deviation_m);
    row.duration_s = Some(v.duration_s);
    row.rmse = Some(v.rmse);
    row.peak_force = Some(v.peak_force);
    row.peak_step_force = Some(v.peak_step_force);
    row.planned_peak_force = Some(v.planned_peak_force);
    row.contact_kept = Some(v.contact_kept);
    row.final_position_error_m = Some(v.final_position_error_m);
    row.final_angle_error_deg = Some(v.final_angle_error_deg);
    row.sim_ms = Some(v.sim_ms);
    row.ok = row.status == "OK" && v.verified;
    if let Some(why) = v.reason {
        add_reason(row, why);
    }
}

/// `task` with the default corridor and carrying limits wherever it sets none: how a partner
/// would have it carried.
pub fn carried(task: &Task) -> Task {
    let mut task = task.clone();
    let radius = task.object.shape.spline().max_radius();
    task.corridor.get_or_insert(dcm_core::Corridor::for_radius(radius));
    task.carrying.get_or_insert_with(dcm_core::Carrying::default);
    task
}

/// Every non-impact task of the scenarios in `paths` (files, or directories of them); with
/// `carry`, each as [`carried`].
pub fn run(paths: &[PathBuf], only: &[String], carry: bool) -> Result<ExecutionReport, String> {
    let tolerances = Tolerances::default();
    let mut rows = Vec::new();
    let mut seen = Vec::new();
    for file in scenario_files(paths)? {
        let scenario = Scenario::load(&file).map_err(|e| e.to_string())?;
        if !only.is_empty() && !only.contains(&scenario.name) {
            continue;
        }
        seen.push(scenario.name.clone());
        for task in scenario.tasks().iter().filter(|t| t.impact.is_none()) {
            rows.push(run_task(&if carry { carried(task) } else { task.clone() }, &tolerances));
        }
    }
    if let Some(missing) = only.iter().find(|o| !seen.contains(o)) {
        return Err(format!("--only: no scenario named `{missing}` in {}", describe_paths(paths)));
    }
    if rows.is_empty() {
        return Err(format!("no non-impact scenario in {}", describe_paths(paths)));
    }
    let ok = rows.iter().filter(|r| r.ok).count();
    let summary =
        ExecutionSummary { scenarios: rows.len(), ok_rate: ok as f64 / rows.len() as f64, tolerances, carried: carry };
    Ok(ExecutionReport { scenarios: rows, summary })
}

fn describe_paths(paths: &[PathBuf]) -> String {
    paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
}

/// The report as a table.
pub fn table(r: &ExecutionReport) -> String {
    let opt = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("—".to_string(), |v| format!("{:.*}", digits, v * scale))
    };
    let mut out = format!(
        "{:<44} {:<11} {:>6} {:>7} {:>19} {:>13} {:>6} {:>13} {:>3}\n",
        "task", "status", "dev cm", "dur s", "RMSE x/z cm, φ°", "peak/plan N", "kept", "end cm, °", "ok"
    );
    for row in &r.scenarios {
        let name = match &row.variant {
            Some(v) => format!("{}/{v}", row.scenario),
            None => row.scenario.clone(),
        };
        let rmse =
            row.rmse.map_or("—".to_string(), |e| format!("{:.1}/{:.1}, {:.1}", e.x * 100.0, e.z * 100.0, e.phi_deg));
        let peak = match (row.peak_force, row.planned_peak_force) {
            (Some(a), Some(b)) => format!("{a:.0}/{b:.0}"),
            _ => "—".into(),
        };
        let end = match (row.final_position_error_m, row.final_angle_error_deg) {
            (Some(d), Some(a)) => format!("{:.1}, {a:.1}", d * 100.0),
            _ => "—".into(),
        };
        out += &format!(
            "{:<44} {:<11} {:>6} {:>7} {:>19} {:>13} {:>6} {:>13} {:>3}\n",
            name,
            row.status,
            opt(row.max_deviation_m, 100.0, 1),
            opt(row.duration_s, 1.0, 1),
            rmse,
            peak,
            opt(row.contact_kept, 100.0, 0),
            end,
            if row.ok { "yes" } else { "no" }
        );
        if let Some(why) = &row.reason {
            out += &format!("    {why}\n");
        }
    }
    out += &format!(
        "{} tasks, ok rate {:.2} (ends within {:.0} cm and {:.0}°, contact kept ≥ {:.0} %, peak ≤ {:.1} × planned + {:.0} N)\n",
        r.summary.scenarios,
        r.summary.ok_rate,
        r.summary.tolerances.position_m * 100.0,
        r.summary.tolerances.angle_deg,
        r.summary.tolerances.contact_kept * 100.0,
        r.summary.tolerances.peak_ratio,
        r.summary.tolerances.peak_margin_n
    );
    out
}
