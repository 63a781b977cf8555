use serde::{Deserialize, Serialize};

use super::agent::{Agent, Side};
use super::object::Object;
use super::partner::{Partner, PartnerParams};
use super::pose::{Pose, State, Twist};
use super::structure::Structure;
use crate::geometry::Vec2;

/// Largest number of knots per phase accepted.
pub const MAX_KNOTS_PER_PHASE: usize = 1000;
/// Largest number of phases in a structure of the motion.
pub const MAX_PHASES: usize = 200;
/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.81;

const MAX_MASS: f64 = 1e5;
const MAX_INERTIA: f64 = 1e6;
const MAX_FRICTION: f64 = 10.0;
const MAX_FORCE: f64 = 1e6;
const MAX_GAIN: f64 = 1e7;
const MAX_TIME: f64 = 1e5;
const MAX_WORKSPACE: f64 = 1e3;
const MAX_SPEED: f64 = 1e3;

/// Which way gravity acts on the plane of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gravity {
    /// The plane is vertical: gravity g = 9.81 m/s² along −z.
    VerticalPlane,
    /// The plane is a table: no gravity in the plane.
    TableTop,
}

impl Gravity {
    /// The gravitational acceleration along −z (m/s²).
    pub fn acceleration(self) -> f64 {
        match self {
            Gravity::VerticalPlane => STANDARD_GRAVITY,
            Gravity::TableTop => 0.0,
        }
    }
}

/// Where an end-effector holds the object: its polar contact angle β (rad, object frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactAngle {
    /// Which end-effector.
    pub side: Side,
    /// Polar angle on the boundary (rad).
    pub beta: f64,
}

/// The task's goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// Goal pose.
    pub pose: Pose,
    /// Goal velocity (usually zero).
    pub velocity: Twist,
    /// Whether the final state must equal the goal (`true`) or is only penalised in the cost.
    pub as_constraint: bool,
}

/// How far the object may stray from its way while it is carried: at every knot, within
/// `half_width` of the straight line from where it starts to its goal, and its orientation
/// within `angle_margin` beyond the range it turns through. Without one, an optimum may let the
/// object fall into a soft partner's springs, or spin it round one hand, and bring it back.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Corridor {
    /// Half-width round the straight line between the start and goal positions (m).
    pub half_width: f64,
    /// How far the orientation may go beyond the range between the start and goal orientations,
    /// on either side (rad): the way back as well as past the goal.
    pub angle_margin: f64,
}

impl Corridor {
    /// The default corridor for an object whose bounding radius is `radius` (m): half of it
    /// round the way (at least 5 cm), and 30° beyond the range the object turns through. A
    /// person carrying their end expects the object near the straight way; half the object's
    /// size leaves room for the turns a regrasp needs (a hand on the side of a box cannot hold
    /// it alone, so the box tilts onto the hand under it) without letting it fall into the
    /// partner's springs.
    pub fn for_radius(radius: f64) -> Self {
        Self { half_width: (0.5 * radius).max(0.05), angle_margin: 30f64.to_radians() }
    }
}

/// How a person expects an object they carry with the robot to move: limits on its speed and
/// turning rate, and what the plan pays for its duration and for abrupt changes of
/// acceleration. People carry and turn large objects at up to about 0.5 m/s and
/// 60°/s with smooth, bell-shaped velocity profiles (point-to-point motion close to minimum
/// jerk); plans faster than that, or that throw the object about between knots, are neither
/// comfortable for the partner nor tracked by an impedance controller. `None` on a task is the
/// reference formulation: no limits but the transcription's rate bound, no duration cost.
/// Opt-in for now (`[carrying]` in a scenario): with them on every task, the inner level fails
/// too many segments for the bilevel planner (docs/search.md, "Plans that survive physics").
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Carrying {
    /// Bound on each component of the object's linear velocity (m/s).
    pub max_speed: f64,
    /// Bound on its angular velocity (rad/s).
    pub max_turn_rate: f64,
    /// Least duration of a phase in which a hand is free (s): long enough for an impedance
    /// controller to lift the hand off and land it (with the duration in the cost, flights
    /// otherwise shrink to the least phase the task allows).
    pub min_free_phase: f64,
    /// Cost per second of the plan's duration (a plan is not slower than it needs to be).
    pub duration_weight: f64,
    /// Cost per (m/s²)² of the change of the object's acceleration between knots (and per
    /// (rad/s²)² times the object's radius squared): smooth accelerations.
    pub smoothness_weight: f64,
}

impl Default for Carrying {
    /// 0.5 m/s, 60°/s, flights of at least 0.3 s; 0.05 per second of motion, 0.01 per (m/s²)² of acceleration change
    /// (docs/search.md says how they were chosen). Accelerations are shaped by the smoothness
    /// cost, not bounded: hard bounds on them beside the speed bounds and an exact goal left the
    /// interior point without a regular step (measured: a 60° turn against the partner's torque
    /// failed with either bound alone converging).
    fn default() -> Self {
        Self {
            max_speed: 0.5,
            max_turn_rate: 60f64.to_radians(),
            min_free_phase: 0.3,
            duration_weight: 0.05,
            smoothness_weight: 0.01,
        }
    }
}

/// Bounds on time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeBounds {
    /// Upper bound on the whole motion, Σ T_p (s).
    pub max_total: f64,
    /// Upper bound on a phase's duration when the end-effector is in contact (s).
    pub max_contact_phase: f64,
    /// Upper bound on a phase's duration when an end-effector is in free motion (s).
    pub max_free_phase: f64,
    /// Lower bound on every phase's duration (s).
    pub min_phase: f64,
}

impl Default for TimeBounds {
    /// The reference defaults of SPEC §3: 3.5 s in contact, 6.5 s in free motion.
    fn default() -> Self {
        Self { max_total: 60.0, max_contact_phase: 3.5, max_free_phase: 6.5, min_phase: 0.05 }
    }
}

/// What an impact-aware task asks for (SPEC §6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ImpactObjective {
    /// Bring the moving object to rest.
    Halt,
    /// Bring it to rest, then push it back to `target` (object x, m).
    HaltAndPush {
        /// Object position to push to.
        target: f64,
    },
}

/// The impact-aware part of a task: the object arrives with the task's start velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactTask {
    /// Halt, or halt and push.
    pub objective: ImpactObjective,
    /// Bounds `[min, max]` on the force-transmission parameter α of each controller stage (1/s).
    pub alpha_bounds: [f64; 2],
}

/// A validated planning task in SI units: the object, the agent, the partner, where to start and
/// where to go, and the knobs of the transcription.
#[derive(Clone, Debug)]
pub struct Task {
    /// Scenario name.
    pub name: String,
    /// Variant name, for scenarios with variants.
    pub variant: Option<String>,
    /// One-line description.
    pub description: String,
    /// The object.
    pub object: Object,
    /// The robot.
    pub agent: Agent,
    /// The human partner, if any.
    pub partner: Option<Partner>,
    /// Vertical plane or table-top.
    pub gravity: Gravity,
    /// Initial object state.
    pub start: State,
    /// Where the end-effectors hold the object at the start (end-effectors not listed start
    /// free).
    pub start_contacts: Vec<ContactAngle>,
    /// The goal.
    pub goal: Goal,
    /// Later changes of the goal: `(t, new goal pose)`, strictly increasing in t.
    pub goal_switches: Vec<(f64, Pose)>,
    /// Time bounds.
    pub time: TimeBounds,
    /// Knots per phase N_p.
    pub knots_per_phase: usize,
    /// The corridor the object is carried in, if the task asks for one (a scenario's
    /// `[corridor]`, with [`Corridor::for_radius`] of the object for what it leaves out).
    pub corridor: Option<Corridor>,
    /// Limits and costs of a motion a partner can live with, if the task asks for them (a
    /// scenario's `[carrying]`, with [`Carrying::default`] for what it leaves out); `None`: the
    /// reference formulation.
    pub carrying: Option<Carrying>,
    /// A fixed structure of the motion, for fixed-structure solves.
    pub structure: Option<Structure>,
    /// Present for impact-aware tasks.
    pub impact: Option<ImpactTask>,
}

/// A problem with one field of a task: the dotted path of the field (as in a scenario file) and
/// what is wrong with it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct FieldError {
    /// Dotted path, e.g. `object.mass` or `agent.end_effectors[1]`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

impl FieldError {
    /// A new error.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self { field: field.into(), problem: problem.into() }
    }
}

fn finite(field: &str, v: f64) -> Result<f64, FieldError> {
    if v.is_finite() { Ok(v) } else { Err(FieldError::new(field, format!("must be a finite number, got {v}"))) }
}

/// `0 < v ≤ max`.
fn positive(field: &str, v: f64, max: f64) -> Result<f64, FieldError> {
    finite(field, v)?;
    if v <= 0.0 {
        return Err(FieldError::new(field, format!("must be positive, got {v}")));
    }
    if v > max {
        return Err(FieldError::new(field, format!("{v} is beyond the accepted maximum {max}")));
    }
    Ok(v)
}

/// `0 ≤ v ≤ max`.
fn non_negative(field: &str, v: f64, max: f64) -> Result<f64, FieldError> {
    finite(field, v)?;
    if v < 0.0 {
        return Err(FieldError::new(field, format!("must not be negative, got {v}")));
    }
    if v > max {
        return Err(FieldError::new(field, format!("{v} is beyond the accepted maximum {max}")));
    }
    Ok(v)
}

fn bounded(field: &str, v: f64, max_abs: f64) -> Result<f64, FieldError> {
    finite(field, v)?;
    if v.abs() > max_abs {
        return Err(FieldError::new(field, format!("|{v}| is beyond the accepted maximum {max_abs}")));
    }
    Ok(v)
}

fn check_pose(field: &str, p: Pose) -> Result<(), FieldError> {
    bounded(&format!("{field}.x"), p.x, MAX_WORKSPACE)?;
    bounded(&format!("{field}.z"), p.z, MAX_WORKSPACE)?;
    bounded(&format!("{field}.phi"), p.phi, 1e3)?;
    Ok(())
}

fn check_twist(field: &str, v: Twist) -> Result<(), FieldError> {
    bounded(&format!("{field}.x"), v.x, MAX_SPEED)?;
    bounded(&format!("{field}.z"), v.z, MAX_SPEED)?;
    bounded(&format!("{field}.phi"), v.phi, MAX_SPEED)?;
    Ok(())
}

fn check_partner_params(field: &str, p: &PartnerParams) -> Result<(), FieldError> {
    check_pose(&format!("{field}.goal"), p.goal)?;
    check_twist(&format!("{field}.goal_velocity"), p.goal_velocity)?;
    for (i, k) in p.stiffness.iter().enumerate() {
        non_negative(&format!("{field}.stiffness[{i}]"), *k, MAX_GAIN)?;
    }
    for (i, d) in p.damping.iter().enumerate() {
        non_negative(&format!("{field}.damping[{i}]"), *d, MAX_GAIN)?;
    }
    Ok(())
}

fn check_switch_times<'a>(field: &str, times: impl Iterator<Item = &'a f64>, max_total: f64) -> Result<(), FieldError> {
    let mut previous = f64::NEG_INFINITY;
    for (i, &at) in times.enumerate() {
        let f = format!("{field}[{i}].at");
        non_negative(&f, at, max_total)?;
        if at <= previous {
            return Err(FieldError::new(f, format!("switch times must increase strictly ({at} after {previous})")));
        }
        previous = at;
    }
    Ok(())
}

impl Task {
    /// The partner's parameters in force at time `t`.
    pub fn partner_at(&self, t: f64) -> Option<&PartnerParams> {
        self.partner.as_ref().map(|p| p.params_at(t))
    }

    /// The partner is `params` from `at` on: the switches after `at` are dropped (they were
    /// what was believed before), and a partner is added if the task had none.
    pub fn switch_partner(&mut self, at: f64, params: PartnerParams) {
        match &mut self.partner {
            Some(p) => {
                p.switches.retain(|(t, _)| *t < at);
                p.switches.push((at, params));
            }
            None => self.partner = Some(Partner { initial: params, switches: Vec::new() }),
        }
    }

    /// The goal is `pose` from `at` on: the goal switches after `at` are dropped.
    pub fn switch_goal(&mut self, at: f64, pose: Pose) {
        self.goal_switches.retain(|(t, _)| *t < at);
        self.goal_switches.push((at, pose));
    }

    /// The task as the robot is told it: the partner and the goal it starts with, without the
    /// switches (a change of mind the partner has not yet had). What the partner does later is
    /// for the robot to find out (dcm-control's estimator).
    pub fn without_switches(&self) -> Task {
        let mut told = self.clone();
        told.goal_switches.clear();
        if let Some(p) = &mut told.partner {
            p.switches.clear();
        }
        told
    }

    /// The goal pose in force at time `t`.
    pub fn goal_at(&self, t: f64) -> Pose {
        self.goal_switches.iter().rev().find(|(at, _)| *at <= t).map_or(self.goal.pose, |(_, p)| *p)
    }

    /// Scenario name with the variant, e.g. `hardware_box_90/robot_leads`.
    pub fn full_name(&self) -> String {
        match &self.variant {
            Some(v) => format!("{}/{v}", self.name),
            None => self.name.clone(),
        }
    }

    /// Checks every number and every relation between fields; the error names the field with
    /// the dotted path a scenario file uses (`object.mass`, `goal.pose.x`, …).
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.name.trim().is_empty() {
            return Err(FieldError::new("name", "must not be empty"));
        }
        positive("object.mass", self.object.mass, MAX_MASS)?;
        positive("object.inertia", self.object.inertia, MAX_INERTIA)?;
        positive("object.friction", self.object.friction, MAX_FRICTION)?;
        self.validate_agent()?;
        self.validate_start_and_goal()?;
        self.validate_time_and_limits()?;
        self.validate_structure()?;
        self.validate_switches()?;
        self.validate_impact()
    }

    /// The end-effectors, their bounds and the workspace.
    fn validate_agent(&self) -> Result<(), FieldError> {
        let agent = &self.agent;
        match agent.end_effectors.as_slice() {
            [_] => {}
            [a, b] if a.side == Side::Left && b.side == Side::Right => {}
            [_, _] => {
                return Err(FieldError::new("agent.end_effectors", "two end-effectors must be [\"left\", \"right\"]"));
            }
            many => {
                return Err(FieldError::new(
                    "agent.end_effectors",
                    format!("the agent has one or two end-effectors, got {}", many.len()),
                ));
            }
        }
        for e in &agent.end_effectors {
            positive("agent.max_force", e.max_force, MAX_FORCE)?;
            if let Some(a) = e.max_acceleration {
                positive("agent.max_acceleration", a, 1e4)?;
            }
        }
        let ws = agent.workspace;
        for (axis, range) in [("x", ws.x), ("z", ws.z)] {
            let f = format!("agent.workspace.{axis}");
            bounded(&format!("{f}[0]"), range[0], MAX_WORKSPACE)?;
            bounded(&format!("{f}[1]"), range[1], MAX_WORKSPACE)?;
            if range[0] >= range[1] {
                return Err(FieldError::new(f, format!("needs min < max, got [{}, {}]", range[0], range[1])));
            }
        }
        non_negative("agent.free_margin", agent.free_margin, 1.0)?;

        Ok(())
    }

    /// The workspace as the start and goal see it, and its description for errors.
    fn inside_workspace(&self) -> (impl Fn(Pose) -> bool, String) {
        let ws = self.agent.workspace;
        let describe = format!("[{}, {}] × [{}, {}] m", ws.x[0], ws.x[1], ws.z[0], ws.z[1]);
        (move |p: Pose| ws.contains(Vec2::new(p.x, p.z)), describe)
    }

    /// Start and goal states, where they are, and the start contacts.
    fn validate_start_and_goal(&self) -> Result<(), FieldError> {
        let agent = &self.agent;
        check_pose("start.pose", self.start.pose)?;
        check_twist("start.velocity", self.start.velocity)?;
        check_pose("goal.pose", self.goal.pose)?;
        check_twist("goal.velocity", self.goal.velocity)?;
        let (inside, describe_ws) = self.inside_workspace();
        // An impact task's object arrives from outside the workspace; any other starts inside it.
        if self.impact.is_none() && !inside(self.start.pose) {
            return Err(FieldError::new(
                "start.pose",
                format!(
                    "the object starts at ({}, {}), outside the workspace {describe_ws}",
                    self.start.pose.x, self.start.pose.z
                ),
            ));
        }
        // For impact tasks the workspace bounds the end-effector only: the object's goal is where
        // it comes to rest after being halted (or pushed), which may be beyond the arm's reach.
        if self.impact.is_none() && !inside(self.goal.pose) {
            return Err(FieldError::new(
                "goal.pose",
                format!("the goal ({}, {}) is outside the workspace {describe_ws}", self.goal.pose.x, self.goal.pose.z),
            ));
        }
        for (i, c) in self.start_contacts.iter().enumerate() {
            let f = format!("start.contacts.{}", c.side);
            if agent.end_effector(c.side).is_none() {
                return Err(FieldError::new(f, format!("the agent has no {} end-effector", c.side)));
            }
            bounded(&f, c.beta, 1e3)?;
            if self.start_contacts[..i].iter().any(|d| d.side == c.side) {
                return Err(FieldError::new(f, "given twice"));
            }
        }

        Ok(())
    }

    /// Time bounds, the corridor, the carrying limits and the knots.
    fn validate_time_and_limits(&self) -> Result<(), FieldError> {
        let t = self.time;
        positive("time.max_total", t.max_total, MAX_TIME)?;
        positive("time.max_contact_phase", t.max_contact_phase, MAX_TIME)?;
        positive("time.max_free_phase", t.max_free_phase, MAX_TIME)?;
        positive("time.min_phase", t.min_phase, MAX_TIME)?;
        if t.min_phase >= t.max_contact_phase.min(t.max_free_phase) {
            return Err(FieldError::new("time.min_phase", "must be below both maximum phase durations"));
        }

        if let Some(c) = self.corridor {
            positive("corridor.half_width", c.half_width, MAX_WORKSPACE)?;
            let m = c.angle_margin.to_degrees();
            if !(0.0..=180.0).contains(&m) {
                return Err(FieldError::new("corridor.angle_margin_deg", format!("must be in [0, 180]°, got {m:.1}")));
            }
        }

        if let Some(c) = self.carrying {
            positive("carrying.max_speed", c.max_speed, MAX_SPEED)?;
            positive("carrying.max_turn_rate_deg", c.max_turn_rate.to_degrees(), MAX_SPEED.to_degrees())?;
            non_negative("carrying.min_free_phase", c.min_free_phase, MAX_TIME)?;
            non_negative("carrying.duration_weight", c.duration_weight, 1e6)?;
            non_negative("carrying.smoothness_weight", c.smoothness_weight, 1e6)?;
            let v = self.start.velocity;
            if self.impact.is_none() && (v.x.abs().max(v.z.abs()) > c.max_speed || v.phi.abs() > c.max_turn_rate) {
                return Err(FieldError::new(
                    "start.velocity",
                    format!(
                        "faster than the carrying limits ({} m/s, {:.0}°/s): raise them in [carrying]",
                        c.max_speed,
                        c.max_turn_rate.to_degrees()
                    ),
                ));
            }
        }

        if !(2..=MAX_KNOTS_PER_PHASE).contains(&self.knots_per_phase) {
            return Err(FieldError::new(
                "knots_per_phase",
                format!("must be between 2 and {MAX_KNOTS_PER_PHASE}, got {}", self.knots_per_phase),
            ));
        }

        Ok(())
    }

    /// The structure's rows against the agent's end-effectors.
    fn validate_structure(&self) -> Result<(), FieldError> {
        let agent = &self.agent;
        if let Some(s) = &self.structure {
            let sides = agent.sides();
            for side in &sides {
                if s.row(*side).is_none() {
                    return Err(FieldError::new(
                        format!("structure.{side}"),
                        "missing: every end-effector needs a row",
                    ));
                }
            }
            for row in &s.rows {
                let f = format!("structure.{}", row.end_effector);
                if !sides.contains(&row.end_effector) {
                    return Err(FieldError::new(f, format!("the agent has no {} end-effector", row.end_effector)));
                }
                if row.in_contact.is_empty() || row.in_contact.len() > MAX_PHASES {
                    return Err(FieldError::new(
                        f,
                        format!("needs between 1 and {MAX_PHASES} phases, got {}", row.in_contact.len()),
                    ));
                }
                if row.in_contact.len() != s.phase_count() {
                    return Err(FieldError::new(f, "every row of the structure must have the same number of phases"));
                }
            }
        }

        Ok(())
    }

    /// The partner and its switches, and the goal's switches.
    fn validate_switches(&self) -> Result<(), FieldError> {
        let t = self.time;
        let (inside, describe_ws) = self.inside_workspace();
        if let Some(p) = &self.partner {
            check_partner_params("partner", &p.initial)?;
            check_switch_times("switches", p.switches.iter().map(|(at, _)| at), t.max_total)?;
            for (i, (_, params)) in p.switches.iter().enumerate() {
                check_partner_params(&format!("switches[{i}].partner"), params)?;
            }
        }
        check_switch_times("switches", self.goal_switches.iter().map(|(at, _)| at), t.max_total)?;
        for (i, (_, pose)) in self.goal_switches.iter().enumerate() {
            check_pose(&format!("switches[{i}].goal"), *pose)?;
            if !inside(*pose) {
                return Err(FieldError::new(
                    format!("switches[{i}].goal"),
                    format!("outside the workspace {describe_ws}"),
                ));
            }
        }

        Ok(())
    }

    /// An impact task's stiffness bounds, acceleration bound and push target.
    fn validate_impact(&self) -> Result<(), FieldError> {
        let agent = &self.agent;
        if let Some(imp) = &self.impact {
            let [lo, hi] = imp.alpha_bounds;
            positive("impact.alpha_bounds[0]", lo, 1e3)?;
            positive("impact.alpha_bounds[1]", hi, 1e3)?;
            if lo >= hi {
                return Err(FieldError::new("impact.alpha_bounds", format!("needs min < max, got [{lo}, {hi}]")));
            }
            if agent.end_effectors.iter().any(|e| e.max_acceleration.is_none()) {
                return Err(FieldError::new("agent.max_acceleration", "impact-aware tasks need a bound on it"));
            }
            if let ImpactObjective::HaltAndPush { target } = imp.objective {
                // Whether the end-effector can reach it is the impact planner's to check (it
                // knows the line of approach).
                bounded("impact.push_target", target, MAX_WORKSPACE)?;
            }
        }
        Ok(())
    }
}
