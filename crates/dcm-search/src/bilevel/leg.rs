//! One leg of the bilevel planner: from a start to a goal, search the structure of the motion
//! (A*), solve its moves one segment at a time, and search again where the inner level takes
//! the object somewhere else, fails, or stops short ([`Planner::plan_from`]).
//!
//! A [`Leg`] holds what the searches share: the plan so far, where the robot is, the transitions
//! excluded and taken. Each step of the loop says with a [`Flow`] whether the leg goes on with
//! the path, searches again, or stops.

use std::collections::HashSet;
use std::time::Instant;

use dcm_core::transcription::{Seed, SegmentStart};
use dcm_core::{Plan, Pose};

use super::*;

/// What a step of the leg says happens next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Flow {
    /// On with the current path.
    Next,
    /// Search again from the leg's node.
    Search,
    /// The leg is over (its outcome's status says why, or it reached its goal).
    Stop,
}

/// A move of the path, with the node its transition aims at (after its last move) and the edge.
type Step = (Move, Option<DiscreteState>, (DiscreteState, Transition));

pub(super) struct Leg<'p, 'c> {
    planner: &'p Planner<'p>,
    /// Where the leg started (its pose is where the way to the goal starts).
    start: &'p SegmentStart,
    t0: f64,
    goal: Pose,
    space: StateSpace,
    on_segment: &'c mut dyn FnMut(&SegmentReport, &Plan),
    started: Instant,
    outcome: PlanOutcome,
    current: SegmentStart,
    node: DiscreteState,
    excluded: HashSet<(DiscreteState, Transition)>,
    stalled: HashSet<DiscreteState>,
    /// Where deviations have taken the plan.
    arrivals: HashSet<DiscreteState>,
    /// The transitions planned so far, each with the state before it: where the search goes
    /// back to when it is stuck where the inner level took it.
    taken: Vec<(Snapshot, (DiscreteState, Transition))>,
    /// Segments added at the end while the plan closes in on the goal, and how far it was.
    settles: usize,
    last_miss: f64,
    /// A lone pusher (its push and brake are tried first, and again where a path stops short),
    /// and how often they were.
    lone: bool,
    brakes: usize,
}

impl<'p, 'c> Leg<'p, 'c> {
    /// The leg from `start` (at node `node`) at task time `t0` to `goal`.
    pub fn new(
        planner: &'p Planner<'p>,
        start: &'p SegmentStart,
        node: DiscreteState,
        t0: f64,
        goal: Pose,
        on_segment: &'c mut dyn FnMut(&SegmentReport, &Plan),
    ) -> Self {
        let mut space = planner.space.clone();
        space.set_goal(goal.phi);
        // On a table, and unless the partner's springs hold the goal along both directions of
        // the plane: they brake the object then, and the hand turns it and helps.
        let partner_holds = planner.task.partner_at(t0).is_some_and(|p| {
            (0..2).all(|d| p.stiffness[d] > 0.0 && p.damping[d] > 0.0)
                && (p.goal.x - goal.x).hypot(p.goal.z - goal.z) < 0.02
        });
        let lone = planner.space.sides().len() == 1 && planner.task.gravity.acceleration() == 0.0 && !partner_holds;
        Self {
            planner,
            start,
            t0,
            goal,
            space,
            on_segment,
            started: Instant::now(),
            outcome: PlanOutcome::empty(PlanStatus::Ok),
            current: start.clone(),
            node,
            excluded: HashSet::new(),
            stalled: HashSet::new(),
            arrivals: HashSet::new(),
            taken: Vec::new(),
            settles: 0,
            last_miss: f64::INFINITY,
            lone,
            brakes: 0,
        }
    }

    fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64() * 1e3
    }

    /// Task time at the end of what is planned so far.
    fn planned_until(&self) -> f64 {
        self.t0 + self.outcome.plan.as_ref().and_then(Plan::span).map_or(0.0, |(_, end)| end)
    }

    fn search_space(&self) -> Excluding<'_> {
        Excluding { space: &self.space, excluded: &self.excluded, stalled: &self.stalled }
    }

    /// Whether a path is found from `from` with what is excluded now.
    fn onward(&self, from: DiscreteState) -> bool {
        matches!(astar(&self.search_space(), from, self.planner.settings.limits).outcome, SearchOutcome::Found { .. })
    }

    /// Searches, follows the path, and settles, until the leg is over; its outcome.
    pub fn run(mut self) -> PlanOutcome {
        loop {
            if let Some(stopped) = self.planner.settings.stop.reason() {
                self.outcome.status = stopped;
                break;
            }
            if self.lone && self.brakes == 0 {
                self.brakes += 1;
                if self.brake() {
                    break;
                }
            }
            let steps = match self.search() {
                Ok(steps) => steps,
                Err(Flow::Search) => continue,
                Err(_) => break,
            };
            match self.follow(steps) {
                Flow::Search => continue,
                Flow::Stop => break,
                Flow::Next => {}
            }
            if self.settle() != Flow::Search {
                break;
            }
        }
        self.finish()
    }

    /// A lone pusher's push and brake from where it is; whether they were planned.
    fn brake(&mut self) -> bool {
        let planned_until = self.planned_until();
        let planner = self.planner;
        let Some(segments) = planner.push_and_brake(&self.current, planned_until, self.goal, self.start.state.pose)
        else {
            return false;
        };
        for Solo { name, label, result, plan, end, exact_goal } in segments {
            let report = SegmentReport::solved(
                self.outcome.segments.len(),
                name,
                label,
                &result,
                &plan,
                exact_goal,
                self.elapsed(),
            );
            self.outcome.contact_changes += report.landings();
            self.outcome.take(report, plan, self.on_segment);
            self.current = end;
        }
        true
    }

    /// One search from the leg's node: the path's moves, or how the leg goes on without one
    /// (`Search` after taking a transition back, `Stop` when nothing reaches the goal).
    fn search(&mut self) -> Result<Vec<Step>, Flow> {
        let settings = &self.planner.settings;
        if self.outcome.searches >= settings.max_searches {
            let why = format!("gave up after {} searches without reaching the goal", self.outcome.searches);
            // What was planned stands, and says how far it got.
            let (end, goal) = (self.current.state.pose, self.goal);
            self.outcome.status = if self.outcome.plan.is_some() {
                PlanStatus::Incomplete(format!(
                    "{why}; the plan ends {:.3} m and {:.1}° from it",
                    (end.x - goal.x).hypot(end.z - goal.z),
                    (end.phi - goal.phi).abs().to_degrees()
                ))
            } else {
                PlanStatus::Infeasible(why)
            };
            return Err(Flow::Stop);
        }
        self.outcome.searches += 1;
        let result = astar(&self.search_space(), self.node, settings.limits);
        self.outcome.graph_size = self.outcome.graph_size.max(result.generated);
        let (nodes, edges) = match result.outcome {
            SearchOutcome::Found { nodes, edges, .. } => (nodes, edges),
            SearchOutcome::Unreachable if !self.taken.is_empty() => {
                // Stuck where the inner level has taken the object (e.g. turned by the partner
                // while a hand was off, the hands now crossed over): take the last transition
                // back and search for another from before it.
                let (before, edge) = self.taken.pop().unwrap_or_else(|| unreachable!());
                self.excluded.insert(edge);
                self.outcome.rescues += 1;
                self.node = before.restore(&mut self.outcome, &mut self.current);
                return Err(Flow::Search);
            }
            SearchOutcome::Unreachable => {
                let from = self.space.describe(&self.node);
                let why = if result.generated <= 1 {
                    // Nothing follows the start: no grasp change, no turn is feasible from it.
                    let force = self.planner.task.agent.max_force();
                    let weight = self.planner.task.object.mass * self.planner.task.gravity.acceleration();
                    format!(
                        "no move is feasible from the start ({from}): the hands cannot hold the object there and                          change grip or turn it within their force bound (agent.max_force {force:.0} N per hand,                          the object's weight {weight:.0} N)"
                    )
                } else {
                    format!("from {from}: all {} reachable discrete states explored", result.generated)
                };
                let goal = self.goal.phi.to_degrees();
                self.outcome.status =
                    PlanStatus::Infeasible(format!("no structure of the motion reaches φ = {goal:.0}°: {why}"));
                return Err(Flow::Stop);
            }
            SearchOutcome::LimitReached => {
                self.outcome.status = PlanStatus::Infeasible(format!(
                    "the search reached its limit of {} expansions before the goal",
                    settings.limits.max_expansions
                ));
                return Err(Flow::Stop);
            }
        };
        let mut steps = moves(&nodes, &edges, &self.space);
        if steps.is_empty() {
            // Already at the goal's orientation cell: one segment to the exact goal.
            let node = self.node;
            steps.push((Move::Rotate { to: node.phi }, Some(node), (node, Transition::Rotate { steps: 0 })));
        }
        Ok(steps)
    }

    /// Solves the path's moves in turn; `Next` when all are done.
    fn follow(&mut self, steps: Vec<Step>) -> Flow {
        let count = steps.len();
        // Where the transition in progress started, to take it back if the inner level lands
        // it where the search cannot go on from.
        let mut snapshot = Snapshot::take(&self.outcome, &self.current, self.node);
        for (k, (step, aimed, edge)) in steps.into_iter().enumerate() {
            if let Some(stopped) = self.planner.settings.stop.reason() {
                self.outcome.status = stopped;
                return Flow::Stop;
            }
            if !step.in_flight() {
                let node = self.planner.node_of(&self.current).unwrap_or(self.node);
                snapshot = Snapshot::take(&self.outcome, &self.current, node);
            }
            let t = self.planned_until();
            // `time.max_total` holds for the whole plan: this segment may take what is left less
            // the shortest the moves after it can be.
            let time = self.planner.task.time;
            let budget = time.max_total - t - (count - k - 1) as f64 * 2.0 * time.min_phase;
            if budget < 2.0 * time.min_phase {
                self.outcome.status = PlanStatus::Incomplete(format!(
                    "time.max_total: {:.1} s are not enough; at {t:.1} s {} more segments were needed",
                    time.max_total,
                    count - k
                ));
                return Flow::Stop;
            }
            let aim =
                Aim { last: k + 1 == count, remaining: count - k, t0: t, target: self.goal, exact: false, budget };
            let (spec, label, solved) = self.solve_move(step, aim);
            if self.add_segment(step, edge, (spec, label, solved)) == Flow::Search {
                return Flow::Search;
            }
            if aimed.is_some() {
                self.taken.push((snapshot.clone(), edge));
            }
            if self.deviated(aimed, edge, aim.last, &snapshot) {
                return Flow::Search;
            }
        }
        Flow::Next
    }

    /// The segment of one move. A rotation should end on the orientation the outer level aims
    /// for, exactly (with the goal only in the cost the inner level may stop short or overshoot
    /// into a state the search cannot continue from); if that cannot be solved, the goal in the
    /// cost is the second try. Regrasps keep the pose and the landing slot in the cost (an
    /// exact landing failed more often than it helped: measured on `dcm bench bilevel`, group v
    /// fell from 95 % to 75 %). A landing that cannot be solved on its face is solved off it,
    /// rather than not at all, and one the partner turned into a dead end is aimed again.
    fn solve_move(&self, step: Move, aim: Aim) -> (SegmentSpec, String, Solved) {
        let planner = self.planner;
        let way_from = self.start.state.pose;
        let attempt = |exact: bool| planner.solve_step(&self.current, step, Aim { exact, ..aim }, way_from);
        let success = |s: &Solved| s.as_ref().is_ok_and(|(_, sol)| sol.plan.is_some());
        match step {
            Move::Rotate { .. } => {
                let first = attempt(true);
                if success(&first.2) { first } else { attempt(false) }
            }
            Move::Release { .. } => attempt(false),
            Move::Land { .. } | Move::Handover { .. } => {
                let (mut spec, label, solved) = attempt(false);
                let solved = if !success(&solved) && spec.contact_windows.iter().any(Option::is_some) {
                    spec.contact_windows.clear();
                    planner.solve_spec(&spec, [way_from, self.goal], &Seed::Quintic, |_| ())
                } else {
                    solved
                };
                let search = self.search_space();
                planner.land_where_held(&search, &self.current, step, aim, way_from, (spec, label, solved))
            }
        }
    }

    /// Adds a move's segment to the plan: the solved one, or (when no other structure can be
    /// tried from here instead: `Search`) the interpolated outer trajectory.
    fn add_segment(
        &mut self,
        step: Move,
        edge: (DiscreteState, Transition),
        move_: (SegmentSpec, String, Solved),
    ) -> Flow {
        let (spec, label, solved) = move_;
        let failed = match solved {
            Ok((name, solution)) if solution.plan.is_some() && solution.end.is_some() => {
                let (plan, end) = (
                    solution.plan.clone().unwrap_or_else(|| unreachable!()),
                    solution.end.clone().unwrap_or_else(|| unreachable!()),
                );
                let index = self.outcome.segments.len();
                let exact = spec.goal.as_constraint;
                let report = SegmentReport::solved(index, name, label, &solution.result, &plan, exact, self.elapsed());
                if step.in_flight() {
                    self.outcome.contact_changes += 1;
                }
                self.outcome.take(report, plan, self.on_segment);
                self.current = end;
                return Flow::Next;
            }
            failed => failed,
        };
        let reason = match &failed {
            Ok((_, s)) => format!("{}: {}", s.result.status.name(), s.result.message),
            Err(e) => e.clone(),
        };
        // An alternative structure first: exclude the failed transition and search again from
        // where the robot is, if nothing has moved yet.
        if !step.in_flight() && self.exclude_failed(step, edge) {
            return Flow::Search;
        }
        // No alternative: the interpolated outer trajectory stands in.
        let (plan, end) = self.planner.fallback(&self.current, &spec, &reason);
        let (iterations, solve_ms) = match &failed {
            Ok((_, s)) => (s.result.iteration_count(), s.result.solve_ms),
            Err(_) => (0, 0.0),
        };
        let report = SegmentReport {
            index: self.outcome.segments.len(),
            primitive: plan.segments.first().map_or(SegmentKind::WholePath, |s| s.primitive),
            transition: label,
            status: SegmentStatus::Fallback,
            iterations,
            solve_ms,
            fallback: true,
            ready_ms: self.elapsed(),
            duration: plan.span().map_or(0.0, |(a, b)| b - a),
            exact_goal: false,
        };
        self.outcome.fallbacks += 1;
        if step.in_flight() {
            self.outcome.contact_changes += 1;
        }
        self.outcome.take(report, plan, self.on_segment);
        self.current = end;
        Flow::Next
    }

    /// Excludes a failed transition (a release that cannot be solved fails whatever the slot
    /// the hand was to land on: every regrasp of that hand from here); whether another path is
    /// found from where the robot is, which the leg then searches from.
    fn exclude_failed(&mut self, step: Move, edge: (DiscreteState, Transition)) -> bool {
        self.excluded.insert(edge);
        if let Move::Release { side } = step {
            let mut next = Vec::new();
            self.space.successors(&edge.0, &mut next);
            self.excluded.extend(next.into_iter().filter_map(|(_, e, _)| match e {
                Transition::Regrasp { side: s, .. } if s == side => Some((edge.0, e)),
                Transition::RegraspBoth { first, .. } if first == side => Some((edge.0, e)),
                _ => None,
            }));
        }
        let Some(n) = self.planner.node_of(&self.current) else { return false };
        if self.onward(n) {
            self.outcome.rescues += 1;
            self.node = n;
            return true;
        }
        false
    }

    /// After a transition's last move: did the inner level land where the outer level aimed?
    /// If not, the rest of the path is stale: the leg searches again (from where it landed, or,
    /// from a dead end, from before the transition, which it takes back).
    fn deviated(
        &mut self,
        aimed: Option<DiscreteState>,
        edge: (DiscreteState, Transition),
        last: bool,
        snapshot: &Snapshot,
    ) -> bool {
        let Some(aimed) = aimed else { return false };
        let Some(reached) = self.planner.node_of(&self.current) else { return false };
        if reached == aimed || last {
            return false;
        }
        self.outcome.deviations += 1;
        // Back where an earlier deviation took it, from elsewhere: the path from there goes
        // round in a circle, through this transition, which is not taken again. (One that stays
        // in its own cell may still creep on towards its aim.)
        if !self.arrivals.insert(reached) && reached != edge.0 {
            self.excluded.insert(edge);
        }
        if self.onward(reached) {
            self.node = reached;
        } else {
            // A dead end: take the transition back and look for another.
            self.taken.pop();
            self.excluded.insert(edge);
            self.outcome.rescues += 1;
            self.node = snapshot.clone().restore(&mut self.outcome, &mut self.current);
        }
        true
    }

    /// The path is done; if the last segment stopped short of the goal, more from where it
    /// ended while each closes a good part of what is left (a segment's phases are short, and
    /// a long way may take several): `Search` to go on.
    fn settle(&mut self) -> Flow {
        let (end, goal) = (self.current.state.pose, self.goal);
        let (distance, angle) = ((end.x - goal.x).hypot(end.z - goal.z), (end.phi - goal.phi).abs());
        let miss = distance + self.planner.task.object.shape.spline().max_radius() * angle;
        let short = distance > 0.02 || angle > 2f64.to_radians();
        if self.lone && short && self.brakes < 2 {
            self.brakes += 1;
            if self.brake() {
                return Flow::Stop;
            }
        }
        if self.settles >= MAX_SETTLES || !short {
            return Flow::Stop;
        }
        let Some(reached) = self.planner.node_of(&self.current) else { return Flow::Stop };
        let closing = self.settles < 2 || miss < 0.95 * self.last_miss;
        // No closer: this grasp does not turn the object on. Once per node, look for another
        // grasp (a regrasp first, then the turn): its turns are excluded, and at the goal's cell
        // it is no goal. (Not for one hand: a lone pusher that does not close in has overshot,
        // and pushing on from other slots took it further away.)
        let another = !closing && self.space.sides().len() == 2 && self.stalled.insert(reached);
        if another {
            for steps in [1, -1] {
                self.excluded.insert((reached, Transition::Rotate { steps }));
            }
        }
        if (closing || another) && self.onward(reached) {
            self.settles += 1;
            self.last_miss = if closing { miss } else { f64::INFINITY };
            self.node = reached;
            return Flow::Search;
        }
        Flow::Stop
    }

    /// The outcome: a leg that ended without a reason but away from its goal, or late, is
    /// incomplete.
    fn finish(mut self) -> PlanOutcome {
        if self.outcome.status == PlanStatus::Ok {
            let (end, goal) = (self.current.state.pose, self.goal);
            let (d, a) = ((end.x - goal.x).hypot(end.z - goal.z), (end.phi - goal.phi).abs().to_degrees());
            let end_time = self.planned_until();
            let max_total = self.planner.task.time.max_total;
            if d > 0.05 || a > 5.0 {
                self.outcome.status =
                    PlanStatus::Incomplete(format!("the plan ends {d:.3} m and {a:.1}° from the goal"));
            } else if end_time > max_total + 1e-6 {
                self.outcome.status = PlanStatus::Incomplete(format!(
                    "time.max_total: the plan ends at {end_time:.1} s, after the {max_total:.1} s allowed"
                ));
            }
        }
        self.outcome.total_ms = self.elapsed();
        self.outcome
    }
}
