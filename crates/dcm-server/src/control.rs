//! Closed-loop execution under the hybrid MPC: dcm-control's [`Mpc`] re-solving the running
//! segment at every tick from what the sensors read, its reference tracked by dcm-sim's
//! [`PlanTracker`] between ticks, in dcm-sim's step-wise closed loop.

pub use dcm_control::{Mpc, MpcSettings, MpcStats, StageSummary, TickReport, TickStatus};
use dcm_core::nlp::{Method, Settings};
use dcm_core::transcription::solved_runs;
use dcm_core::{Plan, Task};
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
    task: &'a Task,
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
            task,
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
        })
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

    /// The MPC's counts.
    pub fn stats(&self) -> &MpcStats {
        self.mpc.stats()
    }

    /// The MPC's stages as they were set up.
    pub fn stages(&self) -> Vec<StageSummary> {
        self.mpc.stages()
    }

    /// What the hands were told to touch, every recording interval.
    pub fn commanded(&self) -> &[CommandedContacts] {
        &self.commanded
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
        let margin = dcm_core::transcription::TranscriptionOptions::for_task(self.task).friction_margin;
        let Some(forces) = dcm_search::holding_forces_at_end(self.task, &reference, end, margin) else {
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
        let centre = dcm_core::Vec2::new(sensors.object.pose.x, sensors.object.pose.z);
        let radius = self.tracker.settings().hand_radius;
        let (sum, steps) = &mut self.hands_wrench;
        for (hand, f) in sensors.hands.iter().zip(&sensors.contact_forces) {
            let towards = centre - hand.position;
            let point = hand.position + towards.scale(radius / towards.norm().max(1e-9));
            let torque = (point - centre).cross(*f);
            sum[0] += f.x;
            sum[1] += f.z;
            sum[2] += torque;
        }
        *steps += 1;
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
            self.ticks.push(report);
            self.next_tick += self.mpc.settings().period;
            if self.mpc.is_done() && !self.holding {
                self.hold_at_end(sensors.t)?;
            }
        }
        if sensors.t + 1e-9 >= self.next_record {
            let reference = self.tracker.reference();
            if let Some((a, b)) = reference.span()
                && let Ok(now) = reference.at(sensors.t.clamp(a, b))
            {
                self.commanded.push(CommandedContacts { t: sensors.t, in_contact: now.in_contact, forces: now.forces });
            }
            self.next_record += self.record_every;
        }
        self.tracker.command(sensors)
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
}

/// Executes `plan` for `task` under the MPC (re-solving the plan's solved segments), in
/// dcm-sim's closed loop, the world made from the task's model as `disturbances` change it;
/// `predictions_every` keeps every so many used ticks' predictions.
#[allow(clippy::too_many_arguments)]
pub fn execute_mpc(
    plan: &Plan,
    task: &Task,
    partner: Option<SimPartner>,
    execute: &ExecuteSettings,
    disturbances: &Disturbances,
    settings: &MpcSettings,
    predictions_every: Option<usize>,
) -> Result<MpcRun, AppError> {
    crate::sim::check_disturbances(disturbances)?;
    let mut controller = MpcController::new(plan, task, execute, settings.clone())?;
    if let Some(every) = predictions_every {
        controller.record_predictions(every);
    }
    let gravity = task.gravity.acceleration();
    let trace = dcm_sim::run_closed_loop(plan, &task.object, gravity, partner, execute, &mut controller, disturbances)
        .map_err(|e| AppError::Simulation(e.to_string()))?;
    let summary = MpcSummary::of(settings, controller.stats(), controller.ticks());
    let stages = controller.stages();
    Ok(MpcRun {
        trace,
        ticks: controller.ticks,
        summary,
        predictions: controller.predictions,
        stages,
        commanded: controller.commanded,
    })
}

/// An MPC error as the application layer's: a setting by name, else the simulation's.
fn mpc_error(e: dcm_control::MpcError) -> AppError {
    match e {
        dcm_control::MpcError::Setting { field, problem } => AppError::Simulation(format!("{field}: {problem}")),
        other => AppError::Simulation(other.to_string()),
    }
}
