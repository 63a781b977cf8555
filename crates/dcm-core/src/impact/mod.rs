//! Impact-aware multi-mode trajectory optimisation (SPEC §6): one impedance-controlled
//! end-effector meets an object that arrives at speed and brings it to rest (`Halt`), or halts
//! it and pushes it back to a target (`HaltAndPush`), planning the stiffness with the motion.
//!
//! The motion happens along the object's **line of approach**: the line through its centre
//! along its start velocity. Positions on it are measured from the object's start (`s`, m),
//! with the axis pointing from the end-effector into the object, so the force the end-effector
//! applies is positive and the arriving object moves towards −s. The box workspace cut by the
//! line is an interval of s; it bounds the end-effector (SPEC §6: "box workspace").
//!
//! [`ImpactMethod::Aware`] is the multi-mode transcription. Its modes are pairs of contact
//! state and controller stage, in the order
//!
//! | phase | contact | stage | what happens |
//! | --- | --- | --- | --- |
//! | approach | free | — | the end-effector moves, bounded `|c̈| ≤ a_max`, and meets the object |
//! | absorb | contact | l = −1 | the force builds from zero through the stage's α; the object comes to rest |
//! | push | contact | l = +1 | `Halt`: held at rest, force back to zero; `HaltAndPush`: pushed to the target |
//!
//! The contact force follows `f̈ + 2α_l ḟ + α_l² f = α_l² f_d` with one α per stage and the
//! set-point `f_d` held over each interval; the plan's impedance is `K = α_l² M`,
//! `D = 2√(M K)`. The end-effector's velocity may jump at the make knot (it takes the object's);
//! the approach's own acceleration is integrated into its velocity everywhere else. In contact
//! the end-effector moves with the object, so the object's deceleration is bounded by the
//! arm's `a_max` too. The cost weighs, in this order of importance: the impact velocity (the
//! end-effector's velocity against the object's at the make knot), the force effort `∫f²`,
//! how far the set-point has to lead the force (what a soft stage costs), the absorbing stage's
//! stiffness (softer is safer), time and arm effort.
//!
//! [`ImpactMethod::Agnostic`] is the baseline the reference compares with: the same end-effector,
//! workspace, bounds and time and effort cost, but no modes, no transmission model and no
//! impact term: the force is a non-negative variable at every knot, tied to the gap only by
//! the relaxed complementarity `f · gap ≤ ε`.
//!
//! Both return a [`Plan`] (one end-effector, world frame) with the solver's status: a plan
//! that did not converge says so, through [`ImpactPlan::converged`] and its segment's origin.

mod blocks;
#[cfg(test)]
mod tests;

use std::time::Instant;

use blocks::{
    Coast, Complementarity, Integration, Lead, SquaredDifference, SquaredIntegral, Transmission, WeightedSum,
};

use crate::geometry::Vec2;
use crate::model::{FieldError, ImpactObjective, Pose, Side, Structure, StructureRow, Task, Twist};
use crate::nlp::{ProblemBuilder, ProblemError, Settings, SolveResult, VarRange, solver_for};
use crate::plan::{
    EndEffectorKnot, Knot, PLAN_FORMAT_VERSION, PhaseTiming, Plan, Segment, SegmentKind, SegmentOrigin, SolverStats,
};

/// Which model plans the contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ImpactMethod {
    /// The multi-mode transcription with the force-transmission model and the stiffness profile.
    #[default]
    Aware,
    /// The baseline: complementarity only, no transmission model, no stiffness.
    Agnostic,
}

impl ImpactMethod {
    /// Both, baseline last.
    pub const ALL: [ImpactMethod; 2] = [ImpactMethod::Aware, ImpactMethod::Agnostic];

    /// `impact_aware` or `impact_agnostic`.
    pub fn name(self) -> &'static str {
        match self {
            ImpactMethod::Aware => "impact_aware",
            ImpactMethod::Agnostic => "impact_agnostic",
        }
    }

    /// Parses [`ImpactMethod::name`] (also `aware` / `agnostic`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "impact_aware" | "aware" => Some(ImpactMethod::Aware),
            "impact_agnostic" | "agnostic" => Some(ImpactMethod::Agnostic),
            _ => None,
        }
    }
}

/// Intervals per phase. The baseline has one phase of `approach + absorb + push` intervals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImpactKnots {
    /// Free approach.
    pub approach: usize,
    /// Contact, stage l = −1.
    pub absorb: usize,
    /// Contact, stage l = +1.
    pub push: usize,
}

impl Default for ImpactKnots {
    /// A push is resolved finely: with α₊₁ at 20/s the force settles in a quarter second, and
    /// coarser knots let the discretisation, not the model, choose α₊₁.
    fn default() -> Self {
        Self { approach: 10, absorb: 20, push: 30 }
    }
}

impl ImpactKnots {
    /// The defaults for `task`: a halt's last stage only holds the object at rest, so a few
    /// knots do.
    pub fn for_task(task: &Task) -> Self {
        match task.impact.map(|i| i.objective) {
            Some(ImpactObjective::Halt) => Self { push: 4, ..Self::default() },
            _ => Self::default(),
        }
    }
}

impl ImpactKnots {
    /// All intervals.
    pub fn total(&self) -> usize {
        self.approach + self.absorb + self.push
    }
}

/// Weights of the cost terms, in the scaled units of the problem (force as f/M in m/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactWeights {
    /// Per second of the plan.
    pub time: f64,
    /// On `∫c̈²` of the free end-effector.
    pub arm_effort: f64,
    /// On `∫(f/M)²` (aware; the baseline has `force_regularisation`).
    pub force: f64,
    /// On `∫(f_d − f)²/M²`: the set-point's lead over the force (aware).
    pub lead: f64,
    /// On `(ċ − ẏ)²` at the make knot (aware).
    pub impact: f64,
    /// On `α₋₁²`: stiffness while absorbing (aware).
    pub compliance: f64,
    /// On `(α_max − α₊₁)²`: the pushing stage's preference for stiffness (aware; small, it only
    /// settles α₊₁ when the stage carries no force).
    pub push_stiffness: f64,
    /// On `∫(f/M)²` in the baseline: a regularisation that makes its force unique.
    pub force_regularisation: f64,
}

impl Default for ImpactWeights {
    fn default() -> Self {
        Self {
            time: 0.02,
            arm_effort: 1e-3,
            force: 1.0,
            lead: 1.0,
            impact: 100.0,
            compliance: 0.01,
            push_stiffness: 1e-3,
            force_regularisation: 1e-5,
        }
    }
}

/// Settings of an impact plan.
#[derive(Clone, Debug, PartialEq)]
pub struct ImpactSettings {
    /// Which model.
    pub method: ImpactMethod,
    /// Intervals per phase.
    pub knots: ImpactKnots,
    /// Cost weights.
    pub weights: ImpactWeights,
    /// ε of the baseline's relaxed complementarity `f/M · gap ≤ ε` (m²/s²).
    pub complementarity: f64,
    /// The NLP solver's settings.
    pub solver: Settings,
}

impl Default for ImpactSettings {
    fn default() -> Self {
        Self {
            method: ImpactMethod::Aware,
            knots: ImpactKnots::default(),
            weights: ImpactWeights::default(),
            complementarity: 1e-4,
            solver: Settings { max_iterations: 300, ..Settings::default() },
        }
    }
}

impl ImpactSettings {
    /// Default settings for `method` on `task` (its knots from [`ImpactKnots::for_task`]).
    pub fn for_task(task: &Task, method: ImpactMethod) -> Self {
        Self { method, knots: ImpactKnots::for_task(task), ..Self::default() }
    }

    fn validate(&self) -> Result<(), ImpactError> {
        let k = self.knots;
        for (field, n) in [("knots.approach", k.approach), ("knots.absorb", k.absorb), ("knots.push", k.push)] {
            if !(2..=200).contains(&n) {
                return Err(ImpactError::Setting { field, problem: format!("must be in 2..=200, got {n}") });
            }
        }
        let w = self.weights;
        for (field, v) in [
            ("weights.time", w.time),
            ("weights.arm_effort", w.arm_effort),
            ("weights.force", w.force),
            ("weights.lead", w.lead),
            ("weights.impact", w.impact),
            ("weights.compliance", w.compliance),
            ("weights.push_stiffness", w.push_stiffness),
            ("weights.force_regularisation", w.force_regularisation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ImpactError::Setting { field, problem: format!("must be finite and ≥ 0, got {v}") });
            }
        }
        if !(self.complementarity.is_finite() && self.complementarity > 0.0) {
            return Err(ImpactError::Setting {
                field: "complementarity",
                problem: format!("must be positive, got {}", self.complementarity),
            });
        }
        Ok(())
    }
}

/// Why an impact plan could not be set up (a solve that runs and fails is not an error: its
/// status is in the [`ImpactPlan`]).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ImpactError {
    /// The task is not an impact task, or cannot be planned as one; names the task's field.
    #[error("{0}")]
    Task(FieldError),
    /// A setting out of range.
    #[error("setting `{field}`: {problem}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The transcription built a broken problem (a bug).
    #[error("internal: {0}")]
    Problem(#[from] ProblemError),
}

fn task_error(field: &str, problem: impl Into<String>) -> ImpactError {
    ImpactError::Task(FieldError::new(field, problem))
}

/// The geometry of the approach, from the task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    /// The object's centre at the start (world, m): `s = 0`.
    pub origin: Vec2,
    /// Unit axis of the line, from the end-effector into the object (against the start velocity).
    pub axis: Vec2,
    /// The object's orientation, kept throughout (rad).
    pub phi: f64,
    /// The object's speed at the start (m/s).
    pub speed: f64,
    /// Distance from the object's centre to the face the end-effector meets (m).
    pub half_width: f64,
    /// Polar angle of that contact point in the object frame (rad).
    pub contact_angle: f64,
    /// The workspace on the line: `[s_min, s_max]` of the end-effector (m).
    pub workspace: [f64; 2],
    /// Where the end-effector waits at the start: the workspace's end nearest the object.
    pub start: f64,
    /// Object mass (kg).
    pub mass: f64,
    /// Bound on the end-effector's acceleration (m/s²).
    pub max_acceleration: f64,
    /// Bound on the contact force (N).
    pub max_force: f64,
    /// Bounds on α.
    pub alpha_bounds: [f64; 2],
    /// The task's bound on the whole plan's duration (s).
    pub max_total: f64,
    /// The task's least phase duration (s).
    pub min_phase: f64,
    /// `Halt`, or the target on the line for `HaltAndPush`.
    pub push_target: Option<f64>,
    /// The end-effector.
    pub side: Side,
}

impl Approach {
    /// The approach of an impact task, or why it has none.
    pub fn of(task: &Task) -> Result<Self, ImpactError> {
        let Some(impact) = task.impact else {
            return Err(task_error("impact", "the task has no [impact] table: it is not an impact task"));
        };
        let [effector] = task.agent.end_effectors.as_slice() else {
            return Err(task_error(
                "agent.end_effectors",
                format!("impact tasks take one end-effector, got {}", task.agent.end_effectors.len()),
            ));
        };
        let Some(max_acceleration) = effector.max_acceleration else {
            return Err(task_error("agent.max_acceleration", "impact-aware tasks need a bound on it"));
        };
        let v = Vec2::new(task.start.velocity.x, task.start.velocity.z);
        let speed = v.norm();
        if speed < 1e-3 {
            return Err(task_error("start.velocity", format!("the object must arrive moving, got {speed} m/s")));
        }
        if task.start.velocity.phi.abs() > 1e-9 {
            return Err(task_error("start.velocity.phi_deg", "the object must arrive without turning"));
        }
        let (min_phase, max_total) = (task.time.min_phase, task.time.max_total);
        if max_total <= 3.0 * min_phase {
            return Err(task_error(
                "time.max_total",
                format!("{max_total} s leaves no room for three phases of at least time.min_phase = {min_phase} s"),
            ));
        }
        let axis = v.scale(-1.0 / speed);
        let pose = task.start.pose;
        // The face the end-effector meets: where the line leaves the object towards −axis.
        let towards = pose.direction_to_object_frame(axis.scale(-1.0));
        let contact_angle = towards.z.atan2(towards.x);
        let boundary = task.object.shape.spline().boundary(contact_angle);
        let normal = boundary.normal;
        if normal.dot(towards) < (5.0f64).to_radians().cos() {
            return Err(task_error(
                "start.pose.phi_deg",
                format!(
                    "the face the object arrives with must be square to its velocity (its normal is {:.1}° off), \
                     or the push would turn it",
                    normal.dot(towards).clamp(-1.0, 1.0).acos().to_degrees()
                ),
            ));
        }
        let half_width = boundary.point.dot(towards);
        // The workspace box cut by the line: lo ≤ origin + s·axis ≤ hi per coordinate.
        let ws = task.agent.workspace;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for (o, a, [blo, bhi]) in [(pose.x, axis.x, ws.x), (pose.z, axis.z, ws.z)] {
            if a.abs() < 1e-12 {
                if o < blo || o > bhi {
                    lo = f64::INFINITY;
                }
                continue;
            }
            let (s0, s1) = ((blo - o) / a, (bhi - o) / a);
            lo = lo.max(s0.min(s1));
            hi = hi.min(s0.max(s1));
        }
        if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
            return Err(task_error("agent.workspace", "does not meet the object's line of approach"));
        }
        if hi >= -half_width {
            return Err(task_error(
                "agent.workspace",
                "reaches the object where it starts: the object must start outside the end-effector's workspace",
            ));
        }
        let push_target = match impact.objective {
            ImpactObjective::Halt => None,
            ImpactObjective::HaltAndPush { target } => {
                if axis.x.abs() < 1e-9 {
                    return Err(task_error(
                        "impact.push_target",
                        "is an x position, and the object does not move in x",
                    ));
                }
                let s = (target - pose.x) / axis.x;
                if !(s - half_width >= lo - 1e-9 && s - half_width <= hi + 1e-9) {
                    return Err(task_error(
                        "impact.push_target",
                        format!(
                            "{target}: the end-effector cannot hold the object there (its face would be at x = {:.3}, \
                             outside the workspace)",
                            pose.x + (s - half_width) * axis.x
                        ),
                    ));
                }
                Some(s)
            }
        };
        Ok(Self {
            origin: Vec2::new(pose.x, pose.z),
            axis,
            phi: pose.phi,
            speed,
            half_width,
            contact_angle,
            workspace: [lo, hi],
            start: hi,
            mass: task.object.mass,
            max_acceleration,
            max_force: effector.max_force,
            alpha_bounds: impact.alpha_bounds,
            max_total,
            min_phase,
            push_target,
            side: effector.side,
        })
    }

    /// The world point at `s` on the line.
    pub fn point(&self, s: f64) -> Vec2 {
        self.origin + self.axis.scale(s)
    }

    /// Largest contact force as f/M (m/s²): the force bound, and in contact the end-effector
    /// moves with the object, so its acceleration bound too.
    fn max_push(&self) -> f64 {
        (self.max_force / self.mass).min(self.max_acceleration)
    }
}

/// An impact plan, with what the solver said and the figures of SPEC §6.
#[derive(Clone, Debug, PartialEq)]
pub struct ImpactPlan {
    /// The model that planned it.
    pub method: ImpactMethod,
    /// The plan (its one segment's origin is `Fallback` with the solver's reason when the
    /// solve did not converge; the knots are then the last iterate).
    pub plan: Plan,
    /// The solver's result.
    pub result: SolveResult,
    /// `[α₋₁, α₊₁]` (aware only).
    pub alpha: Option<[f64; 2]>,
    /// End-effector's velocity against the object's where contact is made (m/s, along the line;
    /// the baseline's at its first contact knot).
    pub impact_velocity: f64,
    /// When contact is made (s).
    pub contact_time: Option<f64>,
    /// Planned contact (s): from the make knot until the object is at rest (halt) or released
    /// at the target (push); the baseline's from its first to its last knot with a force.
    pub contact_duration: f64,
    /// Largest planned contact force (N).
    pub peak_force: f64,
    /// Wall time to build and solve (ms).
    pub plan_ms: f64,
    /// The approach it was planned on.
    pub approach: Approach,
}

impl ImpactPlan {
    /// Whether the solve converged (or reached the acceptable tolerance).
    pub fn converged(&self) -> bool {
        self.result.status.is_success()
    }

    /// `K = α² M` and `D = 2√(M K)` of a stage.
    pub fn impedance(alpha: f64, mass: f64) -> (f64, f64) {
        let k = alpha * alpha * mass;
        (k, 2.0 * (mass * k).sqrt())
    }
}

/// Plans an impact task.
pub fn plan_impact(task: &Task, settings: &ImpactSettings) -> Result<ImpactPlan, ImpactError> {
    settings.validate()?;
    let approach = Approach::of(task)?;
    let clock = Instant::now();
    let (builder, layout) = match settings.method {
        ImpactMethod::Aware => aware(&approach, task, settings),
        ImpactMethod::Agnostic => agnostic(&approach, task, settings),
    };
    let problem = builder.build()?;
    let solve = |x0: &[f64], max_time: f64| {
        let solver = Settings { max_time, ..settings.solver.clone() };
        solver_for(&problem, solver).solve_from(x0, None)
    };
    // Where to bring the object to rest before a push is a choice the local solver does not
    // revisit: as deep into the workspace as the seed goes (a long, soft absorption and a long
    // push), or at the target when it is on the way in (no push). Both are solved and the
    // cheaper kept.
    let mut result = solve(&layout.seed(&approach, HaltDepth::Deep), settings.solver.max_time);
    if settings.method == ImpactMethod::Aware
        && let Some(seed) = layout.seed_at_target(&approach)
    {
        // The time limit is for the whole plan: the second solve gets what the first left.
        let left = settings.solver.max_time - clock.elapsed().as_secs_f64();
        let other = solve(&seed, left.max(0.0));
        let better = match (other.status.is_success(), result.status.is_success()) {
            (true, false) => true,
            (true, true) => other.objective < result.objective,
            _ => false,
        };
        if better {
            result = other;
        }
    }
    let plan_ms = clock.elapsed().as_secs_f64() * 1e3;
    Ok(layout.read(task, &approach, settings.method, result, plan_ms, problem.num_variables()))
}

/// The problem `plan_impact` solves, and its first seed (for derivative checks).
pub fn problem_of(task: &Task, settings: &ImpactSettings) -> Result<(crate::nlp::Problem, Vec<f64>), ImpactError> {
    let approach = Approach::of(task)?;
    let (builder, layout) = match settings.method {
        ImpactMethod::Aware => aware(&approach, task, settings),
        ImpactMethod::Agnostic => agnostic(&approach, task, settings),
    };
    let seed = layout.seed(&approach, HaltDepth::Deep);
    Ok((builder.build()?, seed))
}

/// Where the seeds meet the object: the face position and time at which an end-effector
/// leaving `s_max` at rest at half its acceleration bound reaches the object's speed (at least
/// halfway into the workspace).
fn meeting(ap: &Approach) -> (f64, f64) {
    let [s_lo, s_hi] = ap.workspace;
    let match_distance = ap.speed * ap.speed / ap.max_acceleration;
    let meet = (s_hi - match_distance).max(s_lo + 0.5 * (s_hi - s_lo));
    (meet, (-ap.half_width - meet) / ap.speed)
}

/// The deep seed's stroke: most of the way through the workspace from the meeting point.
fn deep_stroke(ap: &Approach) -> f64 {
    0.8 * (meeting(ap).0 - ap.workspace[0])
}

/// Where a seed brings the object to rest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HaltDepth {
    /// Most of the way through the workspace.
    Deep,
    /// At the push target, when it is on the way.
    AtTarget,
}

/// Where the variables of either transcription sit.
struct Layout {
    /// Phase durations: three for the aware transcription, one for the baseline.
    durations: VarRange,
    /// `[α₋₁, α₊₁]` (aware).
    alpha: Option<VarRange>,
    intervals: [usize; 3],
    /// Object position and velocity per knot.
    y: VarRange,
    v: VarRange,
    /// End-effector position, velocity and acceleration per free knot (aware: knots 0..=make,
    /// the last one before the velocity jump; baseline: every knot).
    c: VarRange,
    w: VarRange,
    u: VarRange,
    /// Force f/M and its rate per contact knot (aware: knots make..=N; baseline: f/M at every
    /// knot, no rate).
    f: VarRange,
    df: Option<VarRange>,
    /// Set-point per contact interval (aware).
    setpoint: Option<VarRange>,
    /// The make knot (aware).
    make: Option<usize>,
}

impl Layout {
    fn knots(&self) -> usize {
        self.y.len
    }

    /// Phase and local interval count of interval `i`.
    fn phase_of(&self, i: usize) -> (usize, usize) {
        if self.alpha.is_none() {
            return (0, self.knots() - 1);
        }
        let [a, b, c] = self.intervals;
        if i < a {
            (0, a)
        } else if i < a + b {
            (1, b)
        } else {
            (2, c)
        }
    }

    fn times(&self, x: &[f64]) -> Vec<f64> {
        let mut t = vec![0.0; self.knots()];
        for i in 1..self.knots() {
            let (p, n) = self.phase_of(i - 1);
            t[i] = t[i - 1] + x[self.durations.at(p)] / n as f64;
        }
        t
    }
}

fn constant(n: usize, v: f64) -> Vec<f64> {
    vec![v; n]
}

/// The object's position and velocity at knots `0..=n`: starting where and as the task says,
/// ending at rest (halt) or at the target moving away (push); `more` adds a transcription's own
/// bounds to `(y_lo, y_hi, v_lo, v_hi)`.
fn object_variables(
    b: &mut ProblemBuilder,
    ap: &Approach,
    n: usize,
    more: impl FnOnce(&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
) -> (VarRange, VarRange) {
    let inf = f64::INFINITY;
    let (mut y_lo, mut y_hi, mut v_lo, mut v_hi) =
        (constant(n + 1, -inf), constant(n + 1, inf), constant(n + 1, -inf), constant(n + 1, inf));
    more(&mut y_lo, &mut y_hi, &mut v_lo, &mut v_hi);
    (y_lo[0], y_hi[0], v_lo[0], v_hi[0]) = (0.0, 0.0, -ap.speed, -ap.speed);
    match ap.push_target {
        None => (v_lo[n], v_hi[n]) = (0.0, 0.0),
        Some(s) => {
            (y_lo[n], y_hi[n]) = (s, s);
            v_lo[n] = 0.0;
        }
    }
    let y = b.add_variables("object position", &y_lo, &y_hi, &constant(n + 1, 0.0));
    let v = b.add_variables("object velocity", &v_lo, &v_hi, &constant(n + 1, 0.0));
    (y, v)
}

/// The free end-effector's position (in the workspace), velocity and acceleration (bounded)
/// at `knots` knots, waiting at rest at its start.
fn end_effector_variables(b: &mut ProblemBuilder, ap: &Approach, knots: usize) -> (VarRange, VarRange, VarRange) {
    let [s_lo, s_hi] = ap.workspace;
    let inf = f64::INFINITY;
    let (mut c_lo, mut c_hi, mut w_lo, mut w_hi) =
        (constant(knots, s_lo), constant(knots, s_hi), constant(knots, -inf), constant(knots, inf));
    (c_lo[0], c_hi[0], w_lo[0], w_hi[0]) = (ap.start, ap.start, 0.0, 0.0);
    let c = b.add_variables("end-effector position", &c_lo, &c_hi, &constant(knots, 0.0));
    let w = b.add_variables("end-effector velocity", &w_lo, &w_hi, &constant(knots, 0.0));
    let a_max = ap.max_acceleration;
    let u = b.add_variables(
        "end-effector acceleration",
        &constant(knots, -a_max),
        &constant(knots, a_max),
        &constant(knots, 0.0),
    );
    (c, w, u)
}

/// The multi-mode transcription.
fn aware(ap: &Approach, task: &Task, settings: &ImpactSettings) -> (ProblemBuilder, Layout) {
    let k = settings.knots;
    let w = settings.weights;
    let n = k.total();
    let make = k.approach;
    let rest = k.approach + k.absorb;
    let (min_phase, max_total) = (task.time.min_phase, task.time.max_total);
    let (inf, h) = (f64::INFINITY, ap.half_width);
    let [s_lo, s_hi] = ap.workspace;
    let f_max = ap.max_push();
    let mut b = ProblemBuilder::new();
    let durations = b.add_variables("durations", &constant(3, min_phase), &constant(3, max_total), &[1.0, 1.0, 0.5]);
    let [a_lo, a_hi] = ap.alpha_bounds;
    let alpha = b.add_variables("alpha", &[a_lo; 2], &[a_hi; 2], &[(a_lo * a_hi).sqrt(), a_hi]);
    // Object: starts where and as the task says; in contact its face is where the end-effector
    // is, so inside the workspace; at the end of the absorbing stage it is at rest.
    let (y, v) = object_variables(&mut b, ap, n, |y_lo, y_hi, v_lo, v_hi| {
        for kk in make..=n {
            y_lo[kk] = s_lo + h;
            y_hi[kk] = s_hi + h;
        }
        (v_lo[rest], v_hi[rest]) = (0.0, 0.0);
    });
    // End-effector in free motion, waiting at rest at the start.
    let (c, wv, u) = end_effector_variables(&mut b, ap, make + 1);
    // Force (as f/M) and its rate in contact: from zero at the make knot, back to zero at the
    // end (a halt leaves the object at rest; a push lets go of it at the target).
    let m = n - make + 1;
    let (f_lo, mut f_hi, mut df_lo, mut df_hi) =
        (constant(m, 0.0), constant(m, f_max), constant(m, -inf), constant(m, inf));
    (f_hi[0], df_lo[0], df_hi[0]) = (0.0, 0.0, 0.0);
    (f_hi[m - 1], df_lo[m - 1], df_hi[m - 1]) = (0.0, 0.0, 0.0);
    let f = b.add_variables("force", &f_lo, &f_hi, &constant(m, 0.0));
    let df = b.add_variables("force rate", &df_lo, &df_hi, &constant(m, 0.0));
    // The set-point is the controller's command: the arm's acceleration bound, either way.
    let setpoint =
        b.add_variables("set-point", &constant(m - 1, -f_max), &constant(m - 1, f_max), &constant(m - 1, 0.0));
    let fk = |kk: usize| f.at(kk - make);
    let dfk = |kk: usize| df.at(kk - make);
    for i in 0..n {
        let (phase, per) = if i < make {
            (0, k.approach)
        } else if i < rest {
            (1, k.absorb)
        } else {
            (2, k.push)
        };
        let t = durations.at(phase);
        let knots = per as f64;
        if phase == 0 {
            b.add_equality(
                "object coasts",
                &[t, y.at(i), v.at(i), y.at(i + 1), v.at(i + 1)],
                &[0.0; 2],
                Coast { knots },
            );
            b.add_equality(
                "end-effector moves",
                &[t, c.at(i), wv.at(i), u.at(i), c.at(i + 1), wv.at(i + 1), u.at(i + 1)],
                &[0.0; 2],
                Integration { knots },
            );
            b.add_cost("arm effort", &[t, u.at(i), u.at(i + 1)], SquaredIntegral { knots, weight: w.arm_effort });
        } else {
            let stage = alpha.at(phase - 1);
            b.add_equality(
                "object is pushed",
                &[t, y.at(i), v.at(i), fk(i), y.at(i + 1), v.at(i + 1), fk(i + 1)],
                &[0.0; 2],
                Integration { knots },
            );
            let set = setpoint.at(i - make);
            b.add_equality(
                "force transmission",
                &[t, stage, set, fk(i), dfk(i), fk(i + 1), dfk(i + 1)],
                &[0.0; 2],
                Transmission { knots },
            );
            b.add_cost("force effort", &[t, fk(i), fk(i + 1)], SquaredIntegral { knots, weight: w.force });
            b.add_cost("set-point lead", &[t, set, fk(i), fk(i + 1)], Lead { knots, weight: w.lead });
        }
    }
    // Free: the end-effector stays off the object; at the make knot it is on its face.
    for i in 0..make {
        b.add_constraint("gap", &[y.at(i), c.at(i)], &[h], &[inf], WeightedSum { weights: vec![1.0, -1.0] });
    }
    b.add_equality("contact is made", &[y.at(make), c.at(make)], &[h], WeightedSum { weights: vec![1.0, -1.0] });
    b.add_constraint("total time", &durations.indices(), &[-inf], &[max_total], WeightedSum { weights: vec![1.0; 3] });
    b.add_cost("impact", &[wv.at(make), v.at(make)], SquaredDifference { weight: w.impact, offset: 0.0 });
    b.add_cost("compliance", &[alpha.at(0)], SquaredDifference { weight: w.compliance, offset: 0.0 });
    b.add_cost("push stiffness", &[alpha.at(1)], SquaredDifference { weight: w.push_stiffness, offset: a_hi });
    b.add_cost("time", &durations.indices(), WeightedSum { weights: vec![w.time; 3] });
    let layout = Layout {
        durations,
        alpha: Some(alpha),
        intervals: [k.approach, k.absorb, k.push],
        y,
        v,
        c,
        w: wv,
        u,
        f,
        df: Some(df),
        setpoint: Some(setpoint),
        make: Some(make),
    };
    (b, layout)
}

/// The impact-agnostic baseline: one phase, complementarity only.
fn agnostic(ap: &Approach, task: &Task, settings: &ImpactSettings) -> (ProblemBuilder, Layout) {
    let n = settings.knots.total();
    let w = settings.weights;
    let (inf, h) = (f64::INFINITY, ap.half_width);
    let mut b = ProblemBuilder::new();
    let durations = b.add_variables("duration", &[task.time.min_phase], &[task.time.max_total], &[2.0]);
    let (y, v) = object_variables(&mut b, ap, n, |_, _, _, _| {});
    let (c, wv, u) = end_effector_variables(&mut b, ap, n + 1);
    // The force is bounded by the agent's force bound only: nothing in this model ties it to
    // the end-effector's motion.
    let mut f_hi = constant(n + 1, ap.max_force / ap.mass);
    if ap.push_target.is_none() {
        f_hi[n] = 0.0;
    }
    let f = b.add_variables("force", &constant(n + 1, 0.0), &f_hi, &constant(n + 1, 0.0));
    let t = durations.at(0);
    let knots = n as f64;
    for i in 0..n {
        b.add_equality(
            "object",
            &[t, y.at(i), v.at(i), f.at(i), y.at(i + 1), v.at(i + 1), f.at(i + 1)],
            &[0.0; 2],
            Integration { knots },
        );
        b.add_equality(
            "end-effector",
            &[t, c.at(i), wv.at(i), u.at(i), c.at(i + 1), wv.at(i + 1), u.at(i + 1)],
            &[0.0; 2],
            Integration { knots },
        );
        b.add_cost("arm effort", &[t, u.at(i), u.at(i + 1)], SquaredIntegral { knots, weight: w.arm_effort });
        b.add_cost("force", &[t, f.at(i), f.at(i + 1)], SquaredIntegral { knots, weight: w.force_regularisation });
    }
    for i in 0..=n {
        b.add_constraint("gap", &[y.at(i), c.at(i)], &[h], &[inf], WeightedSum { weights: vec![1.0, -1.0] });
        b.add_constraint(
            "complementarity",
            &[y.at(i), c.at(i), f.at(i)],
            &[-inf],
            &[settings.complementarity],
            Complementarity { half_width: h },
        );
    }
    b.add_cost("time", &[t], WeightedSum { weights: vec![w.time] });
    let layout = Layout {
        durations,
        alpha: None,
        intervals: [n, 0, 0],
        y,
        v,
        c,
        w: wv,
        u,
        f,
        df: None,
        setpoint: None,
        make: None,
    };
    (b, layout)
}

impl Layout {
    /// A starting point that is physical but not optimal: the end-effector gives way to meet the
    /// object at its speed a little inside the workspace, the object is brought to rest by a
    /// smooth force over most of the rest of the workspace, then held or pushed.
    /// The seed that halts the object at the push target, when that differs from the deep one
    /// (the target is on the object's way in, short of the deep seed's stroke).
    fn seed_at_target(&self, ap: &Approach) -> Option<Vec<f64>> {
        let target = ap.push_target?;
        let (meet, _) = meeting(ap);
        let stroke = meet - (target - ap.half_width);
        (stroke > 1e-3 && (stroke - deep_stroke(ap)).abs() > 1e-3).then(|| self.seed(ap, HaltDepth::AtTarget))
    }

    fn seed(&self, ap: &Approach, depth: HaltDepth) -> Vec<f64> {
        let mut x = vec![0.0; self.initial_len()];
        let [_, s_hi] = ap.workspace;
        let v0 = ap.speed;
        let (meet, t_meet) = meeting(ap);
        let t_meet = t_meet.max(ap.min_phase);
        let stroke = match (depth, ap.push_target) {
            (HaltDepth::AtTarget, Some(target)) if target - ap.half_width < meet => meet - (target - ap.half_width),
            _ => deep_stroke(ap),
        };
        // Within the time the task allows: the absorption at the mean speed v0/2 (at most 60 %
        // of what is left), then a brief hold, or a gentle push over what remains (≤ 3 s).
        let left = ap.max_total - t_meet;
        let t_absorb = (2.0 * stroke / v0).min(0.6 * left).max(ap.min_phase);
        let hold = if ap.push_target.is_some() { (left - t_absorb).min(3.0) } else { 0.5 }.max(ap.min_phase);
        let n = self.knots() - 1;
        match (self.alpha, self.make) {
            (Some(alpha), Some(make)) => {
                let [na, nb, nc] = self.intervals;
                x[self.durations.at(0)] = t_meet;
                x[self.durations.at(1)] = t_absorb;
                x[self.durations.at(2)] = hold;
                let [lo, hi] = ap.alpha_bounds;
                x[alpha.at(0)] = (4.74 / t_absorb).clamp(lo, hi);
                x[alpha.at(1)] = hi;
                for kk in 0..=na {
                    let s = kk as f64 / na as f64;
                    let t = s * t_meet;
                    x[self.y.at(kk)] = -v0 * t;
                    x[self.v.at(kk)] = -v0;
                    // Waits at s_max, then gives way at half its acceleration bound so as to
                    // reach the object's speed at the meeting point (at once, if the object
                    // is too close to wait).
                    let a = (0.5 * ap.max_acceleration).max(v0 / t_meet);
                    let go = (t_meet - v0 / a).max(0.0);
                    let (c, w, u) =
                        if t < go { (s_hi, 0.0, 0.0) } else { (s_hi - 0.5 * a * (t - go).powi(2), -a * (t - go), -a) };
                    x[self.c.at(kk)] = c;
                    x[self.w.at(kk)] = w;
                    x[self.u.at(kk)] = u;
                }
                // Absorb: deceleration 2d sin²(πs) (mean d) from the object's speed to rest.
                let d = v0 / t_absorb;
                let y_meet = meet + ap.half_width;
                for j in 0..=nb {
                    let s = j as f64 / nb as f64;
                    let t = s * t_absorb;
                    let kk = make + j;
                    let phase = std::f64::consts::PI * s;
                    x[self.f.at(kk - make)] = 2.0 * d * phase.sin().powi(2);
                    if let Some(df) = self.df {
                        x[df.at(kk - make)] = 2.0 * d * (2.0 * phase).sin() * std::f64::consts::PI / t_absorb;
                    }
                    // v = −v0 + d (t − sin(2πs) T / 2π)
                    let vel = -v0 + d * (t - (2.0 * phase).sin() * t_absorb / std::f64::consts::TAU);
                    let pos = y_meet - v0 * t
                        + d * (t * t / 2.0
                            + ((2.0 * phase).cos() - 1.0) * t_absorb * t_absorb
                                / (std::f64::consts::TAU * std::f64::consts::TAU));
                    x[self.y.at(kk)] = pos;
                    x[self.v.at(kk)] = vel;
                }
                // Push: from rest, force 2d sin²(πs) with d such that the object covers the
                // distance to the target (it leaves at speed d·T); a halt has d = 0.
                let y_rest = x[self.y.at(make + nb)];
                let goal = ap.push_target.unwrap_or(y_rest);
                let d = 2.0 * (goal - y_rest).max(0.0) / (hold * hold);
                for j in 0..=nc {
                    let s = j as f64 / nc as f64;
                    let t = s * hold;
                    let kk = make + nb + j;
                    let phase = std::f64::consts::PI * s;
                    x[self.f.at(kk - make)] = 2.0 * d * phase.sin().powi(2);
                    if let Some(df) = self.df {
                        x[df.at(kk - make)] = 2.0 * d * (2.0 * phase).sin() * std::f64::consts::PI / hold;
                    }
                    x[self.v.at(kk)] = d * (t - (2.0 * phase).sin() * hold / std::f64::consts::TAU);
                    x[self.y.at(kk)] = y_rest
                        + d * (t * t / 2.0
                            + ((2.0 * phase).cos() - 1.0) * hold * hold
                                / (std::f64::consts::TAU * std::f64::consts::TAU));
                }
                if let Some(setpoint) = self.setpoint {
                    for i in 0..setpoint.len {
                        x[setpoint.at(i)] = x[self.f.at(i)];
                    }
                }
            }
            _ => {
                // The baseline: the end-effector waits at s_max; the object runs into it and is
                // stopped over a few knots.
                let t_reach = (-ap.half_width - s_hi) / v0;
                let total = t_reach + 0.5;
                x[self.durations.at(0)] = total;
                let dt = total / n as f64;
                let stop = 3.0 * dt;
                for kk in 0..=n {
                    let t = kk as f64 * dt;
                    x[self.c.at(kk)] = s_hi;
                    let (pos, vel, force) = if t < t_reach {
                        (-v0 * t, -v0, 0.0)
                    } else if t < t_reach + stop {
                        let tau = t - t_reach;
                        let d = v0 / stop;
                        (-v0 * t_reach - v0 * tau + 0.5 * d * tau * tau, -v0 + d * tau, d)
                    } else {
                        (-v0 * t_reach - 0.5 * v0 * stop, 0.0, 0.0)
                    };
                    x[self.y.at(kk)] = pos;
                    x[self.v.at(kk)] = vel;
                    x[self.f.at(kk)] = force;
                }
                if let Some(s) = ap.push_target {
                    x[self.y.at(n)] = s;
                }
            }
        }
        x
    }

    fn initial_len(&self) -> usize {
        [
            Some(self.durations),
            self.alpha,
            Some(self.y),
            Some(self.v),
            Some(self.c),
            Some(self.w),
            Some(self.u),
            Some(self.f),
            self.df,
            self.setpoint,
        ]
        .into_iter()
        .flatten()
        .map(|r| r.start + r.len)
        .max()
        .unwrap_or(0)
    }

    /// Reads a result back into a plan.
    fn read(
        &self,
        task: &Task,
        ap: &Approach,
        method: ImpactMethod,
        result: SolveResult,
        plan_ms: f64,
        variables: usize,
    ) -> ImpactPlan {
        let x = &result.x;
        let times = self.times(x);
        let n = self.knots() - 1;
        let mass = ap.mass;
        let alpha = self.alpha.map(|a| [x[a.at(0)], x[a.at(1)]]);
        let rows = self.rows(x, ap);
        let knots = self.plan_knots(x, ap, &rows, &times, alpha);
        let phases = self.phases(x, &rows, &times);
        let structure = Structure {
            rows: vec![StructureRow {
                end_effector: ap.side,
                in_contact: phases.iter().map(|p| p.in_contact[0]).collect(),
            }],
        };
        let stats = SolverStats::of(&result, variables);
        let origin = if result.status.is_success() {
            SegmentOrigin::Solved { stats }
        } else {
            SegmentOrigin::Fallback {
                reason: format!("{}: {}", result.status.name(), result.message),
                stats: Some(stats),
            }
        };
        let end = times[n];
        let plan = Plan {
            format_version: PLAN_FORMAT_VERSION,
            task: task.full_name(),
            object: task.object.fingerprint(),
            end_effectors: vec![ap.side],
            knots,
            phases,
            structure,
            segments: vec![Segment { primitive: SegmentKind::Impact(method), start: 0.0, end, origin }],
        };
        let (impact_velocity, contact_time, contact_duration) = self.contact_figures(x, ap, &rows, &times);
        let peak_force = rows.iter().filter(|r| r.3).map(|r| r.2 * mass).fold(0.0, f64::max);
        ImpactPlan {
            method,
            plan,
            result,
            alpha,
            impact_velocity,
            contact_time,
            contact_duration,
            peak_force,
            plan_ms,
            approach: *ap,
        }
    }

    /// Per knot: the end-effector's position and velocity on the line, its force f/M, whether
    /// it is in contact, and the controller stage.
    fn rows(&self, x: &[f64], ap: &Approach) -> Vec<KnotRow> {
        let n = self.knots() - 1;
        let mass = ap.mass;
        let mut rows = Vec::with_capacity(n + 1);
        for kk in 0..=n {
            let (yk, vk) = (x[self.y.at(kk)], x[self.v.at(kk)]);
            let row = match self.make {
                Some(make) if kk >= make => {
                    // A knot's gains hold until the next knot, so the knot that ends the
                    // absorbing stage carries the push's.
                    let stage = if kk < make + self.intervals[1] { 0 } else { 1 };
                    (yk - ap.half_width, vk, x[self.f.at(kk - make)], true, Some(stage))
                }
                Some(_) => (x[self.c.at(kk)], x[self.w.at(kk)], 0.0, false, None),
                None => {
                    let gap = yk - ap.half_width - x[self.c.at(kk)];
                    let fk = x[self.f.at(kk)];
                    // Contact where the force acts (the relaxed complementarity lets a small
                    // force act across a small gap: it is in the plan all the same) or the gap
                    // is closed.
                    (x[self.c.at(kk)], x[self.w.at(kk)], fk, fk * mass > 0.05 || gap <= 1e-6, None)
                }
            };
            rows.push(row);
        }
        rows
    }

    /// The plan's knots from the rows: the object on its line, the end-effector's state, its
    /// gains in the stage it is in.
    fn plan_knots(
        &self,
        x: &[f64],
        ap: &Approach,
        rows: &[KnotRow],
        times: &[f64],
        alpha: Option<[f64; 2]>,
    ) -> Vec<Knot> {
        let n = self.knots() - 1;
        let mass = ap.mass;
        let object_frame_angle = ap.contact_angle;
        (0..=n)
            .map(|kk| {
                let (yk, vk) = (x[self.y.at(kk)], x[self.v.at(kk)]);
                let (ck, wk, fk, contact, stage) = rows[kk];
                let centre = ap.point(yk);
                let (stiffness, damping) = match (alpha, stage) {
                    (Some(a), Some(l)) => {
                        let (kk_, dd) = ImpactPlan::impedance(a[l], mass);
                        (Some(kk_), Some(dd))
                    }
                    _ => (None, None),
                };
                EndEffectorKnot {
                    position: ap.point(ck),
                    in_contact: contact,
                    contact_angle: contact.then_some(object_frame_angle),
                    force: if contact { ap.axis.scale(fk * mass) } else { Vec2::default() },
                    stiffness,
                    damping,
                    // Straight along the line: no turn about the centre, the distance to it changes
                    // at the relative speed.
                    polar_rates: Some([0.0, if contact { 0.0 } else { vk - wk }]),
                }
                .into_knot(
                    times[kk],
                    Pose { x: centre.x, z: centre.z, phi: ap.phi },
                    Twist { x: vk * ap.axis.x, z: vk * ap.axis.z, phi: 0.0 },
                )
            })
            .collect()
    }

    /// Phases: the aware transcription's three, or the runs of the baseline's contact.
    fn phases(&self, x: &[f64], rows: &[KnotRow], times: &[f64]) -> Vec<PhaseTiming> {
        let n = self.knots() - 1;
        let mut phases: Vec<PhaseTiming> = Vec::new();
        match self.make {
            Some(_) => {
                let mut start = 0.0;
                for (p, contact) in [false, true, true].into_iter().enumerate() {
                    let duration = x[self.durations.at(p)];
                    phases.push(PhaseTiming { start, duration, in_contact: vec![contact] });
                    start += duration;
                }
            }
            None => {
                for i in 0..n {
                    let contact = rows[i].3 && rows[i + 1].3;
                    match phases.last_mut() {
                        Some(last) if last.in_contact[0] == contact => last.duration += times[i + 1] - times[i],
                        _ => phases.push(PhaseTiming {
                            start: times[i],
                            duration: times[i + 1] - times[i],
                            in_contact: vec![contact],
                        }),
                    }
                }
            }
        }
        phases
    }

    /// The relative velocity where contact is made, when, and for how long it is planned.
    fn contact_figures(&self, x: &[f64], ap: &Approach, rows: &[KnotRow], times: &[f64]) -> (f64, Option<f64>, f64) {
        let n = self.knots() - 1;
        let mass = ap.mass;
        let first = rows.iter().position(|r| r.3);
        // The relative velocity where contact is made: the aware plan's pre-impact velocity at
        // the make knot; the baseline's at the knot before its first contact (at the contact
        // knot its force has already slowed the object over half an interval).
        let (impact_velocity, contact_time) = match (self.make, first) {
            (Some(make), _) => (x[self.w.at(make)] - x[self.v.at(make)], Some(times[make])),
            (None, Some(kk)) => {
                let before = kk.saturating_sub(1);
                (x[self.w.at(before)] - x[self.v.at(before)], Some(times[kk]))
            }
            (None, None) => (0.0, None),
        };
        // Planned contact: from the make knot to the object at rest (a halt then only holds
        // it) or to the release at the target; the baseline's from its first contact knot to
        // the last one with a force.
        let contact_duration = match (self.make, contact_time) {
            (_, None) => 0.0,
            (Some(make), Some(t0)) if ap.push_target.is_none() => times[make + self.intervals[1]] - t0,
            (Some(_), Some(t0)) => times[n] - t0,
            (None, Some(t0)) => {
                let last = (0..=n).rev().find(|&kk| rows[kk].3 && rows[kk].2 * mass > 0.05);
                last.map_or(0.0, |kk| (times[kk] - t0).max(0.0))
            }
        };
        (impact_velocity, contact_time, contact_duration)
    }
}

/// One knot of an impact plan as read back: position and velocity on the line, force f/M,
/// contact, controller stage.
type KnotRow = (f64, f64, f64, bool, Option<usize>);

impl EndEffectorKnot {
    fn into_knot(self, t: f64, pose: Pose, velocity: Twist) -> Knot {
        Knot { t, pose, velocity, end_effectors: vec![self] }
    }
}
