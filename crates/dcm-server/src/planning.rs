//! Plan and replan (`dcm plan SCENARIO`, `dcm.plan`, the daemon's Plan and Replan requests):
//! the bilevel planner (dcm-search) on a task, every segment handed to the caller as it is
//! solved, then one [`PlanReport`].

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use dcm_core::{Scenario, Task};
use dcm_search::{GridSettings, PlannerSettings, SegmentReport, Session, Stop, plan_with_switches};

use crate::error::{AppError, Field};
pub use crate::report::{Outcome, PlanReport, ReplanLine, describe, progress_line};
use crate::solve::pick_task;

/// What plan was asked, by any front end.
#[derive(Clone, Debug, Default)]
pub struct PlanOptions {
    /// A variant of the scenario instead of its base task.
    pub variant: Option<String>,
    /// The state space's settings (simultaneous regrasps).
    pub grid: GridSettings,
    /// Execute the plan in dcm-sim and hold it to the default tolerances.
    pub verify: bool,
    /// Seconds planning may take (`None`: no deadline); in (0, 1e6].
    pub deadline_s: Option<f64>,
    /// The NLP method of every segment's solve (the interior point by default).
    pub method: dcm_core::nlp::Method,
}

impl PlanOptions {
    /// A deadline of `seconds`, checked: in (0, 1e6] (every front end takes "no deadline" as
    /// its own none: no flag, `None`, 0 on the wire).
    pub fn check_deadline(seconds: f64) -> Result<f64, AppError> {
        if seconds.is_finite() && seconds > 0.0 && seconds <= 1e6 {
            Ok(seconds)
        } else {
            Err(AppError::option(Field::Deadline, format!("must be a number of seconds in (0, 1e6], got {seconds}")))
        }
    }

    /// The deadline from now, checked ([`PlanOptions::check_deadline`]); `None` for none.
    pub fn deadline(&self) -> Result<Option<Instant>, AppError> {
        let seconds = self.deadline_s.map(Self::check_deadline).transpose()?;
        Ok(seconds.map(|s| Instant::now() + Duration::from_secs_f64(s)))
    }
}

/// A planned task: the session (for replanning) and its report.
pub struct Planned {
    /// The session: the plan so far, its goal, and what replanning needs.
    pub session: Session,
    /// The report (with the plan in it).
    pub report: PlanReport,
}

/// Loads the scenario and plans its task (or `options.variant`): [`plan_task`].
pub fn plan(
    path: &Path,
    options: &PlanOptions,
    progress: &mut dyn FnMut(&SegmentReport),
) -> Result<PlanReport, AppError> {
    let scenario = Scenario::load(path)?;
    let task = pick_task(&scenario, options.variant.as_deref())?;
    let mut on_segment = |report: &SegmentReport, _: &dcm_core::Plan| progress(report);
    Ok(plan_task(task, options, None, &mut on_segment)?.report)
}

/// Plans `task` (and replays its switches), calling `on_segment` with every segment as it is
/// ready; stops when `cancelled` is set or at `options.deadline_s`. With `options.verify`,
/// executes the plan in dcm-sim and holds it to the default tolerances (not after a cancel).
pub fn plan_task(
    task: &Task,
    options: &PlanOptions,
    cancelled: Option<Arc<AtomicBool>>,
    on_segment: &mut dyn FnMut(&SegmentReport, &dcm_core::Plan),
) -> Result<Planned, AppError> {
    let stop = Stop { cancelled, deadline: options.deadline()? };
    let mut settings = PlannerSettings { grid: options.grid, stop, ..PlannerSettings::for_task(task) };
    settings.solver.method = options.method;
    let mut planned = plan_with(task, settings, on_segment)?;
    if options.verify
        && planned.report.status != Outcome::Cancelled
        && let Some(plan) = &planned.report.plan
    {
        let tolerances = crate::verify::Tolerances::default();
        let verified = crate::verify::verify(task, plan, &tolerances).map_err(AppError::Simulation)?;
        planned.report.verification = Some(verified);
    }
    Ok(planned)
}

/// Replans `session` at task time `at` towards `goal` (with the partner's new parameters from
/// then on, if given), from the plan's state at the end of the segment running at `at`, or
/// `from` (the object as measured) at `at`: the session's whole new plan, its report timed for
/// this replanning.
pub fn replan(
    session: &mut Session,
    at: f64,
    goal: dcm_core::Pose,
    partner: Option<dcm_core::model::PartnerParams>,
    from: Option<&dcm_core::transcription::SegmentStart>,
    on_segment: &mut dyn FnMut(&SegmentReport, &dcm_core::Plan),
) -> Result<PlanReport, AppError> {
    let replanned = match from {
        Some(start) => session.replan_from(at, start, goal, partner, on_segment),
        None => session.replan(at, goal, partner, on_segment),
    };
    let first = replanned.map_err(|e| AppError::Task(format!("replan: {e}")))?.outcome.clone();
    let task = session.task().clone();
    let mut report = PlanReport::of_session(&task, session, &first);
    report.first_segment_ms = first.first_segment_ms;
    report.total_ms = first.total_ms;
    Ok(report)
}

/// Plans `task` with the planner's own `settings` (the benches' and the daemon's way in).
pub fn plan_with(
    task: &Task,
    settings: PlannerSettings,
    on_segment: &mut dyn FnMut(&SegmentReport, &dcm_core::Plan),
) -> Result<Planned, AppError> {
    let (session, first) = plan_with_switches(task, settings, on_segment)
        .map_err(|e| AppError::Task(format!("{}: {e}", task.full_name())))?;
    let report = PlanReport::of_session(task, &session, &first);
    Ok(Planned { session, report })
}
