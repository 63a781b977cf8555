//! `dcm plan SCENARIO`: the bilevel planner (dcm-search) on a scenario's task, one progress
//! line per segment as it is solved, then a summary.

use std::path::Path;

use dcm_core::{Scenario, Task};
use dcm_search::{GridSettings, PlanOutcome, PlanStatus, PlannerSettings, SegmentReport, Session, plan_with_switches};
use serde::Serialize;

use crate::solve::pick_task;

/// One replanning after a switch of goal or partner.
#[derive(Clone, Debug, Serialize)]
pub struct ReplanLine {
    /// When the switch came (s).
    pub at: f64,
    /// Where the new plan takes over (s).
    pub from: f64,
    /// The new goal's orientation (degrees).
    pub goal_deg: f64,
    /// Time to the new plan's first segment (ms).
    pub first_segment_ms: f64,
    /// Time for the rest (ms).
    pub rest_ms: f64,
    /// `OK` or `INFEASIBLE`.
    pub status: String,
}

/// What `dcm plan` prints.
#[derive(Clone, Debug, Serialize)]
pub struct PlanSummary {
    /// Task.
    pub task: String,
    /// `OK`, `INFEASIBLE` (no structure reaches the goal) or `INCOMPLETE` (a plan that ends
    /// away from the goal).
    pub status: String,
    /// Why not, when not OK.
    pub reason: Option<String>,
    /// Segments.
    pub segments: Vec<SegmentReport>,
    /// Contact changes.
    pub contact_changes: usize,
    /// Motion horizon (s).
    pub horizon: f64,
    /// Nodes of the largest search.
    pub graph_size: usize,
    /// Searches (first, re-searches, rescues).
    pub searches: usize,
    /// Re-searches after a segment ended at another node.
    pub deviations: usize,
    /// Failed segments rescued by another structure.
    pub rescues: usize,
    /// Segments that fell back to the interpolated trajectory.
    pub fallbacks: usize,
    /// Time to the first segment (ms).
    pub first_segment_ms: f64,
    /// Total planning time (ms).
    pub total_ms: f64,
    /// Replannings after the scenario's switches.
    pub replans: Vec<ReplanLine>,
    /// Whether the plan ends within 5 cm and 5° of the (last) goal.
    pub reached_goal: bool,
    /// Final pose of the plan `[x, z, φ]`.
    pub final_pose: Option<[f64; 3]>,
    /// The (last) goal pose `[x, z, φ]`.
    pub goal: [f64; 3],
    /// The plan executed in dcm-sim and held to the tolerances (`dcm plan --verify`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verification: Option<crate::verify::Verification>,
    /// The plan (JSON output only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<dcm_core::Plan>,
}

/// What `dcm plan` was asked.
#[derive(Clone, Debug, Default)]
pub struct PlanOptions {
    /// A variant of the scenario instead of its base task.
    pub variant: Option<String>,
    /// The state space's settings (simultaneous regrasps).
    pub grid: GridSettings,
    /// Execute the plan in dcm-sim and hold it to the default tolerances.
    pub verify: bool,
    /// Seconds planning may take (`None`: no deadline).
    pub deadline_s: Option<f64>,
}

/// Plans the scenario's task (or `options.variant`), printing a line per segment with
/// `progress`; with `options.verify`, executes the plan in dcm-sim and holds it to the default
/// tolerances.
pub fn plan(
    path: &Path,
    options: &PlanOptions,
    progress: &mut dyn FnMut(&SegmentReport),
) -> Result<PlanSummary, String> {
    let scenario = Scenario::load(path).map_err(|e| e.to_string())?;
    let task = pick_task(&scenario, options.variant.as_deref())?;
    let (grid, verify) = (options.grid, options.verify);
    let deadline = options.deadline_s.map(|s| std::time::Instant::now() + std::time::Duration::from_secs_f64(s));
    let mut settings = PlannerSettings { grid, ..PlannerSettings::for_task(task) };
    settings.stop.deadline = deadline;
    let mut on_segment = |report: &SegmentReport, _: &dcm_core::Plan| progress(report);
    let (session, first) = plan_task(task, settings, &mut on_segment)?;
    let mut summary = summarise(task, &session, &first);
    if verify && let Some(plan) = &summary.plan {
        summary.verification = Some(crate::verify::verify(task, plan, &crate::verify::Tolerances::default())?);
    }
    Ok(summary)
}

/// Plans `task` (and replays its switches), calling `on_segment` with every segment as it is
/// ready: the session and the first leg's outcome.
pub fn plan_task(
    task: &Task,
    settings: PlannerSettings,
    on_segment: &mut dyn FnMut(&SegmentReport, &dcm_core::Plan),
) -> Result<(Session, PlanOutcome), String> {
    plan_with_switches(task, settings, on_segment).map_err(|e| format!("{}: {e}", task.full_name()))
}

/// The status's name (as on the wire) and its reason.
pub fn status_of(s: &PlanStatus) -> (String, Option<String>) {
    match s {
        PlanStatus::Ok => ("OK".to_string(), None),
        PlanStatus::Infeasible(why) => ("INFEASIBLE".to_string(), Some(why.clone())),
        PlanStatus::Incomplete(why) => ("INCOMPLETE".to_string(), Some(why.clone())),
        PlanStatus::Cancelled => ("CANCELLED".to_string(), None),
        PlanStatus::DeadlineExceeded => ("DEADLINE_EXCEEDED".to_string(), None),
    }
}

/// The summary of a session after its first leg `first` (and any replannings).
pub fn summarise(task: &Task, session: &Session, first: &PlanOutcome) -> PlanSummary {
    let (status, reason) = status_of(session.status());
    let legs = std::iter::once(first).chain(session.replans().iter().map(|r| &r.outcome));
    let plan = session.plan().cloned();
    let sum = |f: fn(&dcm_search::PlanOutcome) -> usize| legs.clone().map(f).sum::<usize>();
    PlanSummary {
        task: task.full_name(),
        status,
        reason,
        segments: session.reports().to_vec(),
        // A regrasp lands in each `Sw2Cnt` of a segment (a lone pusher's brake may land twice);
        // an impact plan makes its one contact.
        contact_changes: session
            .reports()
            .iter()
            .map(|r| if r.primitive == dcm_core::impact::ImpactMethod::Aware.name() { 1 } else { r.landings() })
            .sum(),
        horizon: plan.as_ref().and_then(|p| p.span()).map_or(0.0, |(a, b)| b - a),
        graph_size: legs.clone().map(|o| o.graph_size).max().unwrap_or(0),
        searches: sum(|o| o.searches),
        deviations: sum(|o| o.deviations),
        rescues: sum(|o| o.rescues),
        fallbacks: sum(|o| o.fallbacks),
        first_segment_ms: first.first_segment_ms,
        total_ms: legs.clone().map(|o| o.total_ms).sum(),
        replans: session
            .replans()
            .iter()
            .map(|r| ReplanLine {
                at: r.at,
                from: r.from,
                goal_deg: r.goal.phi.to_degrees(),
                first_segment_ms: r.first_segment_ms,
                rest_ms: r.rest_ms,
                status: status_of(&r.outcome.status).0,
            })
            .collect(),
        reached_goal: session.reached_goal(),
        final_pose: plan.as_ref().and_then(|p| p.knots.last()).map(|k| k.pose.to_array()),
        goal: session.goal().to_array(),
        verification: None,
        plan,
    }
}

/// A progress line.
pub fn progress_line(s: &SegmentReport) -> String {
    format!(
        "segment {:>2} {:<14} {:<34} {:<12} {:>4} it {:>8.1} ms  ready at {:>8.1} ms{}",
        s.index,
        s.primitive,
        s.transition,
        s.status,
        s.iterations,
        s.solve_ms,
        s.ready_ms,
        if s.fallback { "  FALLBACK" } else { "" }
    )
}

/// The summary in words.
pub fn describe(s: &PlanSummary) -> String {
    let mut out = format!("{}: {}", s.task, s.status);
    if let Some(r) = &s.reason {
        out += &format!(" — {r}");
    }
    out += &format!(
        "\n{} segments, {} contact changes, horizon {:.2} s; graph {} nodes, {} searches ({} after deviations, {} rescues), {} fallbacks\nfirst segment after {:.1} ms, whole plan in {:.1} ms\n",
        s.segments.len(),
        s.contact_changes,
        s.horizon,
        s.graph_size,
        s.searches,
        s.deviations,
        s.rescues,
        s.fallbacks,
        s.first_segment_ms,
        s.total_ms
    );
    for r in &s.replans {
        out += &format!(
            "replanned at {:.2} s (from {:.2} s) for φ = {:.0}°: {}; first segment {:.1} ms, the rest {:.1} ms\n",
            r.at, r.from, r.goal_deg, r.status, r.first_segment_ms, r.rest_ms
        );
    }
    if let Some(p) = s.final_pose {
        out += &format!(
            "final pose x {:.3} m, z {:.3} m, φ {:.1}° (goal {:.3}, {:.3}, {:.1}°)\n",
            p[0],
            p[1],
            p[2].to_degrees(),
            s.goal[0],
            s.goal[1],
            s.goal[2].to_degrees()
        );
    }
    if let Some(v) = &s.verification {
        out += &crate::verify::describe(v);
    }
    out
}
