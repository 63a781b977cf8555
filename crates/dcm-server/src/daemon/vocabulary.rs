//! The protocol's enums and their twins in dcm (solver status, segment kind, plan outcome),
//! and the [`PlanReport`] on the wire: what the daemon sends in a `PlanReply` reads back as the
//! report the planner made in process.

use dcm_core::impact::ImpactMethod;
use dcm_core::nlp::Status;
use dcm_core::plan::SegmentKind;
use dcm_core::transcription::Primitive;
use dcm_search::{SegmentReport, SegmentStatus};

use super::protocol::pb;
use crate::report::{MadeBy, Outcome, PlanReport, ReplanLine};

impl From<Status> for pb::SolverStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::Converged => pb::SolverStatus::Converged,
            Status::Acceptable => pb::SolverStatus::Acceptable,
            Status::MaxIterations => pb::SolverStatus::MaxIterations,
            Status::TimeLimit => pb::SolverStatus::TimeLimit,
            Status::Infeasible => pb::SolverStatus::Infeasible,
            Status::Unbounded => pb::SolverStatus::Unbounded,
            Status::NumericalError => pb::SolverStatus::NumericalError,
        }
    }
}

/// The solver status of a wire value (`field` names it in the error).
pub fn solver_status(value: i32, field: &str) -> Result<Status, String> {
    match pb::SolverStatus::try_from(value) {
        Ok(pb::SolverStatus::Converged) => Ok(Status::Converged),
        Ok(pb::SolverStatus::Acceptable) => Ok(Status::Acceptable),
        Ok(pb::SolverStatus::MaxIterations) => Ok(Status::MaxIterations),
        Ok(pb::SolverStatus::TimeLimit) => Ok(Status::TimeLimit),
        Ok(pb::SolverStatus::Infeasible) => Ok(Status::Infeasible),
        Ok(pb::SolverStatus::Unbounded) => Ok(Status::Unbounded),
        Ok(pb::SolverStatus::NumericalError) => Ok(Status::NumericalError),
        Ok(pb::SolverStatus::Unspecified) | Err(_) => Err(format!("{field}: not a solver status ({value})")),
    }
}

/// The HOLM primitives in the order of the protocol's values 1…10: [`Primitive::all`]'s order,
/// pinned to the values' names by a test.
fn holm_primitives() -> Vec<Primitive> {
    Primitive::all()
}

impl From<SegmentKind> for pb::SegmentKind {
    fn from(kind: SegmentKind) -> Self {
        let (primitive, landings) = match kind {
            SegmentKind::Holm(p) => {
                let i = holm_primitives().iter().position(|q| *q == p).expect("every primitive has a value");
                (pb::Primitive::Cnt2cnt as i32 + i as i32, 0)
            }
            SegmentKind::WholePath => (pb::Primitive::WholePath as i32, 0),
            SegmentKind::Brake { landings } => (pb::Primitive::Brake as i32, landings as u32),
            SegmentKind::Impact(ImpactMethod::Aware) => (pb::Primitive::ImpactAware as i32, 0),
            SegmentKind::Impact(ImpactMethod::Agnostic) => (pb::Primitive::ImpactAgnostic as i32, 0),
            SegmentKind::Hold => (pb::Primitive::Hold as i32, 0),
        };
        pb::SegmentKind { primitive, landings }
    }
}

/// The segment kind of a wire value (`field` names it in the error).
pub fn segment_kind(kind: Option<&pb::SegmentKind>, field: &str) -> Result<SegmentKind, String> {
    let Some(kind) = kind else { return Err(format!("{field}: missing")) };
    let holm = (kind.primitive - pb::Primitive::Cnt2cnt as i32) as usize;
    match pb::Primitive::try_from(kind.primitive) {
        Ok(pb::Primitive::WholePath) => Ok(SegmentKind::WholePath),
        Ok(pb::Primitive::Brake) if kind.landings >= 1 => Ok(SegmentKind::Brake { landings: kind.landings as usize }),
        Ok(pb::Primitive::Brake) => Err(format!("{field}.landings: a brake lands at least once, got 0")),
        Ok(pb::Primitive::ImpactAware) => Ok(SegmentKind::Impact(ImpactMethod::Aware)),
        Ok(pb::Primitive::ImpactAgnostic) => Ok(SegmentKind::Impact(ImpactMethod::Agnostic)),
        Ok(pb::Primitive::Hold) => Ok(SegmentKind::Hold),
        Ok(pb::Primitive::Unspecified) | Err(_) => {
            Err(format!("{field}.primitive: not a primitive ({})", kind.primitive))
        }
        Ok(_) => holm_primitives()
            .get(holm)
            .copied()
            .map(SegmentKind::Holm)
            .ok_or_else(|| format!("{field}.primitive: not a primitive ({})", kind.primitive)),
    }
}

impl From<Outcome> for pb::PlanOutcome {
    fn from(o: Outcome) -> Self {
        match o {
            Outcome::Ok => pb::PlanOutcome::Ok,
            Outcome::Infeasible => pb::PlanOutcome::Infeasible,
            Outcome::Incomplete => pb::PlanOutcome::Incomplete,
            Outcome::Cancelled => pb::PlanOutcome::Cancelled,
            Outcome::DeadlineExceeded => pb::PlanOutcome::DeadlineExceeded,
        }
    }
}

fn outcome(value: i32, field: &str) -> Result<Outcome, String> {
    Outcome::ALL
        .into_iter()
        .find(|o| pb::PlanOutcome::from(*o) as i32 == value)
        .ok_or_else(|| format!("{field}: not a plan outcome ({value})"))
}

impl Outcome {
    /// The response's status for a plan that ended so: INCOMPLETE is INFEASIBLE there (the
    /// plan does not reach the goal), and Python raises `dcm.Infeasible` for both.
    pub fn response_status(self) -> pb::Status {
        match self {
            Outcome::Ok => pb::Status::Ok,
            Outcome::Infeasible | Outcome::Incomplete => pb::Status::Infeasible,
            Outcome::Cancelled => pb::Status::Cancelled,
            Outcome::DeadlineExceeded => pb::Status::DeadlineExceeded,
        }
    }
}

impl From<&SegmentReport> for pb::Segment {
    /// The segment without its plan, of no session (the caller sets both where it has them).
    fn from(r: &SegmentReport) -> Self {
        let solver_status = match r.status {
            SegmentStatus::Solved(s) => pb::SolverStatus::from(s) as i32,
            SegmentStatus::Fallback | SegmentStatus::Hold => pb::SolverStatus::Unspecified as i32,
        };
        pb::Segment {
            session_id: 0,
            index: r.index as u32,
            primitive: Some(r.primitive.into()),
            transition: r.transition.clone(),
            solver_status,
            iterations: r.iterations as u32,
            solve_ms: r.solve_ms,
            ready_ms: r.ready_ms,
            duration_s: r.duration,
            fallback: r.fallback,
            hold: r.status == SegmentStatus::Hold,
            exact_goal: r.exact_goal,
            plan: None,
        }
    }
}

impl pb::Segment {
    /// The segment's report (`field` names it in the error).
    pub fn to_report(&self, field: &str) -> Result<SegmentReport, String> {
        let status = match (self.hold, pb::SolverStatus::try_from(self.solver_status)) {
            (true, _) => SegmentStatus::Hold,
            (false, Ok(pb::SolverStatus::Unspecified)) if self.fallback => SegmentStatus::Fallback,
            (false, _) => SegmentStatus::Solved(solver_status(self.solver_status, &format!("{field}.solver_status"))?),
        };
        Ok(SegmentReport {
            index: self.index as usize,
            primitive: segment_kind(self.primitive.as_ref(), &format!("{field}.primitive"))?,
            transition: self.transition.clone(),
            status,
            iterations: self.iterations as usize,
            solve_ms: self.solve_ms,
            fallback: self.fallback,
            ready_ms: self.ready_ms,
            duration: self.duration_s,
            exact_goal: self.exact_goal,
        })
    }
}

fn pose(p: [f64; 3]) -> pb::Pose {
    pb::Pose { x: p[0], z: p[1], phi: p[2] }
}

impl pb::PlanReply {
    /// The reply for `report` of session `session_id` (the plan in it, if any, and no
    /// execution yet).
    pub fn of_report(session_id: u64, r: &PlanReport) -> Self {
        pb::PlanReply {
            session_id,
            task: r.task.clone(),
            segments: r.segments.len() as u32,
            contact_changes: r.contact_changes as u32,
            fallbacks: r.fallbacks as u32,
            rescues: r.rescues as u32,
            searches: r.searches as u32,
            graph_size: r.graph_size as u64,
            horizon_s: r.horizon,
            first_segment_ms: r.first_segment_ms,
            planning_ms: r.total_ms,
            final_pose: r.final_pose.map(pose),
            goal: Some(pose(r.goal)),
            reached_goal: r.reached_goal,
            worker_ms: r.worker_ms.unwrap_or(0.0),
            plan: r.plan.as_ref().map(pb::Plan::from),
            execution: None,
            outcome: pb::PlanOutcome::from(r.status) as i32,
            reason: r.reason.clone().unwrap_or_default(),
            segment_reports: r.segments.iter().map(pb::Segment::from).collect(),
            deviations: r.deviations as u32,
            replans: r
                .replans
                .iter()
                .map(|l| pb::Replan {
                    at_s: l.at,
                    from_s: l.from,
                    goal_deg: l.goal_deg,
                    first_segment_ms: l.first_segment_ms,
                    rest_ms: l.rest_ms,
                    outcome: pb::PlanOutcome::from(l.status) as i32,
                })
                .collect(),
        }
    }

    /// The report the daemon made (`made_by` daemon; `field` names the reply in the error).
    pub fn to_report(&self, field: &str) -> Result<PlanReport, String> {
        let to_array = |p: &pb::Pose| [p.x, p.z, p.phi];
        Ok(PlanReport {
            task: self.task.clone(),
            status: outcome(self.outcome, &format!("{field}.outcome"))?,
            reason: (!self.reason.is_empty()).then(|| self.reason.clone()),
            made_by: MadeBy::Daemon,
            segments: self
                .segment_reports
                .iter()
                .enumerate()
                .map(|(i, s)| s.to_report(&format!("{field}.segment_reports[{i}]")))
                .collect::<Result<_, _>>()?,
            contact_changes: self.contact_changes as usize,
            horizon: self.horizon_s,
            graph_size: self.graph_size as usize,
            searches: self.searches as usize,
            deviations: self.deviations as usize,
            rescues: self.rescues as usize,
            fallbacks: self.fallbacks as usize,
            first_segment_ms: self.first_segment_ms,
            total_ms: self.planning_ms,
            worker_ms: Some(self.worker_ms),
            replans: self
                .replans
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    Ok(ReplanLine {
                        at: l.at_s,
                        from: l.from_s,
                        goal_deg: l.goal_deg,
                        first_segment_ms: l.first_segment_ms,
                        rest_ms: l.rest_ms,
                        status: outcome(l.outcome, &format!("{field}.replans[{i}].outcome"))?,
                    })
                })
                .collect::<Result<_, String>>()?,
            reached_goal: self.reached_goal,
            final_pose: self.final_pose.as_ref().map(to_array),
            goal: self.goal.as_ref().map_or([f64::NAN; 3], to_array),
            verification: None,
            solve: None,
            plan: self.plan.as_ref().map(|p| p.to_plan(&format!("{field}.plan"))).transpose()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_status_and_kind_survives_the_wire_and_unknown_values_are_refused() {
        use Status::*;
        for s in [Converged, Acceptable, MaxIterations, TimeLimit, Infeasible, Unbounded, NumericalError] {
            assert_eq!(solver_status(pb::SolverStatus::from(s) as i32, "s"), Ok(s));
        }
        assert_eq!(
            solver_status(0, "segment.solver_status"),
            Err("segment.solver_status: not a solver status (0)".into())
        );
        let kinds = Primitive::all()
            .into_iter()
            .map(SegmentKind::Holm)
            .chain([SegmentKind::WholePath, SegmentKind::Hold, SegmentKind::Brake { landings: 2 }])
            .chain(ImpactMethod::ALL.map(SegmentKind::Impact));
        let mut values = std::collections::HashSet::new();
        for kind in kinds {
            let wire = pb::SegmentKind::from(kind);
            assert!(values.insert((wire.primitive, wire.landings)), "{kind}: its value is another's");
            assert_eq!(segment_kind(Some(&wire), "k"), Ok(kind));
        }
        assert_eq!(values.len(), 15);
        // The wire values are the proto's names: PRIMITIVE_CNT_SW2CNT is `Cnt&Sw2Cnt`.
        for p in Primitive::all() {
            let wire = pb::Primitive::try_from(pb::SegmentKind::from(SegmentKind::Holm(p)).primitive).expect("a value");
            assert_eq!(
                wire.as_str_name(),
                format!("PRIMITIVE_{}", p.name().to_uppercase().replace('&', "_")),
                "{}",
                p.name()
            );
        }
        let bad = pb::SegmentKind { primitive: 99, landings: 0 };
        assert_eq!(
            segment_kind(Some(&bad), "plan.segments[0].primitive").expect_err("refused"),
            "plan.segments[0].primitive.primitive: not a primitive (99)"
        );
        let brake = pb::SegmentKind { primitive: pb::Primitive::Brake as i32, landings: 0 };
        assert!(segment_kind(Some(&brake), "k").expect_err("refused").contains("k.landings"));
        assert_eq!(segment_kind(None, "segment.primitive").expect_err("refused"), "segment.primitive: missing");
        for o in Outcome::ALL {
            assert_eq!(outcome(pb::PlanOutcome::from(o) as i32, "o"), Ok(o));
        }
        assert!(outcome(0, "plan_reply.outcome").is_err());
    }

    /// A plan's report sent as a PlanReply reads back as it was made (only who made it and
    /// the worker's time differ), the plan in it too.
    #[test]
    fn a_plan_report_survives_the_wire() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
        let scenario = dcm_core::Scenario::load(&path).expect("scenario");
        let options = crate::planning::PlanOptions::default();
        let made = crate::planning::plan_task(scenario.base(), &options, None, &mut |_, _| {}).expect("planned").report;
        assert_eq!(made.status, Outcome::Ok, "{:?}", made.reason);
        let read = pb::PlanReply::of_report(7, &made).to_report("plan_reply").expect("reads back");
        assert_eq!((read.made_by, read.worker_ms), (MadeBy::Daemon, Some(0.0)));
        let json = |r: &PlanReport| {
            let mut v = serde_json::to_value(r).expect("json");
            let map = v.as_object_mut().expect("an object");
            map.remove("made_by");
            map.remove("worker_ms");
            v
        };
        assert_eq!(json(&read), json(&made));
        assert!(read.segments.len() >= 3 && read.plan.is_some());
        let mut stopped = made.clone();
        (stopped.status, stopped.reason) = (Outcome::Incomplete, Some("ends 7 cm away".into()));
        let reply = pb::PlanReply::of_report(7, &stopped);
        assert_eq!(reply.to_report("r").map(|r| (r.status, r.reason)), Ok((Outcome::Incomplete, stopped.reason)));
        assert_eq!(Outcome::Incomplete.response_status(), pb::Status::Infeasible);
    }

    #[test]
    fn a_segment_report_survives_the_wire_whether_solved_fallen_back_or_held() {
        let solved = SegmentReport {
            index: 2,
            primitive: SegmentKind::parse("Cnt2Sw&Sw2Cnt").expect("a segment kind"),
            transition: "left regrasps".into(),
            status: SegmentStatus::Solved(Status::Acceptable),
            iterations: 41,
            solve_ms: 12.5,
            fallback: false,
            ready_ms: 30.25,
            duration: 1.5,
            exact_goal: true,
        };
        let fallback = SegmentReport { status: SegmentStatus::Fallback, fallback: true, ..solved.clone() };
        let hold = SegmentReport::hold(3, SegmentKind::Hold, 0.75);
        for report in [solved, fallback, hold] {
            assert_eq!(pb::Segment::from(&report).to_report("segment"), Ok(report));
        }
    }
}
