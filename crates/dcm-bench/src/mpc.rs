//! `dcm bench mpc`: plans executed in dcm-sim under the hybrid MPC and open loop, in a world
//! that is not the controller's model, case by case.
//!
//! - **Tasks**: the catalogue's two-hand tasks (`box_translate_rotate`,
//!   `unsupported_rotation_90`, `dyadic_box_rotate_180`, `cylinder_90_to_180`); the first of
//!   them on shapes the catalogue does not have (a rounded hexagon, an ellipse given by boundary
//!   samples); and `dyadic_translate_rotate` with partners from a pure follower (K = 0) through
//!   the catalogue's partner to a firm leader. Each is planned once, as `dcm plan` (or
//!   `dcm solve` for a fixed structure) plans it, with the task's own model.
//! - **Disturbances** ([`Disturbance`]), hidden from both controllers: none; the object 30 %
//!   heavier and lighter; friction 20 % lower; a 20 N push for 0.2 s in the middle of the
//!   segment running at the plan's midpoint; the partner's stiffness and damping 50 % above
//!   the model's; sensor noise of 2 N, 1 mm, 0.2°.
//! - **Success** ([`Success`]): the object ends within 5 cm and 5° of the task's (last) goal,
//!   and no contact is lost for more than 50 ms outside the plan's breaks: wherever the plan
//!   has a hand in contact carrying at least 1 N, a contact is measured within every 50 ms (a
//!   hand the plan has resting on the object with no force has nothing to lose). How late
//!   each make came after the plan's is reported beside it (`latest_make_s`).
//!
//! The runs are sequential: the MPC's tick times are this machine's, uncontended.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dcm_core::{Partner, PartnerParams, Plan, Scenario, Shape, Task, Vec2};
use dcm_server::control::{
    CommandedContacts, MpcOptions, MpcSettings, MpcSummary, execute_mpc, mpc_settings, solving_tick_ms,
};
use dcm_server::sim::{disturbances_of, execute_plan, execution_settings_for};
use dcm_sim::{Disturbances, ExecuteSettings, ExecutionTrace, Rmse, SimPartner};
use serde::Serialize;

/// What success means for one execution.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Success {
    /// The object's final position within this of the goal (m).
    pub position_m: f64,
    /// Its final angle within this of the goal's (degrees).
    pub angle_deg: f64,
    /// No contact lost for longer than this (s): no measured contact this long on end where
    /// the plan has the hand in contact carrying at least `carrying_force`.
    pub contact_gap_s: f64,
    /// A planned contact counts (for `contact_gap_s`) where the plan's force on it is at
    /// least this (N): a hand planned to rest on the object with no force has nothing to lose.
    pub carrying_force: f64,
}

impl Default for Success {
    fn default() -> Self {
        Self { position_m: 0.05, angle_deg: 5.0, contact_gap_s: 0.05, carrying_force: 1.0 }
    }
}

/// One disturbance case of the bench.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Disturbance {
    /// The world is the model.
    Nominal,
    /// The object 30 % heavier (its inertia with it).
    MassPlus30,
    /// The object 30 % lighter.
    MassMinus30,
    /// Friction 20 % below the model's.
    FrictionMinus20,
    /// 20 N along x for 0.2 s from the middle of the segment running at the plan's midpoint.
    Push,
    /// The partner's stiffness and damping 50 % above the model's.
    PartnerPlus50,
    /// Noise on every sensor: 2 N on the force sensors, 1 mm and 0.2° on the object's pose.
    SensorNoise,
}

impl Disturbance {
    /// Every case, in the report's order.
    pub const ALL: [Disturbance; 7] = [
        Disturbance::Nominal,
        Disturbance::MassPlus30,
        Disturbance::MassMinus30,
        Disturbance::FrictionMinus20,
        Disturbance::Push,
        Disturbance::PartnerPlus50,
        Disturbance::SensorNoise,
    ];

    /// The case's name in the report (and for `--disturbance`).
    pub fn name(self) -> &'static str {
        match self {
            Disturbance::Nominal => "nominal",
            Disturbance::MassPlus30 => "mass+30%",
            Disturbance::MassMinus30 => "mass-30%",
            Disturbance::FrictionMinus20 => "friction-20%",
            Disturbance::Push => "push",
            Disturbance::PartnerPlus50 => "partner+50%",
            Disturbance::SensorNoise => "sensor-noise",
        }
    }

    /// The case named `name`.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|d| d.name() == name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|d| d.name()).collect();
            format!("--disturbance: `{name}` is none of {}", names.join(", "))
        })
    }

    /// The disturbances of this case for `plan` of `task`; `None` when the case does not apply
    /// (a partner error on a task without a partner).
    fn of(self, task: &Task, plan: &Plan, seed: u64) -> Option<Disturbances> {
        let none = disturbances_of([0.0; 4], &[], None, seed);
        Some(match self {
            Disturbance::Nominal => none,
            Disturbance::MassPlus30 => disturbances_of([0.3, 0.0, 0.0, 0.0], &[], None, seed),
            Disturbance::MassMinus30 => disturbances_of([-0.3, 0.0, 0.0, 0.0], &[], None, seed),
            Disturbance::FrictionMinus20 => disturbances_of([0.0, 0.0, -0.2, 0.0], &[], None, seed),
            Disturbance::Push => disturbances_of([0.0; 4], &[(20.0, push_start(plan), 0.2)], None, seed),
            Disturbance::PartnerPlus50 => {
                task.partner.as_ref()?;
                disturbances_of([0.0, 0.0, 0.0, 0.5], &[], None, seed)
            }
            Disturbance::SensorNoise => disturbances_of([0.0; 4], &[], Some((2.0, 1e-3, 0.2)), seed),
        })
    }
}

/// The middle of the plan's segment running at the plan's midpoint (of the plan's middle
/// when it has no segments).
fn push_start(plan: &Plan) -> f64 {
    let (start, end) = plan.span().unwrap_or((0.0, 0.0));
    let middle = 0.5 * (start + end);
    plan.segments.iter().find(|s| s.start <= middle && middle <= s.end).map_or(middle, |s| 0.5 * (s.start + s.end))
}

/// One execution: a task, a disturbance, a controller.
#[derive(Clone, Debug, Serialize)]
pub struct MpcCase {
    /// The task's full name (scenario/variant).
    pub task: String,
    /// [`Disturbance::name`].
    pub disturbance: String,
    /// `open-loop` or `mpc`.
    pub controller: String,
    /// Within [`Success`]'s bounds.
    pub success: bool,
    /// Why not, when not (or why the case could not run).
    pub reason: Option<String>,
    /// RMSE per DoF of the executed object against the plan.
    pub rmse: Option<Rmse>,
    /// Largest measured contact force (N), over the simulator's force window.
    pub peak_force: Option<f64>,
    /// The plan's largest contact force (N).
    pub planned_peak_force: f64,
    /// The object's final distance from the goal (m).
    pub final_position_error_m: Option<f64>,
    /// Its final angle from the goal's (degrees).
    pub final_angle_error_deg: Option<f64>,
    /// The longest time the plan had a hand in contact, carrying at least
    /// [`Success::carrying_force`], while no contact was measured, on end (s).
    pub longest_contact_gap_s: Option<f64>,
    /// The longest time from a planned make to the hand's first measured contact (s): not a
    /// lost contact, reported beside it.
    pub latest_make_s: Option<f64>,
    /// Where the longest lost contact was: when it ended (s) and whose hand (`left`, …).
    pub longest_contact_gap_at: Option<(f64, String)>,
    /// Under the MPC: median solve time of a tick (ms).
    pub tick_p50_ms: Option<f64>,
    /// Under the MPC: 99th percentile (ms).
    pub tick_p99_ms: Option<f64>,
    /// Under the MPC: its counts, settings and tick times.
    pub mpc: Option<MpcSummary>,
    /// Wall time of the simulation (ms).
    pub sim_ms: f64,
    /// Under the MPC: every solving tick's time (ms), for the pooled percentiles.
    #[serde(skip)]
    pub tick_ms: Vec<f64>,
}

/// A task the bench planned.
#[derive(Clone, Debug, Serialize)]
pub struct MpcTask {
    /// Full name.
    pub task: String,
    /// How it was planned: `solved` (a fixed structure) or `planned` (the bilevel planner).
    pub planner: String,
    /// The planner's status.
    pub status: String,
    /// Plan duration (s), when there is a plan.
    pub duration_s: Option<f64>,
    /// Segments of the plan.
    pub segments: usize,
    /// Planning time (ms).
    pub plan_ms: f64,
    /// What the task stands for in the bench.
    pub role: String,
}

/// The totals.
#[derive(Clone, Debug, Serialize)]
pub struct MpcBenchSummary {
    /// Cases per controller.
    pub cases: usize,
    /// Share of the MPC's cases that succeeded.
    pub mpc_success_rate: f64,
    /// Share of open loop's.
    pub open_loop_success_rate: f64,
    /// The same over the disturbed cases only (all but nominal).
    pub mpc_disturbed_success_rate: f64,
    /// Open loop's over the disturbed cases.
    pub open_loop_disturbed_success_rate: f64,
    /// 99th percentile of every MPC tick's solve time, all cases pooled (ms).
    pub tick_p99_ms: f64,
    /// Median of them (ms).
    pub tick_p50_ms: f64,
    /// The largest per-case p99 (ms).
    pub worst_case_tick_p99_ms: f64,
    /// Ticks over their deadline, all cases.
    pub overruns: usize,
    /// Ticks in all.
    pub ticks: usize,
    /// The control rate (Hz).
    pub control_rate_hz: f64,
    /// Whether the ticks ran without a time budget or deadline (`--untimed`).
    pub untimed: bool,
    /// The bounds a case is held to.
    pub success: Success,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct MpcBenchReport {
    /// Every task and how it was planned.
    pub tasks: Vec<MpcTask>,
    /// Every case.
    pub cases: Vec<MpcCase>,
    /// Totals.
    pub summary: MpcBenchSummary,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct MpcBenchOptions {
    /// The catalogue's directory.
    pub scenarios: PathBuf,
    /// Only the tasks with these full names (all when empty).
    pub only: Vec<String>,
    /// Only these disturbances (all when empty).
    pub disturbances: Vec<Disturbance>,
    /// The MPC's control rate (Hz).
    pub control_rate: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// The MPC's settings, when not those of `control_rate` (`mpc_settings`): for tuning from
    /// code; their period is then the control rate.
    pub settings: Option<MpcSettings>,
    /// The ticks without a time budget or deadline (`MpcSettings::untimed`): the outcomes
    /// depend on the iterations alone, not on the machine or the build.
    pub untimed: bool,
}

/// The bench's tasks: the catalogue's four, the shapes and the partners (see the module's
/// docs), each with its role.
pub fn tasks(scenarios: &Path) -> Result<Vec<(Task, String)>, String> {
    let load = |name: &str| -> Result<Scenario, String> {
        Scenario::load(&scenarios.join(format!("{name}.toml"))).map_err(|e| e.to_string())
    };
    let mut tasks = Vec::new();
    for name in ["box_translate_rotate", "unsupported_rotation_90", "dyadic_box_rotate_180", "cylinder_90_to_180"] {
        tasks.push((load(name)?.base().clone(), "catalogue".to_string()));
    }
    let boxed = load("box_translate_rotate")?.base().clone();
    let shaped = |variant: &str, shape: Shape| {
        let mut task = boxed.clone();
        task.variant = Some(variant.into());
        task.object = dcm_core::Object::new(shape, boxed.object.mass, boxed.object.friction, None);
        task
    };
    // A hexagon with flats where the hands start (0° and 180°), its corners rounded by 3 cm.
    let hexagon: Vec<Vec2> = (0..6)
        .map(|k| {
            let a = (30.0 + 60.0 * k as f64).to_radians();
            Vec2::new(0.3 * a.cos(), 0.3 * a.sin())
        })
        .collect();
    let hexagon = Shape::polygon(&hexagon, Some(0.03)).map_err(|e| format!("the hexagon: {e}"))?;
    tasks.push((shaped("hexagon", hexagon), "shape: a polygon".into()));
    let ellipse: Vec<Vec2> = (0..32)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 32.0;
            Vec2::new(0.2 * a.cos(), 0.32 * a.sin())
        })
        .collect();
    let ellipse = Shape::from_samples(&ellipse).map_err(|e| format!("the ellipse: {e}"))?;
    tasks.push((shaped("ellipse_samples", ellipse), "shape: boundary samples".into()));
    let dyadic = load("dyadic_translate_rotate")?;
    let follower = dyadic
        .tasks()
        .iter()
        .find(|t| t.variant.as_deref() == Some("follower"))
        .ok_or("dyadic_translate_rotate has no `follower` variant")?
        .clone();
    tasks.push((follower, "partner: a pure follower (K = 0)".into()));
    tasks.push((dyadic.base().clone(), "partner: the catalogue's (K = 40 N/m, 4 N·m/rad)".into()));
    let mut leader = dyadic.base().clone();
    leader.variant = Some("firm_leader".into());
    let params = leader.partner.as_ref().map_or_else(
        || PartnerParams {
            goal: leader.goal.pose,
            goal_velocity: Default::default(),
            stiffness: [0.0; 3],
            damping: [0.0; 3],
        },
        |p| p.initial,
    );
    leader.partner = Some(Partner {
        initial: PartnerParams { stiffness: [200.0, 200.0, 20.0], damping: [60.0, 60.0, 6.0], ..params },
        switches: Vec::new(),
    });
    tasks.push((leader, "partner: a firm leader (K = 200 N/m, 20 N·m/rad)".into()));
    Ok(tasks)
}

/// Plans `task` as the CLI would: solved for its fixed structure, or by the bilevel planner.
fn plan(task: &Task) -> (MpcTask, Option<Plan>) {
    let started = Instant::now();
    let (planner, outcome) = if task.structure.is_some() {
        let options = dcm_server::solve::SolveOptions { max_iterations: 300, ..Default::default() };
        let solved = dcm_server::solve::solve_task(task, &options);
        ("solved", solved.map(|s| (s.status.name().to_string(), s.plan)))
    } else {
        let planned = dcm_server::planning::plan_task(task, &Default::default(), None, &mut |_, _| {});
        ("planned", planned.map(|p| (p.report.status.name().to_string(), p.report.plan)))
    };
    let plan_ms = started.elapsed().as_secs_f64() * 1e3;
    let (status, plan) = match outcome {
        Ok((status, plan)) => (status, plan),
        Err(e) => (format!("refused: {e}"), None),
    };
    let row = MpcTask {
        task: task.full_name(),
        planner: planner.into(),
        status,
        duration_s: plan.as_ref().and_then(|p| p.span()).map(|(a, b)| b - a),
        segments: plan.as_ref().map_or(0, |p| p.segments.len()),
        plan_ms,
        role: String::new(),
    };
    (row, plan)
}

/// Contact as measured against the plan's, per hand and planned contact phase: how long the
/// plan had a hand carry with no contact measured, on end, and how long after the planned make
/// the first measured contact came.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct ContactGaps {
    /// The longest time the plan had a hand in contact carrying at least the carrying force
    /// while no contact was measured, on end (s).
    lost: f64,
    /// When that run of `lost` ended (s), and whose hand it was (index in the plan's
    /// end-effectors).
    lost_at: Option<(f64, usize)>,
    /// The longest time from a planned make to the first measured contact (s).
    late: f64,
}

/// [`ContactGaps`] of an execution, from its recorded instants (each standing for the
/// recording interval before it).
fn contact_gaps(
    plan: &Plan,
    commanded: Option<&[CommandedContacts]>,
    trace: &ExecutionTrace,
    threshold: f64,
    carrying: f64,
    interval: f64,
) -> ContactGaps {
    let Some((start, end)) = plan.span() else { return ContactGaps::default() };
    // A controller that replanned ran past the plan's end, telling the hands what to touch.
    let end = commanded.and_then(|c| c.last()).map_or(end, |last| end.max(last.t));
    let hands = plan.end_effectors.len();
    // What the hands were told at t: the controller's reference as last recorded by then (its
    // instants are the trace's), or the plan.
    let told = |t: f64| -> Option<(Vec<bool>, Vec<Vec2>)> {
        match commanded {
            Some(c) => {
                let i = c.partition_point(|r| r.t <= t + 1e-6);
                i.checked_sub(1).map(|i| (c[i].in_contact.clone(), c[i].forces.clone()))
            }
            None => plan.at(t.clamp(start, end)).ok().map(|s| (s.in_contact, s.forces)),
        }
    };
    // Per hand, in the current planned contact phase: whether it was planned in contact at
    // the last instant, whether a contact was measured since the phase began, the time since
    // the planned make while none was, and the current run without a measured contact where
    // the plan carries.
    let mut planned_before = vec![false; hands];
    let mut made = vec![false; hands];
    let mut unmade = vec![0.0; hands];
    let mut run = vec![0.0; hands];
    let mut gaps = ContactGaps::default();
    for sample in trace.contacts.iter().filter(|s| s.t <= end) {
        let Some((in_contact, forces)) = told(sample.t) else { continue };
        for h in 0..hands {
            let touching = sample.measured.get(h).is_some_and(|f| f.norm() > threshold);
            let in_contact = in_contact[h];
            if in_contact != planned_before[h] {
                (made[h], unmade[h], run[h]) = (false, 0.0, 0.0);
            }
            planned_before[h] = in_contact;
            if !in_contact {
                continue;
            }
            made[h] |= touching;
            if !made[h] {
                unmade[h] += interval;
                gaps.late = gaps.late.max(unmade[h]);
            }
            run[h] = if touching || forces[h].norm() < carrying { 0.0 } else { run[h] + interval };
            // A run before the first make counts too: the plan had the hand carry, and it was
            // not there.
            if run[h] > gaps.lost {
                (gaps.lost, gaps.lost_at) = (run[h], Some((sample.t, h)));
            }
        }
    }
    gaps
}

/// Runs one case.
fn run_case(
    task: &Task,
    plan: &Plan,
    disturbance: Disturbance,
    disturbances: &Disturbances,
    mpc: Option<&MpcSettings>,
    success: &Success,
) -> MpcCase {
    let execute: ExecuteSettings = execution_settings_for(task);
    let partner = task.partner.clone().map(SimPartner::new);
    let started = Instant::now();
    let outcome = match mpc {
        None => execute_plan(plan, task, partner, &execute, disturbances).map(|t| (t, None)),
        Some(settings) => execute_mpc(plan, task, partner, &execute, disturbances, &MpcOptions::new(settings.clone()))
            .map(|r| (r.trace, Some((r.summary, solving_tick_ms(&r.ticks), r.commanded)))),
    };
    let sim_ms = started.elapsed().as_secs_f64() * 1e3;
    let controller = if mpc.is_some() { "mpc" } else { "open-loop" };
    let mut case = MpcCase {
        planned_peak_force: dcm_server::sim::plan_peak(plan),
        sim_ms,
        ..MpcCase::failed(task, disturbance.name(), controller, None)
    };
    let (trace, summary) = match outcome {
        Ok(done) => done,
        Err(e) => {
            case.reason = Some(format!("did not run: {e}"));
            return case;
        }
    };
    let end = trace.touch.final_state.pose;
    // The goal after the last switch.
    let goal = task.goal_at(f64::INFINITY);
    let position = ((end.x - goal.x).powi(2) + (end.z - goal.z).powi(2)).sqrt();
    let angle = dcm_sim::wrap_angle(end.phi - goal.phi).abs().to_degrees();
    let commanded = summary.as_ref().map(|(_, _, c)| c.as_slice());
    let gaps =
        contact_gaps(plan, commanded, &trace, execute.contact_threshold, success.carrying_force, execute.record_every);
    case.rmse = Some(trace.motion.rmse);
    case.peak_force = Some(trace.peak_contact_force);
    case.final_position_error_m = Some(position);
    case.final_angle_error_deg = Some(angle);
    case.longest_contact_gap_s = Some(gaps.lost);
    case.latest_make_s = Some(gaps.late);
    case.longest_contact_gap_at = gaps.lost_at.map(|(t, h)| (t, plan.end_effectors[h].to_string()));
    if let Some((s, ms, _)) = summary {
        (case.tick_p50_ms, case.tick_p99_ms) = (Some(s.tick_p50_ms), Some(s.tick_p99_ms));
        case.mpc = Some(s);
        case.tick_ms = ms;
    }
    let mut why = Vec::new();
    if position > success.position_m {
        why.push(format!("ends {:.1} cm from the goal", 100.0 * position));
    }
    if angle > success.angle_deg {
        why.push(format!("ends {angle:.1}° from the goal's angle"));
    }
    // A gap counts by whole recording intervals; a little slack keeps 50 ms from reading 60.
    if gaps.lost > success.contact_gap_s + 1e-6 {
        let (t, h) = gaps.lost_at.unwrap_or((0.0, 0));
        why.push(format!(
            "the {} hand's contact was lost for {:.0} ms until {t:.2} s",
            plan.end_effectors[h],
            1e3 * gaps.lost
        ));
    }
    case.success = why.is_empty();
    case.reason = (!why.is_empty()).then(|| why.join("; "));
    case
}

/// Runs the bench.
pub fn run(options: &MpcBenchOptions) -> Result<MpcBenchReport, String> {
    let settings = match &options.settings {
        Some(settings) => settings.clone(),
        None => mpc_settings(options.control_rate).map_err(|e| e.to_string())?,
    };
    let settings = if options.untimed { settings.untimed() } else { settings };
    let success = Success::default();
    let mut all = tasks(&options.scenarios)?;
    if !options.only.is_empty() {
        if let Some(missing) = options.only.iter().find(|o| !all.iter().any(|(t, _)| &t.full_name() == *o)) {
            let names: Vec<String> = all.iter().map(|(t, _)| t.full_name()).collect();
            return Err(format!("--only: no bench task `{missing}` (the tasks: {})", names.join(", ")));
        }
        all.retain(|(t, _)| options.only.contains(&t.full_name()));
    }
    let disturbances =
        if options.disturbances.is_empty() { Disturbance::ALL.to_vec() } else { options.disturbances.clone() };
    let mut tasks = Vec::new();
    let mut cases = Vec::new();
    for (task, role) in &all {
        let (mut row, plan) = plan(task);
        row.role = role.clone();
        tasks.push(row);
        for &disturbance in &disturbances {
            let Some(plan) = plan.as_ref() else {
                for controller in ["open-loop", "mpc"] {
                    cases.push(unplanned(task, disturbance, controller, &tasks[tasks.len() - 1].status));
                }
                continue;
            };
            let Some(world) = disturbance.of(task, plan, options.seed) else { continue };
            for mpc in [None, Some(&settings)] {
                cases.push(run_case(task, plan, disturbance, &world, mpc, &success));
            }
        }
    }
    let summary = summarise(&cases, options.control_rate, options.untimed, success);
    Ok(MpcBenchReport { tasks, cases, summary })
}

/// The two cases of a task that has no plan: failures, saying why.
fn unplanned(task: &Task, disturbance: Disturbance, controller: &str, status: &str) -> MpcCase {
    MpcCase::failed(task, disturbance.name(), controller, Some(format!("no plan to execute ({status})")))
}

impl MpcCase {
    /// A case of `task` that has not succeeded (nothing measured yet), and why if known.
    fn failed(task: &Task, disturbance: &str, controller: &str, reason: Option<String>) -> Self {
        MpcCase {
            task: task.full_name(),
            disturbance: disturbance.into(),
            controller: controller.into(),
            success: false,
            reason,
            rmse: None,
            peak_force: None,
            planned_peak_force: 0.0,
            final_position_error_m: None,
            final_angle_error_deg: None,
            longest_contact_gap_s: None,
            latest_make_s: None,
            longest_contact_gap_at: None,
            tick_p50_ms: None,
            tick_p99_ms: None,
            mpc: None,
            sim_ms: 0.0,
            tick_ms: Vec::new(),
        }
    }
}

fn summarise(cases: &[MpcCase], control_rate_hz: f64, untimed: bool, success: Success) -> MpcBenchSummary {
    let rate = |controller: &str, disturbed: bool| {
        let of: Vec<&MpcCase> = cases
            .iter()
            .filter(|c| c.controller == controller && (!disturbed || c.disturbance != Disturbance::Nominal.name()))
            .collect();
        if of.is_empty() { f64::NAN } else { of.iter().filter(|c| c.success).count() as f64 / of.len() as f64 }
    };
    let mpc: Vec<&MpcSummary> = cases.iter().filter_map(|c| c.mpc.as_ref()).collect();
    let pooled: Vec<f64> = cases.iter().flat_map(|c| c.tick_ms.iter().copied()).collect();
    MpcBenchSummary {
        cases: cases.iter().filter(|c| c.controller == "mpc").count(),
        mpc_success_rate: rate("mpc", false),
        open_loop_success_rate: rate("open-loop", false),
        mpc_disturbed_success_rate: rate("mpc", true),
        open_loop_disturbed_success_rate: rate("open-loop", true),
        tick_p99_ms: crate::percentile(pooled.clone(), 0.99),
        tick_p50_ms: crate::percentile(pooled, 0.5),
        worst_case_tick_p99_ms: mpc.iter().map(|s| s.tick_p99_ms).fold(0.0, f64::max),
        overruns: mpc.iter().map(|s| s.stats.overruns).sum(),
        ticks: mpc.iter().map(|s| s.stats.ticks).sum(),
        control_rate_hz,
        untimed,
        success,
    }
}

/// The report as a table.
pub fn table(r: &MpcBenchReport) -> String {
    let mut out = String::from("tasks:\n");
    for t in &r.tasks {
        out += &format!(
            "  {:<40} {:<8} {:<12} {:>6} s {:>3} segments, {:>7.0} ms  ({})\n",
            t.task,
            t.planner,
            t.status,
            t.duration_s.map_or("—".into(), |d| format!("{d:.2}")),
            t.segments,
            t.plan_ms,
            t.role
        );
    }
    out += &format!(
        "\n{:<40} {:<13} {:<9} {:>4} {:>14} {:>7} {:>7} {:>7} {:>13}\n",
        "task", "disturbance", "control", "ok", "end cm, °", "lost ms", "late ms", "peak N", "tick p50/p99"
    );
    for c in &r.cases {
        let end = match (c.final_position_error_m, c.final_angle_error_deg) {
            (Some(p), Some(a)) => format!("{:.1}, {a:.1}", 100.0 * p),
            _ => "—".into(),
        };
        let ticks = match (c.tick_p50_ms, c.tick_p99_ms) {
            (Some(a), Some(b)) => format!("{a:.2}/{b:.2}"),
            _ => "".into(),
        };
        out += &format!(
            "{:<40} {:<13} {:<9} {:>4} {:>14} {:>7} {:>7} {:>7} {:>13}\n",
            c.task,
            c.disturbance,
            c.controller,
            if c.success { "yes" } else { "no" },
            end,
            c.longest_contact_gap_s.map_or("—".into(), |g| format!("{:.0}", 1e3 * g)),
            c.latest_make_s.map_or("—".into(), |g| format!("{:.0}", 1e3 * g)),
            c.peak_force.map_or("—".into(), |f| format!("{f:.0}")),
            ticks
        );
    }
    let s = &r.summary;
    out += &format!(
        "\n{} cases per controller at {:.0} Hz: success MPC {:.0} %, open loop {:.0} %; disturbed only: MPC {:.0} %, open loop {:.0} %\n",
        s.cases,
        s.control_rate_hz,
        100.0 * s.mpc_success_rate,
        100.0 * s.open_loop_success_rate,
        100.0 * s.mpc_disturbed_success_rate,
        100.0 * s.open_loop_disturbed_success_rate
    );
    out += &format!(
        "MPC ticks: {} in all, p50 {:.2} ms, p99 {:.2} ms pooled (worst case's p99 {:.2} ms), {} over their deadline\n",
        s.ticks, s.tick_p50_ms, s.tick_p99_ms, s.worst_case_tick_p99_ms, s.overruns
    );
    out += &format!(
        "success: within {:.0} cm and {:.0}° of the goal, no contact lost for more than {:.0} ms in a planned contact phase\n",
        100.0 * s.success.position_m,
        s.success.angle_deg,
        1e3 * s.success.contact_gap_s
    );
    out
}
