//! `dcm sim PLAN.json|SCENARIO`: a plan (given, or solved first for the scenario's fixed
//! structure) simulated in dcm-sim, by feed-forward playback or by execution with
//! impedance-controlled hands and real contacts, against the partner of the scenario.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dcm_core::impact::{Approach, ImpactMethod, ImpactPlan, ImpactSettings, plan_impact};
use dcm_core::{Plan, Scenario, Task};
use dcm_sim::{
    Backend, Disturbances, ExecuteSettings, ExecutionTrace, PartnerNoise, PlanTracker, PlaybackSettings, PlaybackTrace,
    Profile, Rmse, SimError, SimPartner,
};
use serde::Serialize;

use crate::error::{AppError, Field};
use crate::solve::{SolveOptions, pick_task};

/// The execution settings the daemon and `dcm sim` simulate a plan of `task` with: the defaults with
/// the task's force bound, or for an impact task those of the impact comparison ([`execution_settings`]).
pub fn execution_settings_for(task: &Task) -> ExecuteSettings {
    match dcm_core::impact::Approach::of(task) {
        Ok(approach) if task.impact.is_some() => execution_settings(&approach),
        _ => ExecuteSettings { max_force: Some(task.agent.max_force()), ..ExecuteSettings::default() },
    }
}

// An impact task is executed as SPEC §6's comparison measures it (`dcm bench impact`).

/// Simulation step of an impact task (s): the stiff gains on a 0.5 kg hand need it below 1 ms
/// for the explicit control law to stay well damped (D·dt/m = 0.4 at 800 N·s/m).
pub const STEP: f64 = 2.5e-4;
/// Simulated time after each plan's end (and, for compliance, after the object would have
/// been halted), to see whether the object stays.
pub const SETTLE: f64 = 1.5;
/// A measured force above this counts as contact (N), in an impact task.
pub const CONTACT: f64 = 0.5;

/// The stiff gains of a task: `(K, D)` at its upper α.
pub fn stiff_gains(approach: &Approach) -> (f64, f64) {
    ImpactPlan::impedance(approach.alpha_bounds[1], approach.mass)
}

/// How an impact plan is executed: the stiff gains wherever the plan sets none (its free
/// approach; everywhere for the baseline), [`STEP`], no clearance for the free hand, and
/// [`SETTLE`] seconds simulated after the plan.
pub fn execution_settings(approach: &Approach) -> ExecuteSettings {
    let (k, d) = stiff_gains(approach);
    ExecuteSettings {
        step: STEP,
        stiffness: Profile::Constant(k),
        damping: Some(Profile::Constant(d)),
        contact_threshold: CONTACT,
        settle: SETTLE,
        // The approach is along a straight line: no corner for a free hand to cut, so the hand
        // follows the planned approach itself (a clearance would leave it short at the make).
        free_clearance: 0.0,
        // The impact bench's figures are of the isotropic hand it was measured with.
        contact_normal_ratio: 1.0,
        // The impact force is the bench's measurement: the step's, unfiltered.
        force_window: 0.0,
        contact_preload: 0.0,
        // The impact bench measures the hand's own impedance at the make, with nothing else
        // correcting the object.
        object_impedance: None,
        ..ExecuteSettings::default()
    }
}

/// How the plan is simulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The plan's forces feed-forward at the planned contact points.
    Playback,
    /// Impedance-controlled hands and real contacts.
    Execute,
}

/// What `dcm sim` was asked.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// The scenario (for a plan file: the task it was made for).
    pub scenario: Option<PathBuf>,
    /// A variant of the scenario.
    pub variant: Option<String>,
    /// Playback or execution.
    pub mode: Mode,
    /// rapier2d or rapier3d.
    pub backend: Backend,
    /// Simulation step (s); `None`: 1 ms, or for an impact task the impact comparison's 0.25 ms.
    pub step: Option<f64>,
    /// Impedance stiffness (N/m) in execution, unless the plan sets one (damping then critical
    /// for the hand); `None`: 2000 N/m, or for an impact task its stiff gains.
    pub stiffness: Option<f64>,
    /// Partner noise: force and torque standard deviations (N, N·m).
    pub partner_noise: Option<(f64, f64)>,
    /// Seed of the partner noise.
    pub seed: u64,
    /// Execution: whether the object's measured error is corrected through the grasp
    /// (`ExecuteSettings::object_impedance`; an impact task's settings have it off whatever
    /// this says).
    pub object_impedance: bool,
    /// How the plan is solved when a scenario is given.
    pub solve: SolveOptions,
    /// Execution: how the simulated world differs from the task's model (mass, inertia,
    /// friction, partner), pushes on the object and sensor noise, all hidden from the hands'
    /// controller; none by default.
    pub disturbances: Disturbances,
    /// Execution: who drives the hands — the plan tracked open loop, or the hybrid MPC
    /// re-solving the running segment every tick (a scenario's plan only: the MPC re-solves
    /// the segment as it was solved).
    pub control: crate::control::Control,
    /// The MPC's settings, under `control: mpc`.
    pub mpc: dcm_control::MpcSettings,
    /// Under the MPC: ask the bilevel planner for a new plan from the measured state when the
    /// MPC finds the plan lost (the execution then runs to the new plan's end).
    pub replan: bool,
    /// Record the plan and the simulation into this MCAP file (under the MPC also its
    /// predictions and every tick's solve statistics, `record` module).
    pub record: Option<std::path::PathBuf>,
    /// Under the MPC: estimate the partner's intention online with these settings and replan
    /// when the partner departs from the model. The robot is then told the task without its
    /// switches (`Task::without_switches`): the simulated partner has them, hidden.
    pub estimate: Option<dcm_control::EstimatorSettings>,
    /// Under the MPC, instead of the estimator: the oracle, telling the robot the task's
    /// switches as they happen (the robot told the task without them, and each replanned for
    /// then) — the loop the estimator is measured against.
    pub oracle: bool,
}

/// The option of the first disturbance set (the one a playback refuses).
fn field_of(disturbances: &Disturbances) -> Field {
    let d = disturbances;
    if d.mass_error != 0.0 {
        Field::MassError
    } else if d.inertia_error != 0.0 {
        Field::InertiaError
    } else if d.friction_error != 0.0 {
        Field::FrictionError
    } else if d.partner_error != 0.0 {
        Field::PartnerError
    } else if !d.pushes.is_empty() {
        Field::Push
    } else {
        Field::SensorNoise
    }
}

/// The disturbances as `dcm sim` and `dcm.sim.execute` take them: the errors as ratios less
/// one, each push `(N, t, duration)` along x on the centre of mass, and the sensor noise
/// `(N, m, degrees)` seeded by `seed`. Checked when executed ([`check_disturbances`]).
pub fn disturbances_of(
    [mass_error, inertia_error, friction_error, partner_error]: [f64; 4],
    pushes: &[(f64, f64, f64)],
    sensor_noise: Option<(f64, f64, f64)>,
    seed: u64,
) -> Disturbances {
    Disturbances {
        mass_error,
        inertia_error,
        friction_error,
        partner_error,
        pushes: pushes
            .iter()
            .map(|&(force, start, duration)| dcm_sim::Push { force: dcm_core::Vec2::new(force, 0.0), start, duration })
            .collect(),
        sensor_noise: sensor_noise.map(|(force_std, position_std, angle_deg)| dcm_sim::SensorNoise {
            force_std,
            position_std,
            angle_std: angle_deg.to_radians(),
            seed,
        }),
    }
}

/// Refuses a disturbance that is not one, naming its option.
pub fn check_disturbances(disturbances: &Disturbances) -> Result<(), AppError> {
    match disturbances.validate() {
        Ok(()) => Ok(()),
        Err(SimError::Setting { field, problem }) => {
            let option = match field {
                "disturbances.mass_error" => Field::MassError,
                "disturbances.inertia_error" => Field::InertiaError,
                "disturbances.friction_error" => Field::FrictionError,
                "disturbances.partner_error" => Field::PartnerError,
                f if f.starts_with("disturbances.pushes") => Field::Push,
                f if f.starts_with("disturbances.sensor_noise") => Field::SensorNoise,
                f => return Err(AppError::Simulation(format!("{f}: {problem}"))),
            };
            Err(AppError::option(option, problem))
        }
        Err(other) => Err(AppError::Simulation(other.to_string())),
    }
}

/// Executes `plan` for `task` with the open-loop tracker (impedance hands, the object's own
/// impedance as `settings` say) in dcm-sim's step-wise closed loop, the world made from the
/// task's model as `disturbances` change it.
pub fn execute_plan(
    plan: &Plan,
    task: &Task,
    partner: Option<SimPartner>,
    settings: &ExecuteSettings,
    disturbances: &Disturbances,
) -> Result<ExecutionTrace, AppError> {
    check_disturbances(disturbances)?;
    let gravity = task.gravity.acceleration();
    let mut tracker = PlanTracker::new(plan, &task.object, settings).map_err(simulation)?;
    dcm_sim::run_closed_loop(plan, &task.object, gravity, partner, settings, &mut tracker, disturbances)
        .map_err(simulation)
}

/// The final pose error.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PoseError {
    /// Position (m).
    pub position: f64,
    /// Angle (degrees).
    pub angle_deg: f64,
}

/// One recorded instant for the JSON trace and the plot.
#[derive(Clone, Debug, Serialize)]
pub struct TraceSample {
    /// Time (s).
    pub t: f64,
    /// Planned `[x, z, φ]`.
    pub planned: [f64; 3],
    /// Simulated `[x, z, φ]`.
    pub simulated: [f64; 3],
}

/// What `dcm sim` prints.
#[derive(Clone, Debug, Serialize)]
pub struct SimSummary {
    /// The task.
    pub task: String,
    /// `playback` or `execute`.
    pub mode: String,
    /// `2d` or `3d`.
    pub backend: String,
    /// Where the plan came from: the plan file, or `solved` with the solver's status.
    pub plan_source: String,
    /// When the plan was solved here: solver iterations and time (ms).
    pub solve: Option<(usize, f64)>,
    /// Knots of the plan.
    pub knots: usize,
    /// Plan duration (s).
    pub duration: f64,
    /// RMSE per DoF over the knots.
    pub rmse: Rmse,
    /// Largest contact force (N): measured from the contact impulses in execution, the
    /// applied (planned) force in playback.
    pub peak_contact_force: f64,
    /// Largest planned contact force (N).
    pub planned_peak_contact_force: f64,
    /// Final pose error: against the plan's last pose at its end; under an MPC that replanned,
    /// against the new plan's last pose where the execution ended (after it).
    pub final_pose_error: PoseError,
    /// Execution only: fraction of the planned contact time with a measured contact.
    pub contact_kept: Option<f64>,
    /// Execution only: RMSE of measured against planned contact force (N).
    pub force_rmse: Option<f64>,
    /// Execution only: how far (m) the planner's surface lies inside the collider the hands
    /// touched, at most (the convex hull of the planner's spline).
    pub collider_deviation_m: Option<f64>,
    /// Wall time of the simulation (ms).
    pub sim_ms: f64,
    /// Planned and simulated poses every 10 ms.
    pub trace: Vec<TraceSample>,
    /// Execution only: measured and planned contact forces and hand positions every 10 ms.
    pub contacts: Vec<dcm_sim::ContactSample>,
    /// Execution only: how the world differed from the task's model (`--mass-error`, `--push`,
    /// …), when it did.
    pub disturbances: Option<Disturbances>,
    /// Execution only: `open-loop` or `mpc`.
    pub control: Option<String>,
    /// Under the MPC: its counts and tick times.
    pub mpc: Option<crate::control::MpcSummary>,
    /// Under the MPC: every tick's report (status, iterations, solve, SQP and QP times, the
    /// observer's wrench, …).
    pub ticks: Vec<dcm_control::TickReport>,
    /// With the estimator: the partner's switches as simulated, hidden from the robot
    /// (time, the partner from then on).
    pub hidden_switches: Vec<(f64, dcm_core::PartnerParams)>,
    /// Execution: the final pose's error against the task's last goal (after its switches),
    /// where the robot was to take the object in the end.
    pub final_goal_error: Option<PoseError>,
    /// The MCAP recording written, when asked.
    pub recording: Option<std::path::PathBuf>,
    /// What the simulation ran with that the plan was not made for (a plan of another task
    /// simulated against this scenario's partner, goal and gravity); empty when none.
    pub warnings: Vec<String>,
}

/// The plan's largest contact force (N).
pub fn plan_peak(plan: &Plan) -> f64 {
    plan.knots
        .iter()
        .flat_map(|k| k.end_effectors.iter().filter(|e| e.in_contact).map(|e| e.force.norm()))
        .fold(0.0, f64::max)
}

/// Runs `dcm sim` on `input` (a `.json` plan or a `.toml` scenario).
pub fn sim(input: &Path, options: &SimOptions) -> Result<SimSummary, AppError> {
    if input.extension().is_some_and(|e| e == "json") {
        let refuse = |why: String| AppError::Task(format!("{}: {why}", input.display()));
        let text = std::fs::read_to_string(input).map_err(|e| refuse(e.to_string()))?;
        let plan = Plan::from_json(&text).map_err(|e| refuse(e.to_string()))?;
        let path = options.scenario.clone().ok_or_else(|| {
            refuse("a plan file needs --scenario FILE.toml for the object, gravity and partner".into())
        })?;
        let scenario = Scenario::load(&path)?;
        let task = pick_task(&scenario, options.variant.as_deref())?;
        // The object must be the plan's (the simulator refuses another); the task may differ
        // on purpose (the same plan against another partner), but not without a word.
        let warning = (plan.task != task.full_name()).then(|| {
            format!(
                "the plan was made for `{}`, and is simulated against `{}`'s partner, goal and gravity",
                plan.task,
                task.full_name()
            )
        });
        let mut summary = simulate(plan, task, options, input.display().to_string(), None)?;
        summary.warnings.extend(warning);
        return Ok(summary);
    }
    let scenario = Scenario::load(input)?;
    sim_task(pick_task(&scenario, options.variant.as_deref())?, options)
}

/// Plans `task` (impact-aware for an impact task, else solved for its fixed structure) and
/// simulates the plan.
pub fn sim_task(task: &Task, options: &SimOptions) -> Result<SimSummary, AppError> {
    if task.impact.is_some() {
        // An impact task is planned by the impact-aware transcription, not solved for a
        // structure.
        let settings = ImpactSettings::for_task(task, ImpactMethod::Aware);
        let planned = plan_impact(task, &settings).map_err(|e| AppError::Task(format!("{}: {e}", task.full_name())))?;
        let r = &planned.result;
        let status = format!("planned (impact-aware): {} after {} iterations", r.status.name(), r.iteration_count());
        let solve = Some((r.iteration_count(), r.solve_ms));
        if options.control == crate::control::Control::Mpc {
            return Err(AppError::option(
                Field::Control,
                format!(
                    "{} is an impact task: the MPC re-solves HOLM segments, not the impact transcription",
                    task.full_name()
                ),
            ));
        }
        return simulate(planned.plan, task, options, status, solve);
    }
    if (options.estimate.is_some() || options.oracle) && task.structure.is_none() {
        // The loop without an oracle replans with the bilevel planner: its first plan comes from
        // it too, for the task as the robot is told it.
        let told = task.without_switches();
        let started = Instant::now();
        let planned = crate::planning::plan_task(&told, &Default::default(), None, &mut |_, _| {})?;
        let report = planned.report;
        let status = format!("planned (bilevel): {} in {} segments", report.status.name(), report.segments.len());
        let plan = report
            .plan
            .ok_or_else(|| AppError::Task(format!("{}: the planner found no plan to simulate", task.full_name())))?;
        let solve = Some((0, started.elapsed().as_secs_f64() * 1e3));
        return simulate(plan, task, options, status, solve);
    }
    let solved_for = if options.estimate.is_some() || options.oracle { task.without_switches() } else { task.clone() };
    let summary = crate::solve::solve_task(&solved_for, &options.solve)?;
    let status = format!("solved: {} after {} iterations", summary.status, summary.iterations);
    let solve = Some((summary.iterations, summary.solve_ms));
    let plan = summary
        .plan
        .ok_or_else(|| AppError::Task(format!("{}: no plan to simulate ({})", summary.task, summary.message)))?;
    simulate(plan, task, options, status, solve)
}

fn simulation(e: impl std::fmt::Display) -> AppError {
    AppError::Simulation(e.to_string())
}

/// How long the loop without an oracle runs at least after the partner's last hidden switch (s).
pub const WATCH_AFTER_SWITCH: f64 = 4.0;

/// The loop without an oracle runs on past the partner's last (hidden) switch in `task`, by
/// [`WATCH_AFTER_SWITCH`], the hands holding the object at `plan`'s end meanwhile, so that the
/// robot can find the change out (and the execution runs on to a replanned plan's end).
pub fn watch_past_switches(task: &Task, plan: &Plan, settings: &mut ExecuteSettings) {
    let last_switch = task.partner.as_ref().and_then(|p| p.switches.last()).map(|(t, _)| *t);
    if let (Some(at), Some((_, end))) = (last_switch, plan.span()) {
        settings.settle = settings.settle.max(at + WATCH_AFTER_SWITCH - end).min(600.0);
    }
}

/// Simulates `plan` against `task`'s object, gravity and partner.
fn simulate(
    plan: Plan,
    task: &Task,
    options: &SimOptions,
    plan_source: String,
    solve: Option<(usize, f64)>,
) -> Result<SimSummary, AppError> {
    let gravity = task.gravity.acceleration();
    if options.estimate.is_some() && options.oracle {
        return Err(AppError::option(
            Field::Estimate,
            "the robot either estimates the partner or is told (--oracle), not both",
        ));
    }
    let field = if options.oracle { Field::Oracle } else { Field::Estimate };
    if (options.estimate.is_some() || options.oracle) && options.mode != Mode::Execute {
        return Err(AppError::option(
            field,
            "the robot's side runs in an execution: add --mode execute (or leave --mode out)",
        ));
    }
    if options.control == crate::control::Control::Mpc && options.mode != Mode::Execute {
        return Err(AppError::option(Field::Control, "the MPC drives the hands of an execution: add --mode execute"));
    }
    if (options.estimate.is_some() || options.oracle) && options.control != crate::control::Control::Mpc {
        let who = if options.oracle {
            "the oracle tells the MPC's closed loop, which replans on it"
        } else {
            "the estimator runs in the MPC's closed loop, which replans on what it finds"
        };
        return Err(AppError::option(field, format!("{who}: add --control mpc")));
    }
    let mut partner = task.partner.clone().map(SimPartner::new);
    if let Some((force_std, torque_std)) = options.partner_noise {
        let p = partner
            .take()
            .ok_or_else(|| AppError::option(Field::PartnerNoise, format!("{} has no partner", task.full_name())))?;
        partner = Some(p.with_noise(PartnerNoise { force_std, torque_std, hold: 0.05, seed: options.seed }));
    }
    let started = Instant::now();
    let mut contacts = Vec::new();
    let mut collider_deviation = None;
    let mut mpc = None;
    let mut ticks = Vec::new();
    let mut predictions = Vec::new();
    let mut executed = None;
    let mut replanned_end = None;
    let mut final_state = None;
    let mut hidden_switches = Vec::new();
    let mut estimates = Vec::new();
    let (motion, peak, kept, force_rmse) = match options.mode {
        Mode::Playback => {
            let settings = PlaybackSettings {
                step: options.step.unwrap_or(PlaybackSettings::default().step),
                backend: options.backend,
                ..Default::default()
            };
            if !options.disturbances.is_none() {
                return Err(AppError::option(
                    field_of(&options.disturbances),
                    "model errors, pushes and sensor noise act on an execution: add --mode execute",
                ));
            }
            let trace = dcm_sim::playback(&plan, &task.object, gravity, partner, &settings).map_err(simulation)?;
            (trace, plan_peak(&plan), None, None)
        }
        Mode::Execute => {
            let mut settings = ExecuteSettings { backend: options.backend, ..execution_settings_for(task) };
            if let Some(step) = options.step {
                settings.step = step;
            }
            if let Some(k) = options.stiffness {
                (settings.stiffness, settings.damping) = (Profile::Constant(k), None);
            }
            if !options.object_impedance {
                settings.object_impedance = None;
            }
            if options.estimate.is_some() || options.oracle {
                watch_past_switches(task, &plan, &mut settings);
            }
            let trace = match options.control {
                crate::control::Control::OpenLoop => {
                    execute_plan(&plan, task, partner, &settings, &options.disturbances)?
                }
                crate::control::Control::Mpc => {
                    let mpc_options = crate::control::MpcOptions {
                        settings: options.mpc.clone(),
                        predictions_every: options.record.is_some().then_some(1),
                        replan: options.replan,
                        estimate: options.estimate.clone(),
                        told: if options.oracle { crate::control::told_switches(task) } else { Vec::new() },
                    };
                    // With the estimator the robot is told the task without its switches; the
                    // simulated partner keeps them.
                    let hidden = options.estimate.is_some() || options.oracle;
                    let told = if hidden { task.without_switches() } else { task.clone() };
                    if hidden {
                        hidden_switches = task.partner.as_ref().map(|p| p.switches.clone()).unwrap_or_default();
                    }
                    let run = crate::control::execute_mpc(
                        &plan,
                        &told,
                        partner,
                        &settings,
                        &options.disturbances,
                        &mpc_options,
                    )?;
                    estimates = run.estimates;
                    mpc = Some(run.summary);
                    ticks = run.ticks;
                    predictions = run.predictions;
                    // Replanned: the execution ran to the new plan's end, and is judged there.
                    replanned_end = run.replanned.as_ref().and_then(|p| p.knots.last()).map(|k| k.pose);
                    run.trace
                }
            };
            collider_deviation = Some(trace.collider_deviation);
            final_state = Some(trace.touch.final_state);
            if options.record.is_some() {
                executed = Some(trace.clone());
            }
            contacts = trace.contacts;
            (trace.motion, trace.peak_contact_force, Some(trace.contact_kept), Some(trace.force_rmse))
        }
    };
    let sim_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut summary = summarise(&plan, task, options, plan_source, &motion, peak, kept, force_rmse, sim_ms)
        .map_err(AppError::Simulation)?;
    summary.solve = solve;
    summary.contacts = contacts;
    summary.disturbances = (!options.disturbances.is_none()).then(|| options.disturbances.clone());
    summary.collider_deviation_m = collider_deviation;
    if options.mode == Mode::Execute {
        summary.control = Some(options.control.name().into());
    }
    summary.mpc = mpc;
    summary.hidden_switches = hidden_switches;
    let error = |p: dcm_core::Pose, to: dcm_core::Pose| PoseError {
        position: (p.x - to.x).hypot(p.z - to.z),
        angle_deg: (p.phi - to.phi).abs().to_degrees(),
    };
    if let (Some(end), Some(state)) = (replanned_end, final_state) {
        summary.final_pose_error = error(state.pose, end);
    }
    summary.final_goal_error = final_state.map(|s| error(s.pose, task.goal_at(f64::INFINITY)));
    if let Some(path) = &options.record {
        let record = |e: crate::record::RecordError| AppError::option(Field::Record, e.to_string());
        let outline = task.object.shape.spline().sample(96);
        let start = crate::record::now_ns();
        let t0 = plan.span().map_or(0.0, |(s, _)| s);
        let mut recorder = crate::record::Recorder::create_at(path).map_err(record)?;
        recorder.plan(&plan, start, &outline).map_err(record)?;
        match &executed {
            Some(trace) => recorder.simulation(trace, start, &outline).map_err(record)?,
            None => recorder.simulated_motion(&motion.trajectory, start, &outline).map_err(record)?,
        }
        recorder.mpc(&predictions, &ticks, start, t0, &outline).map_err(record)?;
        recorder.estimates(&estimates, start, t0).map_err(record)?;
        summary.recording = Some(recorder.finish().map_err(record)?);
    }
    summary.ticks = ticks;
    Ok(summary)
}

#[allow(clippy::too_many_arguments)]
fn summarise(
    plan: &Plan,
    task: &Task,
    options: &SimOptions,
    plan_source: String,
    motion: &PlaybackTrace,
    peak: f64,
    contact_kept: Option<f64>,
    force_rmse: Option<f64>,
    sim_ms: f64,
) -> Result<SimSummary, String> {
    let (start, end) = plan.span().ok_or("the plan is empty")?;
    let trace = motion
        .trajectory
        .iter()
        .map(|(t, p)| {
            let planned = plan.at(t.clamp(start, end)).map_err(|e| e.to_string())?.pose;
            Ok(TraceSample { t: *t, planned: planned.to_array(), simulated: p.to_array() })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(SimSummary {
        task: task.full_name(),
        mode: match options.mode {
            Mode::Playback => "playback",
            Mode::Execute => "execute",
        }
        .into(),
        backend: options.backend.name().into(),
        plan_source,
        solve: None,
        knots: plan.knots.len(),
        duration: end - start,
        rmse: motion.rmse,
        peak_contact_force: peak,
        warnings: Vec::new(),
        planned_peak_contact_force: plan_peak(plan),
        final_pose_error: PoseError { position: motion.final_error.0, angle_deg: motion.final_error.1 },
        contact_kept,
        force_rmse,
        sim_ms,
        trace,
        contacts: Vec::new(),
        disturbances: None,
        collider_deviation_m: None,
        control: None,
        mpc: None,
        ticks: Vec::new(),
        hidden_switches: Vec::new(),
        final_goal_error: None,
        recording: None,
    })
}

/// The summary in words.
pub fn describe(s: &SimSummary) -> String {
    let mut out = format!(
        "{}: {} in {} ({} knots over {:.3} s; plan {})\n",
        s.task, s.mode, s.backend, s.knots, s.duration, s.plan_source
    );
    out += &format!(
        "RMSE x {:.4} m, z {:.4} m, φ {:.3}°; final pose error {:.4} m, {:.3}°\n",
        s.rmse.x, s.rmse.z, s.rmse.phi_deg, s.final_pose_error.position, s.final_pose_error.angle_deg
    );
    out += &format!("peak contact force {:.2} N (planned {:.2} N)", s.peak_contact_force, s.planned_peak_contact_force);
    if let (Some(kept), Some(rmse)) = (s.contact_kept, s.force_rmse) {
        out += &format!("; contact kept {:.1} % of the planned contact time; force RMSE {:.2} N", 100.0 * kept, rmse);
    }
    if let Some(d) = &s.disturbances {
        out += &format!("\nhidden from the controller: {}", describe_disturbances(d));
    }
    if let Some(m) = &s.mpc {
        let c = &m.stats;
        out += &format!(
            "\nunder the MPC at {:.0} Hz: {} ticks ({} converged, {} used unconverged, {} failed, {} overran), {} handovers, the plan counted lost on {} ticks; tick p50 {:.2} ms, p99 {:.2} ms",
            1.0 / m.settings.period,
            c.ticks,
            c.solved,
            c.iterated,
            c.failed,
            c.overruns,
            c.handovers,
            c.lost,
            m.tick_p50_ms,
            m.tick_p99_ms
        );
        for (t, p) in &s.hidden_switches {
            out += &format!(
                "\n  hidden from the robot: at {t:.2} s the partner switches to goal ({:.3} m, {:.3} m, {:.1}°), K {:?}",
                p.goal.x,
                p.goal.z,
                p.goal.phi.to_degrees(),
                p.stiffness
            );
        }
        if let Some(e) = &m.estimate {
            for c in &e.changes {
                out += &format!("\n  the estimator detected a change in {} at {:.2} s ({:?})", c.dof, c.t, c.cause);
            }
        }
        for r in &m.replans {
            let why = match &r.cause {
                crate::control::ReplanCause::Lost { .. } => "the plan was lost".to_string(),
                crate::control::ReplanCause::Partner { reasons, .. } => reasons.join("; "),
            };
            out += &format!("\n  replan at {:.2} s ({why}): {} after {:.0} ms", r.t, r.outcome, r.planning_ms);
            if r.segments > 0 {
                out += &format!(" ({} segments, {:.2} s)", r.segments, r.duration);
            }
        }
        if let Some(e) = &m.estimate {
            let st = &e.stats;
            out += &format!(
                "\n  the estimator: {} samples, {} used; rejected {} invalid, {} out of order, {} after gaps, {} implausible, {} at contact switches, {} outliers",
                st.samples,
                st.used,
                st.invalid,
                st.time_order,
                st.gaps,
                st.implausible,
                st.contact_switches,
                st.outliers
            );
            for (name, d) in dcm_control::estimate::DOFS.iter().zip(&e.last.dofs) {
                let goal = match d.goal {
                    Some(g) if *name == "phi" => format!("{:.1}° ± {:.1}°", g.to_degrees(), d.goal_std.to_degrees()),
                    Some(g) => format!("{g:.3} ± {:.3} m", d.goal_std),
                    None => "none".into(),
                };
                out += &format!(
                    "\n    {name:<3}: K {:.1} ± {:.1}, D {:.1} ± {:.1}, goal {goal}, {:?}{}",
                    d.stiffness,
                    d.stiffness_std,
                    d.damping,
                    d.damping_std,
                    d.role,
                    d.unidentified.as_ref().map_or(String::new(), |w| format!(" ({w})"))
                );
            }
        }
    }
    if let Some(g) = s.final_goal_error.filter(|_| !s.hidden_switches.is_empty()) {
        out += &format!("\nends {:.4} m, {:.2}° from the task's last goal", g.position, g.angle_deg);
    }
    out += &format!("\nsimulated in {:.1} ms", s.sim_ms);
    if let Some(path) = &s.recording {
        out += &format!("; recorded to {} (`dcm inspect` it, or open it in Foxglove)", path.display());
    }
    out.push('\n');
    out
}

/// The disturbances in a line: `mass +30 %, push (20.0, 0.0) N at 0.50 s for 0.20 s`.
fn describe_disturbances(d: &Disturbances) -> String {
    let mut parts = Vec::new();
    for (name, error) in [
        ("mass", d.mass_error),
        ("inertia", d.inertia_error),
        ("friction", d.friction_error),
        ("partner gains", d.partner_error),
    ] {
        if error != 0.0 {
            parts.push(format!("{name} {:+.0} %", 100.0 * error));
        }
    }
    for p in &d.pushes {
        parts.push(format!("push ({:.1}, {:.1}) N at {:.2} s for {:.2} s", p.force.x, p.force.z, p.start, p.duration));
    }
    if let Some(n) = d.sensor_noise {
        parts.push(format!(
            "sensor noise {} N, {} m, {}° (seed {})",
            n.force_std,
            n.position_std,
            n.angle_std.to_degrees(),
            n.seed
        ));
    }
    parts.join(", ")
}
