//! `dcm.plan` (the bilevel planner: the structure searched, each segment solved) and
//! `dcm.solve` (the hybrid trajectory optimisation for a fixed structure), in this process,
//! with the GIL released while they run.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use dcm_search::{GridSettings, PlannerSettings, SegmentReport, Stop};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{error, invalid};
use crate::plan::PyPlan;
use crate::scenario::resolve;

fn segment_dict<'py>(py: Python<'py>, r: &SegmentReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", r.index)?;
    d.set_item("primitive", &r.primitive)?;
    d.set_item("transition", &r.transition)?;
    // `status`, as the plan's report names it; `solver_status`, as the daemon's `Segment` does.
    d.set_item("status", &r.status)?;
    d.set_item("solver_status", &r.status)?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("solve_ms", r.solve_ms)?;
    d.set_item("ready_ms", r.ready_ms)?;
    d.set_item("duration", r.duration)?;
    d.set_item("fallback", r.fallback)?;
    Ok(d)
}

/// A deadline in seconds (`None`: none), checked: the seconds.
pub(crate) fn deadline_seconds(py: Python<'_>, seconds: Option<f64>) -> PyResult<Option<f64>> {
    match seconds {
        Some(s) if !(s.is_finite() && s > 0.0 && s <= 1e6) => {
            Err(invalid(py, format!("deadline: must be a number of seconds in (0, 1e6] (or None), got {s}")))
        }
        checked => Ok(checked),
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
/// beside the planned ones, `verified` and, when not, the `reason`.
#[pyfunction]
#[pyo3(signature = (task, *, variant = None, simultaneous_regrasp = false, deadline = None, on_segment = None, verify = false))]
pub fn plan(
    py: Python<'_>,
    task: &Bound<'_, PyAny>,
    variant: Option<&str>,
    simultaneous_regrasp: bool,
    deadline: Option<f64>,
    on_segment: Option<Py<PyAny>>,
    verify: bool,
) -> PyResult<PyPlan> {
    let task = resolve(task, variant)?.task;
    let cancelled = Arc::new(AtomicBool::new(false));
    let deadline = deadline_seconds(py, deadline)?.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let stop = Stop { cancelled: Some(cancelled.clone()), deadline };
    let settings = PlannerSettings {
        grid: GridSettings { simultaneous_regrasp, ..Default::default() },
        stop,
        ..PlannerSettings::for_task(&task)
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
                    Some(cb) => segment_dict(py, r).and_then(|d| cb.call1(py, (d,))).map(|_| ()),
                    None => Ok(()),
                });
                if let Err(e) = called {
                    raised = Some(e);
                    cancelled.store(true, Ordering::Relaxed);
                }
            });
        };
        let planned = dcm_server::planning::plan_task(&task, settings, &mut callback)
            .map(|(session, first)| dcm_server::planning::summarise(&task, &session, &first))
            .and_then(|mut summary| {
                if verify
                    && raised.is_none()
                    && let Some(plan) = &summary.plan
                {
                    let tolerances = dcm_server::verify::Tolerances::default();
                    summary.verification = Some(dcm_server::verify::verify(&task, plan, &tolerances)?);
                }
                Ok(summary)
            });
        (planned, raised)
    });
    let (summary, raised) = planned;
    if let Some(e) = raised {
        return Err(e);
    }
    let mut summary = summary.map_err(|e| invalid(py, e))?;
    let plan = summary.plan.take();
    let report = serde_json::to_string(&summary).ok();
    let made = plan.map(|p| PyPlan { status: summary.status.clone(), report, ..PyPlan::bare(p, Some(task.clone())) });
    let message = match &summary.reason {
        Some(why) => format!("{}: {}: {why}", summary.task, summary.status),
        None => format!("{}: {}", summary.task, summary.status),
    };
    match summary.status.as_str() {
        "OK" => made.ok_or_else(|| error(py, "INTERNAL", format!("{message}, but no plan"), None)),
        "INFEASIBLE" | "INCOMPLETE" => Err(error(py, "INFEASIBLE", message, made)),
        other => Err(error(py, other, message, made)),
    }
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
/// or `"block"` (per-block convexified).
#[pyo3(signature = (task, structure = None, *, variant = None, knots_per_phase = None, max_iterations = 300, method = None, hessian = "exact", sqp = false))]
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
    if max_iterations == 0 {
        return Err(invalid(py, "max_iterations: must be at least 1"));
    }
    if knots_per_phase == Some(0) {
        return Err(invalid(py, "knots_per_phase: must be at least 1"));
    }
    let options = dcm_server::solve::SolveOptions {
        structure: structure.map(|s| structure_text(py, s)).transpose()?,
        knots: knots_per_phase,
        max_iterations,
        block_hessian,
        sqp,
        variant: None,
    };
    let solved = py.detach(|| dcm_server::solve::solve_task(&task, &options));
    let mut summary = solved.map_err(|e| {
        invalid(py, e.replace("--structure", "structure").replace("--max-iterations", "max_iterations"))
    })?;
    let plan = summary.plan.take();
    let converged = matches!(summary.status.as_str(), "Converged" | "Acceptable");
    let report = serde_json::to_string(&summary).ok();
    let status = if converged { "OK" } else { "INFEASIBLE" };
    let made = plan.map(|p| PyPlan { status: status.into(), report, ..PyPlan::bare(p, Some(task.clone())) });
    if converged {
        return made.ok_or_else(|| error(py, "INTERNAL", format!("{}: converged, but no plan", summary.task), None));
    }
    let message = format!(
        "{}: the solver did not converge: {} after {} iterations ({})",
        summary.task, summary.status, summary.iterations, summary.message
    );
    Err(error(py, "INFEASIBLE", message, made))
}
