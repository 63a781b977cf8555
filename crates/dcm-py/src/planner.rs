//! `dcm.plan` (the bilevel planner: the structure searched, each segment solved) and
//! `dcm.solve` (the hybrid trajectory optimisation for a fixed structure), in this process,
//! with the GIL released while they run.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use dcm_search::{GridSettings, SegmentReport};
use dcm_server::planning::PlanOptions;
use dcm_server::{Outcome, PlanReport};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{app_error, error, internal, invalid};
use crate::plan::PyPlan;
use crate::scenario::resolve;

/// A value as Python sees its JSON: what `json.loads` makes of it.
pub(crate) fn json_value<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| internal(py, e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A deadline in seconds (`None`: none), checked as the application layer checks it: the
/// seconds.
pub(crate) fn deadline_seconds(py: Python<'_>, seconds: Option<f64>) -> PyResult<Option<f64>> {
    seconds.map(PlanOptions::check_deadline).transpose().map_err(|e| app_error(py, &e))
}

/// The plan of a report, or the exception for how it ended (`.plan` holding what was made).
fn plan_or_raise(py: Python<'_>, mut report: PlanReport, task: &dcm_core::Task) -> PyResult<PyPlan> {
    let plan = report.plan.take();
    let message = report.headline();
    let json = serde_json::to_string(&report).ok();
    let made = plan.map(|p| PyPlan { status: report.status, report: json, ..PyPlan::bare(p, Some(task.clone())) });
    match report.status {
        Outcome::Ok => made.ok_or_else(|| internal(py, format!("{message}, but no plan"))),
        other => Err(error(py, other.response_status(), message, made)),
    }
}

/// Plans a task with the bilevel planner: the structure of the motion searched (A* over
/// contact states and orientations), each segment solved as a HOLM primitive, switches of
/// goal or partner replanned. Returns the plan; raises `dcm.Infeasible` (no structure
/// reaches the goal, or the plan ends away from it; `.plan` holds what was planned),
/// `dcm.DeadlineExceeded` (`deadline`: seconds, `None` for none), `dcm.InvalidArgument`.
/// `on_segment(dict)` is called as each segment is ready; an exception in it, or Ctrl-C,
/// cancels planning and is raised. With `verify`, the plan is executed in dcm-sim as
/// `dcm plan --verify` executes it, and `plan.report["verification"]` holds the executed figures
/// beside the planned ones, `verified` and, when not, the `reason`. `method` is the NLP method
/// of every segment's solve, as `dcm plan --method`: `"interior-point"` (the default) or `"sqp"`.
#[pyfunction]
#[pyo3(signature = (task, *, variant = None, simultaneous_regrasp = false, deadline = None, on_segment = None, verify = false, method = "interior-point"))]
#[allow(clippy::too_many_arguments)]
pub fn plan(
    py: Python<'_>,
    task: &Bound<'_, PyAny>,
    variant: Option<&str>,
    simultaneous_regrasp: bool,
    deadline: Option<f64>,
    on_segment: Option<Py<PyAny>>,
    verify: bool,
    method: &str,
) -> PyResult<PyPlan> {
    let method = match method {
        "interior-point" => dcm_core::nlp::Method::InteriorPoint,
        "sqp" => dcm_core::nlp::Method::Sqp,
        other => return Err(invalid(py, format!("method: \"interior-point\" or \"sqp\", got {other:?}"))),
    };
    let task = resolve(task, variant)?.task;
    let cancelled = Arc::new(AtomicBool::new(false));
    let options = PlanOptions {
        variant: None,
        grid: GridSettings { simultaneous_regrasp, ..Default::default() },
        verify,
        deadline_s: deadline_seconds(py, deadline)?,
        method,
    };
    let planned = py.detach(|| {
        let mut raised: Option<PyErr> = None;
        // Between segments: Python's signals (Ctrl-C cancels planning) and the callback.
        let mut callback = |r: &SegmentReport, _: &dcm_core::Plan| {
            if raised.is_some() {
                return;
            }
            Python::attach(|py| {
                let called = py.check_signals().and_then(|()| match &on_segment {
                    Some(cb) => json_value(py, r).and_then(|d| cb.call1(py, (d,))).map(|_| ()),
                    None => Ok(()),
                });
                if let Err(e) = called {
                    raised = Some(e);
                    cancelled.store(true, Ordering::Relaxed);
                }
            });
        };
        let planned = dcm_server::planning::plan_task(&task, &options, Some(cancelled.clone()), &mut callback);
        (planned, raised)
    });
    let (planned, raised) = planned;
    if let Some(e) = raised {
        return Err(e);
    }
    let report = planned.map_err(|e| app_error(py, &e))?.report;
    plan_or_raise(py, report, &task)
}

/// A structure given as `"left=CFC,right=CCC"` or `{"left": "CFC", "right": [1, 1, 1]}`.
fn structure_text(py: Python<'_>, structure: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(text) = structure.extract::<String>() {
        return Ok(text);
    }
    let Ok(rows) = structure.cast::<PyDict>() else {
        return Err(invalid(py, "structure: `left=CFC,right=CCC` or a dict of rows"));
    };
    let mut parts = Vec::new();
    for (side, row) in rows.iter() {
        let side: String = side.extract().map_err(|_| invalid(py, "structure: keys must be end-effector names"))?;
        let phases = match row.extract::<String>() {
            Ok(s) => s,
            Err(_) => row
                .try_iter()?
                .map(|v| {
                    let v = v?;
                    let contact =
                        v.extract::<bool>().or_else(|_| v.extract::<i64>().map(|i| i != 0)).map_err(|_| {
                            invalid(py, format!("structure.{side}: phases are 1/0, True/False or a string of C and F"))
                        })?;
                    Ok(if contact { 'C' } else { 'F' })
                })
                .collect::<PyResult<String>>()?,
        };
        parts.push(format!("{side}={phases}"));
    }
    Ok(parts.join(","))
}

/// Solves a task for a fixed structure (the task's own, or `structure`) with the hybrid
/// trajectory optimisation: phase durations, contact locations, forces and the object's
/// motion at once. Returns the plan (its `report` holds the solver's statistics and the
/// independent checker's worst residual); raises `dcm.Infeasible` when the solver does not
/// converge (`.plan` holds its last iterate when there is one) and `dcm.InvalidArgument`.
#[pyfunction]
/// `method` is the NLP method, as `dcm solve --method`: `"interior-point"` (the default) or
/// `"sqp"` (`sqp=True` says the same); `hessian` the SQP's Hessian, as `--hessian`: `"exact"`
/// or `"block"` (per-block convexified); with `trace`, as `--trace`, `report["solve"]["trace"]`
/// holds every iteration's statistics.
#[pyo3(signature = (task, structure = None, *, variant = None, knots_per_phase = None, max_iterations = 300, method = None, hessian = "exact", sqp = false, trace = false))]
#[allow(clippy::too_many_arguments)]
pub fn solve(
    py: Python<'_>,
    task: &Bound<'_, PyAny>,
    structure: Option<&Bound<'_, PyAny>>,
    variant: Option<&str>,
    knots_per_phase: Option<usize>,
    max_iterations: usize,
    method: Option<&str>,
    hessian: &str,
    sqp: bool,
    trace: bool,
) -> PyResult<PyPlan> {
    let sqp = match (method, sqp) {
        (None, sqp) => sqp,
        (Some("sqp"), _) => true,
        (Some("interior-point" | "interior"), false) => false,
        (Some("interior-point" | "interior"), true) => {
            return Err(invalid(py, "method: \"interior-point\" contradicts sqp=True"));
        }
        (Some(other), _) => {
            return Err(invalid(py, format!("method: \"interior-point\" or \"sqp\", got {other:?}")));
        }
    };
    let block_hessian = match hessian {
        "exact" => false,
        "block" => true,
        other => return Err(invalid(py, format!("hessian: \"exact\" or \"block\", got {other:?}"))),
    };
    let task = resolve(task, variant)?.task;
    let options = dcm_server::solve::SolveOptions {
        structure: structure.map(|s| structure_text(py, s)).transpose()?,
        knots: knots_per_phase,
        max_iterations,
        block_hessian,
        sqp,
        variant: None,
        trace,
    };
    let solved = py.detach(|| dcm_server::solve::solve_task(&task, &options));
    let summary = solved.map_err(|e| app_error(py, &e))?;
    plan_or_raise(py, PlanReport::of_solve(&task, summary), &task)
}
