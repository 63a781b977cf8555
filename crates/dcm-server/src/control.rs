//! Closed-loop execution under the hybrid MPC: dcm-control's [`Mpc`] re-solving the running
//! segment at every tick from what the sensors read, its reference tracked by dcm-sim's
//! [`PlanTracker`] between ticks, in dcm-sim's step-wise closed loop.

pub use dcm_control::estimate::DOFS as ESTIMATED_DOFS;
use dcm_control::estimate::{ChangeEvent, EstimatorStats, Rejection};
pub use dcm_control::{
    EstimatorSettings, Mpc, MpcSettings, MpcStats, PartnerEstimate, PartnerEstimator, PartnerSample, StageSummary,
    TickReport, TickStatus,
};
use dcm_core::nlp::{Method, Settings};
use dcm_core::transcription::{SegmentStart, solved_runs};
use dcm_core::{Plan, Task};
use dcm_search::{PlanStatus, Planner, PlannerSettings};
use dcm_sim::{
    Disturbances, ExecuteSettings, ExecutionTrace, HandCommand, HandController, PlanTracker, Sensors, SimError,
    SimPartner,
};
use serde::Serialize;

use crate::error::{AppError, Field};

/// Who drives the hands in execution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Control {
    /// The plan as planned, tracked with the object's own impedance ([`PlanTracker`]).
    #[default]
    OpenLoop,
    /// The hybrid MPC re-solving the running segment every tick, its prediction tracked.
    Mpc,
}

impl Control {
    /// `open-loop` or `mpc`.
    pub fn name(self) -> &'static str {
        match self {
            Control::OpenLoop => "open-loop",
            Control::Mpc => "mpc",
        }
    }

    /// Parses [`Control::name`].
    pub fn parse(text: &str) -> Result<Self, AppError> {
        match text {
            "open-loop" => Ok(Control::OpenLoop),
            "mpc" => Ok(Control::Mpc),
            other => Err(AppError::option(Field::Control, format!("`{other}` is neither `open-loop` nor `mpc`"))),
        }
    }
}

/// The MPC's settings at a control rate of `rate_hz`: a tick every 1/rate, its deadline half
/// of that and its time budget at most 0.4 of it, the rest as [`MpcSettings::default`].
/// Refused for a rate that is not positive, or above the simulation's 1 kHz.
pub fn mpc_settings(rate_hz: f64) -> Result<MpcSettings, AppError> {
    if !(rate_hz > 0.0 && rate_hz <= 1000.0) {
        return Err(AppError::option(
            Field::ControlRate,
            format!("must be a rate in (0, 1000] Hz (at most one tick a simulation step), got {rate_hz}"),
        ));
    }
    let period = 1.0 / rate_hz;
    let defaults = MpcSettings::default();
    Ok(MpcSettings { period, deadline: 0.5 * period, budget: defaults.budget.min(0.4 * period), ..defaults })
}

/// The SQP settings the MPC starts from: the defaults (its ticks' tolerance and limits are the
/// MPC's own, `MpcSettings::tolerance`, `iterations`, `budget`).
pub fn mpc_solver_settings() -> Settings {
    Settings { method: Method::Sqp, ..Settings::default() }
}

/// The robot's side under the MPC: a tick every period at the sensors' time, the tracker on
/// the MPC's reference in between.
pub struct MpcController<'a> {
    mpc: Mpc,
    tracker: PlanTracker<'a>,
    /// The robot's model of the task: the one it was given, with the partner and the goal it
    /// replanned for since.
    model: Task,
    /// Whether the hands hold the object where the MPC's last prediction left it.
    holding: bool,
    next_tick: f64,
    ticks: Vec<TickReport>,
    /// Every `predictions_every`-th used tick's prediction, when recorded.
    predictions: Vec<Plan>,
    predictions_every: Option<usize>,
    used: usize,
    /// The hands' wrench on the object summed over the steps since the last tick, and the
    /// steps.
    hands_wrench: ([f64; 3], usize),
    /// What the hands were told, every `record_every` (the execution's recording interval).
    commanded: Vec<CommandedContacts>,
    record_every: f64,
    next_record: f64,
    /// Who is asked for another plan when the MPC finds its plan lost (none: it goes on).
    replanner: Option<Box<dyn Replanner + 'a>>,
    replans: Vec<ReplanRecord>,
    /// The plan in execution when the controller replanned (the MPC runs over it).
    replanned: Option<Plan>,
    /// The counts of the MPCs replaced by a replan.
    earlier_stats: MpcStats,
    /// The partner's intention estimator, when it runs.
    intent: Option<IntentLoop>,
    /// The model's outline in the object frame, finely sampled: where the hands touch it.
    outline: Vec<dcm_core::Vec2>,
    /// The switches the oracle tells ([`MpcOptions::told`]), and how many were replanned for.
    told: Vec<(f64, dcm_core::PartnerParams, dcm_core::Pose)>,
    told_done: usize,
}

/// The estimator in the controller: sampled every its period with the hands' mean wrench
/// since its last sample; a departure of the partner from the model is replanned for.
struct IntentLoop {
    estimator: PartnerEstimator,
    next_sample: f64,
    hands_wrench: ([f64; 3], usize),
    /// Every sample's estimate.
    trace: Vec<PartnerEstimate>,
    /// When it started (s), which hands the force sensors last felt touching, and when that
    /// last changed.
    started: f64,
    touching: Option<Vec<bool>>,
    touch_changed: Option<f64>,
}

/// Samples of the outline the hands' contact points are found on (with the segments between
/// them: exact on a polygon's faces).
const OUTLINE_SAMPLES: usize = 720;

/// The point of the closed polyline `outline` nearest `q`.
fn nearest_on_outline(outline: &[dcm_core::Vec2], q: dcm_core::Vec2) -> dcm_core::Vec2 {
    let mut best = (f64::INFINITY, q);
    for (i, &a) in outline.iter().enumerate() {
        let b = outline[(i + 1) % outline.len()];
        let ab = b - a;
        let s = ((q - a).dot(ab) / ab.dot(ab).max(1e-18)).clamp(0.0, 1.0);
        let p = a + ab.scale(s);
        let d = (q - p).dot(q - p);
        if d < best.0 {
            best = (d, p);
        }
    }
    best.1
}

/// A force sensor reading above this (N) is a hand touching the object (the estimator's test of
/// a measured make or break).
const TOUCH_FORCE: f64 = 0.5;

/// How often the oracle asks again while a hand is not holding (s).
pub const TOLD_RETRY: f64 = 0.1;

/// How long before and after a hand's commanded contact switch the estimator's samples count as
/// switching (s): the make's impact and the contact point's settling.
const CONTACT_SWITCH_WINDOW: f64 = 0.05;

/// How long after a replan (or a refused one) the controller waits before asking again (s):
/// the new plan's first ticks start off it by as much as made the old one lost.
pub const REPLAN_COOLDOWN: f64 = 0.5;
/// At most this many replans in one execution (not counting those put off while a hand was
/// not holding): a lost plan's and the partner's together (the estimator's bench has runs
/// with two changes of mind, each replanned for and refined).
pub const MAX_REPLANS: usize = 10;
/// A [`ReplanRecord::outcome`]: put off, a hand was not holding the object.
const NOT_HOLDING: &str = "a hand not holding";

/// Why the robot's side asks the planner for another plan.
#[derive(Clone, Debug, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ReplanCause {
    /// The MPC found the plan lost (`TickReport::lost`): the object this far off the plan's
    /// path (m, rad), or its ticks failing in a row.
    Lost {
        /// Position (m).
        position_error: f64,
        /// Orientation (rad).
        angle_error: f64,
    },
    /// The partner's parameters are believed to have changed, from `at` on (what the intention
    /// estimator reports: `dcm_control::estimate::Departure`).
    Partner {
        /// The partner from then on.
        partner: dcm_core::PartnerParams,
        /// The goal the robot heads for from then on.
        goal: dcm_core::Pose,
        /// Why, in words.
        reasons: Vec<String>,
    },
}

/// A request for another plan, from where the object and the hands are now.
#[derive(Clone, Debug)]
pub struct ReplanRequest {
    /// Task time (s): the new plan starts then.
    pub at: f64,
    /// The measured object and the hands as they hold it.
    pub start: SegmentStart,
    /// Why.
    pub cause: ReplanCause,
}

/// Who plans again for the robot's side (the application layer asks dcm-search; dcm-control
/// only reports a lost plan).
pub trait Replanner {
    /// A plan from `request.start` at `request.at` (its times from then on) to the task's goal
    /// then, or `None` where the planner finds none (the caller goes on with the plan it has).
    fn replan(&mut self, request: &ReplanRequest) -> Result<Option<Plan>, AppError>;
}

/// The bilevel planner, asked in-process: a new structure from the measured state.
pub struct PlannerReplanner {
    task: Task,
    settings: PlannerSettings,
}

impl PlannerReplanner {
    /// The planner for `task` with its own settings (`PlannerSettings::for_task`).
    pub fn new(task: &Task) -> Self {
        Self { task: task.clone(), settings: PlannerSettings::for_task(task) }
    }
}

impl PlannerReplanner {
    /// From `at` on, the partner is `partner` and the goal `goal` (what the robot believes,
    /// replanned for elsewhere).
    pub fn believe(&mut self, at: f64, partner: dcm_core::PartnerParams, goal: dcm_core::Pose) {
        self.task.switch_partner(at, partner);
        self.task.switch_goal(at, goal);
    }
}

impl Replanner for PlannerReplanner {
    fn replan(&mut self, request: &ReplanRequest) -> Result<Option<Plan>, AppError> {
        if let ReplanCause::Partner { partner, goal, .. } = &request.cause {
            self.believe(request.at, *partner, *goal);
        }
        let planner = Planner::new(&self.task, self.settings.clone())
            .map_err(|e| AppError::Task(format!("{}: cannot replan: {e}", self.task.full_name())))?;
        let outcome = planner.plan_from(&request.start, request.at, self.task.goal_at(request.at), &mut |_, _| {});
        // The leg's times start at zero: moved to start at `at`, in the task's time.
        Ok(match (outcome.status, outcome.plan) {
            (PlanStatus::Ok, Some(plan)) => {
                let start = plan.span().map_or(request.at, |(s, _)| s);
                Some(plan.from_knot(0, request.at - start))
            }
            _ => None,
        })
    }
}

/// A replan the controller asked for, and what came of it.
#[derive(Clone, Debug, Serialize)]
pub struct ReplanRecord {
    /// When (s).
    pub t: f64,
    /// Why.
    pub cause: ReplanCause,
    /// `replanned`, `no plan` (the planner found none: the old plan goes on), `refused: …`
    /// (the planner or the MPC refused the request, why), or `a hand not holding` (a regrasp
    /// under way: the planner starts from hands that hold; asked again after the cooldown).
    pub outcome: String,
    /// Wall time of the planner and of setting the MPC up on the new plan (ms); the simulation
    /// waits for it.
    pub planning_ms: f64,
    /// The new plan's segments and duration (s), when there is one.
    pub segments: usize,
    /// Its duration (s).
    pub duration: f64,
}

/// The contacts the hands were told to make at one instant: the reference the tracker had then
/// (the MPC's, with its own timings and forces, or the plan).
#[derive(Clone, Debug, Serialize)]
pub struct CommandedContacts {
    /// Time (s).
    pub t: f64,
    /// Per end-effector: in contact by the reference.
    pub in_contact: Vec<bool>,
    /// Per end-effector: the reference's force on the object (N, world frame).
    pub forces: Vec<dcm_core::Vec2>,
}

impl<'a> MpcController<'a> {
    /// An MPC over the solved segments of `plan` for `task` (the controller's model: its
    /// object, gravity and partner), tracked with `execute` settings.
    pub fn new(
        plan: &'a Plan,
        task: &'a Task,
        execute: &'a ExecuteSettings,
        settings: MpcSettings,
    ) -> Result<Self, AppError> {
        let segments = solved_runs(task, plan)
            .map_err(|e| AppError::Task(format!("{}: the MPC cannot re-solve the plan: {e}", task.full_name())))?;
        if segments.is_empty() {
            return Err(AppError::option(
                Field::Control,
                "the plan has no solved segment for the MPC to re-solve (only holds or fallbacks)",
            ));
        }
        let mpc = Mpc::new(plan, &segments, settings, &mpc_solver_settings()).map_err(mpc_error)?;
        let tracker = PlanTracker::new(plan, &task.object, execute).map_err(|e| AppError::Simulation(e.to_string()))?;
        let next_tick = plan.span().map_or(0.0, |(start, _)| start);
        Ok(Self {
            mpc,
            tracker,
            model: task.clone(),
            holding: false,
            next_tick,
            ticks: Vec::new(),
            predictions: Vec::new(),
            predictions_every: None,
            used: 0,
            hands_wrench: ([0.0; 3], 0),
            commanded: Vec::new(),
            record_every: execute.record_every,
            next_record: next_tick,
            replanner: None,
            replans: Vec::new(),
            replanned: None,
            earlier_stats: MpcStats::default(),
            intent: None,
            outline: task.object.shape.spline().sample(OUTLINE_SAMPLES),
            told: Vec::new(),
            told_done: 0,
        })
    }

    /// Runs the partner's intention estimator on the sensors (its model: the task's object and
    /// gravity), and replans when the partner departs from the model
    /// ([`dcm_control::PartnerEstimate::departure`]), with the replanner of
    /// [`MpcController::replan_with`].
    pub fn estimate_with(&mut self, settings: EstimatorSettings) -> Result<(), AppError> {
        let estimator = PartnerEstimator::new(&self.model.object, self.model.gravity.acceleration(), settings)
            .map_err(|e| AppError::option(Field::Estimate, e.to_string()))?;
        self.intent = Some(IntentLoop {
            estimator,
            next_sample: self.next_tick,
            hands_wrench: ([0.0; 3], 0),
            trace: Vec::new(),
            started: self.next_tick,
            touching: None,
            touch_changed: None,
        });
        Ok(())
    }

    /// The robot's model of the task as it stands.
    pub fn model(&self) -> &Task {
        &self.model
    }

    /// The estimator, when it runs.
    pub fn estimator(&self) -> Option<&PartnerEstimator> {
        self.intent.as_ref().map(|i| &i.estimator)
    }

    /// Every estimator sample's estimate.
    pub fn estimates(&self) -> &[PartnerEstimate] {
        self.intent.as_ref().map_or(&[], |i| &i.trace)
    }

    /// Asks `replanner` for another plan whenever the MPC finds its plan lost (at most every
    /// [`REPLAN_COOLDOWN`], [`MAX_REPLANS`] times).
    pub fn replan_with(&mut self, replanner: Box<dyn Replanner + 'a>) {
        self.replanner = Some(replanner);
    }

    /// The replans asked for so far.
    pub fn replans(&self) -> &[ReplanRecord] {
        &self.replans
    }

    /// Asks the replanner (if any) for a plan from the measured `object` at `t`, the hands as
    /// the reference holds them; on a plan, the MPC is set up on it and its reference tracked.
    /// What came of it is recorded ([`MpcController::replans`]).
    pub fn replan(&mut self, t: f64, object: dcm_core::State, cause: ReplanCause) -> Result<(), SimError> {
        if self.replanner.is_none() {
            return Ok(());
        }
        let started = std::time::Instant::now();
        let mut record = ReplanRecord {
            t,
            cause: cause.clone(),
            outcome: String::new(),
            planning_ms: 0.0,
            segments: 0,
            duration: 0.0,
        };
        let Some(hands) = self.reference_at(t).filter(|h| h.in_contact.iter().all(|c| *c)) else {
            record.outcome = NOT_HOLDING.into();
            self.replans.push(record);
            return Ok(());
        };
        // The hands where the reference holds the object, moved with the measured object.
        let end_effectors = hands
            .object_frame_positions
            .iter()
            .map(|q| dcm_core::transcription::EndEffectorStart::Contact { beta: q.z.atan2(q.x) })
            .collect();
        let request = ReplanRequest { at: t, start: SegmentStart { state: object, end_effectors }, cause };
        let Some(replanner) = self.replanner.as_mut() else { return Ok(()) };
        let replanned = replanner.replan(&request);
        // The model the new plan and its MPC are for: the partner and goal it was asked with.
        if let (Ok(Some(_)), ReplanCause::Partner { partner, goal, .. }) = (&replanned, &request.cause) {
            self.model.switch_partner(t, *partner);
            self.model.switch_goal(t, *goal);
        }
        match replanned {
            Ok(Some(plan)) => match self.take_plan(plan, t) {
                Ok((segments, duration)) => {
                    (record.outcome, record.segments, record.duration) = ("replanned".into(), segments, duration);
                }
                Err(e) => record.outcome = format!("refused: {e}"),
            },
            Ok(None) => record.outcome = "no plan".into(),
            Err(e) => record.outcome = format!("refused: {e}"),
        }
        record.planning_ms = started.elapsed().as_secs_f64() * 1e3;
        self.replans.push(record);
        Ok(())
    }

    /// Sets the MPC up on `plan` from `t` and tracks its reference; its segments and duration.
    fn take_plan(&mut self, plan: Plan, t: f64) -> Result<(usize, f64), AppError> {
        let segments = solved_runs(&self.model, &plan).map_err(|e| {
            AppError::Task(format!("{}: the MPC cannot re-solve the new plan: {e}", self.model.full_name()))
        })?;
        if segments.is_empty() {
            return Err(AppError::Task("the new plan has no solved segment".into()));
        }
        let mpc = Mpc::new(&plan, &segments, self.mpc.settings().clone(), &mpc_solver_settings()).map_err(mpc_error)?;
        // A plan that starts later than `t` (a daemon's session keeps the segment in execution
        // to its end) follows the reference from its start.
        let from = plan.span().map_or(t, |(start, _)| start.max(t));
        let reference = self
            .tracker
            .reference()
            .spliced(from, plan.clone())
            .map_err(|e| AppError::Simulation(format!("the new plan cannot follow the reference: {e}")))?;
        self.tracker.set_reference(reference, t).map_err(|e| AppError::Simulation(e.to_string()))?;
        let stats = self.mpc.stats().clone();
        self.earlier_stats = add_stats(&self.earlier_stats, &stats);
        self.mpc = mpc;
        self.holding = false;
        let summary = (plan.segments.len(), plan.span().map_or(0.0, |(a, b)| b - a));
        self.replanned = Some(plan);
        Ok(summary)
    }

    /// The tracker's reference at `t` (at its ends outside its span).
    fn reference_at(&self, t: f64) -> Option<dcm_core::plan::PlanSample> {
        let reference = self.tracker.reference();
        reference.span().and_then(|(a, b)| reference.at(t.clamp(a, b)).ok())
    }

    /// Keeps every `every`-th used tick's prediction ([`MpcController::predictions`]).
    pub fn record_predictions(&mut self, every: usize) {
        self.predictions_every = Some(every.max(1));
    }

    /// Every tick's report so far.
    pub fn ticks(&self) -> &[TickReport] {
        &self.ticks
    }

    /// The predictions kept.
    pub fn predictions(&self) -> &[Plan] {
        &self.predictions
    }

    /// The MPC's counts (over every plan it ran on, when it replanned).
    pub fn stats(&self) -> MpcStats {
        add_stats(&self.earlier_stats, self.mpc.stats())
    }

    /// The MPC's stages as they were set up.
    pub fn stages(&self) -> Vec<StageSummary> {
        self.mpc.stages()
    }

    /// What the hands were told to touch, every recording interval.
    pub fn commanded(&self) -> &[CommandedContacts] {
        &self.commanded
    }

    /// The oracle's next switch, once its time has come: replanned for, or asked again after
    /// [`TOLD_RETRY`] while a hand is not holding.
    fn tell(&mut self, sensors: &Sensors) -> Result<(), SimError> {
        let Some(&(at, partner, goal)) = self.told.get(self.told_done) else { return Ok(()) };
        if sensors.t + 1e-9 < at || self.replans.last().is_some_and(|r| r.t >= at && sensors.t - r.t < TOLD_RETRY) {
            return Ok(());
        }
        let reasons = vec![format!("told: the partner switches at {at:.2} s")];
        self.replan(sensors.t, sensors.object, ReplanCause::Partner { partner, goal, reasons })?;
        if self.replans.last().is_some_and(|r| r.outcome != NOT_HOLDING) {
            self.told_done += 1;
        }
        Ok(())
    }

    /// Whether a replan may be asked at `t`: at most [`MAX_REPLANS`] (not counting those put
    /// off), and [`REPLAN_COOLDOWN`] after the last request.
    fn may_replan(&self, t: f64) -> bool {
        self.replans.iter().filter(|r| r.outcome != NOT_HOLDING).count() < MAX_REPLANS
            && self.replans.last().is_none_or(|r| t - r.t >= REPLAN_COOLDOWN)
    }

    /// The estimator's sample at its times, and a replan where the partner departs from the
    /// model.
    fn sample_intent(&mut self, sensors: &Sensors) -> Result<(), SimError> {
        let Some(intent) = &mut self.intent else { return Ok(()) };
        if sensors.t + 1e-9 < intent.next_sample {
            return Ok(());
        }
        intent.next_sample += intent.estimator.settings().period;
        let (sum, steps) = std::mem::take(&mut intent.hands_wrench);
        if steps == 0 {
            return Ok(());
        }
        // Switching: a commanded make or break within the window either side, a measured one
        // within it before (a make lands late, a break early), or the grasp still settling
        // after the start.
        let window = CONTACT_SWITCH_WINDOW;
        let measured =
            intent.touch_changed.is_some_and(|t| sensors.t - t <= window) || sensors.t - intent.started <= 2.0 * window;
        let contacts = |t: f64| self.reference_at(t).map(|r| r.in_contact);
        let contact_switching = measured
            || contacts(sensors.t - window) != contacts(sensors.t + window)
            || contacts(sensors.t) != contacts(sensors.t + window);
        let Some(intent) = &mut self.intent else { return Ok(()) };
        let sample = PartnerSample {
            t: sensors.t,
            object: sensors.object,
            hands_wrench: sum.map(|v| v / steps as f64),
            contact_switching,
        };
        intent.estimator.update(&sample);
        let estimate = intent.estimator.estimate();
        // A task without a partner models one who does nothing.
        let goal = self.model.goal_at(sensors.t);
        let model = self.model.partner_at(sensors.t).copied().unwrap_or(dcm_core::PartnerParams {
            goal,
            goal_velocity: Default::default(),
            stiffness: [0.0; 3],
            damping: [0.0; 3],
        });
        let departure = estimate.departure(&model, goal, intent.estimator.settings());
        intent.trace.push(estimate);
        if let Some(d) = departure
            && self.replanner.is_some()
            && self.may_replan(sensors.t)
        {
            let cause = ReplanCause::Partner { partner: d.partner, goal: d.goal, reasons: d.reasons };
            self.replan(sensors.t, sensors.object, cause)?;
        }
        Ok(())
    }

    /// Once the MPC is done: the hands hold the object at rest where the last prediction ends,
    /// with the least forces that hold it there against its weight and the partner (the
    /// prediction's last forces need not: nothing after its last knot asks them to). Without
    /// them, a hand that ended a pushed box's motion on 1.2 N let go while the other held it.
    /// Where no forces hold it (or the prediction ends in motion), the reference stays.
    fn hold_at_end(&mut self, t: f64) -> Result<(), SimError> {
        self.holding = true;
        let reference = self.tracker.reference().clone();
        let Some((_, end)) = reference.span() else { return Ok(()) };
        let margin = dcm_core::transcription::TranscriptionOptions::for_task(&self.model).friction_margin;
        let Some(forces) = dcm_search::holding_forces_at_end(&self.model, &reference, end, margin) else {
            return Ok(());
        };
        // Held for as long as anything may still be simulated after it.
        let Ok(hold) = reference.held_until(end.max(t) + HOLD_AFTER_END, &forces) else { return Ok(()) };
        let mut held = reference;
        if held.append(hold).is_ok() {
            self.tracker.set_reference(held, t)?;
        }
        Ok(())
    }
}

/// How long the hands hold the object after the MPC's last prediction (s): longer than any
/// settling a simulation runs after a plan.
const HOLD_AFTER_END: f64 = 60.0;

impl HandController for MpcController<'_> {
    fn command(&mut self, sensors: &Sensors) -> Result<Vec<HandCommand>, SimError> {
        // The wrench the force sensors read over the last step, about the object's centre (each
        // force at the hand's contact point: its centre moved a radius towards the object).
        // The wrench the force sensors read over the last step, about the object's centre.
        // For the estimator each force acts at its contact point, the point of the model's
        // outline nearest the hand (the object as measured): the point on the hand towards
        // the object's centre is up to 1.6 cm off on a box's face, 0.3 N·m at 20 N, which the
        // estimator took for the partner turning the object (9° of a 2 N·m/rad partner's
        // goal). The MPC's observer keeps that point: with the outline's, `dcm bench mpc` went
        // from 98.3 to 93.3 % (its partner+50 % half turn failing 101 ticks); its tuning was
        // measured with the other.
        let pose = sensors.object.pose;
        let centre = dcm_core::Vec2::new(pose.x, pose.z);
        let radius = self.tracker.settings().hand_radius;
        let (mut wrench, mut sensed) = ([0.0; 3], [0.0; 3]);
        for (hand, f) in sensors.hands.iter().zip(&sensors.contact_forces) {
            let towards = centre - hand.position;
            let point = hand.position + towards.scale(radius / towards.norm().max(1e-9));
            wrench[0] += f.x;
            wrench[1] += f.z;
            wrench[2] += (point - centre).cross(*f);
            if self.intent.is_some() {
                let contact = nearest_on_outline(&self.outline, pose.to_object_frame(hand.position));
                sensed[2] += contact.cross(pose.direction_to_object_frame(*f));
            }
        }
        (sensed[0], sensed[1]) = (wrench[0], wrench[1]);
        let (sum, steps) = &mut self.hands_wrench;
        (0..3).for_each(|d| sum[d] += wrench[d]);
        *steps += 1;
        if let Some(intent) = &mut self.intent {
            let (sum, steps) = &mut intent.hands_wrench;
            (0..3).for_each(|d| sum[d] += sensed[d]);
            *steps += 1;
            let touching: Vec<bool> = sensors.contact_forces.iter().map(|f| f.norm() > TOUCH_FORCE).collect();
            if intent.touching.as_ref().is_some_and(|before| *before != touching) {
                intent.touch_changed = Some(sensors.t);
            }
            intent.touching = Some(touching);
        }
        // Within a nanosecond of the tick's time: the loop's steps are sums of floats.
        if sensors.t + 1e-9 >= self.next_tick && !self.mpc.is_done() {
            let (sum, steps) = std::mem::take(&mut self.hands_wrench);
            let hands = (steps > 0).then(|| sum.map(|v| v / steps as f64));
            let report =
                self.mpc.tick(sensors.t, sensors.object, hands).map_err(|e| SimError::Controller(e.to_string()))?;
            if matches!(report.status, TickStatus::Solved | TickStatus::Iterated) {
                self.tracker.set_reference(self.mpc.reference().clone(), sensors.t)?;
                if let (Some(every), Some(prediction)) = (self.predictions_every, self.mpc.prediction())
                    && self.used.is_multiple_of(every)
                {
                    self.predictions.push(prediction.clone());
                }
                self.used += 1;
            }
            let lost = report
                .lost
                .then_some(ReplanCause::Lost { position_error: report.plan_error.0, angle_error: report.plan_error.1 });
            self.ticks.push(report);
            self.next_tick += self.mpc.settings().period;
            if let Some(cause) = lost
                && self.may_replan(sensors.t)
            {
                self.replan(sensors.t, sensors.object, cause)?;
            }
            if self.mpc.is_done() && !self.holding {
                self.hold_at_end(sensors.t)?;
            }
        }
        self.sample_intent(sensors)?;
        self.tell(sensors)?;
        if sensors.t + 1e-9 >= self.next_record {
            if let Some(now) = self.reference_at(sensors.t) {
                self.commanded.push(CommandedContacts { t: sensors.t, in_contact: now.in_contact, forces: now.forces });
            }
            self.next_record += self.record_every;
        }
        self.tracker.command(sensors)
    }

    fn end(&self) -> Option<f64> {
        self.replanned.as_ref().and_then(|p| p.span()).map(|(_, end)| end)
    }
}

/// Two runs' counts together.
fn add_stats(a: &MpcStats, b: &MpcStats) -> MpcStats {
    MpcStats {
        ticks: a.ticks + b.ticks,
        solved: a.solved + b.solved,
        iterated: a.iterated + b.iterated,
        failed: a.failed + b.failed,
        overruns: a.overruns + b.overruns,
        handovers: a.handovers + b.handovers,
        lost: a.lost + b.lost,
    }
}

/// Whether a tick solved (not one that waited or found the plan over).
fn solved(t: &TickReport) -> bool {
    !matches!(t.status, TickStatus::Waiting | TickStatus::Done)
}

/// The solve times of the ticks that solved (not those that waited or found the plan over),
/// in tick order (ms).
pub fn solving_tick_ms(ticks: &[TickReport]) -> Vec<f64> {
    ticks.iter().filter(|t| solved(t)).map(|t| t.solve_ms).collect()
}

/// The ticks' solve times: median and 99th percentile (ms), over the ticks that solved.
pub fn tick_percentiles(ticks: &[TickReport]) -> (f64, f64) {
    let mut ms = solving_tick_ms(ticks);
    ms.sort_by(f64::total_cmp);
    sorted_percentiles(&ms)
}

/// Median and 99th percentile of sorted times; zeros for none.
fn sorted_percentiles(ms: &[f64]) -> (f64, f64) {
    if ms.is_empty() {
        return (0.0, 0.0);
    }
    let at = |q: f64| ms[((q * (ms.len() - 1) as f64).round() as usize).min(ms.len() - 1)];
    (at(0.5), at(0.99))
}

/// What the MPC did over a run.
#[derive(Clone, Debug, Serialize)]
pub struct MpcSummary {
    /// The settings it ran with.
    pub settings: MpcSettings,
    /// Its counts.
    pub stats: MpcStats,
    /// Median solve time of a tick (ms).
    pub tick_p50_ms: f64,
    /// 99th percentile (ms).
    pub tick_p99_ms: f64,
    /// Largest (ms).
    pub tick_max_ms: f64,
    /// Median SQP iterations of a tick.
    pub tick_iterations_p50: f64,
    /// The replans asked for (the plan lost, the partner departed from the model), and what
    /// came of each.
    pub replans: Vec<ReplanRecord>,
    /// What the partner's intention estimator found, when it ran.
    pub estimate: Option<EstimateSummary>,
}

/// What the partner's intention estimator found over a run.
#[derive(Clone, Debug, Serialize)]
pub struct EstimateSummary {
    /// The settings it ran with.
    pub settings: EstimatorSettings,
    /// Its counts.
    pub stats: EstimatorStats,
    /// Every change of the partner it raised.
    pub changes: Vec<ChangeEvent>,
    /// The first samples it rejected, with their reasons.
    pub rejections: Vec<Rejection>,
    /// The estimate at the end.
    pub last: PartnerEstimate,
}

impl EstimateSummary {
    /// The summary of `estimator`'s run.
    pub fn of(estimator: &PartnerEstimator) -> Self {
        Self {
            settings: estimator.settings().clone(),
            stats: estimator.stats().clone(),
            changes: estimator.changes().to_vec(),
            rejections: estimator.rejections().to_vec(),
            last: estimator.estimate(),
        }
    }
}

impl MpcSummary {
    /// The summary of `ticks` run with `settings`.
    pub fn of(settings: &MpcSettings, stats: &MpcStats, ticks: &[TickReport]) -> Self {
        let mut ms = solving_tick_ms(ticks);
        ms.sort_by(f64::total_cmp);
        let (p50, p99) = sorted_percentiles(&ms);
        let mut iterations: Vec<f64> = ticks.iter().filter(|t| solved(t)).map(|t| t.iterations as f64).collect();
        iterations.sort_by(f64::total_cmp);
        Self {
            settings: settings.clone(),
            stats: stats.clone(),
            tick_p50_ms: p50,
            tick_p99_ms: p99,
            tick_max_ms: ms.last().copied().unwrap_or(0.0),
            tick_iterations_p50: iterations.get(iterations.len() / 2).copied().unwrap_or(0.0),
            replans: Vec::new(),
            estimate: None,
        }
    }
}

/// An execution under the MPC.
pub struct MpcRun {
    /// The truth's trace, against the plan as planned.
    pub trace: ExecutionTrace,
    /// Every tick.
    pub ticks: Vec<TickReport>,
    /// The summary.
    pub summary: MpcSummary,
    /// The predictions kept (every `record_every`-th used tick's), when asked.
    pub predictions: Vec<Plan>,
    /// The stages as they were set up.
    pub stages: Vec<StageSummary>,
    /// What the hands were told to touch, every recording interval.
    pub commanded: Vec<CommandedContacts>,
    /// The last plan the controller replanned to, when it did (the execution ran to its end).
    pub replanned: Option<Plan>,
    /// Every estimator sample's estimate, when it ran.
    pub estimates: Vec<PartnerEstimate>,
    /// The robot's model of the task at the end (the partner and goal it last replanned for).
    pub model: Task,
}

/// How the robot's side runs an execution under the MPC.
#[derive(Clone, Debug)]
pub struct MpcOptions {
    /// The MPC's settings.
    pub settings: MpcSettings,
    /// Keep every so many used ticks' predictions (none: keep none).
    pub predictions_every: Option<usize>,
    /// Ask the bilevel planner for a new plan from the measured state when the MPC finds the
    /// plan lost or (with `estimate`) the partner departs from the model
    /// ([`PlannerReplanner`]); the execution runs on to the new plan's end.
    pub replan: bool,
    /// Run the partner's intention estimator with these settings.
    pub estimate: Option<EstimatorSettings>,
    /// The oracle: the partner's switches told to the robot as they happen — at each time, the
    /// partner from then on and the goal to head for — each replanned for (when the hands hold
    /// the object; until then asked again every [`TOLD_RETRY`]). For comparisons with the
    /// estimator: a robot is told nothing.
    pub told: Vec<(f64, dcm_core::PartnerParams, dcm_core::Pose)>,
}

/// The oracle's switches for `task` ([`MpcOptions::told`]): at each time a partner or goal
/// switch of the task's happens, the partner and the goal from then on.
pub fn told_switches(task: &Task) -> Vec<(f64, dcm_core::PartnerParams, dcm_core::Pose)> {
    let mut times: Vec<f64> = task.partner.iter().flat_map(|p| p.switches.iter().map(|(t, _)| *t)).collect();
    times.extend(task.goal_switches.iter().map(|(t, _)| *t));
    times.sort_by(f64::total_cmp);
    times.dedup();
    times
        .into_iter()
        .map(|t| {
            let goal = task.goal_at(t);
            let partner = task.partner_at(t).copied().unwrap_or(dcm_core::PartnerParams {
                goal,
                goal_velocity: Default::default(),
                stiffness: [0.0; 3],
                damping: [0.0; 3],
            });
            (t, partner, goal)
        })
        .collect()
}

impl MpcOptions {
    /// `settings`, replanning, no estimator, no predictions kept.
    pub fn new(settings: MpcSettings) -> Self {
        Self { settings, predictions_every: None, replan: true, estimate: None, told: Vec::new() }
    }
}

/// Executes `plan` for `task` under the MPC (re-solving the plan's solved segments), in
/// dcm-sim's closed loop, the world made from the task's model as `disturbances` change it, and
/// `partner` (the simulated one, which may differ from the task's: its switches hidden) acting
/// in it; `options` say what else the robot's side does (replanning, the estimator).
pub fn execute_mpc(
    plan: &Plan,
    task: &Task,
    partner: Option<SimPartner>,
    execute: &ExecuteSettings,
    disturbances: &Disturbances,
    options: &MpcOptions,
) -> Result<MpcRun, AppError> {
    let replanner: Option<Box<dyn Replanner>> =
        options.replan.then(|| Box::new(PlannerReplanner::new(task)) as Box<dyn Replanner>);
    execute_mpc_with(plan, task, partner, execute, disturbances, options, replanner)
}

/// [`execute_mpc`] with another replanner than the in-process planner (`dcm demo` asks the
/// daemon); `options.replan` is then not read.
pub fn execute_mpc_with<'r>(
    plan: &'r Plan,
    task: &'r Task,
    partner: Option<SimPartner>,
    execute: &'r ExecuteSettings,
    disturbances: &Disturbances,
    options: &MpcOptions,
    replanner: Option<Box<dyn Replanner + 'r>>,
) -> Result<MpcRun, AppError> {
    crate::sim::check_disturbances(disturbances)?;
    let settings = &options.settings;
    let mut controller = MpcController::new(plan, task, execute, settings.clone())?;
    if let Some(replanner) = replanner {
        controller.replan_with(replanner);
    }
    if let Some(every) = options.predictions_every {
        controller.record_predictions(every);
    }
    if let Some(estimate) = &options.estimate {
        controller.estimate_with(estimate.clone())?;
    }
    controller.told = options.told.clone();
    let gravity = task.gravity.acceleration();
    let trace = dcm_sim::run_closed_loop(plan, &task.object, gravity, partner, execute, &mut controller, disturbances)
        .map_err(|e| AppError::Simulation(e.to_string()))?;
    let mut summary = MpcSummary::of(settings, &controller.stats(), controller.ticks());
    summary.replans = controller.replans.clone();
    summary.estimate = controller.estimator().map(EstimateSummary::of);
    let stages = controller.stages();
    Ok(MpcRun {
        trace,
        ticks: controller.ticks,
        summary,
        predictions: controller.predictions,
        stages,
        commanded: controller.commanded,
        replanned: controller.replanned,
        estimates: controller.intent.map(|i| i.trace).unwrap_or_default(),
        model: controller.model,
    })
}

/// An MPC error as the application layer's: a setting by name, else the simulation's.
fn mpc_error(e: dcm_control::MpcError) -> AppError {
    match e {
        dcm_control::MpcError::Setting { field, problem } => AppError::Simulation(format!("{field}: {problem}")),
        other => AppError::Simulation(other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use dcm_core::Scenario;
    use dcm_core::transcription::EndEffectorStart;

    use super::*;

    /// The bilevel planner asked from a state in the middle of a task: the plan it gives starts
    /// there and then (task time), from the state asked, and ends at the goal; a partner who
    /// changed is the partner from then on (the task's switches replaced after `at`).
    #[test]
    fn the_planner_replans_from_the_state_and_time_it_is_asked_at() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/scenarios/dyadic_translate_rotate.toml");
        let scenario = Scenario::load(&path).expect("scenario");
        let task = scenario.base().clone();
        let mut replanner = PlannerReplanner::new(&task);
        let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
        let mut start = planner.start();
        // Displaced and turned a little from where the task starts, the hands where they were.
        start.state.pose.x += 0.05;
        start.state.pose.phi += 0.1;
        assert!(start.end_effectors.iter().all(|e| matches!(e, EndEffectorStart::Contact { .. })));
        let goal = task.goal_at(0.7);
        for cause in [
            ReplanCause::Lost { position_error: 0.2, angle_error: 0.0 },
            ReplanCause::Partner {
                partner: dcm_core::PartnerParams {
                    stiffness: [60.0, 60.0, 6.0],
                    ..task.partner.as_ref().expect("a partner").initial
                },
                goal,
                reasons: vec!["a test".into()],
            },
        ] {
            let request = ReplanRequest { at: 0.7, start: start.clone(), cause: cause.clone() };
            let plan = replanner.replan(&request).expect("no error").expect("a plan");
            let (first, last) = (plan.knots.first().expect("knots"), plan.knots.last().expect("knots"));
            assert!((first.t - 0.7).abs() < 1e-9, "{cause:?}: starts at {}", first.t);
            assert!(
                (first.pose.x - start.state.pose.x).abs() < 1e-6
                    && (first.pose.phi - start.state.pose.phi).abs() < 1e-6
            );
            assert!(
                (last.pose.x - goal.x).hypot(last.pose.z - goal.z) < 0.05
                    && (last.pose.phi - goal.phi).abs() < 5f64.to_radians(),
                "{cause:?}: ends at {:?}, the goal {goal:?}",
                last.pose
            );
        }
        let partner = replanner.task.partner.as_ref().expect("a partner");
        assert_eq!(partner.switches.last().map(|(t, p)| (*t, p.stiffness)), Some((0.7, [60.0, 60.0, 6.0])));
    }
}

#[cfg(test)]
mod without_an_oracle {
    use dcm_core::Scenario;
    use dcm_sim::SimPartner;

    use super::*;

    /// The loop without an oracle on `goal_change_150_to_m55`: the robot is given the task
    /// without its switch (150°) and nothing but its sensors; the simulated partner changes
    /// their mind to −55° at 6 s, after the plan's end, while the robot holds the box. The
    /// estimator raises the change within 0.3 s, the robot replans for the goal it estimated,
    /// and the box ends at −55° within 5 cm and 5°.
    #[test]
    fn a_hidden_change_of_mind_is_detected_and_the_new_goal_reached() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/scenarios/goal_change_150_to_m55.toml");
        let truth = Scenario::load(&path).expect("scenario").base().clone();
        let told = truth.without_switches();
        assert!(told.partner.as_ref().is_some_and(|p| p.switches.is_empty()) && told.goal_switches.is_empty());
        let plan = crate::planning::plan_task(&told, &Default::default(), None, &mut |_, _| {})
            .expect("planned")
            .report
            .plan
            .expect("a plan");
        let mut execute = crate::sim::execution_settings_for(&told);
        let end = plan.span().expect("span").1;
        execute.settle = 6.0 + crate::sim::WATCH_AFTER_SWITCH - end;
        let options = MpcOptions {
            estimate: Some(EstimatorSettings::default()),
            ..MpcOptions::new(mpc_settings(100.0).expect("settings").untimed())
        };
        // The switch lives in the simulated partner alone.
        let partner = truth.partner.clone().map(SimPartner::new);
        let run = execute_mpc(&plan, &told, partner, &execute, &Default::default(), &options).expect("executed");
        let estimate = run.summary.estimate.as_ref().expect("the estimator ran");
        let first = estimate.changes.iter().find(|c| c.dof == "phi").expect("a change in φ");
        assert!(first.t >= 6.0 && first.t - 6.0 <= 0.3, "raised at {}", first.t);
        assert!(estimate.changes.iter().all(|c| c.t >= 6.0), "a false alarm: {:?}", estimate.changes);
        let replans: Vec<&ReplanRecord> =
            run.summary.replans.iter().filter(|r| matches!(r.cause, ReplanCause::Partner { .. })).collect();
        // The first ask may find no plan from the turning object (measured: none at 6.26 s, one
        // at 6.76 s for −54.9° ± 2.4°).
        assert!(replans.first().is_some_and(|r| r.t >= first.t), "{replans:?}");
        assert!(replans.iter().any(|r| r.outcome == "replanned"), "{replans:?}");
        // The robot's model took the goal it estimated, when it estimated it.
        let goal = run.model.goal_at(f64::INFINITY);
        assert!((goal.phi.to_degrees() + 55.0).abs() < 30.0, "{goal:?}");
        assert!(run.model.goal_switches.iter().all(|(t, _)| *t >= first.t));
        let end = run.trace.touch.final_state.pose;
        let target = truth.goal_at(f64::INFINITY);
        assert!(
            (end.x - target.x).hypot(end.z - target.z) < 0.05 && (end.phi - target.phi).abs() < 5f64.to_radians(),
            "ends at {end:?}, the goal {target:?}"
        );
    }
}
