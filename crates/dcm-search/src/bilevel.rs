//! The bilevel planner (SPEC §5): the outer level's discrete path cut into HOLM segments, the
//! segments solved in order by the inner level, the discrete search redone from the node
//! actually reached whenever a segment ends elsewhere, and an alternative structure searched
//! for when a segment cannot be solved; the interpolated outer trajectory stands in (marked
//! `fallback`) when no alternative exists.

use std::collections::HashSet;
use std::f64::consts::{FRAC_PI_2, TAU};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use dcm_core::model::{Structure, StructureRow};
use dcm_core::nlp::{Settings, SolveResult};
use dcm_core::plan::{EndEffectorKnot, Knot, PhaseTiming, Segment as PlanSegment, SegmentKind, SegmentOrigin};
use dcm_core::transcription::{
    EndEffectorStart, Seed, Segment, SegmentSolution, SegmentSpec, SegmentStart, TranscriptionOptions,
};
use dcm_core::{Goal, Plan, PolarSpline, Pose, Side, State, Task, Twist, Vec2};

use crate::astar::{SearchLimits, SearchOutcome, SearchProblem, astar};
use crate::quasistatic::Contact;
use crate::space::{DiscreteState, GridSettings, SpaceError, StateSpace, Transition};

mod leg;

/// Settings of the planner.
#[derive(Clone, Debug)]
pub struct PlannerSettings {
    /// The discrete state space.
    pub grid: GridSettings,
    /// The search's limits.
    pub limits: SearchLimits,
    /// The inner level's transcription (knots per phase, weights, friction reserve, …).
    pub transcription: TranscriptionOptions,
    /// The inner level's solver.
    pub solver: Settings,
    /// How many times the outer level may search again (deviations and rescues together).
    pub max_searches: usize,
    /// When to stop early: a cancel flag and a deadline, checked before every search and every
    /// segment (a segment being solved finishes first).
    pub stop: Stop,
}

/// A request to stop planning early.
#[derive(Clone, Debug, Default)]
pub struct Stop {
    /// Set (by another thread) to cancel.
    pub cancelled: Option<Arc<AtomicBool>>,
    /// Stop when this instant has passed.
    pub deadline: Option<Instant>,
}

impl Stop {
    /// Why to stop now, if at all.
    pub(crate) fn reason(&self) -> Option<PlanStatus> {
        if self.cancelled.as_ref().is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Some(PlanStatus::Cancelled);
        }
        match self.deadline {
            Some(d) if Instant::now() >= d => Some(PlanStatus::DeadlineExceeded),
            _ => None,
        }
    }
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            grid: GridSettings::default(),
            limits: SearchLimits::default(),
            transcription: TranscriptionOptions::default(),
            solver: Settings::default(),
            max_searches: 50,
            stop: Stop::default(),
        }
    }
}

impl PlannerSettings {
    /// The defaults with the task's transcription (knots per phase, corridor, carrying limits).
    pub fn for_task(task: &Task) -> Self {
        Self { transcription: TranscriptionOptions::for_task(task), ..Self::default() }
    }
}

/// Why planning could not start.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// The task does not fit the graph search.
    #[error(transparent)]
    Space(#[from] SpaceError),
    /// The task has no start contact for a hand.
    #[error("start.contacts: {0}")]
    Start(String),
    /// An impact task that cannot be planned as one.
    #[error(transparent)]
    Impact(#[from] dcm_core::impact::ImpactError),
    /// A replanning of an impact task (its plan is one solve from the arrival of the object).
    #[error("replan: an impact task's session cannot be replanned; plan the task again")]
    ImpactReplan,
    /// A replan's new leg does not follow the plan kept before it.
    #[error("replan: {0}")]
    Replan(String),
}

/// How planning ended.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanStatus {
    /// The plan reaches the goal (some segments may be fallbacks; see the report).
    Ok,
    /// No structure of the motion reaches the goal: the reason, in words.
    Infeasible(String),
    /// A plan was made, but it ends away from the goal (more than 5 cm or 5°): by how much.
    Incomplete(String),
    /// Stopped by the caller's cancel flag (`PlannerSettings::stop`); the plan so far is kept.
    Cancelled,
    /// Stopped at the caller's deadline; the plan so far is kept.
    DeadlineExceeded,
}

/// How a segment was obtained, as its report says: the solver's status, or no solve that
/// counts. Written `Converged` (the solver's name), `fallback` or `hold` in JSON and words.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentStatus {
    /// Solved; the solver's status (an impact plan that did not converge keeps it, and its
    /// report says `fallback`).
    Solved(dcm_core::nlp::Status),
    /// The solver failed; the outer level's interpolated trajectory stands in.
    Fallback,
    /// No solve: the object held at rest until a replanning took over.
    Hold,
}

impl SegmentStatus {
    /// `Converged` (…), `fallback` or `hold`.
    pub fn name(self) -> &'static str {
        match self {
            SegmentStatus::Solved(s) => s.name(),
            SegmentStatus::Fallback => "fallback",
            SegmentStatus::Hold => "hold",
        }
    }
}

impl std::fmt::Display for SegmentStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for SegmentStatus {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// One segment as the planner reports it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SegmentReport {
    /// Index in the plan.
    pub index: usize,
    /// What the segment was solved as (a HOLM primitive, …).
    pub primitive: SegmentKind,
    /// The outer level's transition it serves, in words.
    pub transition: String,
    /// How it was obtained.
    pub status: SegmentStatus,
    /// Solver iterations.
    pub iterations: usize,
    /// Solve time (ms).
    pub solve_ms: f64,
    /// Whether the interpolated outer trajectory stands in for it.
    pub fallback: bool,
    /// Time since planning started when this segment was ready (ms).
    pub ready_ms: f64,
    /// The segment's motion duration (s).
    pub duration: f64,
    /// Whether the segment ends exactly on its goal pose (a rotation solved with the goal as a
    /// constraint) rather than near it (the goal in the cost).
    pub exact_goal: bool,
}

impl SegmentReport {
    /// The report of a segment the inner level solved (`r`, into `plan`), ready at
    /// `ready_ms` since planning started.
    fn solved(
        index: usize,
        primitive: SegmentKind,
        transition: String,
        r: &SolveResult,
        plan: &Plan,
        exact_goal: bool,
        ready_ms: f64,
    ) -> Self {
        Self {
            index,
            primitive,
            transition,
            status: SegmentStatus::Solved(r.status),
            iterations: r.iteration_count(),
            solve_ms: r.solve_ms,
            fallback: false,
            ready_ms,
            duration: plan.span().map_or(0.0, |(a, b)| b - a),
            exact_goal,
        }
    }

    /// The contact changes the segment makes ([`SegmentKind::landings`]).
    pub fn landings(&self) -> usize {
        self.primitive.landings()
    }

    /// The report of a hold ([`dcm_core::plan::SegmentOrigin::Hold`]) of `duration` at
    /// `index`: no solve, status `hold`.
    pub fn hold(index: usize, primitive: SegmentKind, duration: f64) -> Self {
        Self {
            index,
            primitive,
            transition: format!("hold for {duration:.2} s"),
            status: SegmentStatus::Hold,
            iterations: 0,
            solve_ms: 0.0,
            fallback: false,
            ready_ms: 0.0,
            duration,
            exact_goal: false,
        }
    }
}

/// The planner's result.
#[derive(Clone, Debug)]
pub struct PlanOutcome {
    /// Status.
    pub status: PlanStatus,
    /// The plan (also when infeasible: the part planned before the search gave up, if any).
    pub plan: Option<Plan>,
    /// Per segment.
    pub segments: Vec<SegmentReport>,
    /// Searches run (the first, re-searches after deviations, and rescues).
    pub searches: usize,
    /// Re-searches because a segment ended at another node than aimed for.
    pub deviations: usize,
    /// Segments whose failure was rescued by an alternative structure.
    pub rescues: usize,
    /// Segments that fell back to the interpolated trajectory.
    pub fallbacks: usize,
    /// Contact changes (landings of a regrasp) in the plan.
    pub contact_changes: usize,
    /// Nodes generated by the largest search: the graph size.
    pub graph_size: usize,
    /// Time to the first segment (ms).
    pub first_segment_ms: f64,
    /// Total planning time (ms).
    pub total_ms: f64,
}

impl PlanOutcome {
    /// Appends a segment ready now: its report, and its plan to the plan (passed on to
    /// `on_segment` first).
    fn take(&mut self, report: SegmentReport, plan: Plan, on_segment: &mut dyn FnMut(&SegmentReport, &Plan)) {
        if self.segments.is_empty() {
            self.first_segment_ms = report.ready_ms;
        }
        on_segment(&report, &plan);
        self.segments.push(report);
        match &mut self.plan {
            Some(p) => {
                let _ = p.append(plan);
            }
            None => self.plan = Some(plan),
        }
    }

    /// Nothing planned yet, with `status`.
    pub(crate) fn empty(status: PlanStatus) -> Self {
        Self {
            status,
            plan: None,
            segments: Vec::new(),
            searches: 0,
            deviations: 0,
            rescues: 0,
            fallbacks: 0,
            contact_changes: 0,
            graph_size: 0,
            first_segment_ms: 0.0,
            total_ms: 0.0,
        }
    }
}

/// Landing slots a lone pusher's brake tries, best first (`Planner::glide_and_brake`).
const BRAKE_SLOTS: usize = 3;

/// How far (°) a lone pusher's plan may turn the object beyond the orientations between the
/// start and the goal of its leg. A push off the centre turns what it moves, so a lone pusher
/// needs more room than the corridor's 30° (`Corridor::for_radius`): at 30° every direct plan
/// of dyadic_push_2m was refused, and the two legs along the box's axes taken instead executed
/// 54 cm and 160° off; at 45° the direct plan executes to 0.1 cm and 1.2°.
const LONE_TURN_MARGIN: f64 = 45.0;

/// Largest curvature, times the boundary's largest radius, of the stretch of boundary a
/// landing is kept on ([`face_around`]): a flat face is 0–1, a circle 1, the rounded corners of
/// the catalogue's rectangles 4–6.
pub(crate) const FACE_CURVATURE: f64 = 2.0;

/// The stretch of boundary round `landing` (rad, object frame) where `κ r̄ ≤` [`FACE_CURVATURE`],
/// up to 90° either way: the face a landing aims for, off the rounded corners. Executed, a hand
/// held alone on a corner slides off it as its force falls (dyadic_box_rotate_180/rotate_330,
/// docs/sim.md). `None` when the landing itself is on a corner.
pub(crate) fn face_around(spline: &PolarSpline, landing: f64) -> Option<[f64; 2]> {
    let r_bar = spline.max_radius();
    let flat = |beta: f64| spline.curvature(beta) * r_bar <= FACE_CURVATURE;
    if !flat(landing) {
        return None;
    }
    let step = 0.5f64.to_radians();
    let reach = |sign: f64| {
        let mut d = 0.0;
        while d < FRAC_PI_2 && flat(landing + sign * (d + step)) {
            d += step;
        }
        d
    };
    let (below, above) = (reach(-1.0), reach(1.0));
    (below + above > 0.0).then_some([landing - below, landing + above])
}

/// Landing slots tried when a landing ends where the hands cannot hold the object
/// (`Planner::land_where_held`).
const LANDING_REPAIRS: usize = 4;

/// Most segments added at the end of a path towards a goal it stopped short of.
const MAX_SETTLES: usize = 12;

/// A step of the inner level: one HOLM segment.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Move {
    /// Both hands hold; turn to orientation index `to`.
    Rotate { to: i32 },
    /// `side` lets go.
    Release { side: Side },
    /// `side` lands on `slot`, going counter-clockwise or not.
    Land { side: Side, slot: u16, ccw: bool },
    /// `side` lands on `slot` while the other hand lets go (`Sw2Cnt&Cnt2Sw`).
    Handover { side: Side, slot: u16, ccw: bool },
}

impl Move {
    /// Whether the move ends or continues a regrasp begun before it (nothing to take back or
    /// exclude at it alone: the hand is already off).
    fn in_flight(self) -> bool {
        matches!(self, Move::Land { .. } | Move::Handover { .. })
    }
}

/// The discrete path as inner-level moves, each with the node it leads to (for the last move
/// of a transition) and the transition it serves.
fn moves(
    nodes: &[DiscreteState],
    edges: &[Transition],
    space: &StateSpace,
) -> Vec<(Move, Option<DiscreteState>, (DiscreteState, Transition))> {
    let mut out: Vec<(Move, Option<DiscreteState>, (DiscreteState, Transition))> = Vec::new();
    for (i, e) in edges.iter().enumerate() {
        let (from, to) = (nodes[i], nodes[i + 1]);
        match *e {
            Transition::Rotate { .. } => {
                // Consecutive rotations are one segment.
                if let Some((Move::Rotate { to: last }, reached, _)) = out.last_mut()
                    && reached.is_some_and(|r| r == from)
                {
                    *last = to.phi;
                    *reached = Some(to);
                    continue;
                }
                out.push((Move::Rotate { to: to.phi }, Some(to), (from, *e)));
            }
            Transition::Regrasp { side, from: a, to: b } => {
                let other = (space.sides().len() == 2).then(|| from.slot(side.other()));
                let ccw = space.regrasp_way(a, b, other).is_none_or(|(_, ccw)| ccw);
                out.push((Move::Release { side }, None, (from, *e)));
                out.push((Move::Land { side, slot: b, ccw }, Some(to), (from, *e)));
            }
            Transition::RegraspBoth { first, left, right } => {
                let second = first.other();
                let target = |side: Side| if side == Side::Left { left } else { right };
                // The first flies past the other's old slot, the second past the first's new one.
                let ccw_first = space
                    .regrasp_way(from.slot(first), target(first), Some(from.slot(second)))
                    .is_none_or(|(_, ccw)| ccw);
                let ccw_second = space
                    .regrasp_way(from.slot(second), target(second), Some(target(first)))
                    .is_none_or(|(_, ccw)| ccw);
                out.push((Move::Release { side: first }, None, (from, *e)));
                out.push((Move::Handover { side: first, slot: target(first), ccw: ccw_first }, None, (from, *e)));
                out.push((Move::Land { side: second, slot: target(second), ccw: ccw_second }, Some(to), (from, *e)));
            }
        }
    }
    out
}

/// The unit direction an object in `state` comes to `goal` from: its velocity where it moves
/// (faster than 5 cm/s, and then `true`), the way to the goal where it is at rest.
fn arrival(state: &State, goal: Pose) -> (Vec2, bool) {
    let (pose, v) = (state.pose, state.velocity);
    let moving = v.x.hypot(v.z) > 0.05;
    let way = if moving { Vec2::new(v.x, v.z) } else { Vec2::new(goal.x - pose.x, goal.z - pose.z) };
    (way.scale(way.norm().max(1e-9).recip()), moving)
}

/// A space with some edges excluded: the outer level's alternative structures.
struct Excluding<'a> {
    space: &'a StateSpace,
    excluded: &'a HashSet<(DiscreteState, Transition)>,
    /// Nodes whose grasp did not close in on the goal: no goal even at the goal's cell.
    stalled: &'a HashSet<DiscreteState>,
}

impl SearchProblem for Excluding<'_> {
    type Node = DiscreteState;
    type Edge = Transition;
    fn successors(&self, n: &DiscreteState, out: &mut Vec<(DiscreteState, Transition, f64)>) {
        self.space.successors(n, out);
        out.retain(|(_, e, _)| !self.excluded.contains(&(*n, *e)));
    }
    fn is_goal(&self, n: &DiscreteState) -> bool {
        self.space.is_goal(n) && !self.stalled.contains(n)
    }
    fn heuristic(&self, n: &DiscreteState) -> f64 {
        self.space.heuristic(n)
    }
}

/// The state before a transition, to take it back.
#[derive(Clone)]
struct Snapshot {
    /// The plan so far.
    plan: Option<Plan>,
    /// Where the robot is.
    start: SegmentStart,
    /// Segments and contact changes so far.
    segments: usize,
    contact_changes: usize,
    /// The discrete node.
    node: DiscreteState,
}

impl Snapshot {
    fn take(outcome: &PlanOutcome, current: &SegmentStart, node: DiscreteState) -> Self {
        Self {
            plan: outcome.plan.clone(),
            start: current.clone(),
            segments: outcome.segments.len(),
            contact_changes: outcome.contact_changes,
            node,
        }
    }

    /// Puts the plan and the robot back; the node to search from.
    fn restore(self, outcome: &mut PlanOutcome, current: &mut SegmentStart) -> DiscreteState {
        outcome.plan = self.plan;
        outcome.segments.truncate(self.segments);
        outcome.contact_changes = self.contact_changes;
        *current = self.start;
        self.node
    }
}

/// What a segment aims for.
#[derive(Clone, Copy, Debug)]
struct Aim {
    /// The last move of the path: its goal is the leg's goal itself.
    last: bool,
    /// Moves left on the path, this one included (the translation is shared among them).
    remaining: usize,
    /// Task time at the segment's start (s).
    t0: f64,
    /// The leg's goal.
    target: Pose,
    /// The goal as a constraint rather than in the cost.
    exact: bool,
    /// Longest the segment may take (s).
    budget: f64,
}

/// A segment solved ahead of its taking into the plan (a lone pusher's brake).
struct Solo {
    name: SegmentKind,
    label: String,
    result: SolveResult,
    plan: Plan,
    end: SegmentStart,
    exact_goal: bool,
}

/// An inner-level solve: the segment's name and solution, or why there is none.
type Solved = Result<(SegmentKind, SegmentSolution), String>;

/// The bilevel planner for one task.
pub struct Planner<'a> {
    task: &'a Task,
    settings: PlannerSettings,
    space: StateSpace,
}

impl<'a> Planner<'a> {
    /// A planner for `task` (two hands, or one, with start contacts).
    pub fn new(task: &'a Task, settings: PlannerSettings) -> Result<Self, PlannerError> {
        let space = StateSpace::new(task, settings.grid)?;
        for &side in space.sides() {
            if !task.start_contacts.iter().any(|c| c.side == side) {
                return Err(PlannerError::Start(format!("the {side} hand has no start contact")));
            }
        }
        Ok(Self { task, settings, space })
    }

    /// The state space.
    pub fn space(&self) -> &StateSpace {
        &self.space
    }

    /// The task's start as a segment start.
    pub fn start(&self) -> SegmentStart {
        let beta = |side| self.task.start_contacts.iter().find(|c| c.side == side).map_or(0.0, |c| c.beta);
        SegmentStart {
            state: self.task.start,
            end_effectors: self
                .space
                .sides()
                .iter()
                .map(|&side| EndEffectorStart::Contact { beta: beta(side) })
                .collect(),
        }
    }

    fn node_of(&self, s: &SegmentStart) -> Option<DiscreteState> {
        let betas: Option<Vec<f64>> = s
            .end_effectors
            .iter()
            .map(|e| match *e {
                EndEffectorStart::Contact { beta } => Some(beta),
                EndEffectorStart::Free { .. } => None,
            })
            .collect();
        Some(self.space.state_of(s.state.pose.phi, &betas?))
    }

    /// Whether two hands where `at` has them can carry the object's weight there
    /// ([`StateSpace::carries`]); false with a hand off.
    pub(crate) fn carries(&self, at: &SegmentStart) -> bool {
        match at.end_effectors.as_slice() {
            [l, r] => self
                .contact_of(l)
                .zip(self.contact_of(r))
                .is_some_and(|(l, r)| self.space.carries(at.state.pose.phi, [l, r])),
            _ => false,
        }
    }

    /// Where a hand holding the object touches it (object frame); `None` for a free hand.
    fn contact_of(&self, e: &EndEffectorStart) -> Option<Contact> {
        match *e {
            EndEffectorStart::Contact { beta } => {
                let b = self.task.object.shape.spline().boundary(beta);
                Some(Contact { point: b.point, normal: b.normal })
            }
            EndEffectorStart::Free { .. } => None,
        }
    }

    /// Index of `side`'s hand among the end-effectors.
    fn index_of(&self, side: Side) -> usize {
        self.space.sides().iter().position(|&s| s == side).unwrap_or(0)
    }

    /// Plans the task to its (first) goal from its start, calling `on_segment` with each
    /// segment's report and plan as soon as it is ready (the receding horizon: the caller may
    /// start executing the first one).
    pub fn plan(&self, on_segment: &mut dyn FnMut(&SegmentReport, &Plan)) -> PlanOutcome {
        self.plan_from(&self.start(), 0.0, self.task.goal.pose, on_segment)
    }

    /// Plans from `start` at task time `t0` (the partner's parameters are those in force from
    /// then on) to `goal` (`bilevel/leg.rs`: the searches, the moves solved in turn, and what
    /// happens when the inner level goes elsewhere).
    pub fn plan_from(
        &self,
        start: &SegmentStart,
        t0: f64,
        goal: Pose,
        on_segment: &mut dyn FnMut(&SegmentReport, &Plan),
    ) -> PlanOutcome {
        let Some(node) = self.node_of(start) else {
            return PlanOutcome::empty(PlanStatus::Infeasible("the start has a free hand".into()));
        };
        leg::Leg::new(self, start, node, t0, goal, on_segment).run()
    }

    /// A lone pusher's way to `goal` from `current` (one hand, which can only push, so it
    /// cannot stop the object from behind): straight to the goal ([`Self::push_leg`]), or, if
    /// that cannot be solved, along the object's own axes one after the other (a push through
    /// the centre goes along a face's normal; a box cannot be pushed diagonally from one face).
    fn push_and_brake(&self, current: &SegmentStart, t0: f64, goal: Pose, way_from: Pose) -> Option<Vec<Solo>> {
        if let Some(leg) = self.push_leg(current, t0, goal, way_from) {
            return Some(leg);
        }
        let pose = current.state.pose;
        let d = Vec2::new(goal.x - pose.x, goal.z - pose.z);
        for axis in [Vec2::polar(pose.phi), Vec2::polar(pose.phi).perp()] {
            let along = axis.scale(d.dot(axis));
            if along.norm() < 0.02 || (d - along).norm() < 0.02 {
                continue;
            }
            let corner = Pose::new(pose.x + along.x, pose.z + along.z, goal.phi);
            let Some(mut first) = self.push_leg(current, t0, corner, way_from) else { continue };
            let end = first.last().map(|s| s.end.clone())?;
            let t = t0 + first.iter().map(|s| s.plan.span().map_or(0.0, |(a, b)| b - a)).sum::<f64>();
            if let Some(second) = self.push_leg(&end, t, goal, way_from) {
                first.extend(second);
                return Some(first);
            }
        }
        None
    }

    /// One leg of a lone pusher's way, from `current` to `goal` at rest ([`Self::glide_and_brake`]);
    /// if that cannot be solved and the hand's slot cannot push along the way, from a regrasp
    /// to the slot that pushes best (the object at rest meanwhile).
    fn push_leg(&self, current: &SegmentStart, t0: f64, goal: Pose, way_from: Pose) -> Option<Vec<Solo>> {
        if let Some(brake) = self.glide_and_brake(current, t0, goal, way_from) {
            return Some(vec![brake]);
        }
        let &[side] = self.space.sides() else { return None };
        let EndEffectorStart::Contact { beta } = current.end_effectors[0] else { return None };
        let pose = current.state.pose;
        let (way, moving) = arrival(&current.state, goal);
        let cone = (self.task.object.friction * (1.0 - self.settings.transcription.friction_margin)).atan();
        let pushes = |slot: u16| self.pushes_along(slot, pose.phi, way);
        let from = self.space.slot_of(beta);
        if moving || pushes(from) >= cone.cos() {
            return None;
        }
        let best = (0..self.space.settings().slots as u16).max_by(|&a, &b| pushes(a).total_cmp(&pushes(b)))?;
        let ccw = self.space.regrasp_way(from, best, None).is_none_or(|(_, ccw)| ccw);
        let mut segments = Vec::new();
        let (mut start, mut t) = (current.clone(), t0);
        // The regrasp keeps the object where it is.
        let stay = Aim { last: false, remaining: 1, t0, target: pose, exact: false, budget: 2.0 };
        for step in [Move::Release { side }, Move::Land { side, slot: best, ccw }] {
            let (_, label, solved) = self.solve_step(&start, step, Aim { t0: t, ..stay }, way_from);
            let (name, solution) = solved.ok()?;
            let (plan, end) = (solution.plan?, solution.end?);
            if !self.turns_within(&plan, pose.phi, pose.phi) {
                return None;
            }
            t += plan.span().map_or(0.0, |(a, b)| b - a);
            segments.push(Solo { name, label, result: solution.result, plan, end: end.clone(), exact_goal: false });
            start = end;
        }
        segments.push(self.glide_and_brake(&start, t, goal, way_from)?);
        Some(segments)
    }

    /// How well `slot` pushes along `dir` at orientation `phi`: its inward normal along it, less
    /// its lever about the centre (the turn the push would give).
    fn pushes_along(&self, slot: u16, phi: f64, dir: Vec2) -> f64 {
        let spline = self.task.object.shape.spline();
        let b = spline.boundary(self.space.slot_angle(slot));
        -b.normal.rotated(phi).dot(dir) - 0.5 * b.point.cross(b.normal).abs() / spline.max_radius()
    }

    /// One segment from `start` to `goal` at rest in which a lone pusher pushes, lets go while
    /// the object glides on and flies round, and lands where it can stop the object, on the
    /// goal exactly (`Cnt2Sw2Cnt`; with a second landing, `Cnt2Sw2Cnt2Sw2Cnt`, where one push
    /// cannot also turn it). The landing slots tried, best first, are those whose push most
    /// opposes the way the object arrives and passes nearest the centre.
    fn glide_and_brake(&self, start: &SegmentStart, t: f64, goal: Pose, way_from: Pose) -> Option<Solo> {
        let &[side] = self.space.sides() else { return None };
        let EndEffectorStart::Contact { beta } = start.end_effectors[0] else { return None };
        let pose = start.state.pose;
        let (way, _) = arrival(&start.state, goal);
        let from = self.space.slot_of(beta);
        let brakes = |slot: u16| self.pushes_along(slot, goal.phi, -way);
        let mut slots: Vec<u16> = (0..self.space.settings().slots as u16).filter(|&s| s != from).collect();
        slots.sort_by(|&a, &b| brakes(b).total_cmp(&brakes(a)));
        let budget = self.task.time.max_total - t;
        // The calmest of the candidates that solve: the least peak speed of the object's
        // points (a partner carries at walking pace; an impedance controller tracks slow
        // motion, and a hand lands on a slow object where it was planned to).
        let radius = self.task.object.shape.spline().max_radius();
        let peak_speed = |plan: &Plan| {
            plan.knots
                .iter()
                .map(|k| k.velocity.x.hypot(k.velocity.z) + radius * k.velocity.phi.abs())
                .fold(0.0, f64::max)
        };
        let mut best: Option<(f64, Solo)> = None;
        for (landings, &slot) in [1, 2].into_iter().flat_map(|n| slots.iter().take(BRAKE_SLOTS).map(move |s| (n, s))) {
            let ccw = self.space.regrasp_way(from, slot, None).is_none_or(|(_, ccw)| ccw);
            let aim = Aim { last: true, remaining: 1, t0: t, target: goal, exact: true, budget };
            let (mut spec, _) = self.spec_for(start, Move::Land { side, slot, ccw }, aim);
            spec.structure.rows[0].in_contact =
                std::iter::once(true).chain((0..landings).flat_map(|_| [false, true])).collect();
            // The goal in the cost first (exactly from a quintic seed it rarely converges), then
            // at rest (the velocity weighted a hundred times), then exactly, each from the last.
            spec.goal.as_constraint = false;
            let way = [way_from, goal];
            let solved = self.solve_spec(&spec, way, &Seed::Quintic, |_| ()).and_then(|(_, near)| {
                let still = |o: &mut TranscriptionOptions| o.weights.goal_velocity *= 100.0;
                let (_, still) = self.solve_spec(&spec, way, &Seed::Vector(near.result.x), still)?;
                let mut exact = spec.clone();
                exact.goal.as_constraint = true;
                self.solve_spec(&exact, way, &Seed::Vector(still.result.x), |_| ())
            });
            if let Ok((_, solution)) = solved
                && let (Some(mut plan), Some(end)) = (solution.plan, solution.end)
                && self.turns_within(&plan, pose.phi, goal.phi)
            {
                // Named by its phases (a whole-path segment to the transcription).
                let name = SegmentKind::Brake { landings };
                for segment in &mut plan.segments {
                    segment.primitive = name;
                }
                let label = format!(
                    "{side} hand pushes, lets go and lands on slot {slot} ({:.1}°) to stop the object{}",
                    self.space.slot_angle(slot).to_degrees(),
                    if landings > 1 { ", landing once more on the way" } else { "" }
                );
                let speed = peak_speed(&plan);
                if best.as_ref().is_none_or(|(b, _)| speed < *b) {
                    best = Some((speed, Solo { name, label, result: solution.result, plan, end, exact_goal: true }));
                }
            }
        }
        best.map(|(_, solo)| solo)
    }

    /// Whether the object in `plan` turns no further than [`LONE_TURN_MARGIN`] beyond the
    /// orientations between `from` and `to` (a push that spins the object round and back is
    /// no way to move it with a person, and tracks badly: the landing slots after it are tried
    /// instead).
    fn turns_within(&self, plan: &Plan, from: f64, to: f64) -> bool {
        let margin = LONE_TURN_MARGIN.to_radians();
        let (lo, hi) = (from.min(to) - margin, from.max(to) + margin);
        plan.knots.iter().all(|k| (lo..=hi).contains(&k.pose.phi))
    }

    /// `first`, the inner level's solve of the landing `step` from `current`, or, if the
    /// partner turned the object while the hand was off and the search cannot go on from where
    /// it landed (no path from that node, or at the goal's orientation with hands that cannot
    /// carry the object), the same flight landed on the slots nearest its own that carry the
    /// object with the other hand where it is, at the orientation it reached
    /// ([`LANDING_REPAIRS`] of them tried). Under a partner's torque that one hand cannot hold, a regrasp turns
    /// the object on towards the partner's goal whatever the plan does
    /// (dyadic_box_rotate_180/rotate_330: 11.5 N·m at the start, at most about 3.6 N·m held
    /// by one hand under the object's far corner): what the landing chooses is where to hold
    /// it when it gets there.
    fn land_where_held(
        &self,
        search: &Excluding,
        current: &SegmentStart,
        step: Move,
        aim: Aim,
        way_from: Pose,
        first: (SegmentSpec, String, Solved),
    ) -> (SegmentSpec, String, Solved) {
        let (Move::Land { side, ccw, .. } | Move::Handover { side, ccw, .. }) = step else { return first };
        if self.space.sides().len() != 2 {
            return first;
        }
        // Where the search cannot go on from: a node it finds no way from, or the goal's cell
        // with hands (where they really are, not their slots) that cannot carry the object.
        let dead_end = |end: &SegmentStart| {
            let Some(r) = self.node_of(end) else { return true };
            (r.phi == search.space.goal_phi() && !self.carries(end))
                || !matches!(astar(search, r, self.settings.limits).outcome, SearchOutcome::Found { .. })
        };
        let Some(end) = first.2.as_ref().ok().and_then(|(_, solution)| solution.end.as_ref()) else { return first };
        let Some(reached) = self.node_of(end) else { return first };
        let phi = end.state.pose.phi;
        if !dead_end(end) {
            return first;
        }
        let n = self.space.settings().slots as u16;
        let e = self.index_of(side);
        let from = self.space.slot_of(match current.end_effectors[e] {
            EndEffectorStart::Free { beta, .. } | EndEffectorStart::Contact { beta } => beta,
        });
        let other = matches!(step, Move::Land { .. }).then(|| reached.slot(side.other()));
        let aimed = reached.slot(side);
        // Slots that carry the object with the other hand where it really is.
        let holding = self.contact_of(&end.end_effectors[1 - e]);
        let mut slots: Vec<u16> = (0..n)
            .filter(|&s| {
                let landed = self.space.slot_contact(s);
                let pair = if side == Side::Left { landed.zip(holding) } else { holding.zip(landed) };
                pair.is_some_and(|(l, r)| self.space.carries(phi, [l, r]))
            })
            .collect();
        let apart = |s: u16| (s + n - aimed).min(aimed + n - s) % n;
        slots.sort_by_key(|&s| apart(s));
        for slot in slots.into_iter().take(LANDING_REPAIRS) {
            let ccw = self.space.regrasp_way(from, slot, other).map_or(ccw, |(_, ccw)| ccw);
            let landing = match step {
                Move::Land { .. } => Move::Land { side, slot, ccw },
                _ => Move::Handover { side, slot, ccw },
            };
            let (mut spec, label) = self.spec_for(current, landing, aim);
            // Where the partner takes the object, not where it was; and on the slot, within half
            // a slot's width of it (on its way there the hand passes slots that do not carry).
            spec.goal.pose.phi = phi;
            if let Some(target) = spec.contact_targets[e] {
                let half = 0.5 * TAU / n as f64;
                let [lo, hi] = spec.contact_windows[e].unwrap_or([target - half, target + half]);
                spec.contact_windows[e] = Some([lo.max(target - half), hi.min(target + half)]);
            }
            let solved = self.solve_spec(&spec, [way_from, aim.target], &Seed::Quintic, |_| ());
            let holds = solved.as_ref().is_ok_and(|(_, solution)| {
                solution.plan.is_some() && solution.end.as_ref().is_some_and(|end| !dead_end(end))
            });
            if holds {
                return (spec, format!("{label}, where the partner turned the object"), solved);
            }
        }
        first
    }

    /// The inner level's solve of `spec` (the corridor, if any, along `way`: from where the
    /// plan started to the goal of its leg).
    fn solve_spec(
        &self,
        spec: &SegmentSpec,
        way: [Pose; 2],
        seed: &Seed,
        adjust: impl FnOnce(&mut TranscriptionOptions),
    ) -> Solved {
        let mut options = self.settings.transcription.clone();
        if options.object_corridor.is_some() {
            options.corridor_way = Some([way[0].to_array(), way[1].to_array()]);
        }
        adjust(&mut options);
        Segment::new(spec.clone(), options).map_err(|e| e.to_string()).and_then(|segment| {
            let solution = segment.solve(seed, &self.settings.solver).map_err(|e| e.to_string())?;
            Ok((segment.kind(), solution))
        })
    }

    /// The inner level's solve of `step` from `current` (the corridor, if any, along the way
    /// from `way_from` to the leg's goal): the segment's spec, its label and the solution.
    fn solve_step(
        &self,
        current: &SegmentStart,
        step: Move,
        aim: Aim,
        way_from: Pose,
    ) -> (SegmentSpec, String, Solved) {
        let (spec, label) = self.spec_for(current, step, aim);
        let solved = self.solve_spec(&spec, [way_from, aim.target], &Seed::Quintic, |_| ());
        (spec, label, solved)
    }

    /// The segment for `step` from `current`: structure, goal, contact target; and a label.
    fn spec_for(&self, current: &SegmentStart, step: Move, aim: Aim) -> (SegmentSpec, String) {
        let Aim { last, remaining, t0, target, exact, budget } = aim;
        let task = self.task;
        let row =
            |side: Side, in_contact: [bool; 2]| StructureRow { end_effector: side, in_contact: in_contact.to_vec() };
        let pose = current.state.pose;
        // Translation is not in the graph: spread what is left of it over the remaining moves.
        let share = 1.0 / remaining.max(1) as f64;
        let towards = Pose::new(pose.x + (target.x - pose.x) * share, pose.z + (target.z - pose.z) * share, pose.phi);
        let sides = self.space.sides();
        let mut targets = vec![None; sides.len()];
        let mut windows = vec![None; sides.len()];
        let (structure, goal, label) = match step {
            Move::Rotate { to } => {
                let phi = if last { target.phi } else { to as f64 * self.space.step() };
                let goal = if last { target } else { Pose { phi, ..towards } };
                (
                    Structure { rows: sides.iter().map(|&s| row(s, [true, true])).collect() },
                    goal,
                    format!("rotate to {:.0}°", phi.to_degrees()),
                )
            }
            Move::Release { side } => {
                let rows =
                    sides.iter().map(|&s| row(s, if s == side { [true, false] } else { [true, true] })).collect();
                (Structure { rows }, towards, format!("{side} hand lets go"))
            }
            Move::Land { side, slot, ccw } | Move::Handover { side, slot, ccw } => {
                // The other hand keeps holding, or lets go as this one lands.
                let other = if matches!(step, Move::Handover { .. }) { [true, false] } else { [true, true] };
                let rows = sides.iter().map(|&s| row(s, if s == side { [false, true] } else { other })).collect();
                let from = match current.end_effectors[self.index_of(side)] {
                    EndEffectorStart::Free { beta, .. } | EndEffectorStart::Contact { beta } => beta,
                };
                let landing = self.space.slot_angle(slot);
                // The landing on the side of the way the hand goes round.
                let landing =
                    if ccw { from + (landing - from).rem_euclid(TAU) } else { from - (from - landing).rem_euclid(TAU) };
                targets[self.index_of(side)] = Some(landing);
                // Kept off the corners where the hand will hold the object with the other off
                // it (two hands); a lone pusher's hand only pushes, and lands where it must.
                if sides.len() == 2 {
                    windows[self.index_of(side)] = face_around(self.task.object.shape.spline(), landing);
                }
                let then = if matches!(step, Move::Handover { .. }) { ", the other lets go" } else { "" };
                (
                    Structure { rows },
                    // A landing on the goal (a lone pusher's brake) ends on all of it.
                    if exact { target } else { towards },
                    format!(
                        "{side} hand lands on slot {slot} ({:.1}°){then}",
                        self.space.slot_angle(slot).to_degrees()
                    ),
                )
            }
        };
        let spec = SegmentSpec {
            task: task.full_name(),
            object: task.object.clone(),
            gravity: task.gravity.acceleration(),
            partner: task.partner_at(t0).copied(),
            workspace: task.agent.workspace,
            free_margin: task.agent.free_margin,
            max_force: task.agent.max_force(),
            sides: sides.to_vec(),
            structure,
            time: dcm_core::TimeBounds { max_total: budget.min(task.time.max_total), ..task.time },
            start: current.clone(),
            goal: Goal { pose: goal, velocity: Twist::default(), as_constraint: exact },
            contact_targets: targets,
            contact_windows: windows,
        };
        (spec, label)
    }

    /// The outer level's interpolated trajectory for `step` (fifth-order in time, no forces):
    /// a plan marked as a fallback, and where it ends.
    fn fallback(&self, current: &SegmentStart, spec: &SegmentSpec, reason: &str) -> (Plan, SegmentStart) {
        let spline = self.task.object.shape.spline();
        let (a, b) = (current.state.pose, spec.goal.pose);
        // A second, or what the time bound leaves this segment.
        let duration = spec.time.max_total.min(1.0);
        let n = 12;
        let quintic = |s: f64| s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        // Each hand's contact in the segment's two phases: holding, lifting off or landing.
        let rows: Vec<[bool; 2]> =
            spec.structure.rows.iter().map(|r| [r.in_contact[0], r.in_contact[r.in_contact.len() - 1]]).collect();
        let polar = |e: usize| match current.end_effectors[e] {
            EndEffectorStart::Contact { beta } => (beta, spline.radius(beta)),
            EndEffectorStart::Free { beta, rho } => (beta, rho),
        };
        let mut knots = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let s = quintic(i as f64 / n as f64);
            let pose = Pose::new(a.x + s * (b.x - a.x), a.z + s * (b.z - a.z), a.phi + s * (b.phi - a.phi));
            let end_effectors = (0..rows.len())
                .map(|e| {
                    let (beta0, rho0) = polar(e);
                    let (beta, rho, in_contact) = match rows[e] {
                        [true, false] => (beta0, spline.radius(beta0) + self.task.agent.free_margin * 2.0 * s, i == 0),
                        [false, true] => {
                            let target = spec.contact_targets.get(e).copied().flatten().unwrap_or(beta0);
                            let beta = beta0 + s * (target - beta0);
                            let lift = (1.0 - s) * (rho0 - spline.radius(beta0)).max(0.0);
                            (beta, spline.radius(beta) + lift, i == n)
                        }
                        _ => (beta0, rho0, true),
                    };
                    let local = Vec2::polar(beta).scale(rho);
                    EndEffectorKnot {
                        position: Vec2::new(pose.x, pose.z) + local.rotated(pose.phi),
                        in_contact,
                        contact_angle: in_contact.then_some(beta),
                        force: Vec2::default(),
                        stiffness: None,
                        damping: None,
                        polar_rates: None,
                    }
                })
                .collect();
            knots.push(Knot { t: duration * i as f64 / n as f64, pose, velocity: Twist::default(), end_effectors });
        }
        let end_ees: Vec<EndEffectorStart> = (0..rows.len())
            .map(|e| {
                let k = &knots[n].end_effectors[e];
                let q = b.to_object_frame(k.position);
                if k.in_contact {
                    EndEffectorStart::Contact { beta: k.contact_angle.unwrap_or(q.z.atan2(q.x)) }
                } else {
                    EndEffectorStart::Free { beta: q.z.atan2(q.x), rho: q.norm() }
                }
            })
            .collect();
        let plan = Plan {
            format_version: dcm_core::plan::PLAN_FORMAT_VERSION,
            task: spec.task.clone(),
            object: self.task.object.fingerprint(),
            end_effectors: spec.sides.clone(),
            knots,
            phases: vec![PhaseTiming { start: 0.0, duration, in_contact: rows.iter().map(|r| r[0] && r[1]).collect() }],
            structure: Structure {
                rows: spec
                    .structure
                    .rows
                    .iter()
                    .map(|r| StructureRow {
                        end_effector: r.end_effector,
                        in_contact: vec![r.in_contact[0] && r.in_contact[1]],
                    })
                    .collect(),
            },
            segments: vec![PlanSegment {
                primitive: SegmentKind::of_structure(&spec.structure),
                start: 0.0,
                end: duration,
                origin: SegmentOrigin::Fallback { reason: reason.to_string(), stats: None },
            }],
        };
        (plan, SegmentStart { state: State { pose: b, velocity: Twist::default() }, end_effectors: end_ees })
    }
}
