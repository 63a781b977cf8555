//! Phase-based hybrid trajectory optimisation (SPEC §2–3), assembled from the small blocks in
//! `blocks.rs` on the NLP layer.
//!
//! A [`Segment`] is one problem for a fixed structure of the motion: a HOLM primitive (two
//! phases) or a whole path (any number of phases). Each phase has `N` intervals and its own
//! duration variable; knots at phase boundaries are shared, so `P` phases have `P·N + 1` knots.
//! Per knot the object has pose, velocity and acceleration. An end-effector in contact has the
//! two coefficients of the friction cone's vertex form per knot and one polar contact angle β
//! per contact run (it sticks). A free end-effector has polar coordinates (β, ρ) and their
//! rates per knot, integrated trapezoidally, kept clear of the surface, and joined to the
//! contact points where it breaks and makes contact.

mod assemble;
mod blocks;
mod checker;
mod from_plan;
mod primitive;
mod shift;
#[cfg(test)]
mod tests;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

pub use checker::{CheckReport, CheckTolerances, check_plan};
pub use from_plan::{solved_runs, solved_segments};
pub use primitive::{ArmPhases, Primitive};
pub use shift::MIN_REMAINING_PHASE;

use crate::friction::FrictionCone;
use crate::geometry::{PolarSpline, Vec2};
use crate::model::{
    Carrying, Corridor, Goal, Object, PartnerParams, Pose, Side, State, Structure, Task, TimeBounds, Twist, Workspace,
};
use crate::nlp::{Problem, ProblemError, Settings, SolveResult, solver_for};
use crate::plan::{
    EndEffectorKnot, Knot, PLAN_FORMAT_VERSION, PhaseTiming, Plan, Segment as PlanSegment, SegmentOrigin, SolverStats,
};

/// How an end-effector is at the start of a segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum EndEffectorStart {
    /// Holding the object at polar angle `beta`.
    Contact {
        /// Contact angle (rad, object frame).
        beta: f64,
    },
    /// Free, at polar coordinates `(beta, rho)` in the object frame.
    Free {
        /// Polar angle (rad).
        beta: f64,
        /// Distance from the centre of mass (m).
        rho: f64,
    },
}

impl EndEffectorStart {
    /// The polar angle, in contact or free.
    pub fn beta(&self) -> f64 {
        match *self {
            EndEffectorStart::Contact { beta } | EndEffectorStart::Free { beta, .. } => beta,
        }
    }
}

/// Where a segment starts: the object's state and each end-effector's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentStart {
    /// Object state.
    pub state: State,
    /// Per end-effector, in the segment's order.
    pub end_effectors: Vec<EndEffectorStart>,
}

/// Weights of the cost terms.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostWeights {
    /// Final position error, per m².
    pub goal_position: f64,
    /// Final angle error, per rad².
    pub goal_angle: f64,
    /// Final velocity error.
    pub goal_velocity: f64,
    /// Force regularisation, per N² of each cone coefficient at each knot.
    pub force: f64,
    /// Object path length (squared steps between knots).
    pub object_path: f64,
    /// Free end-effector path length (squared steps between knots).
    pub free_path: f64,
    /// Distance of a last contact angle to its target (`SegmentSpec::contact_targets`), per rad².
    pub contact_target: f64,
    /// Distance of each knot's pose to the straight line from the start to the goal (by knot
    /// index), per m² (and per rad² times the object's radius squared): keeps the object on its
    /// way instead of letting it drop into the partner's springs between start and goal. 0 (the
    /// reference formulation's) by default; the bilevel planner sets it.
    pub object_tracking: f64,
    /// Change of the object's acceleration between consecutive knots, per (m/s²)² (and per
    /// (rad/s²)² times the object's radius squared), added to [`Carrying`]'s when carrying.
    /// 0 (the reference formulation's) by default. Without it, solutions chatter: knot
    /// accelerations alternating in sign (±60 rad/s² on bench tasks; the integration's
    /// alternating mode costs nothing but the forces' small regularisation), so that the same
    /// segment started 10 ms later is a different problem. The control case, a solved segment
    /// re-solved warm along its solution, wants it: 1e-3 takes its median to 2–3 SQP iterations
    /// on every primitive (docs/nlp.md).
    #[serde(default)]
    pub object_smoothness: f64,
    /// Distance of each knot's pose but the first to a reference pose of its own that can be
    /// moved without building the NLP again ([`Segment::set_plan_reference`]), per m² (and per
    /// rad² times the object's radius squared): a receding horizon kept on the plan it
    /// executes rather than free to wander off along the many nearly-as-cheap ways to its goal.
    /// 0 (no such cost) by default; the MPC sets it.
    #[serde(default)]
    pub plan_tracking: f64,
    /// Distance of each phase's duration to a reference of its own, moved with the poses' (per
    /// s²; only with `plan_tracking`): the plan's timing kept unless keeping it costs more,
    /// since a phase drawn out or cut short is the plan at another time. 0 by default.
    #[serde(default)]
    pub plan_timing: f64,
    /// Distance of each knot's velocity but the first's to its reference's, moved with the
    /// poses' (per (m/s)², per (rad/s)² times the object's radius squared; only with
    /// `plan_tracking`). 0 by default.
    #[serde(default)]
    pub plan_tracking_velocity: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            goal_position: 100.0,
            goal_angle: 10.0,
            goal_velocity: 1.0,
            force: 1e-4,
            object_path: 1e-2,
            free_path: 1e-2,
            contact_target: 10.0,
            object_tracking: 0.0,
            object_smoothness: 0.0,
            plan_tracking: 0.0,
            plan_timing: 0.0,
            plan_tracking_velocity: 0.0,
        }
    }
}

/// Options of the transcription.
#[derive(Clone, Debug, PartialEq)]
pub struct TranscriptionOptions {
    /// Intervals per phase, N.
    pub knots_per_phase: usize,
    /// Cost weights.
    pub weights: CostWeights,
    /// Whether the force is zero at the knots where a contact is made or broken
    /// (pre-contact: on the surface, f = 0).
    pub zero_force_at_switch: bool,
    /// Bound on the object's velocity (m/s, rad/s) and on a free end-effector's polar rates
    /// (rad/s, m/s), per component, as in the reference formulation (10). Without it a free
    /// hand may spin round the object at tens of rad/s in early iterations, where its path
    /// cost is small, which leaves the solver far from any sensible motion.
    pub max_rate: f64,
    /// Whether a free run's polar rates are zero at the knots where it leaves or reaches the
    /// surface (the hand at rest relative to the object at a make or break): without it a hand
    /// may land on the object at metres per second, an impact the plan does not model. The
    /// reference formulation has no such condition; the HOLM bench turns it off to match it.
    pub soft_switch: bool,
    /// Fraction of the friction coefficient held in reserve: forces are planned inside the cone
    /// of μ·(1 − margin). Executed with real contacts (dcm-sim), a plan with its forces on the
    /// cone's edge (where the optimum usually puts them) slips at the first disturbance; with
    /// 20 % in reserve `box_translate_rotate` executes to millimetres (docs/sim.md). The
    /// reference formulation has none; the HOLM bench sets 0 to match it.
    pub friction_margin: f64,
    /// The corridor the object stays in at every knot (`None`: none, the reference
    /// formulation), round the straight line from the segment's start to its goal, or round
    /// `corridor_way`. With one, a structure that cannot carry the object along (one hand
    /// holding it from above while the other moves) is infeasible, and the planner looks for
    /// another (docs/search.md).
    pub object_corridor: Option<Corridor>,
    /// The way (start and end poses `[x, z, φ]`) the corridor is round, if not the segment's
    /// own start and goal: a planner chaining segments gives the whole leg's, so that the object
    /// cannot sink a little further in every segment; the orientation may then range over what
    /// the segment and the whole leg turn through.
    pub corridor_way: Option<[[f64; 3]; 2]>,
    /// Limits on the object's speed and turning rate, the least duration of a flight, and the
    /// costs of the duration and of changes of acceleration (a motion a partner can live with);
    /// `None`: the reference formulation (only `max_rate`, no duration cost).
    pub carrying: Option<Carrying>,
    /// Longest time between two knots (s): a phase lasts at most `knots_per_phase` times it.
    /// The trapezoidal integration between knots is the physics only while the knots are close
    /// beside the fastest motion the object has of itself — the partner's spring-damper,
    /// `ω = √(K/M)` per DoF — and a plan with knots half a second apart under a partner of
    /// 20 N·m/rad moves in ways rapier does not (docs/sim.md: executed, such plans ended
    /// tens of centimetres off with kilonewton peaks). `None`: the reference formulation,
    /// bounded by the task's phase durations only.
    pub max_knot_interval: Option<f64>,
    /// Whether the object's dynamics take a constant external wrench on it, world frame
    /// `[f_x, f_z, τ]`, moved in place ([`Segment::set_external_wrench`]; zero until then):
    /// what a controller estimates the model is missing (a push, a heavier object).
    pub external_wrench: bool,
}

/// The knot interval dcm plans a task with: [`MAX_KNOT_INTERVAL`], or less where the partner's
/// spring-damper is faster — `KNOT_PHASE / ω` with `ω = max(√(K/M), D/(2M))` over the DoFs (the
/// rotation's with the object's inertia) and over every partner the task switches to.
pub fn knot_interval_for(task: &Task) -> f64 {
    let mass = [task.object.mass, task.object.mass, task.object.inertia];
    let params = task.partner.iter().flat_map(|p| std::iter::once(&p.initial).chain(p.switches.iter().map(|(_, q)| q)));
    let omega = params
        .flat_map(|q| (0..3).map(move |d| (q.stiffness[d], q.damping[d], d)))
        .map(|(k, damping, d)| (k / mass[d]).sqrt().max(0.5 * damping / mass[d]))
        .fold(0.0f64, f64::max);
    if omega > 0.0 { MAX_KNOT_INTERVAL.min(KNOT_PHASE / omega) } else { MAX_KNOT_INTERVAL }
}

/// The least swing of a seeded flight's landing angle where it has no knot to lift
/// (`Segment::swing_short_flights`), and its size where the object does not turn in the flight:
/// any swing gives the clearance a first-order sensitivity (on `box_translate_rotate/knots_2`
/// both hands at ±0.05 to ±0.6 rad converged, by both methods).
pub const MIN_SEED_SWING: f64 = 0.1;

/// The least knots per phase for a one-arm agent: a lone pusher's phases are a push and a
/// glide, which the partner's spring may take a second or more to carry out; at six knots of
/// at most 50 ms a phase lasted 0.3 s and the pushes ended away from the goal
/// (dyadic_push_2m/field_diagonal: 8.3 cm and 73° off; with 20 knots it plans to the goal
/// and executes to 1.1 cm and 0.1°; 30 knots planned two more pushes that did not execute).
pub const LONE_KNOTS_PER_PHASE: usize = 20;

/// The longest knot interval of any task (s): measured on the catalogue, where 50 ms executed to
/// millimetres and 100 ms to centimetres (docs/sim.md).
pub const MAX_KNOT_INTERVAL: f64 = 0.05;

/// How far (rad) the partner's spring-damper may turn its own motion between two knots: at 0.3
/// the trapezoid's frequency error, `(ω Δt)² / 12`, stays under 1 %.
pub const KNOT_PHASE: f64 = 0.3;

impl TranscriptionOptions {
    /// The defaults with the task's knots per phase, corridor and carrying limits: how dcm
    /// plans the task.
    ///
    /// The knots are at most [`knot_interval_for`] apart; where that would leave a phase no
    /// longer than twice the task's least phase (`time.min_phase`, e.g. a regrasp the task wants
    /// slow), the phases get more knots instead, and a one-arm agent's get at least
    /// [`LONE_KNOTS_PER_PHASE`].
    pub fn for_task(task: &Task) -> Self {
        let dt = knot_interval_for(task);
        let mut knots = (2.0 * task.time.min_phase / dt).ceil() as usize;
        if task.agent.end_effectors.len() == 1 {
            knots = knots.max(LONE_KNOTS_PER_PHASE);
        }
        Self {
            knots_per_phase: task.knots_per_phase.max(knots),
            object_corridor: task.corridor,
            carrying: task.carrying,
            max_knot_interval: Some(dt),
            ..Self::default()
        }
    }
}

/// The friction cone the forces are planned in.
fn planning_cone(spec: &SegmentSpec, options: &TranscriptionOptions) -> FrictionCone {
    FrictionCone::new(spec.object.friction * (1.0 - options.friction_margin))
}

impl Default for TranscriptionOptions {
    fn default() -> Self {
        Self {
            knots_per_phase: 6,
            weights: CostWeights::default(),
            zero_force_at_switch: true,
            max_rate: 10.0,
            soft_switch: true,
            friction_margin: 0.2,
            object_corridor: None,
            corridor_way: None,
            carrying: None,
            max_knot_interval: None,
            external_wrench: false,
        }
    }
}

/// The initial guess.
#[derive(Clone, Debug, PartialEq)]
pub enum Seed {
    /// No motion: the object stays at its start, forces zero, free end-effectors stay where they
    /// start (the reference work's "zero initial guess").
    Rest,
    /// The object moves along a straight line in pose space from the start to the goal.
    Interpolated,
    /// A full vector of decision variables (a warm start from a previous solution).
    Vector(Vec<f64>),
    /// Fifth-order polynomials in time between the start and the goal (SPEC §4's outer-level
    /// trajectory): the object's pose, velocity and acceleration from a quintic time scaling
    /// (at rest at both ends); a free end-effector lifted off the surface and carried round
    /// to its landing target (`SegmentSpec::contact_targets`) along the same scaling; a
    /// landing contact angle at its target.
    Quintic,
}

/// Why a segment could not be set up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TranscriptionError {
    /// The structure does not fit the end-effectors or the start.
    #[error("structure: {0}")]
    Structure(String),
    /// The start does not fit the structure.
    #[error("start: {0}")]
    Start(String),
    /// The NLP could not be built.
    #[error("problem: {0}")]
    Problem(#[from] ProblemError),
    /// A seed of the wrong size.
    #[error("seed has {found} values, the problem {expected}")]
    SeedSize {
        /// Values given.
        found: usize,
        /// Variables.
        expected: usize,
    },
}

/// The physical and task data a segment needs.
#[derive(Clone, Debug)]
pub struct SegmentSpec {
    /// Name of the task it belongs to.
    pub task: String,
    /// The object.
    pub object: Object,
    /// Gravity along −z (m/s²).
    pub gravity: f64,
    /// The partner's parameters during the segment.
    pub partner: Option<PartnerParams>,
    /// End-effector workspace.
    pub workspace: Workspace,
    /// Free end-effectors' clearance from the surface (m).
    pub free_margin: f64,
    /// Upper bound on each cone coefficient (N).
    pub max_force: f64,
    /// End-effectors, in order.
    pub sides: Vec<Side>,
    /// The structure of the motion, rows in the order of `sides`.
    pub structure: Structure,
    /// Time bounds.
    pub time: TimeBounds,
    /// Start.
    pub start: SegmentStart,
    /// Goal.
    pub goal: Goal,
    /// Per end-effector (in `sides` order), a contact angle its last contact run should take
    /// (rad, object frame), in the cost (`CostWeights::contact_target`): how the outer level
    /// says which slot a regrasp aims for. Empty, or `None` for an end-effector: no target.
    pub contact_targets: Vec<Option<f64>>,
    /// Per end-effector (in `sides` order), bounds `[lo, hi]` on the contact angle of its last
    /// contact run (rad, object frame, `lo < hi`), when that run is a landing: how the outer
    /// level keeps a landing on the face it aims for and off the rounded corners, where a hand
    /// held alone slides off when executed. Empty, or `None` for an end-effector: unbounded.
    pub contact_windows: Vec<Option<[f64; 2]>>,
}

impl SegmentSpec {
    /// The whole task with its own structure of the motion, start contacts and goal.
    pub fn from_task(task: &Task, structure: &Structure) -> Result<Self, TranscriptionError> {
        // One segment has one set of partner parameters and one goal; changes during the task
        // are for replanning from the state at the switch.
        let switches = task.partner.as_ref().map_or(0, |p| p.switches.len()) + task.goal_switches.len();
        if switches > 0 {
            return Err(TranscriptionError::Start(format!(
                "the task switches its goal or partner during the motion ({switches} switches); a fixed-structure \
                 solve uses one goal and one partner — switches are handled by replanning"
            )));
        }
        let sides = task.agent.sides();
        let end_effectors = sides
            .iter()
            .map(|side| match task.start_contacts.iter().find(|c| c.side == *side) {
                Some(c) => Ok(EndEffectorStart::Contact { beta: c.beta }),
                None => Err(TranscriptionError::Start(format!(
                    "the {side} end-effector has no start contact (start.contacts); a free start needs a position"
                ))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            task: task.full_name(),
            object: task.object.clone(),
            gravity: task.gravity.acceleration(),
            partner: task.partner_at(0.0).copied(),
            workspace: task.agent.workspace,
            free_margin: task.agent.free_margin,
            max_force: task.agent.max_force(),
            sides,
            structure: structure.clone(),
            time: task.time,
            start: SegmentStart { state: task.start, end_effectors },
            goal: task.goal,
            contact_targets: Vec::new(),
            contact_windows: Vec::new(),
        })
    }
}

/// Where each quantity sits in the vector of decision variables.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Phases.
    pub phases: usize,
    /// Intervals per phase.
    pub intervals: usize,
    /// Per phase: duration variable.
    pub durations: Vec<usize>,
    /// Per knot: pose `[x, z, φ]`.
    pub pose: Vec<[usize; 3]>,
    /// Per knot: velocity.
    pub velocity: Vec<[usize; 3]>,
    /// Per knot: acceleration.
    pub acceleration: Vec<[usize; 3]>,
    /// Per end-effector: its runs of equal contact state.
    pub runs: Vec<Vec<Run>>,
}

/// A maximal run of consecutive phases in which an end-effector's contact state is the same.
#[derive(Clone, Debug)]
pub enum Run {
    /// In contact at one angle.
    Contact {
        /// First and last phase.
        phases: (usize, usize),
        /// First and last knot.
        knots: (usize, usize),
        /// The contact angle variable.
        beta: usize,
        /// Per knot of the run: the two cone coefficients.
        forces: Vec<[usize; 2]>,
    },
    /// Free.
    Free {
        /// First and last phase.
        phases: (usize, usize),
        /// First and last knot.
        knots: (usize, usize),
        /// Per knot: `[β, ρ, β̇, ρ̇]`.
        polar: Vec<[usize; 4]>,
    },
}

impl Run {
    /// First and last phase.
    pub fn phases(&self) -> (usize, usize) {
        match self {
            Run::Contact { phases, .. } | Run::Free { phases, .. } => *phases,
        }
    }

    /// First and last knot.
    pub fn knots(&self) -> (usize, usize) {
        match self {
            Run::Contact { knots, .. } | Run::Free { knots, .. } => *knots,
        }
    }
}

impl Layout {
    /// Knots.
    pub fn knots(&self) -> usize {
        self.pose.len()
    }

    /// Phase of interval `i` (between knots `i` and `i + 1`).
    pub fn phase_of_interval(&self, i: usize) -> usize {
        (i / self.intervals).min(self.phases - 1)
    }

    /// The contact run of end-effector `e` holding knot `k`: its β variable and coefficients.
    pub fn contact_at(&self, e: usize, k: usize) -> Option<(usize, [usize; 2])> {
        self.runs[e].iter().find_map(|r| match r {
            Run::Contact { knots, beta, forces, .. } if k >= knots.0 && k <= knots.1 => {
                Some((*beta, forces[k - knots.0]))
            }
            _ => None,
        })
    }

    /// The free run of end-effector `e` holding knot `k`: its polar variables there.
    pub fn free_at(&self, e: usize, k: usize) -> Option<[usize; 4]> {
        self.runs[e].iter().find_map(|r| match r {
            Run::Free { knots, polar, .. } if k >= knots.0 && k <= knots.1 => Some(polar[k - knots.0]),
            _ => None,
        })
    }
}

/// A segment: its NLP, ready to solve, and how to read a solution back into a [`Plan`].
pub struct Segment {
    spec: SegmentSpec,
    options: TranscriptionOptions,
    spline: Arc<PolarSpline>,
    problem: Problem,
    layout: Layout,
    /// The first phase's duration bounds as built, before any time elapsed in it
    /// ([`Segment::set_elapsed`]).
    first_phase_bounds: (f64, f64),
    /// The row of the bound on the total time.
    total_time_row: Option<usize>,
    /// The references of the plan-tracking costs (when weighted).
    plan_references: assemble::PlanReferences,
    /// The clearance rows at the first phase's knots of each free run that starts the
    /// segment (a flight under way): the row and the run's `[β, ρ]` variables there.
    first_clearances: Vec<(usize, [usize; 2])>,
    /// The rate variables `[β̇, ρ̇]` at knot 0 of each free run that starts the segment, with
    /// their bounds as built.
    first_rates: Vec<(usize, (f64, f64))>,
    /// The external wrench the dynamics take (with `TranscriptionOptions::external_wrench`).
    external: Option<Arc<blocks::SharedValues<3>>>,
}

/// A segment as the planner solved it, with what it takes to solve it again: what a
/// receding-horizon controller re-solves from measured states while the plan is executed.
#[derive(Clone, Debug)]
pub struct SolvedSegment {
    /// Its data.
    pub spec: SegmentSpec,
    /// Its transcription's options.
    pub options: TranscriptionOptions,
    /// The solution vector.
    pub x: Vec<f64>,
    /// When it starts in the plan (s).
    pub start: f64,
}

/// A solved (or failed) segment.
pub struct SegmentSolution {
    /// What the solver reported.
    pub result: SolveResult,
    /// The plan — only when the solve succeeded (`Converged` or `Acceptable`).
    pub plan: Option<Plan>,
    /// Where the segment ends, for chaining (only on success).
    pub end: Option<SegmentStart>,
}

impl Segment {
    /// Builds the NLP of a segment (`assemble.rs`: each variable set, constraint set and cost
    /// term in turn).
    pub fn new(spec: SegmentSpec, options: TranscriptionOptions) -> Result<Self, TranscriptionError> {
        assemble::validate(&spec, &options)?;
        let spline = Arc::new(spec.object.shape.spline().clone());
        let external = options.external_wrench.then(|| Arc::new(blocks::SharedValues::new([0.0; 3])));
        let (problem, layout, plan_references) =
            assemble::Assembly::new(&spec, &options, spline.clone(), external.clone()).build()?;
        let (lo, hi) = problem.variable_bounds();
        let first_phase_bounds = (lo[layout.durations[0]], hi[layout.durations[0]]);
        let total_time_row = problem.block_names().0.iter().find(|(name, _)| *name == "total_time").map(|(_, r)| *r);
        let rows: std::collections::HashMap<&str, usize> = problem.block_names().0.into_iter().collect();
        let mut first_clearances = Vec::new();
        let mut first_rates = Vec::new();
        let (lo, hi) = problem.variable_bounds();
        for (e, runs) in layout.runs.iter().enumerate() {
            if let Some(Run::Free { knots, polar, .. }) = runs.iter().find(|r| r.knots().0 == 0) {
                for j in [polar[0][2], polar[0][3]] {
                    first_rates.push((j, (lo[j], hi[j])));
                }
                for (k, q) in polar.iter().enumerate().take(layout.intervals.min(knots.1) + 1).skip(1) {
                    if let Some(&row) = rows.get(format!("{}/clearance/{k}", spec.sides[e]).as_str()) {
                        first_clearances.push((row, [q[0], q[1]]));
                    }
                }
            }
        }
        Ok(Self {
            spec,
            options,
            spline,
            problem,
            layout,
            first_phase_bounds,
            total_time_row,
            plan_references,
            first_clearances,
            first_rates,
            external,
        })
    }

    /// The NLP.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// Where each quantity sits in the decision vector.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The transcription's options.
    pub fn options(&self) -> &TranscriptionOptions {
        &self.options
    }

    /// The segment's data.
    pub fn spec(&self) -> &SegmentSpec {
        &self.spec
    }

    /// Number of decision variables.
    pub fn variables(&self) -> usize {
        self.problem.num_variables()
    }

    /// What the segment solves: the HOLM primitive of its structure, or the whole path.
    pub fn kind(&self) -> crate::plan::SegmentKind {
        crate::plan::SegmentKind::of_structure(&self.spec.structure)
    }

    /// The kind's name, e.g. `Cnt&Sw2Cnt`, or `whole-path`.
    pub fn name(&self) -> String {
        self.kind().name()
    }

    /// The initial guess for a seed.
    pub fn seed(&self, seed: &Seed) -> Result<Vec<f64>, TranscriptionError> {
        let mut x = self.problem.initial_point().to_vec();
        match seed {
            Seed::Rest => {}
            Seed::Vector(v) => {
                if v.len() != x.len() {
                    return Err(TranscriptionError::SeedSize { found: v.len(), expected: x.len() });
                }
                x.copy_from_slice(v);
            }
            Seed::Quintic => self.quintic_seed(&mut x),
            Seed::Interpolated => {
                let l = &self.layout;
                let knots = l.knots();
                let total: f64 = l.durations.iter().map(|&d| x[d]).sum();
                let (a, b) = (self.spec.start.state.pose.to_array(), self.spec.goal.pose.to_array());
                for kk in 1..knots {
                    let s = kk as f64 / (knots - 1) as f64;
                    for d in 0..3 {
                        x[l.pose[kk][d]] = a[d] + s * (b[d] - a[d]);
                        if kk < knots - 1 {
                            x[l.velocity[kk][d]] = (b[d] - a[d]) / total;
                        }
                    }
                }
                self.swing_short_flights(&mut x);
            }
        }
        Ok(x)
    }

    /// Seeds each flight of two intervals between a break and a make to land away from where it
    /// took off. With soft switches its radial rate is zero at both ends, so the integration puts
    /// its middle knot at the mean of the ends' radii: it clears the surface there only by a swing
    /// Δβ of its landing angle (the chord of r(β) passes outside the surface by about Δβ²·r''/8).
    /// Seeded at no swing, the clearance row has no first-order sensitivity to the swing and no
    /// linearisation of the constraints is feasible, so an SQP cannot leave the seed
    /// (docs/nlp.md, `knots_2`). Such a flight lands where a hand that kept still in the world
    /// would: at its take-off angle less the object's turn over the flight in the seed, by at
    /// least [`MIN_SEED_SWING`]; each knot keeps its height above the surface, and the hand's
    /// later runs move with the landing. For the interpolated seed, whose hands stay at their
    /// start's angles (the quintic one lands a flight at its target when it has one).
    fn swing_short_flights(&self, x: &mut [f64]) {
        if !self.options.soft_switch {
            return;
        }
        let l = &self.layout;
        let (lo, hi) = self.problem.variable_bounds();
        for runs in &l.runs {
            let mut offset = 0.0;
            for (g, run) in runs.iter().enumerate() {
                match run {
                    Run::Contact { beta, .. } => x[*beta] = (x[*beta] + offset).clamp(lo[*beta], hi[*beta]),
                    Run::Free { knots: (k0, k1), polar, .. } => {
                        let swing = if polar.len() <= 3 && g > 0 && g + 1 < runs.len() {
                            let turn = x[l.pose[*k1][2]] - x[l.pose[*k0][2]];
                            if turn.abs() >= MIN_SEED_SWING { -turn } else { MIN_SEED_SWING }
                        } else {
                            0.0
                        };
                        let n = (polar.len() - 1).max(1) as f64;
                        for (i, q) in polar.iter().enumerate() {
                            let height = x[q[1]] - self.spline.radius(x[q[0]]);
                            let beta = x[q[0]] + offset + swing * i as f64 / n;
                            x[q[0]] = beta;
                            x[q[1]] = (self.spline.radius(beta) + height).clamp(lo[q[1]], hi[q[1]]);
                        }
                        offset += swing;
                    }
                }
            }
        }
    }

    /// Fills `x` with the quintic outer-level trajectory (durations as they are in `x`).
    fn quintic_seed(&self, x: &mut [f64]) {
        let l = &self.layout;
        let times = self.knot_times(x);
        let total = times.last().copied().unwrap_or(1.0).max(1e-9);
        // s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives in time.
        let scaling = |t: f64, span: f64| {
            let u = (t / span).clamp(0.0, 1.0);
            (
                u * u * u * (10.0 - 15.0 * u + 6.0 * u * u),
                30.0 * u * u * (1.0 - u) * (1.0 - u) / span,
                60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (span * span),
            )
        };
        let (a, b) = (self.spec.start.state.pose.to_array(), self.spec.goal.pose.to_array());
        for kk in 1..l.knots() {
            let (s, ds, dds) = scaling(times[kk], total);
            for d in 0..3 {
                x[l.pose[kk][d]] = a[d] + s * (b[d] - a[d]);
                x[l.velocity[kk][d]] = ds * (b[d] - a[d]);
                x[l.acceleration[kk][d]] = dds * (b[d] - a[d]);
            }
        }
        for (e, runs) in l.runs.iter().enumerate() {
            let target = self.spec.contact_targets.get(e).copied().flatten();
            for (g, run) in runs.iter().enumerate() {
                match run {
                    Run::Contact { beta, .. } => {
                        if let Some(t) = target
                            && g + 1 == runs.len()
                            && g > 0
                        {
                            x[*beta] = t;
                        }
                    }
                    Run::Free { knots: (k0, k1), polar, .. } => {
                        let (b0, r0) = (x[polar[0][0]], x[polar[0][1]]);
                        let b1 = match (target, runs.get(g + 1)) {
                            (Some(t), Some(Run::Contact { .. })) => t,
                            _ => b0,
                        };
                        let span = (times[*k1] - times[*k0]).max(1e-9);
                        let lift = 2.0 * self.spec.free_margin;
                        for (i, q) in polar.iter().enumerate() {
                            let t = times[k0 + i] - times[*k0];
                            let (s, ds, _) = scaling(t, span);
                            let beta = b0 + s * (b1 - b0);
                            // Off the surface by the margin and more in mid-flight.
                            let bump = 4.0 * s * (1.0 - s);
                            let rho = self.spline.radius(beta)
                                + lift * bump
                                + (r0 - self.spline.radius(b0)).max(0.0) * (1.0 - s);
                            if i > 0
                                || !matches!(self.spec.start.end_effectors[e], EndEffectorStart::Free { .. })
                                || *k0 > 0
                            {
                                x[q[0]] = beta;
                                x[q[1]] = rho;
                            }
                            x[q[2]] = ds * (b1 - b0);
                            x[q[3]] = lift * 4.0 * (1.0 - 2.0 * s) * ds;
                        }
                    }
                }
            }
        }
        // Within the variables' bounds.
        let (lo, hi) = self.problem.variable_bounds();
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(lo[i], hi[i]);
        }
    }

    /// Solves from a seed with the given settings, by the method they name.
    pub fn solve(&self, seed: &Seed, settings: &Settings) -> Result<SegmentSolution, TranscriptionError> {
        let x0 = self.seed(seed)?;
        let result = solver_for(&self.problem, settings.clone()).solve_from(&x0, None);
        Ok(self.solution(result))
    }

    /// Reads a solver result back: a plan and an end state when it succeeded.
    pub fn solution(&self, result: SolveResult) -> SegmentSolution {
        if !result.status.is_success() {
            return SegmentSolution { result, plan: None, end: None };
        }
        let plan = self.plan(&result);
        let end = Some(self.end_state(&result.x));
        SegmentSolution { plan: Some(plan), end, result }
    }

    /// Knot times of a solution vector.
    pub fn knot_times(&self, x: &[f64]) -> Vec<f64> {
        let l = &self.layout;
        let mut t = vec![0.0; l.knots()];
        for i in 1..l.knots() {
            let p = l.phase_of_interval(i - 1);
            t[i] = t[i - 1] + x[l.durations[p]] / l.intervals as f64;
        }
        t
    }

    /// Where solution `x` ends the segment: the object's state and each end-effector's.
    pub fn end_state(&self, x: &[f64]) -> SegmentStart {
        let l = &self.layout;
        let last = l.knots() - 1;
        let get = |v: [usize; 3]| [x[v[0]], x[v[1]], x[v[2]]];
        let state =
            State { pose: Pose::from_array(get(l.pose[last])), velocity: Twist::from_array(get(l.velocity[last])) };
        let end_effectors = (0..self.spec.sides.len())
            .map(|e| match (l.contact_at(e, last), l.free_at(e, last)) {
                (Some((beta, _)), _) => EndEffectorStart::Contact { beta: x[beta] },
                (None, Some(q)) => EndEffectorStart::Free { beta: x[q[0]], rho: x[q[1]] },
                (None, None) => EndEffectorStart::Free { beta: 0.0, rho: 0.0 },
            })
            .collect();
        SegmentStart { state, end_effectors }
    }

    fn plan(&self, result: &SolveResult) -> Plan {
        let stats = SolverStats::of(result, self.problem.num_variables());
        self.plan_of(&result.x, 0.0, SegmentOrigin::Solved { stats })
    }

    /// The plan of solution vector `x`, its knot times from `t0`, its one segment obtained as
    /// `origin` says.
    pub(crate) fn plan_of(&self, x: &[f64], t0: f64, origin: SegmentOrigin) -> Plan {
        let l = &self.layout;
        let times: Vec<f64> = self.knot_times(x).into_iter().map(|t| t0 + t).collect();
        let cone = planning_cone(&self.spec, &self.options);
        let get = |v: [usize; 3]| [x[v[0]], x[v[1]], x[v[2]]];
        let knots = (0..l.knots())
            .map(|kk| {
                let pose = Pose::from_array(get(l.pose[kk]));
                let velocity = Twist::from_array(get(l.velocity[kk]));
                let centre = Vec2::new(pose.x, pose.z);
                let end_effectors = (0..self.spec.sides.len())
                    .map(|e| match (l.contact_at(e, kk), l.free_at(e, kk)) {
                        (Some((beta, [a1, a2])), _) => {
                            let b = self.spline.boundary(x[beta]);
                            let f = cone.force(b.normal, [x[a1], x[a2]]).rotated(pose.phi);
                            EndEffectorKnot {
                                position: centre + b.point.rotated(pose.phi),
                                in_contact: true,
                                contact_angle: Some(x[beta]),
                                force: f,
                                stiffness: None,
                                damping: None,
                                polar_rates: Some([0.0, 0.0]),
                            }
                        }
                        (None, Some(q)) => EndEffectorKnot {
                            position: centre + Vec2::polar(x[q[0]]).scale(x[q[1]]).rotated(pose.phi),
                            in_contact: false,
                            contact_angle: None,
                            force: Vec2::default(),
                            stiffness: None,
                            damping: None,
                            polar_rates: Some([x[q[2]], x[q[3]]]),
                        },
                        (None, None) => EndEffectorKnot {
                            position: centre,
                            in_contact: false,
                            contact_angle: None,
                            force: Vec2::default(),
                            stiffness: None,
                            damping: None,
                            polar_rates: None,
                        },
                    })
                    .collect();
                Knot { t: times[kk], pose, velocity, end_effectors }
            })
            .collect::<Vec<_>>();
        let phases = (0..l.phases)
            .map(|p| PhaseTiming {
                start: times[p * l.intervals],
                duration: x[l.durations[p]],
                in_contact: self.spec.structure.rows.iter().map(|r| r.in_contact[p]).collect(),
            })
            .collect();
        let end = times[times.len() - 1];
        Plan {
            format_version: PLAN_FORMAT_VERSION,
            task: self.spec.task.clone(),
            object: self.spec.object.fingerprint(),
            end_effectors: self.spec.sides.clone(),
            knots,
            phases,
            structure: self.spec.structure.clone(),
            segments: vec![PlanSegment { primitive: self.kind(), start: t0, end, origin }],
        }
    }
}
