//! `dcm bench plan SCENARIO…`: the bilevel planner called from Rust, repeated on each scenario's
//! task, exactly what `dcm.plan` runs on the Rust side (plan the task, sum the session up), so
//! that the Python package's harness (`crates/dcm-py/bench/plan_overhead.py`) can set its own
//! medians against these.

use std::path::PathBuf;
use std::time::Instant;

use dcm_core::Scenario;
use dcm_search::PlannerSettings;
use serde::Serialize;

/// One scenario's timings.
#[derive(Clone, Debug, Serialize)]
pub struct PlanTiming {
    /// The task.
    pub task: String,
    /// Plans timed (after one warm-up).
    pub repeat: usize,
    /// Median wall time of a plan, called from Rust (ms).
    pub median_ms: f64,
    /// Fastest (ms).
    pub min_ms: f64,
    /// 90th percentile (ms).
    pub p90_ms: f64,
    /// The planner's status.
    pub status: String,
}

/// Plans each scenario's base task `repeat` times after a warm-up.
pub fn run(scenarios: &[PathBuf], repeat: usize) -> Result<Vec<PlanTiming>, String> {
    if repeat == 0 {
        return Err("--repeat: at least 1".into());
    }
    scenarios
        .iter()
        .map(|path| {
            let scenario = Scenario::load(path).map_err(|e| e.to_string())?;
            let task = scenario.base();
            let mut ms = Vec::with_capacity(repeat);
            let mut status = String::new();
            for i in 0..=repeat {
                let started = Instant::now();
                let settings = PlannerSettings::for_task(task);
                let summary = dcm_server::planning::plan_with(task, settings, &mut |_, _| {})?.report;
                if i > 0 {
                    ms.push(started.elapsed().as_secs_f64() * 1e3);
                }
                status = summary.status.name().to_string();
            }
            Ok(PlanTiming {
                task: task.full_name(),
                repeat,
                median_ms: super::percentile(ms.clone(), 0.5),
                min_ms: super::percentile(ms.clone(), 0.0),
                p90_ms: super::percentile(ms, 0.9),
                status,
            })
        })
        .collect()
}

/// The timings as a table.
#[allow(clippy::ptr_arg)] // the shape `print_report` takes: a table of the report it is given
pub fn table(rows: &Vec<PlanTiming>) -> String {
    let mut out = format!("{:<34} {:>6} {:>10} {:>10} {:>10}  status\n", "task", "n", "median ms", "min ms", "p90 ms");
    for r in rows {
        out += &format!(
            "{:<34} {:>6} {:>10.2} {:>10.2} {:>10.2}  {}\n",
            r.task, r.repeat, r.median_ms, r.min_ms, r.p90_ms, r.status
        );
    }
    out
}
