//! One report of a plan, whoever made it: the planner in this process (`dcm plan`,
//! `dcm.plan`), the daemon (`dcm request`, `dcm.Client.plan`), or the hybrid TO for a fixed
//! structure (`dcm solve`, `dcm.solve`). `plan.report` in Python is this, as JSON; a test
//! holds the three to one schema.

use dcm_core::Task;
use dcm_search::{PlanOutcome, PlanStatus, SegmentReport, SegmentStatus, Session};
use serde::Serialize;

/// How planning ended, by name: the one vocabulary of `plan.report["status"]`, `dcm plan`'s
/// output, and (with INCOMPLETE counted as INFEASIBLE) the protocol's status and Python's
/// exceptions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Outcome {
    /// The plan reaches the goal.
    Ok,
    /// No structure reaches the goal (or, for `solve`, the solver did not converge).
    Infeasible,
    /// A plan that ends away from the goal.
    Incomplete,
    /// Stopped by a cancel.
    Cancelled,
    /// Stopped at the deadline.
    DeadlineExceeded,
}

impl Outcome {
    /// The outcome of a planner's status and its reason.
    pub fn of(status: &PlanStatus) -> (Self, Option<String>) {
        match status {
            PlanStatus::Ok => (Outcome::Ok, None),
            PlanStatus::Infeasible(why) => (Outcome::Infeasible, Some(why.clone())),
            PlanStatus::Incomplete(why) => (Outcome::Incomplete, Some(why.clone())),
            PlanStatus::Cancelled => (Outcome::Cancelled, None),
            PlanStatus::DeadlineExceeded => (Outcome::DeadlineExceeded, None),
        }
    }

    /// `OK`, `INFEASIBLE`, `INCOMPLETE`, `CANCELLED` or `DEADLINE_EXCEEDED`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Ok => "OK",
            Outcome::Infeasible => "INFEASIBLE",
            Outcome::Incomplete => "INCOMPLETE",
            Outcome::Cancelled => "CANCELLED",
            Outcome::DeadlineExceeded => "DEADLINE_EXCEEDED",
        }
    }

    /// Every outcome.
    pub const ALL: [Outcome; 5] =
        [Outcome::Ok, Outcome::Infeasible, Outcome::Incomplete, Outcome::Cancelled, Outcome::DeadlineExceeded];
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Who made the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MadeBy {
    /// The bilevel planner in this process.
    Planner,
    /// The bilevel planner in the daemon.
    Daemon,
    /// The hybrid TO for a fixed structure.
    Solve,
}

/// One replanning after a switch of goal or partner.
#[derive(Clone, Debug, PartialEq, Serialize)]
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
    /// How the replanning ended.
    pub status: Outcome,
}

/// The report of a plan: what `dcm plan` prints and `plan.report` holds.
#[derive(Clone, Debug, Serialize)]
pub struct PlanReport {
    /// Task.
    pub task: String,
    /// How planning ended.
    pub status: Outcome,
    /// Why not, when not OK.
    pub reason: Option<String>,
    /// Who made the plan.
    pub made_by: MadeBy,
    /// Time the daemon's worker spent on the request (ms; `None` in process).
    pub worker_ms: Option<f64>,
    /// Segments.
    pub segments: Vec<SegmentReport>,
    /// Contact changes.
    pub contact_changes: usize,
    /// Motion horizon (s).
    pub horizon: f64,
    /// Nodes of the largest search (0 for `solve`, which searches nothing).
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
    /// The plan executed in dcm-sim and held to the tolerances (`dcm plan --verify`); `None`
    /// when not asked.
    pub verification: Option<crate::verify::Verification>,
    /// For `solve`: the structure, the method, the solver's own figures and the independent
    /// checker's worst residual; `None` for a planned plan.
    pub solve: Option<crate::solve::SolveSummary>,
    /// The plan (JSON output only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<dcm_core::Plan>,
}

impl PlanReport {
    /// The report of a session after its first leg `first` (and any replannings).
    pub fn of_session(task: &Task, session: &Session, first: &PlanOutcome) -> Self {
        let (status, reason) = Outcome::of(session.status());
        let legs = std::iter::once(first).chain(session.replans().iter().map(|r| &r.outcome));
        let plan = session.plan().cloned();
        let sum = |f: fn(&PlanOutcome) -> usize| legs.clone().map(f).sum::<usize>();
        PlanReport {
            task: task.full_name(),
            status,
            reason,
            made_by: MadeBy::Planner,
            segments: session.reports().to_vec(),
            contact_changes: session.reports().iter().map(SegmentReport::landings).sum(),
            horizon: plan.as_ref().and_then(|p| p.span()).map_or(0.0, |(a, b)| b - a),
            graph_size: legs.clone().map(|o| o.graph_size).max().unwrap_or(0),
            searches: sum(|o| o.searches),
            deviations: sum(|o| o.deviations),
            rescues: sum(|o| o.rescues),
            fallbacks: sum(|o| o.fallbacks),
            first_segment_ms: first.first_segment_ms,
            total_ms: legs.clone().map(|o| o.total_ms).sum(),
            worker_ms: None,
            replans: session
                .replans()
                .iter()
                .map(|r| ReplanLine {
                    at: r.at,
                    from: r.from,
                    goal_deg: r.goal.phi.to_degrees(),
                    first_segment_ms: r.first_segment_ms,
                    rest_ms: r.rest_ms,
                    status: Outcome::of(&r.outcome.status).0,
                })
                .collect(),
            reached_goal: session.reached_goal(),
            final_pose: plan.as_ref().and_then(|p| p.knots.last()).map(|k| k.pose.to_array()),
            goal: session.goal().to_array(),
            verification: None,
            solve: None,
            plan,
        }
    }

    /// The report of a fixed-structure solve: one segment, no search; OK when the solver
    /// converged, INFEASIBLE (with the solver's status and message) when not.
    pub fn of_solve(task: &Task, mut solved: crate::solve::SolveSummary) -> Self {
        let plan = solved.plan.take();
        let converged = solved.status.is_success();
        let reason = (!converged).then(|| {
            format!(
                "the solver did not converge: {} after {} iterations ({})",
                solved.status, solved.iterations, solved.message
            )
        });
        let horizon = plan.as_ref().and_then(|p| p.span()).map_or(0.0, |(a, b)| b - a);
        let segment = SegmentReport {
            index: 0,
            primitive: solved.problem,
            transition: solved.structure.join(", "),
            status: SegmentStatus::Solved(solved.status),
            iterations: solved.iterations,
            solve_ms: solved.solve_ms,
            fallback: false,
            ready_ms: solved.solve_ms,
            duration: horizon,
            exact_goal: converged && task.goal.as_constraint,
        };
        let goal = task.goal.pose;
        PlanReport {
            task: task.full_name(),
            status: if converged { Outcome::Ok } else { Outcome::Infeasible },
            reason,
            made_by: MadeBy::Solve,
            contact_changes: solved.contact_changes,
            segments: vec![segment],
            horizon,
            graph_size: 0,
            searches: 0,
            deviations: 0,
            rescues: 0,
            fallbacks: 0,
            first_segment_ms: solved.solve_ms,
            total_ms: solved.solve_ms,
            worker_ms: None,
            replans: Vec::new(),
            reached_goal: converged && plan.as_ref().is_some_and(|p| dcm_search::plan_reaches(p, goal)),
            final_pose: plan.as_ref().and_then(|p| p.knots.last()).map(|k| k.pose.to_array()),
            goal: goal.to_array(),
            verification: None,
            solve: Some(solved),
            plan,
        }
    }

    /// `task: STATUS` and the reason, if any: the message of an error for this report.
    pub fn headline(&self) -> String {
        match &self.reason {
            Some(why) => format!("{}: {}: {why}", self.task, self.status),
            None => format!("{}: {}", self.task, self.status),
        }
    }
}

/// A progress line.
pub fn progress_line(s: &SegmentReport) -> String {
    format!(
        "segment {:>2} {:<14} {:<34} {:<12} {:>4} it {:>8.1} ms  ready at {:>8.1} ms{}",
        s.index,
        s.primitive.name(),
        s.transition,
        s.status.name(),
        s.iterations,
        s.solve_ms,
        s.ready_ms,
        if s.fallback { "  FALLBACK" } else { "" }
    )
}

/// The report in words.
pub fn describe(s: &PlanReport) -> String {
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
