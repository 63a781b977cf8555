//! Replanning sessions (SPEC §5): a running plan takes a new goal or new partner parameters at
//! time t and is replanned from the state it reaches at the end of the segment in execution
//! at t (with both hands in contact); a scenario's switches are replayed this way.

use dcm_core::model::PartnerParams;
use dcm_core::plan::SegmentKind;
use dcm_core::transcription::{EndEffectorStart, SegmentStart};
use dcm_core::{Plan, Pose, State, Task};

use crate::bilevel::{PlanOutcome, PlanStatus, Planner, PlannerError, PlannerSettings, SegmentReport, SegmentStatus};
use crate::quasistatic::{Contact, holding_forces};

/// One replanning.
#[derive(Clone, Debug)]
pub struct Replan {
    /// When the change was requested (task time, s).
    pub at: f64,
    /// Where the new plan takes over (the end of the segment in execution, s).
    pub from: f64,
    /// The new goal.
    pub goal: Pose,
    /// Time to the new plan's first segment (ms).
    pub first_segment_ms: f64,
    /// Time for the rest of it (ms).
    pub rest_ms: f64,
    /// The new leg's outcome.
    pub outcome: PlanOutcome,
}

/// A planning session for one task.
pub struct Session {
    task: Task,
    settings: PlannerSettings,
    goal: Pose,
    plan: Option<Plan>,
    status: PlanStatus,
    replans: Vec<Replan>,
    /// The reports of the plan's segments as it stands (executed prefixes and new legs).
    reports: Vec<SegmentReport>,
}

impl Session {
    /// Plans `task` to its first goal; `on_segment` sees every segment as it is ready.
    pub fn start(
        task: &Task,
        settings: PlannerSettings,
        on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
    ) -> Result<(Self, PlanOutcome), PlannerError> {
        let outcome = if task.impact.is_some() {
            impact_outcome(task, &settings, on_segment)?
        } else {
            Planner::new(task, settings.clone())?.plan(on_segment)
        };
        let session = Self {
            task: task.clone(),
            settings,
            goal: task.goal.pose,
            plan: outcome.plan.clone(),
            status: outcome.status.clone(),
            replans: Vec::new(),
            reports: outcome.segments.clone(),
        };
        Ok((session, outcome))
    }

    /// The task as it stands (with the partner switches of replannings).
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Sets when the next replannings stop early (a cancel flag, a deadline).
    pub fn set_stop(&mut self, stop: crate::Stop) {
        self.settings.stop = stop;
    }

    /// The plan as it stands.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }

    /// The status of the latest planning.
    pub fn status(&self) -> &PlanStatus {
        &self.status
    }

    /// The goal as it stands.
    pub fn goal(&self) -> Pose {
        self.goal
    }

    /// The reports of the plan's segments, in order.
    pub fn reports(&self) -> &[SegmentReport] {
        &self.reports
    }

    /// Replannings so far.
    pub fn replans(&self) -> &[Replan] {
        &self.replans
    }

    /// Replans at task time `at` towards `goal`, with `partner` from then on if given.
    pub fn replan(
        &mut self,
        at: f64,
        goal: Pose,
        partner: Option<PartnerParams>,
        on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
    ) -> Result<&Replan, PlannerError> {
        self.take_partner(at, partner)?;
        // The executed part: up to the end of the segment running at `at`, and on until both
        // hands hold (a regrasp in progress completes).
        let (prefix, start, from) = match &self.plan {
            Some(plan) => {
                let mut prefix = plan.up_to_segment_end_after(at);
                while let Some(last) = prefix.knots.last()
                    && !last.end_effectors.iter().all(|e| e.in_contact)
                    && prefix.knots.len() < plan.knots.len()
                {
                    let end = prefix.span().map_or(at, |(_, e)| e);
                    prefix = plan.up_to_segment_end_after(end + 1e-9);
                }
                let start = prefix.knots.last().map(|k| SegmentStart {
                    state: State { pose: k.pose, velocity: k.velocity },
                    end_effectors: k
                        .end_effectors
                        .iter()
                        .map(|e| {
                            let q = k.pose.to_object_frame(e.position);
                            match (e.in_contact, e.contact_angle) {
                                (true, Some(beta)) => EndEffectorStart::Contact { beta },
                                _ => EndEffectorStart::Free { beta: q.z.atan2(q.x), rho: q.norm() },
                            }
                        })
                        .collect(),
                });
                let mut from = prefix.span().map_or(0.0, |(_, e)| e);
                // The plan ended before the replanning's time: the robot holds the object where
                // it left it until then (it did not know the partner would change their mind),
                // and the new leg starts at `at`, with the partner as they are from then on.
                if from < at - 1e-9
                    && let Some(forces) =
                        holding_forces_at_end(&self.task, &prefix, from, self.settings.transcription.friction_margin)
                    && let Ok(hold) = prefix.held_until(at, &forces)
                {
                    let _ = prefix.append(hold);
                    let index = prefix.segments.len() - 1;
                    self.reports.truncate(index);
                    self.reports.push(SegmentReport::hold(index, prefix.segments[index].primitive, at - from));
                    from = at;
                }
                (Some(prefix), start, from)
            }
            None => (None, None, 0.0),
        };
        let planner = Planner::new(&self.task, self.settings.clone())?;
        let start = start.unwrap_or_else(|| planner.start());
        let outcome = planner.plan_from(&start, from, goal, on_segment);
        let kept = prefix.as_ref().map_or(0, |p| p.segments.len());
        let mut plan = prefix;
        if let Some(leg) = outcome.plan.clone() {
            match &mut plan {
                Some(p) => {
                    let _ = p.append(leg);
                }
                None => plan = Some(leg),
            }
        }
        Ok(self.record(at, from, goal, plan, outcome, kept))
    }

    /// A replan's partner from `at` on, if given (an impact task's session is refused).
    fn take_partner(&mut self, at: f64, partner: Option<PartnerParams>) -> Result<(), PlannerError> {
        if self.task.impact.is_some() {
            return Err(PlannerError::ImpactReplan);
        }
        if let Some(params) = partner {
            self.task.switch_partner(at, params);
        }
        Ok(())
    }

    /// Takes a replan's new `plan` and its leg's `outcome` (from `from`, towards `goal`): the
    /// reports of the first `kept` segments stay, the leg's follow; the replan is recorded.
    fn record(
        &mut self,
        at: f64,
        from: f64,
        goal: Pose,
        plan: Option<Plan>,
        outcome: PlanOutcome,
        kept: usize,
    ) -> &Replan {
        self.reports.truncate(kept);
        self.reports.extend(outcome.segments.iter().cloned().map(|mut r| {
            r.index += kept;
            r
        }));
        self.plan = plan;
        self.status = outcome.status.clone();
        self.goal = goal;
        let replan = Replan {
            at,
            from,
            goal,
            first_segment_ms: outcome.first_segment_ms,
            rest_ms: (outcome.total_ms - outcome.first_segment_ms).max(0.0),
            outcome,
        };
        self.replans.push(replan);
        self.replans.last().unwrap_or_else(|| unreachable!())
    }

    /// Replans at task time `at` from `start` — the object as measured and the hands holding it,
    /// where a robot's execution has taken it, not where the plan has it — towards `goal`,
    /// with `partner` from then on if given. The plan is kept up to `at` (the segment holding
    /// it ends there) and the new leg follows from `at`.
    pub fn replan_from(
        &mut self,
        at: f64,
        start: &SegmentStart,
        goal: Pose,
        partner: Option<PartnerParams>,
        on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
    ) -> Result<&Replan, PlannerError> {
        self.take_partner(at, partner)?;
        let planner = Planner::new(&self.task, self.settings.clone())?;
        let mut outcome = planner.plan_from(start, at, goal, on_segment);
        // The leg's times start at zero: moved to start at `at`, in the task's time.
        let leg = outcome.plan.take().map(|p| {
            let begins = p.span().map_or(at, |(s, _)| s);
            p.from_knot(0, at - begins)
        });
        let kept = self.plan.as_ref().map_or(0, |p| p.segments.iter().filter(|s| s.start < at - 1e-9).count());
        let plan = match (self.plan.clone(), leg.clone()) {
            (Some(old), Some(leg)) => Some(old.spliced(at, leg).map_err(|e| PlannerError::Replan(e.to_string()))?),
            (None, leg) => leg,
            (old, None) => old,
        };
        outcome.plan = leg;
        Ok(self.record(at, at, goal, plan, outcome, kept))
    }

    /// Whether the plan ends within 5 cm and 5° of the goal (the planner's `Ok`); for an impact
    /// task, whether its solve converged (its goal is the object at rest, or pushed to the
    /// target, wherever the solve puts it).
    pub fn reached_goal(&self) -> bool {
        if self.task.impact.is_some() {
            return self.status == PlanStatus::Ok;
        }
        self.plan.as_ref().is_some_and(|p| plan_reaches(p, self.goal))
    }
}

/// Whether `plan` ends within 5 cm and 5° of `goal`.
pub fn plan_reaches(plan: &Plan, goal: Pose) -> bool {
    plan.knots.last().is_some_and(|k| {
        (k.pose.x - goal.x).hypot(k.pose.z - goal.z) < 0.05 && (k.pose.phi - goal.phi).abs() < 5f64.to_radians()
    })
}

/// The least sum of cone coefficients (N) of every hand in a hold: a squeeze that keeps a hand
/// the load does not need on the object (with none, such a hand drifted off in a long hold
/// and was not there when the replanned leg pushed with it).
const HOLD_SQUEEZE: f64 = 2.0;

/// The forces with which the hands in contact at the plan's last knot hold the object at rest
/// there against its weight and the partner's spring (the parameters in force at `t`), inside
/// the friction cone the inner level plans in (`friction_margin` held in reserve) and under the
/// force bound; `None` if they cannot (or no hand is in contact).
pub fn holding_forces_at_end(task: &Task, plan: &Plan, t: f64, friction_margin: f64) -> Option<Vec<dcm_core::Vec2>> {
    use dcm_core::Vec2;
    let last = plan.knots.last()?;
    let spline = task.object.shape.spline();
    let pose = last.pose;
    let held: Vec<(usize, Contact)> = last
        .end_effectors
        .iter()
        .enumerate()
        .filter(|(_, e)| e.in_contact)
        .map(|(i, e)| {
            let beta = e.contact_angle.unwrap_or_else(|| {
                let q = pose.to_object_frame(e.position);
                q.z.atan2(q.x)
            });
            let b = spline.boundary(beta);
            (i, Contact { point: b.point, normal: b.normal }.rotated(pose.phi))
        })
        .collect();
    let lambda = task.partner.as_ref().map_or([0.0; 3], |p| p.params_at(t).wrench(pose.to_array(), [0.0; 3]));
    let weight = task.object.mass * task.gravity.acceleration();
    let load = Vec2::new(-lambda[0], weight - lambda[1]);
    let cone = dcm_core::FrictionCone::new(task.object.friction * (1.0 - friction_margin));
    let max_force = task.agent.max_force();
    let contacts: Vec<Contact> = held.iter().map(|(_, c)| *c).collect();
    // With the squeeze if the grasp allows it (a hand at the side cannot be squeezed against
    // one underneath), else without.
    let forces = holding_forces(&contacts, cone, [HOLD_SQUEEZE, max_force], load, -lambda[2])
        .or_else(|| holding_forces(&contacts, cone, [0.0, max_force], load, -lambda[2]))?;
    let mut all = vec![Vec2::default(); last.end_effectors.len()];
    for ((i, _), f) in held.iter().zip(forces) {
        all[*i] = f;
    }
    Some(all)
}

/// An impact task (SPEC §6) planned by the impact-aware transcription: one segment, one
/// solve. A solve that does not converge leaves its last iterate as the plan and says so.
fn impact_outcome(
    task: &Task,
    settings: &PlannerSettings,
    on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
) -> Result<PlanOutcome, PlannerError> {
    use dcm_core::impact::{ImpactMethod, ImpactSettings, plan_impact};
    if let Some(stop) = settings.stop.reason() {
        return Ok(PlanOutcome::empty(stop));
    }
    let mut impact = ImpactSettings::for_task(task, ImpactMethod::Aware);
    impact.solver = settings.solver.clone();
    // A deadline bounds the whole plan (both solves of a halt-and-push).
    if let Some(deadline) = settings.stop.deadline {
        let left = deadline.saturating_duration_since(std::time::Instant::now()).as_secs_f64();
        impact.solver.max_time = impact.solver.max_time.min(left);
    }
    let planned = plan_impact(task, &impact)?;
    let converged = planned.converged();
    let result = &planned.result;
    let report = SegmentReport {
        index: 0,
        primitive: SegmentKind::Impact(ImpactMethod::Aware),
        transition: "approach → absorb (l = −1) → push (l = +1)".to_string(),
        status: SegmentStatus::Solved(result.status),
        iterations: result.iteration_count(),
        solve_ms: result.solve_ms,
        fallback: !converged,
        ready_ms: planned.plan_ms,
        duration: planned.plan.span().map_or(0.0, |(a, b)| b - a),
        exact_goal: converged,
    };
    on_segment(&report, &planned.plan);
    let status = match result.status {
        _ if converged => PlanStatus::Ok,
        dcm_core::nlp::Status::TimeLimit if settings.stop.deadline.is_some() => PlanStatus::DeadlineExceeded,
        dcm_core::nlp::Status::Infeasible => {
            PlanStatus::Infeasible(format!("the impact-aware solve: {}", result.message))
        }
        s => PlanStatus::Incomplete(format!(
            "the impact-aware solve did not converge ({}): {}",
            s.name(),
            result.message
        )),
    };
    Ok(PlanOutcome {
        status,
        plan: Some(planned.plan),
        segments: vec![report],
        fallbacks: usize::from(!converged),
        contact_changes: 1,
        first_segment_ms: planned.plan_ms,
        total_ms: planned.plan_ms,
        ..PlanOutcome::empty(PlanStatus::Ok)
    })
}

/// Plans `task` and replays its switches of goal and partner (the scenario's `[[switches]]`):
/// the session after every replanning.
pub fn plan_with_switches(
    task: &Task,
    settings: PlannerSettings,
    on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
) -> Result<(Session, PlanOutcome), PlannerError> {
    let (mut session, first) = Session::start(task, settings, on_segment)?;
    let mut times: Vec<f64> = task.goal_switches.iter().map(|(t, _)| *t).collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    for t in times {
        // Nothing to replan from, or the caller stopped the planning (a cancel, a deadline):
        // the plan so far stands with that status (replanning from a leg cut off mid-flight
        // answered "the start has a free hand" instead).
        if (matches!(session.status, PlanStatus::Infeasible(_)) && session.plan.is_none())
            || matches!(session.status, PlanStatus::Cancelled | PlanStatus::DeadlineExceeded)
        {
            break;
        }
        // The partner's switch at the same time is in the task already.
        let goal = task.goal_at(t);
        session.replan(t, goal, None, on_segment)?;
    }
    Ok((session, first))
}
