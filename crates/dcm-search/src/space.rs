//! The discrete state space of the outer level (SPEC §4): object orientation on a grid × a
//! contact slot per hand, the feasibility rules (1)–(5) of states and the transition rules
//! (i)–(ii), with movement-length edge costs and the angular-distance heuristic.
//!
//! For two hands (left and right) the rules are SPEC §4's. For one hand (a single arm, alone or
//! with a partner) there is no other hand to hold while it changes its grip: the state is the
//! orientation and the hand's slot, the hand must hold the object alone at every node, and it
//! may leave the object only when nothing needs holding — no weight (a table-top task), or a
//! partner whose spring carries the weight.

use std::f64::consts::TAU;

use dcm_core::{FrictionCone, PartnerParams, Side, Task, Vec2};

use crate::astar::SearchProblem;
use crate::quasistatic::{Contact, PartnerWrench, one_hand_can_hold, two_hands_can_hold};

/// Settings of the discrete state space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSettings {
    /// Orientation grid step (degrees).
    pub orientation_step_deg: f64,
    /// Contact slots per hand, evenly spaced in polar angle around the boundary.
    pub slots: usize,
    /// Least distance between the two hands' contact points (m), rule (2).
    pub min_hand_distance: f64,
    /// Largest torque of the object's weight about a lone holding hand (N·m) while the other
    /// changes its grip, rule (5): what the partner must counteract. `None`: the weight's
    /// torque at three quarters of the object's bounding radius (a hand at the side of a round
    /// object may not hold alone, one nearer below or above its centre may).
    pub max_pivot_torque: Option<f64>,
    /// Whether both hands may change contact in one transition (rule ii allows it). The two
    /// flights overlap as HOLM primitives allow (SPEC §3: no phase with both hands free): the
    /// first hand lets go, lands while the second lets go (`Sw2Cnt&Cnt2Sw`), and the second
    /// lands; each holds alone in turn.
    pub simultaneous_regrasp: bool,
}

impl Default for GridSettings {
    fn default() -> Self {
        Self {
            orientation_step_deg: 30.0,
            slots: 16,
            min_hand_distance: 0.1,
            max_pivot_torque: None,
            simultaneous_regrasp: false,
        }
    }
}

/// A discrete state: orientation index (φ = index × step, any number of turns) and each
/// hand's slot. For a one-hand agent only its own side's field is a slot; the other is 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DiscreteState {
    /// Orientation index.
    pub phi: i32,
    /// Left hand's slot.
    pub left: u16,
    /// Right hand's slot.
    pub right: u16,
}

/// A transition between discrete states.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Transition {
    /// Turn the object by `steps` grid steps, both hands holding (rule i).
    Rotate {
        /// ±1.
        steps: i32,
    },
    /// One hand moves to another slot while the other holds (rule ii); for a one-hand agent,
    /// while nothing holds.
    Regrasp {
        /// Which hand.
        side: Side,
        /// From slot.
        from: u16,
        /// To slot.
        to: u16,
    },
    /// Both hands move in one transition (rule ii; only with `simultaneous_regrasp`): `first`
    /// lets go, lands as the other lets go, and the other lands.
    RegraspBoth {
        /// The hand that moves first.
        first: Side,
        /// Left's new slot.
        left: u16,
        /// Right's new slot.
        right: u16,
    },
}

/// Why a state space cannot be built for a task.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SpaceError {
    /// The task does not fit the graph search.
    #[error("{field}: {problem}")]
    Task {
        /// The field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// The discrete state space of one task, with its goal orientation.
#[derive(Clone, Debug)]
pub struct StateSpace {
    settings: GridSettings,
    /// The hands, in the order of the agent's end-effectors: `[Left, Right]`, or one of them.
    sides: Vec<Side>,
    /// For one hand: whether the object may be left with no hand on it (rule ii).
    unheld: bool,
    step: f64,
    steps_per_turn: i32,
    /// Slot contacts in the object frame.
    slots: Vec<Contact>,
    /// Boundary arc length (m) from slot 0 counter-clockwise to each slot, and the perimeter.
    arc: Vec<f64>,
    perimeter: f64,
    /// Per orientation (mod a turn) and slot pair: rules (1)–(4).
    feasible: Vec<bool>,
    /// Per orientation (mod a turn) and slot: rule (5) for a lone holding hand.
    can_hold_alone: Vec<bool>,
    /// For a task carried within limits (`Task::carrying`): the stricter rule (5).
    lone_hold: Option<LoneHold>,
    /// Rule (4) with the partner's torque, for two hands at rest: see [`PartnerTwist`].
    partner_twist: PartnerTwist,
    min_radius: f64,
    goal_phi: i32,
}

/// Rule (5) for a carried task: the object cannot be let fall onto the other hand (its speed is
/// bounded), so the lone hand must hold it quasi-statically — its force in the friction cone
/// (with the inner level's reserve) and bound, the partner's wrench what SPEC §1's
/// spring-damper gives at rest over the poses the corridor allows round the node
/// (`K_p ⊙ (y* − y)`, pulling towards the partner's goal whether or not that helps), and no
/// torque left. Asked per successor: the orientation is unwrapped (the partner's torque
/// depends on how far the object is from the partner's goal, not modulo a turn).
#[derive(Clone, Debug)]
struct LoneHold {
    cone: FrictionCone,
    max_force: f64,
    weight: f64,
    /// Partner stiffness and goal `[x, z, φ]`; none: no partner.
    partner: Option<([f64; 3], [f64; 3])>,
    /// Where the object may be: x and z ranges round the straight way (infinite without a
    /// corridor), and how far its orientation may be from the node's (rad).
    x: [f64; 2],
    z: [f64; 2],
    angle: f64,
}

/// Rule (4) with a partner who turns the object: at rest at a node the partner's spring puts
/// `K_p,φ (φ* − φ)` on it (the orientation unwrapped: a partner a whole turn from their goal
/// pulls with a whole turn's torque), and the two hands must hold that as well as the weight,
/// with their forces in the friction cone (rule 3). The partner's force is taken as zero:
/// translation is not in the graph.
///
/// It judges a start (at rest, by definition), not the graph's nodes: as a rule of every node
/// it cut the graph apart under a partner far from their goal (`dcm bench bilevel` fell to
/// 75/75/65/10 % in groups ii–v), while the inner level, which plans the dynamics, lets the
/// partner turn the object while a hand is off and lands it where the search goes on from.
#[derive(Clone, Debug)]
struct PartnerTwist {
    cone: FrictionCone,
    max_force: f64,
    weight: f64,
    /// K_p,φ (N·m/rad; 0: no partner, or one who does not turn it) and the partner's goal
    /// orientation φ* (rad).
    stiffness: f64,
    goal: f64,
}

impl PartnerTwist {
    fn set(&mut self, params: Option<&PartnerParams>) {
        (self.stiffness, self.goal) = params.map_or((0.0, 0.0), |p| (p.stiffness[2], p.goal.phi));
    }

    /// Whether hands at `contacts` (object frame) hold the object at orientation `phi`.
    fn holds(&self, contacts: [Contact; 2], phi: f64) -> bool {
        self.stiffness == 0.0 || self.carry(contacts, phi, -self.stiffness * (self.goal - phi))
    }

    /// Whether hands at `contacts` carry the object's weight at orientation `phi` with `torque`
    /// on it as well.
    fn carry(&self, contacts: [Contact; 2], phi: f64, torque: f64) -> bool {
        let load = Vec2::new(0.0, self.weight).rotated(-phi);
        two_hands_can_hold(contacts, self.cone, self.max_force, load, torque)
    }
}

impl LoneHold {
    /// The reserve the inner level keeps in the friction cone, and the share of the corridor
    /// the object may use while one hand holds it (the rest is room for the motion).
    const FRICTION_MARGIN: f64 = 0.2;
    const CORRIDOR_SHARE: f64 = 0.75;

    fn of(task: &Task, max_force: f64) -> Option<Self> {
        task.carrying?;
        let (start, goal) = (task.start.pose, task.goal.pose);
        let (x, z, angle) = match task.corridor {
            Some(c) => {
                let d = Self::CORRIDOR_SHARE * c.half_width;
                (
                    [start.x.min(goal.x) - d, start.x.max(goal.x) + d],
                    [start.z.min(goal.z) - d, start.z.max(goal.z) + d],
                    Self::CORRIDOR_SHARE * c.angle_margin,
                )
            }
            None => ([f64::NEG_INFINITY, f64::INFINITY], [f64::NEG_INFINITY, f64::INFINITY], f64::INFINITY),
        };
        Some(Self {
            cone: FrictionCone::new(task.object.friction * (1.0 - Self::FRICTION_MARGIN)),
            max_force,
            weight: task.object.mass * task.gravity.acceleration(),
            partner: task.partner.as_ref().map(|p| (p.initial.stiffness, p.initial.goal.to_array())),
            x,
            z,
            angle,
        })
    }

    /// Whether `contact` (object frame) holds alone at orientation `phi`.
    fn holds(&self, contact: &Contact, phi: f64) -> bool {
        // K (y* − y) over y in [lo, hi]: an interval (0 without a partner or stiffness; all of
        // it when the range is unbounded).
        let spring = |k: f64, target: f64, [lo, hi]: [f64; 2]| -> [f64; 2] {
            if k == 0.0 { [0.0, 0.0] } else { [k * (target - hi), k * (target - lo)] }
        };
        let wrench = match self.partner {
            None => PartnerWrench { lower: [0.0; 3], upper: [0.0; 3] },
            Some((k, goal)) => {
                let bounds = [
                    spring(k[0], goal[0], self.x),
                    spring(k[1], goal[1], self.z),
                    spring(k[2], goal[2], [phi - self.angle, phi + self.angle]),
                ];
                PartnerWrench { lower: bounds.map(|b| b[0]), upper: bounds.map(|b| b[1]) }
            }
        };
        let world = contact.rotated(phi);
        one_hand_can_hold(world, self.cone, self.max_force, Vec2::new(0.0, self.weight), wrench)
    }
}

impl StateSpace {
    /// The state space of `task` (two end-effectors, left and right) with `settings`.
    pub fn new(task: &Task, settings: GridSettings) -> Result<Self, SpaceError> {
        let bad = |field, problem: String| Err(SpaceError::Task { field, problem });
        if !(settings.orientation_step_deg > 0.0 && settings.orientation_step_deg <= 180.0)
            || (360.0 / settings.orientation_step_deg - (360.0 / settings.orientation_step_deg).round()).abs() > 1e-9
        {
            return bad("orientation_step_deg", format!("must divide 360°, got {}", settings.orientation_step_deg));
        }
        if !(4..=360).contains(&settings.slots) {
            return bad("slots", format!("must be between 4 and 360, got {}", settings.slots));
        }
        let non_negative = |v: f64| v >= 0.0; // false for NaN
        if !(non_negative(settings.min_hand_distance)
            && settings.min_hand_distance.is_finite()
            && settings.max_pivot_torque.is_none_or(non_negative))
        {
            return bad("grid", "the hand distance and the pivot torque must be non-negative".into());
        }
        let sides: Vec<Side> = task.agent.end_effectors.iter().map(|e| e.side).collect();
        if !matches!(sides.as_slice(), [Side::Left, Side::Right] | [_]) {
            return bad(
                "agent.end_effectors",
                format!("the graph search needs one hand, or a left and a right hand, got {sides:?}"),
            );
        }
        let max_force = task.agent.max_force();
        let spline = task.object.shape.spline();
        let slots: Vec<Contact> = (0..settings.slots)
            .map(|k| {
                let b = spline.boundary(TAU * k as f64 / settings.slots as f64);
                Contact { point: b.point, normal: b.normal }
            })
            .collect();
        // Arc length along the boundary, sampled finely between slots.
        let per_slot = 16;
        let mut arc = vec![0.0];
        let mut total = 0.0;
        for k in 0..settings.slots {
            for s in 0..per_slot {
                let b0 = TAU * (k as f64 + s as f64 / per_slot as f64) / settings.slots as f64;
                let b1 = TAU * (k as f64 + (s + 1) as f64 / per_slot as f64) / settings.slots as f64;
                total += (spline.point(b1) - spline.point(b0)).norm();
            }
            arc.push(total);
        }
        let perimeter = arc.pop().unwrap_or(total);
        let step = settings.orientation_step_deg.to_radians();
        let steps_per_turn = (360.0 / settings.orientation_step_deg).round() as i32;
        let weight = task.object.mass * task.gravity.acceleration();
        let max_pivot_torque = settings.max_pivot_torque.unwrap_or(0.75 * spline.max_radius() * weight);
        let cone = FrictionCone::new(task.object.friction);
        let n = settings.slots;
        let mut feasible = vec![false; steps_per_turn as usize * n * n];
        let mut can_hold_alone = vec![false; steps_per_turn as usize * n];
        for o in 0..steps_per_turn {
            let phi = o as f64 * step;
            // The load the hands supply, in the object frame: the weight's opposite.
            let load = Vec2::new(0.0, weight).rotated(-phi);
            let world = |c: &Contact| c.point.rotated(phi);
            for (s, c) in slots.iter().enumerate() {
                // Rule (5): the weight's torque about the lone hand.
                let torque = world(c).x.abs() * weight;
                can_hold_alone[o as usize * n + s] = torque <= max_pivot_torque + 1e-12;
            }
            if sides.len() == 1 {
                // One hand always holds alone: rules (3)-(4) ask that its cone carry the weight
                // (the partner counteracting the pivoting torque, which rule 5 bounds); rules
                // (1)-(2) have no other hand. A weightless object needs nothing of it.
                let pivot = PartnerWrench { lower: [0.0, 0.0, f64::NEG_INFINITY], upper: [0.0, 0.0, f64::INFINITY] };
                for (s, c) in slots.iter().enumerate() {
                    let cell = &mut can_hold_alone[o as usize * n + s];
                    *cell = *cell && one_hand_can_hold(c.rotated(phi), cone, max_force, Vec2::new(0.0, weight), pivot);
                }
                continue;
            }
            for l in 0..n {
                for r in 0..n {
                    let (pl, pr) = (world(&slots[l]), world(&slots[r]));
                    let ok = l != r
                        && pl.x < pr.x - 1e-9 // (1), not by rounding
                        && (pl - pr).norm() >= settings.min_hand_distance // (2)
                        && two_hands_can_hold([slots[l], slots[r]], cone, max_force, load, 0.0); // (3), (4)
                    feasible[(o as usize * n + l) * n + r] = ok;
                }
            }
        }
        let goal_phi = (task.goal.pose.phi / step).round() as i32;
        // With no hand on it a weightless object stays where it is (or goes where the partner
        // takes it, which the inner level plans); a heavy one only if the partner's spring
        // carries its weight.
        let unheld = weight == 0.0 || task.partner.as_ref().is_some_and(|p| p.initial.stiffness[1] > 0.0);
        Ok(Self {
            settings,
            sides,
            unheld,
            step,
            steps_per_turn,
            slots,
            arc,
            perimeter,
            feasible,
            can_hold_alone,
            lone_hold: LoneHold::of(task, max_force),
            partner_twist: {
                let mut twist = PartnerTwist { cone, max_force, weight, stiffness: 0.0, goal: 0.0 };
                twist.set(task.partner.as_ref().map(|p| &p.initial));
                twist
            },
            min_radius: spline.min_radius(),
            goal_phi,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &GridSettings {
        &self.settings
    }

    /// The orientation step (rad).
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The goal's orientation index.
    pub fn goal_phi(&self) -> i32 {
        self.goal_phi
    }

    /// Sets the goal orientation (rad), e.g. when the partner changes their mind.
    pub fn set_goal(&mut self, phi: f64) {
        self.goal_phi = (phi / self.step).round() as i32;
    }

    /// Sets the partner whose torque [`StateSpace::holds_against_partner`] asks two hands to
    /// hold (the task's initial partner until set); `None`: no partner.
    pub fn set_partner(&mut self, params: Option<&PartnerParams>) {
        self.partner_twist.set(params);
    }

    /// The slot nearest to a polar contact angle.
    pub fn slot_of(&self, beta: f64) -> u16 {
        let n = self.settings.slots as f64;
        ((beta / TAU * n).round().rem_euclid(n)) as u16
    }

    /// A slot's polar angle (rad).
    pub fn slot_angle(&self, slot: u16) -> f64 {
        TAU * slot as f64 / self.settings.slots as f64
    }

    /// The hands, in the order of the agent's end-effectors.
    pub fn sides(&self) -> &[Side] {
        &self.sides
    }

    /// The discrete state nearest to orientation `phi` with contacts at `betas`, one per hand
    /// in the order of [`StateSpace::sides`].
    pub fn state_of(&self, phi: f64, betas: &[f64]) -> DiscreteState {
        let mut state = DiscreteState { phi: (phi / self.step).round() as i32, left: 0, right: 0 };
        for (side, &beta) in self.sides.iter().zip(betas) {
            *state.slot_mut(*side) = self.slot_of(beta);
        }
        state
    }

    fn orientation(&self, phi: i32) -> usize {
        phi.rem_euclid(self.steps_per_turn) as usize
    }

    /// `state` in words: the object's orientation and where each hand holds it, e.g.
    /// `φ = 0°, the left hand at 180°, the right at 0°`.
    pub fn describe(&self, state: &DiscreteState) -> String {
        let mut out = format!("φ = {:.0}°", (state.phi as f64 * self.step).to_degrees());
        for (i, side) in self.sides.iter().enumerate() {
            let angle = self.slot_angle(state.slot(*side)).to_degrees();
            let hand = if i == 0 { format!("the {side} hand") } else { format!("the {side}") };
            out.push_str(&format!(", {hand} at {angle:.0}°"));
        }
        out
    }

    /// Rules (1)–(4) at `state` (for one hand: that it holds the object alone, rule 5).
    pub fn is_feasible(&self, state: &DiscreteState) -> bool {
        let n = self.settings.slots;
        if let [side] = self.sides[..] {
            let other = state.slot(side.other());
            let slot = state.slot(side);
            return other == 0 && (slot as usize) < n && (self.unheld || self.holds_alone(state.phi, slot));
        }
        let (l, r) = (state.left as usize, state.right as usize);
        l < n && r < n && self.feasible[(self.orientation(state.phi) * n + l) * n + r]
    }

    /// Whether two hands at `state` can hold the object at rest against the partner's torque
    /// there as well as its weight (see [`PartnerTwist`]); true for one hand, and for a partner
    /// who does not turn the object. A start where they cannot is no state of rest: the
    /// partner's spring turns the object away at once, whatever the hands do.
    pub fn holds_against_partner(&self, state: &DiscreteState) -> bool {
        let n = self.settings.slots;
        let (l, r) = (state.left as usize, state.right as usize);
        self.sides.len() == 1
            || (l < n
                && r < n
                && self.partner_twist.holds([self.slots[l], self.slots[r]], state.phi as f64 * self.step))
    }

    /// Rules (3)-(4) alone for two hands at `contacts` (object frame) with the object at
    /// orientation `phi` (rad): whether they can carry its weight with their forces in the
    /// friction cone, wherever they are (crossed over or not).
    pub fn carries(&self, phi: f64, contacts: [Contact; 2]) -> bool {
        self.partner_twist.carry(contacts, phi, 0.0)
    }

    /// The contact at `slot` (object frame).
    pub fn slot_contact(&self, slot: u16) -> Option<Contact> {
        self.slots.get(slot as usize).copied()
    }

    /// Rule (5): whether `slot` can hold alone at orientation `phi` (for a carried task, also
    /// quasi-statically with the partner's spring: [`LoneHold`]).
    pub fn holds_alone(&self, phi: i32, slot: u16) -> bool {
        let n = self.settings.slots;
        (slot as usize) < n
            && self.can_hold_alone[self.orientation(phi) * n + slot as usize]
            && self.lone_hold.as_ref().is_none_or(|h| h.holds(&self.slots[slot as usize], phi as f64 * self.step))
    }

    /// Boundary arc length (m) a hand travels from slot `from` to `to` going the way that
    /// does not pass the other hand's slot `other` (the shorter way without one), or `None` if
    /// both ways do.
    pub fn regrasp_length(&self, from: u16, to: u16, other: Option<u16>) -> Option<f64> {
        self.regrasp_way(from, to, other).map(|(length, _)| length)
    }

    /// The way a regrasp goes: its arc length and whether counter-clockwise (increasing β).
    pub fn regrasp_way(&self, from: u16, to: u16, other: Option<u16>) -> Option<(f64, bool)> {
        let n = self.settings.slots as u16;
        let between = |a: u16, b: u16, x: Option<u16>| {
            // Whether x lies strictly inside the counter-clockwise run from a to b.
            x.is_some_and(|x| {
                let (da, dx) = ((b + n - a) % n, (x + n - a) % n);
                dx > 0 && dx < da
            })
        };
        let ccw = (self.arc[to as usize] - self.arc[from as usize]).rem_euclid(self.perimeter);
        let cw = self.perimeter - ccw;
        match (between(from, to, other), between(to, from, other)) {
            (false, false) => Some(if ccw <= cw { (ccw, true) } else { (cw, false) }),
            (false, true) => Some((ccw, true)),
            (true, false) => Some((cw, false)),
            (true, true) => None,
        }
    }

    /// Cost of turning by `steps` with both hands on their slots: the arc their contact points
    /// travel about the centre.
    fn rotation_cost(&self, state: &DiscreteState, steps: i32) -> f64 {
        let radius = |s: u16| self.slots[s as usize].point.norm();
        let arm: f64 = self.sides.iter().map(|&side| radius(state.slot(side))).sum();
        arm * self.step * steps.abs() as f64
    }

    /// One hand's successors: turn with it, or (where the object may be left unheld) move it
    /// to any other slot the shorter way round.
    fn lone_successors(&self, side: Side, s: &DiscreteState, out: &mut Vec<(DiscreteState, Transition, f64)>) {
        if !self.unheld {
            return;
        }
        let from = s.slot(side);
        for to in (0..self.settings.slots as u16).filter(|&to| to != from) {
            let mut next = *s;
            *next.slot_mut(side) = to;
            if let (true, Some(len)) = (self.is_feasible(&next), self.regrasp_length(from, to, None)) {
                out.push((next, Transition::Regrasp { side, from, to }, len));
            }
        }
    }
}

impl DiscreteState {
    /// The slot of `side`'s hand.
    pub fn slot(&self, side: Side) -> u16 {
        if side == Side::Left { self.left } else { self.right }
    }

    fn slot_mut(&mut self, side: Side) -> &mut u16 {
        if side == Side::Left { &mut self.left } else { &mut self.right }
    }
}

impl SearchProblem for StateSpace {
    type Node = DiscreteState;
    type Edge = Transition;

    fn successors(&self, s: &DiscreteState, out: &mut Vec<(DiscreteState, Transition, f64)>) {
        for steps in [1, -1] {
            let next = DiscreteState { phi: s.phi + steps, ..*s };
            if self.is_feasible(&next) {
                out.push((next, Transition::Rotate { steps }, self.rotation_cost(s, steps)));
            }
        }
        if let [side] = self.sides[..] {
            return self.lone_successors(side, s, out);
        }
        let n = self.settings.slots as u16;
        for to in 0..n {
            if to != s.left && self.holds_alone(s.phi, s.right) {
                let next = DiscreteState { left: to, ..*s };
                if let (true, Some(len)) = (self.is_feasible(&next), self.regrasp_length(s.left, to, Some(s.right))) {
                    out.push((next, Transition::Regrasp { side: Side::Left, from: s.left, to }, len));
                }
            }
            if to != s.right && self.holds_alone(s.phi, s.left) {
                let next = DiscreteState { right: to, ..*s };
                if let (true, Some(len)) = (self.is_feasible(&next), self.regrasp_length(s.right, to, Some(s.left))) {
                    out.push((next, Transition::Regrasp { side: Side::Right, from: s.right, to }, len));
                }
            }
        }
        if self.settings.simultaneous_regrasp {
            for l in 0..n {
                for r in 0..n {
                    if l == s.left || r == s.right {
                        continue;
                    }
                    let next = DiscreteState { phi: s.phi, left: l, right: r };
                    if !self.is_feasible(&next) {
                        continue;
                    }
                    for first in [Side::Left, Side::Right] {
                        // (old, new) slots of the hand that moves first and of the other.
                        let ((a0, a1), (b0, b1)) =
                            if first == Side::Left { ((s.left, l), (s.right, r)) } else { ((s.right, r), (s.left, l)) };
                        // The other holds alone while the first flies, then the first (on its
                        // new slot) while the other flies; neither passes the other.
                        if !(self.holds_alone(s.phi, b0) && self.holds_alone(s.phi, a1)) {
                            continue;
                        }
                        if let (Some(la), Some(lb)) =
                            (self.regrasp_length(a0, a1, Some(b0)), self.regrasp_length(b0, b1, Some(a1)))
                        {
                            out.push((next, Transition::RegraspBoth { first, left: l, right: r }, la + lb));
                        }
                    }
                }
            }
        }
    }

    fn is_goal(&self, s: &DiscreteState) -> bool {
        s.phi == self.goal_phi
    }

    fn heuristic(&self, s: &DiscreteState) -> f64 {
        // Every grid step of rotation moves each hand's contact point by at least r_min × step,
        // and nothing else changes the orientation: admissible and consistent.
        self.sides.len() as f64 * self.min_radius * self.step * (self.goal_phi - s.phi).abs() as f64
    }
}
