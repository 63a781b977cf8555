//! The hybrid MPC over a plan's segments (docs/mpc.md).
//!
//! Each planned segment is cut into stages, one per phase: stage `p` is the window of its
//! phases `p..p + horizon` ([`Segment::window`]), so that the running phase is always the first
//! of the NLP a tick solves and the next contact switch stays in its horizon.
//! Every stage holds two copies of its NLP: a tick restarts the idle one at the measured state
//! in place ([`Segment::restart_from`], [`Segment::set_elapsed`]) while the other still holds
//! the last solution, and the SQP moves between them with its QPs ([`SqpWorkspace`]); the
//! QPs of every stage are set up before execution, so that no tick builds one.

use std::time::Instant;

use dcm_core::nlp::{Method, Settings, SolveResult, Solver, Sqp, SqpWorkspace, Status};
use dcm_core::plan::{SegmentOrigin, SolverStats};
use dcm_core::transcription::{MIN_REMAINING_PHASE, Segment, SegmentStart, SolvedSegment, TranscriptionError};
use dcm_core::{Plan, Pose, State};

/// How the MPC runs.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MpcSettings {
    /// Control period (s): a tick every this long.
    pub period: f64,
    /// Intervals per phase of the MPC's NLPs (`None`: the plan's): fewer than the plan's make a
    /// tick cheaper (its cost grows with the knots), seeded by sampling the plan
    /// ([`Segment::seed_from_plan`]).
    pub knots_per_phase: Option<usize>,
    /// Phases in the horizon: a tick solves the running phase and the next `horizon − 1` of
    /// its segment (the rest of the segment where fewer are left), drawn at the end to where
    /// the plan is then; a HOLM primitive's two phases are one horizon of 2.
    pub horizon: usize,
    /// The KKT tolerance at which a tick's SQP stops (scaled residuals, as
    /// `Settings::tolerance`): a tick needs a step towards a moving optimum, not the optimum to
    /// 10⁻⁸. At the solver's default 10⁻⁸ most slow ticks ran all their iterations to no use;
    /// at 10⁻⁵ the bench's tick p99 went from 1.9–3.0 ms to 1.4–1.5 ms, its successes the same.
    pub tolerance: f64,
    /// SQP iterations per tick at most (real-time iteration: the iterate after them is used,
    /// converged or not, when its constraints hold to `max_violation`).
    pub iterations: usize,
    /// Time a tick's solve may take (s): iterations stop after the one that passes it, and the
    /// iterate is used as after the last of `iterations`.
    pub budget: f64,
    /// A tick whose solve takes longer than this (s) overruns: its solution comes too late for
    /// its tick and is not used (the previous prediction goes on), and it is counted.
    pub deadline: f64,
    /// The largest constraint violation (max norm) of an iterate used before it has converged.
    pub max_violation: f64,
    /// How far (m) the measured object may be from the plan's path (`TickReport::plan_error`)
    /// before the plan counts as lost. Not the prediction's end: on 4 intervals a phase's
    /// prediction ends up to 22° from the plan on `unsupported_rotation_90` undisturbed, whose
    /// execution stays within 2° of it. The bench's cases the MPC brings home stray up to
    /// 12 cm and 11° (a push), and 3 cm and 10.5° (mass +30 %).
    pub lost_position: f64,
    /// How far (rad) in orientation, likewise.
    pub lost_angle: f64,
    /// How many ticks in a row may fail or overrun before the plan counts as lost.
    pub lost_after: usize,
    /// How much of the reference's past (s) is kept behind the tick (the hands' controller
    /// reads the contact states around now: a hand that has just let go, say).
    pub history: f64,
    /// SQP iterations of each stage's first solve before execution (from the plan's solution,
    /// setting up its QPs).
    pub warm_up_iterations: usize,
    /// The weight of each knot's distance to the plan's pose at the same point of its phase
    /// (`CostWeights::plan_tracking`, per m²): the MPC goes back to the plan rather than
    /// wandering off along other ways to the segment's goal that cost nearly as little.
    pub plan_tracking: f64,
    /// The weight of each phase's duration's distance to the plan's (per s²; with
    /// `plan_tracking`): a phase drawn out or cut short only where that pays.
    pub plan_timing: f64,
    /// The weight of each knot's velocity's distance to the plan's (per (m/s)²; with
    /// `plan_tracking`).
    pub plan_tracking_velocity: f64,
    /// The tube round the prediction within which the measured state is left to the hands'
    /// impedance (`[x, z, φ, ẋ, ż, φ̇]`: m, rad, m/s, rad/s): a tick starts its NLP from the
    /// last prediction at its time moved towards the measured state by as much of the error
    /// as lies outside the tube, so that a small error is corrected by the stiff feedback at
    /// the simulation's rate and a large one (a push, a heavier object's sag) is planned for
    /// (tube MPC). Zeros: every tick starts at the measured state.
    pub tube: [f64; 6],
    /// The disturbance observer's gain in (0, 1]: each tick the wrench the model is missing is
    /// measured — the object's mass and inertia times its measured acceleration over the tick,
    /// less the wrench the hands' force sensors measured on it, the model's gravity and the
    /// model's partner — and the estimate moves this share of the way to it; the next solve's
    /// dynamics take it (offset-free MPC: a push, a heavier or lighter object, a partner
    /// stiffer than modelled, without changing the model). 0: off. It needs the hands' wrench
    /// ([`Mpc::tick`]); a tick without one leaves the estimate as it is.
    pub disturbance_gain: f64,
    /// The most the estimated wrench may be, per component (N; for the torque, this times
    /// the object's bounding radius, N·m).
    pub disturbance_limit: f64,
    /// The least weight of the velocity at a window's end against its goal's (the plan's
    /// there; `CostWeights::goal_velocity`, per (m/s)²): the segments' own weight (1) let a
    /// window that ends the plan end it early with the object still moving at 0.3 m/s; 10
    /// took the bench from 55 to 58 of its 60 cases (100 lost some of those again).
    pub end_velocity: f64,
    /// The least weight of the object's smoothness (`CostWeights::object_smoothness`) the
    /// MPC's NLPs keep: without it a segment's knot accelerations chatter, and the same segment
    /// a tick later is another problem (docs/nlp.md).
    pub smoothness: f64,
}

impl Default for MpcSettings {
    /// 100 Hz; a horizon of 2 phases of 4 intervals; at most 10 iterations or 4 ms a tick, a
    /// 5 ms deadline (half the period), a violation of 10⁻² at most; lost beyond 15 cm or 15° off the plan's path, or
    /// after 10 ticks in a row that failed or overran; 0.2 s of history; the tracking and
    /// observer weights as measured on the catalogue's tasks (docs/mpc.md).
    fn default() -> Self {
        Self {
            period: 0.01,
            knots_per_phase: Some(4),
            horizon: 2,
            tolerance: 1e-5,
            iterations: 10,
            budget: 4e-3,
            deadline: 0.005,
            max_violation: 1e-2,
            lost_position: 0.15,
            lost_angle: 15f64.to_radians(),
            lost_after: 10,
            history: 0.2,
            warm_up_iterations: 50,
            plan_tracking: 1000.0,
            plan_timing: 1e4,
            plan_tracking_velocity: 1.0,
            smoothness: 1e-3,
            end_velocity: 10.0,
            tube: [0.0; 6],
            disturbance_gain: 0.5,
            disturbance_limit: 50.0,
        }
    }
}

impl MpcSettings {
    /// These settings with neither a time budget nor a deadline: every tick runs its
    /// iterations (or to its tolerance) whatever they take, and its solution is used. A run's
    /// outcome then depends on the iterations alone, not on the machine, its load or the
    /// build (a debug build's ticks take 10–30 times a release build's, and would overrun);
    /// the ticks' times are still measured. For tests and reproducible comparisons, not for
    /// a robot.
    pub fn untimed(self) -> Self {
        Self { budget: f64::INFINITY, deadline: f64::INFINITY, ..self }
    }

    /// Refuses a setting out of range, by name.
    pub fn validate(&self) -> Result<(), MpcError> {
        let bad = |field, problem: String| Err(MpcError::Setting { field, problem });
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.period) {
            return bad("mpc.period", format!("must be a positive time (s), got {}", self.period));
        }
        if self.knots_per_phase.is_some_and(|k| k < 2) {
            return bad("mpc.knots_per_phase", "must be at least 2 intervals a phase".into());
        }
        if self.horizon == 0 {
            return bad("mpc.horizon", "must be at least 1 phase".into());
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad("mpc.tolerance", format!("must be in (0, 1), got {}", self.tolerance));
        }
        if self.iterations == 0 {
            return bad("mpc.iterations", "must be at least 1".into());
        }
        if self.budget.is_nan() || self.budget <= 0.0 {
            return bad("mpc.budget", format!("must be a positive time (s), got {}", self.budget));
        }
        if self.deadline.is_nan() || self.deadline <= 0.0 {
            return bad("mpc.deadline", format!("must be a positive time (s), got {}", self.deadline));
        }
        if !positive(self.max_violation) {
            return bad("mpc.max_violation", format!("must be positive, got {}", self.max_violation));
        }
        if !positive(self.lost_position) {
            return bad("mpc.lost_position", format!("must be a positive distance (m), got {}", self.lost_position));
        }
        if !positive(self.lost_angle) {
            return bad("mpc.lost_angle", format!("must be a positive angle (rad), got {}", self.lost_angle));
        }
        if self.lost_after == 0 {
            return bad("mpc.lost_after", "must be at least 1".into());
        }
        if !(self.history >= 0.0 && self.history.is_finite()) {
            return bad("mpc.history", format!("must be a time ≥ 0 (s), got {}", self.history));
        }
        if !(self.plan_tracking >= 0.0 && self.plan_tracking.is_finite()) {
            return bad("mpc.plan_tracking", format!("must be a weight ≥ 0, got {}", self.plan_tracking));
        }
        if !(self.plan_timing >= 0.0 && self.plan_timing.is_finite()) {
            return bad("mpc.plan_timing", format!("must be a weight ≥ 0, got {}", self.plan_timing));
        }
        if !(self.plan_tracking_velocity >= 0.0 && self.plan_tracking_velocity.is_finite()) {
            return bad(
                "mpc.plan_tracking_velocity",
                format!("must be a weight ≥ 0, got {}", self.plan_tracking_velocity),
            );
        }
        if !(self.end_velocity >= 0.0 && self.end_velocity.is_finite()) {
            return bad("mpc.end_velocity", format!("must be a weight ≥ 0, got {}", self.end_velocity));
        }
        if !(self.smoothness >= 0.0 && self.smoothness.is_finite()) {
            return bad("mpc.smoothness", format!("must be a weight ≥ 0, got {}", self.smoothness));
        }
        if self.tube.iter().any(|r| !(*r >= 0.0 && r.is_finite())) {
            return bad("mpc.tube", format!("must be six radii ≥ 0, got {:?}", self.tube));
        }
        if !(0.0..=1.0).contains(&self.disturbance_gain) {
            return bad("mpc.disturbance_gain", format!("must be in [0, 1], got {}", self.disturbance_gain));
        }
        if !positive(self.disturbance_limit) {
            return bad(
                "mpc.disturbance_limit",
                format!("must be a positive force (N), got {}", self.disturbance_limit),
            );
        }
        if self.warm_up_iterations == 0 {
            return bad("mpc.warm_up_iterations", "must be at least 1".into());
        }
        Ok(())
    }
}

/// Why the MPC could not be set up or tick.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// A setting out of range.
    #[error("{field}: {problem}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// A segment the MPC was given does not fit the plan or cannot be set up.
    #[error("segment {index}: {problem}")]
    Segment {
        /// Its index.
        index: usize,
        /// What is wrong.
        problem: String,
    },
    /// A tick's input is not one (a time before the last tick's, a state not finite).
    #[error("tick: {0}")]
    Tick(String),
}

/// What became of a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TickStatus {
    /// The solve converged; its prediction is the reference.
    Solved,
    /// The solve ran its iterations without converging, its constraints held: its prediction
    /// is the reference (real-time iteration).
    Iterated,
    /// The solve failed: the previous prediction goes on.
    Failed,
    /// The solve took longer than the deadline: the previous prediction goes on.
    Overrun,
    /// A hold or fallback of the plan is under way (no solved segment to solve again): the
    /// reference goes on with it, as long as the plan has it, from where the last prediction
    /// ended.
    Waiting,
    /// The plan's last phase is over: nothing left to solve.
    Done,
}

/// One tick, as the MPC reports it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TickReport {
    /// Time of the tick (s).
    pub t: f64,
    /// The segment in execution: its index among those the MPC was given (dcm-server gives it
    /// the plan's runs of segments, `dcm_core::transcription::solved_runs`).
    pub segment: usize,
    /// The phase of that segment.
    pub phase: usize,
    /// What became of the tick.
    pub status: TickStatus,
    /// The solver's own status (`None` for a tick that did not solve).
    pub solver_status: Option<Status>,
    /// SQP iterations.
    pub iterations: usize,
    /// Wall time of the tick (ms): the seed, the restart, the solve and the new reference.
    pub solve_ms: f64,
    /// Of it, the SQP's own (ms).
    pub sqp_ms: f64,
    /// Of the SQP's, in QP solves (Clarabel) (ms).
    pub qp_ms: f64,
    /// Of the SQP's, making the QPs convex (factorisations searching the Hessian's shift) (ms).
    pub convexification_ms: f64,
    /// The NLP's objective where the solve ended.
    pub objective: f64,
    /// Its constraint violation there (max norm).
    pub violation: f64,
    /// How far the prediction ends from where the plan is at the end of the window solved:
    /// position (m) and angle (rad); zero when nothing was predicted.
    pub end_error: (f64, f64),
    /// How far the measured pose is from the plan's path near this time: the least position
    /// (m) and, separately, the least angle (rad) distance to the plan's knots within
    /// [`PLAN_TIME_SLACK`] of the tick (the MPC retimes phases, so the plan at the same instant
    /// is not where it should be).
    pub plan_error: (f64, f64),
    /// Whether the plan counts as lost after this tick: the measured pose is more than
    /// `lost_position` or `lost_angle` off the plan's path (`plan_error`), or `lost_after`
    /// ticks in a row failed or overran.
    pub lost: bool,
    /// Whether this tick handed over to the next phase or segment.
    pub handover: bool,
    /// The measured pose less the last used prediction's at this tick's time `[x, z, φ]` (m,
    /// rad): how far the world went from what the model foresaw; zero before a prediction.
    pub prediction_error: [f64; 3],
    /// The external wrench the solve's dynamics took, world frame `[f_x, f_z, τ]` (N, N·m):
    /// the disturbance observer's estimate of what the model is missing.
    pub estimated_wrench: [f64; 3],
}

/// Counts over a run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct MpcStats {
    /// Ticks that solved (not `Done`).
    pub ticks: usize,
    /// Of them, converged.
    pub solved: usize,
    /// Of them, used without converging.
    pub iterated: usize,
    /// Of them, failed (the previous prediction went on).
    pub failed: usize,
    /// Of them, overran the deadline (the previous prediction went on).
    pub overruns: usize,
    /// Handovers to the next phase or segment.
    pub handovers: usize,
    /// Ticks after which the plan counted as lost.
    pub lost: usize,
}

/// One stage of the MPC, as it was set up: a window of a planned segment's phases.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StageSummary {
    /// The planned segment (among those the MPC re-solves) and its first phase in the window.
    pub segment: usize,
    /// The window's first phase in that segment.
    pub phase: usize,
    /// Phases in the window.
    pub phases: usize,
    /// Decision variables of its NLP.
    pub variables: usize,
    /// How its solve before execution ended (from the plan's values).
    pub warm_up: Status,
    /// Its iterations.
    pub warm_up_iterations: usize,
    /// The constraint violation of the plan's values in its NLP (how well the plan fits it).
    pub plan_violation: f64,
}

/// One stage: a planned segment from one of its phases on.
struct Stage {
    segment: usize,
    phase: usize,
    /// Two copies of its NLP: one holds the last solution while the other is restarted.
    pair: [Segment; 2],
    /// Its seed from the plan.
    planned: Vec<f64>,
    /// When each of its phases starts in the plan, and how long it lasts (s).
    planned_phases: Vec<(f64, f64)>,
    /// Where its window ends in the plan.
    end: PlannedEnd,
    summary: StageSummary,
    workspace: Option<SqpWorkspace>,
}

/// Where a stage's window ends in the plan.
struct PlannedEnd {
    /// The plan's knot at its end.
    knot: usize,
    pose: Pose,
}

/// What a tick does ([`Mpc::where_at`]).
enum Where {
    Solve {
        stage: usize,
        seed: Vec<f64>,
        same: bool,
        spent: f64,
    },
    /// Until the plan begins the stage given (after a hold or fallback).
    Wait(usize),
    Done,
}

/// The last tick that was used.
struct Last {
    t: f64,
    stage: usize,
    /// Which of the stage's pair holds it.
    copy: usize,
    result: SolveResult,
}

/// The hybrid MPC over a plan's segments (module docs; docs/mpc.md).
pub struct Mpc {
    settings: MpcSettings,
    solver: Settings,
    plan: Plan,
    stages: Vec<Stage>,
    last: Option<Last>,
    /// When the running stage's first phase began (s).
    stage_start: f64,
    reference: Plan,
    prediction: Option<Plan>,
    failures_in_a_row: usize,
    done: bool,
    stats: MpcStats,
    /// The disturbance observer's estimate (world frame).
    wrench: [f64; 3],
    /// The measured state at the last tick, and its time.
    last_measured: Option<(f64, State)>,
    /// The object's mass and inertia, and its bounding radius: the observer's scale.
    inertia: [f64; 3],
    radius: f64,
}

impl Mpc {
    /// An MPC for `plan`, made of `segments` in order (each as the planner solved it, its
    /// start the plan's time where it begins): every stage's NLP is built and solved once from
    /// the plan's solution, so that ticks only restart and iterate. `solver` gives the SQP's
    /// settings (its iteration limit is the settings' `iterations` per tick).
    pub fn new(
        plan: &Plan,
        segments: &[SolvedSegment],
        settings: MpcSettings,
        solver: &Settings,
    ) -> Result<Self, MpcError> {
        settings.validate()?;
        plan.validate().map_err(|e| MpcError::Segment { index: 0, problem: format!("the plan: {e}") })?;
        if segments.is_empty() {
            return Err(MpcError::Segment { index: 0, problem: "an MPC needs at least one segment".into() });
        }
        let tick_settings = Settings {
            method: Method::Sqp,
            max_iterations: settings.iterations,
            max_time: settings.budget,
            tolerance: settings.tolerance,
            acceptable_tolerance: solver.acceptable_tolerance.max(100.0 * settings.tolerance),
            ..solver.clone()
        };
        // The stages' first solves, from the plan, to the ticks' tolerance: their solutions
        // seed the first ticks, and their QPs are the ticks' (the solver's own 10⁻⁸ there left
        // the first ticks of a stage failing in a row on dyadic_box_rotate_180).
        let warm_up = Settings {
            max_iterations: settings.warm_up_iterations,
            max_time: solver.max_time,
            ..tick_settings.clone()
        };
        let mut stages = Vec::new();
        for (index, solved) in segments.iter().enumerate() {
            let refuse = |problem: String| MpcError::Segment { index, problem };
            let transcription = |e: TranscriptionError| refuse(e.to_string());
            let mut options = solved.options.clone();
            options.external_wrench = true;
            options.weights.plan_tracking = settings.plan_tracking;
            options.weights.plan_timing = settings.plan_timing;
            options.weights.plan_tracking_velocity = settings.plan_tracking_velocity;
            options.weights.object_smoothness = options.weights.object_smoothness.max(settings.smoothness);
            options.weights.goal_velocity = options.weights.goal_velocity.max(settings.end_velocity);
            let knots = settings.knots_per_phase.unwrap_or(options.knots_per_phase);
            let resampled = knots != options.knots_per_phase;
            options.knots_per_phase = knots;
            let base = Segment::new(solved.spec.clone(), options).map_err(transcription)?;
            // On another grid than the plan's, the plan sampled onto it.
            let x = if resampled {
                base.seed_from_plan(plan, solved.start).map_err(transcription)?
            } else {
                solved.x.clone()
            };
            let solved = &SolvedSegment { x, ..solved.clone() };
            if solved.x.len() != base.variables() {
                return Err(refuse(format!(
                    "a solution of {} values for a segment of {}",
                    solved.x.len(),
                    base.variables()
                )));
            }
            let times = base.knot_times(&solved.x);
            let n = base.layout().intervals;
            let phases = base.layout().phases;
            let phase_times: Vec<(f64, f64)> =
                (0..phases).map(|q| (solved.start + times[q * n], times[(q + 1) * n] - times[q * n])).collect();
            for phase in 0..phases {
                let to = (phase + settings.horizon).min(phases);
                // Where the window ends in the plan.
                let end = solved.start + times[to * n];
                let knot = plan
                    .knots
                    .iter()
                    .position(|k| (k.t - end).abs() < 1e-6)
                    .ok_or_else(|| refuse(format!("phase {to} begins at {end} s, where the plan has no knot")))?;
                let end = PlannedEnd { knot, pose: plan.knots[knot].pose };
                let (first, seed) = base.window(&solved.x, phase, to).map_err(transcription)?;
                let (second, _) = base.window(&solved.x, phase, to).map_err(transcription)?;
                if settings.plan_tracking > 0.0 {
                    // The plan's own poses, as its knots have them, until a tick moves them.
                    let l = first.layout();
                    let poses: Vec<State> = (1..l.knots())
                        .map(|k| State {
                            pose: Pose::from_array(l.pose[k].map(|v| seed[v])),
                            velocity: dcm_core::Twist::from_array(l.velocity[k].map(|v| seed[v])),
                        })
                        .collect();
                    let durations: Vec<f64> = l.durations.iter().map(|&d| seed[d]).collect();
                    for copy in [&first, &second] {
                        copy.set_plan_reference(&poses, &durations).map_err(transcription)?;
                    }
                }
                // Solved once from the plan's solution: the stage's QPs set up, and its seed
                // the tail's own optimum (the plan's less what the earlier phases spent).
                let mut sqp = Sqp::new(first.problem(), warm_up.clone());
                let r = sqp.solve_from(&seed, None);
                let summary = StageSummary {
                    segment: index,
                    phase,
                    phases: to - phase,
                    variables: first.variables(),
                    warm_up: r.status,
                    warm_up_iterations: r.iteration_count(),
                    plan_violation: r.iterations.first().map_or(f64::NAN, |i| i.constraint_violation),
                };
                let planned = if r.status.is_success() { r.x } else { seed };
                let workspace = sqp.into_workspace().with_settings(tick_settings.clone());
                stages.push(Stage {
                    segment: index,
                    phase,
                    pair: [first, second],
                    planned,
                    planned_phases: phase_times[phase..to].to_vec(),
                    end,
                    summary,
                    workspace: Some(workspace),
                });
            }
        }
        Ok(Self {
            settings,
            solver: tick_settings,
            plan: plan.clone(),
            stages,
            last: None,
            stage_start: segments[0].start,
            reference: plan.clone(),
            prediction: None,
            failures_in_a_row: 0,
            done: false,
            stats: MpcStats::default(),
            wrench: [0.0; 3],
            last_measured: None,
            inertia: [segments[0].spec.object.mass, segments[0].spec.object.mass, segments[0].spec.object.inertia],
            radius: segments[0].spec.object.shape.spline().max_radius(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// What the hands track now: the plan as planned until the first tick, then the last used
    /// tick's prediction spliced in (from its time to the end of its window), followed by the
    /// plan from there to the end of the segment that holds it, moved in time to follow the
    /// prediction.
    pub fn reference(&self) -> &Plan {
        &self.reference
    }

    /// The last used tick's prediction alone: the running segment from that tick to its end.
    pub fn prediction(&self) -> Option<&Plan> {
        self.prediction.as_ref()
    }

    /// Every stage as it was set up.
    pub fn stages(&self) -> Vec<StageSummary> {
        self.stages.iter().map(|s| s.summary.clone()).collect()
    }

    /// The counts so far.
    pub fn stats(&self) -> &MpcStats {
        &self.stats
    }

    /// Whether the plan's last phase is over.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The measured pose less the last prediction's at `t`.
    fn prediction_error(&self, t: f64, measured: State) -> [f64; 3] {
        let Some(p) = &self.prediction else { return [0.0; 3] };
        let Some((a, b)) = p.span() else { return [0.0; 3] };
        let Ok(s) = p.at(t.clamp(a, b)) else { return [0.0; 3] };
        let (m, q) = (measured.pose.to_array(), s.pose.to_array());
        std::array::from_fn(|d| m[d] - q[d])
    }

    /// The disturbance observer (`MpcSettings::disturbance_gain`): from the measured
    /// velocities at the last tick and at `t`, and the hands' mean wrench in between.
    fn observe(&mut self, t: f64, measured: State, hands: Option<[f64; 3]>) {
        if self.last_measured.is_some_and(|(t0, _)| t <= t0) {
            return;
        }
        let previous = self.last_measured.replace((t, measured));
        let (gain, Some(hands), Some((t0, before))) = (self.settings.disturbance_gain, hands, previous) else {
            return;
        };
        let dt = t - t0;
        if gain == 0.0 || dt <= 0.0 {
            return;
        }
        let spec = self.stages[self.last.as_ref().map_or(0, |l| l.stage)].pair[0].spec();
        let partner =
            spec.partner.map_or([0.0; 3], |p| p.wrench(measured.pose.to_array(), measured.velocity.to_array()));
        let (v, w) = (measured.velocity.to_array(), before.velocity.to_array());
        let gravity = [0.0, self.inertia[0] * spec.gravity, 0.0];
        let limit = self.settings.disturbance_limit;
        for d in 0..3 {
            let bound = if d == 2 { limit * self.radius } else { limit };
            let missing = self.inertia[d] * (v[d] - w[d]) / dt + gravity[d] - hands[d] - partner[d];
            self.wrench[d] = (self.wrench[d] + gain * (missing - self.wrench[d])).clamp(-bound, bound);
        }
    }

    /// Where a tick at `t` starts its NLP: the last prediction there (the plan before the
    /// first), moved towards `measured` by the part of the error outside the tube.
    fn tube_start(&self, t: f64, measured: State) -> State {
        let reference = self.prediction.as_ref().unwrap_or(&self.plan);
        let Some((a, b)) = reference.span() else { return measured };
        let Ok(nominal) = reference.at(t.clamp(a, b)) else { return measured };
        let (m, n) = (
            [measured.pose.to_array(), measured.velocity.to_array()].concat(),
            [nominal.pose.to_array(), nominal.velocity.to_array()].concat(),
        );
        let start: [f64; 6] = std::array::from_fn(|d| {
            let e = m[d] - n[d];
            n[d] + e.signum() * (e.abs() - self.settings.tube[d]).max(0.0)
        });
        State {
            pose: Pose::new(start[0], start[1], start[2]),
            velocity: dcm_core::Twist::new(start[3], start[4], start[5]),
        }
    }

    /// What a tick at `t` does: which stage it solves from which seed, whether the last
    /// solution's multipliers fit it, and the time already spent in its first phase (for a
    /// stage begun since the last tick: since the phase began by the last prediction, or by
    /// the plan after a hold); or that it waits (a hold or fallback of the plan is under
    /// way), or that the plan is over.
    fn where_at(&self, t: f64) -> Result<Where, MpcError> {
        let tick = |e: TranscriptionError| MpcError::Tick(e.to_string());
        let (mut s, mut x, mut elapsed, mut same) = match &self.last {
            Some(last) => (last.stage, last.result.x.clone(), t - last.t, true),
            None => (0, self.stages[0].planned.clone(), t - self.stages[0].planned_phases[0].0, false),
        };
        if elapsed < 0.0 && self.last.is_none() {
            return Ok(Where::Wait(0));
        }
        // While the stage's first phase ends before t, on to the next stage (a phase shorter
        // than a period is passed in one tick).
        loop {
            let stage = &self.stages[s];
            let copy = match &self.last {
                Some(last) if same => last.copy,
                _ => 0,
            };
            let segment = &stage.pair[copy];
            let first = x[segment.layout().durations[0]];
            if elapsed < first - MIN_REMAINING_PHASE {
                let seed = if elapsed > 0.0 { segment.shifted_seed(&x, elapsed).map_err(tick)? } else { x };
                // The time spent in the first phase: since the stage began, or in a stage
                // begun since the last tick, since its phase began.
                let spent = if same { t - self.stage_start } else { elapsed }.max(0.0);
                return Ok(Where::Solve { stage: s, seed, same, spent });
            }
            let Some(next) = self.stages.get(s + 1) else {
                return Ok(Where::Done);
            };
            // (Down to MIN_REMAINING_PHASE below zero: the phase began a little after t.)
            elapsed -= first;
            let (window_end, next_start) =
                (stage.planned_phases.last().map_or(0.0, |(a, d)| a + d), next.planned_phases[0].0);
            if next.segment != stage.segment && next_start > window_end + MIN_REMAINING_PHASE {
                // A hold or fallback in between, as long as the plan has it: the reference has
                // it from where the prediction ended, and the next segment begins after it.
                elapsed -= next_start - window_end;
                if elapsed < 0.0 {
                    return Ok(Where::Wait(s + 1));
                }
            }
            x = if next.segment == stage.segment {
                // What the two windows share from the last solution, the rest as planned.
                let mut seed = next.planned.clone();
                segment.map_seed(&x, 1, &next.pair[0], &mut seed).map_err(tick)?;
                seed
            } else {
                next.planned.clone()
            };
            s += 1;
            same = false;
        }
    }

    /// One tick at `t` from the measured state: the running stage restarted there and
    /// iterated; its prediction, when used, becomes the reference. `hands`: the mean wrench
    /// the hands' force sensors measured on the object since the last tick (world frame
    /// `[f_x, f_z, τ]` about its centre), for the disturbance observer; `None`: none measured.
    pub fn tick(&mut self, t: f64, measured: State, hands: Option<[f64; 3]>) -> Result<TickReport, MpcError> {
        if !(t.is_finite() && measured.pose.is_finite() && measured.velocity.is_finite()) {
            return Err(MpcError::Tick(format!("a tick needs a finite time and state, got {t} s and {measured:?}")));
        }
        if let Some(last) = &self.last
            && t < last.t
        {
            return Err(MpcError::Tick(format!("a tick at {t} s comes before the last one at {} s", last.t)));
        }
        // A tick that solves nothing, reported at the stage it waits for (the last when done).
        let idle_report = |s: &Self, stage: usize, status| TickReport {
            t,
            segment: s.stages.get(stage).map_or(0, |st| st.segment),
            phase: s.stages.get(stage).map_or(0, |st| st.phase),
            status,
            solver_status: None,
            iterations: 0,
            solve_ms: 0.0,
            sqp_ms: 0.0,
            qp_ms: 0.0,
            convexification_ms: 0.0,
            objective: 0.0,
            violation: 0.0,
            end_error: (0.0, 0.0),
            plan_error: (0.0, 0.0),
            lost: false,
            handover: false,
            prediction_error: [0.0; 3],
            estimated_wrench: s.wrench,
        };
        let last_stage = self.stages.len() - 1;
        if self.done {
            return Ok(idle_report(self, last_stage, TickStatus::Done));
        }
        let started = Instant::now();
        let plan_error = off_plan(&self.plan, t, measured.pose);
        if let Some(w) = hands
            && w.iter().any(|v| !v.is_finite())
        {
            return Err(MpcError::Tick(format!("the hands' wrench must be finite, got {w:?}")));
        }
        self.observe(t, measured, hands);
        let (s, seed, same, elapsed) = match self.where_at(t)? {
            Where::Solve { stage, seed, same, spent } => (stage, seed, same, spent),
            Where::Wait(stage) => return Ok(idle_report(self, stage, TickStatus::Waiting)),
            Where::Done => {
                self.done = true;
                return Ok(idle_report(self, last_stage, TickStatus::Done));
            }
        };
        let tick = |e: TranscriptionError| MpcError::Tick(e.to_string());
        let handover = self.last.as_ref().is_some_and(|l| l.stage != s);
        // The copy the last solution is not in.
        let copy = match &self.last {
            Some(l) if l.stage == s => 1 - l.copy,
            _ => 0,
        };
        let multipliers = match (&self.last, same) {
            (Some(l), true) => Some(l.result.multipliers()),
            _ => None,
        };
        let prediction_error = self.prediction_error(t, measured);
        let start_state = self.tube_start(t, measured);
        let stage = &mut self.stages[s];
        let segment = &mut stage.pair[copy];
        let planned_start = segment.start_of_phase(&seed, 0).map_err(tick)?;
        let start = SegmentStart { state: start_state, end_effectors: planned_start.end_effectors };
        segment.restart_from(&start).map_err(tick)?;
        segment.set_elapsed(elapsed, elapsed).map_err(tick)?;
        segment.continue_flights(&seed).map_err(tick)?;
        segment.set_external_wrench(self.wrench).map_err(tick)?;
        if self.settings.plan_tracking > 0.0 {
            let poses = plan_reference(&self.plan, &stage.planned_phases, segment, &seed, elapsed)?;
            // The plan's durations, the first phase's less what has passed of it (at least
            // what its bounds allow).
            let durations: Vec<f64> = stage
                .planned_phases
                .iter()
                .enumerate()
                .map(|(q, &(_, d))| if q == 0 { (d - elapsed).max(MIN_REMAINING_PHASE) } else { d })
                .collect();
            segment.set_plan_reference(&poses, &durations).map_err(tick)?;
        }
        let workspace = stage.workspace.take();
        let segment = &stage.pair[copy];
        let mut sqp = match workspace {
            Some(w) => w.resume(segment.problem()),
            None => Sqp::new(segment.problem(), self.solver.clone()),
        };
        let r = sqp.solve_from(&seed, multipliers);
        stage.workspace = Some(sqp.into_workspace());
        let solve_ms = started.elapsed().as_secs_f64() * 1e3;
        let converged = r.status.is_success();
        let usable = (converged
            || (matches!(r.status, Status::MaxIterations | Status::TimeLimit)
                && r.kkt.primal <= self.settings.max_violation))
            && r.x.iter().all(|v| v.is_finite());
        let status = if !usable {
            TickStatus::Failed
        } else if solve_ms > self.settings.deadline * 1e3 {
            TickStatus::Overrun
        } else if converged {
            TickStatus::Solved
        } else {
            TickStatus::Iterated
        };
        let (segment_index, phase) = (stage.segment, stage.phase);
        let mut report = TickReport {
            t,
            segment: segment_index,
            phase,
            status,
            solver_status: Some(r.status),
            iterations: r.iteration_count(),
            solve_ms,
            sqp_ms: r.solve_ms,
            qp_ms: r.step_ms(),
            convexification_ms: r.convexification_ms(),
            objective: r.objective,
            violation: r.kkt.primal,
            end_error: (0.0, 0.0),
            plan_error,
            lost: false,
            handover: false,
            prediction_error,
            estimated_wrench: self.wrench,
        };
        self.stats.ticks += 1;
        match status {
            TickStatus::Solved => self.stats.solved += 1,
            TickStatus::Iterated => self.stats.iterated += 1,
            TickStatus::Failed => self.stats.failed += 1,
            TickStatus::Overrun => self.stats.overruns += 1,
            TickStatus::Waiting | TickStatus::Done => {}
        }
        if matches!(status, TickStatus::Solved | TickStatus::Iterated) {
            let origin = SegmentOrigin::Solved { stats: SolverStats::of(&r, segment.variables()) };
            let prediction = segment.prediction(&r.x, t, origin).map_err(tick)?;
            let end = &stage.end;
            let predicted_end = prediction.knots.last().map_or(end.pose, |k| k.pose);
            report.end_error = (
                (predicted_end.x - end.pose.x).hypot(predicted_end.z - end.pose.z),
                (predicted_end.phi - end.pose.phi).abs(),
            );
            // The next planned segment as planned, moved to follow the prediction.
            let mut ahead = prediction.clone();
            let (_, predicted_t) = prediction.span().unwrap_or((t, t));
            if end.knot + 1 < self.plan.knots.len() {
                let rest = self.plan.from_knot(end.knot, predicted_t - self.plan.knots[end.knot].t);
                let next = rest.up_to_segment_end_after(predicted_t + 1e-9);
                ahead.append(next).map_err(|e| MpcError::Tick(e.to_string()))?;
            }
            self.reference.forget_before(t - self.settings.history);
            self.reference = self.reference.spliced(t, ahead).map_err(|e| MpcError::Tick(e.to_string()))?;
            self.prediction = Some(prediction);
            if !same {
                // A stage begun since the last used tick (or the first one used): its phase
                // began `elapsed` ago.
                self.stage_start = t - elapsed;
            }
            if handover {
                self.stats.handovers += 1;
                report.handover = true;
            }
            self.last = Some(Last { t, stage: s, copy, result: r });
            self.failures_in_a_row = 0;
        } else {
            self.failures_in_a_row += 1;
        }
        report.lost = self.failures_in_a_row >= self.settings.lost_after
            || report.plan_error.0 > self.settings.lost_position
            || report.plan_error.1 > self.settings.lost_angle;
        if report.lost {
            self.stats.lost += 1;
        }
        report.solve_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(report)
    }
}

/// How far a tick may be from a plan's knot in time for the knot to count in its
/// `plan_error` (s).
pub const PLAN_TIME_SLACK: f64 = 0.25;

/// The least position and the least angle distance from `pose` to `plan`'s knots within
/// [`PLAN_TIME_SLACK`] of `t` (to its first or last knot where none are).
fn off_plan(plan: &Plan, t: f64, pose: Pose) -> (f64, f64) {
    let distance = |p: &Pose| ((p.x - pose.x).hypot(p.z - pose.z), (p.phi - pose.phi).abs());
    let near = plan.knots.iter().filter(|k| (k.t - t).abs() <= PLAN_TIME_SLACK);
    let (mut position, mut angle) = (f64::INFINITY, f64::INFINITY);
    for k in near {
        let (dp, da) = distance(&k.pose);
        position = position.min(dp);
        angle = angle.min(da);
    }
    if position.is_finite() {
        return (position, angle);
    }
    let nearest = if plan.knots.first().is_some_and(|k| t < k.t) { plan.knots.first() } else { plan.knots.last() };
    nearest.map_or((0.0, 0.0), |k| distance(&k.pose))
}

/// The plan's state for each knot but the first of `segment` (a stage whose phases the plan has
/// at `phases`), at the same point of its phase: the knots of a phase spread over it evenly,
/// and the first phase, `elapsed` into it already, over what `seed` leaves of it.
fn plan_reference(
    plan: &Plan,
    phases: &[(f64, f64)],
    segment: &Segment,
    seed: &[f64],
    elapsed: f64,
) -> Result<Vec<State>, MpcError> {
    let l = segment.layout();
    let n = l.intervals;
    let remaining = seed[l.durations[0]];
    let (start, end) = plan.span().unwrap_or((0.0, 0.0));
    (1..l.knots())
        .map(|k| {
            let (q, i) = if k == l.knots() - 1 { (l.phases - 1, n) } else { (k / n, k % n) };
            let (t0, duration) = phases[q];
            let fraction = if q == 0 {
                (elapsed + remaining * i as f64 / n as f64) / (elapsed + remaining)
            } else {
                i as f64 / n as f64
            };
            plan.at((t0 + fraction * duration).clamp(start, end))
                .map(|s| State { pose: s.pose, velocity: s.velocity })
                .map_err(|e| MpcError::Tick(e.to_string()))
        })
        .collect()
}
