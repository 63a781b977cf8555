//! `dcm bench impact`: SPEC §6's comparison and sweep.
//!
//! - **halt**: `halt_moving_object` and its variants (0.88 m/s, a workspace 20 cm shorter,
//!   both) in dcm-sim, a 20 kg box sliding without friction into one impedance-controlled hand
//!   driven by (a) pure compliance control, the hand waiting still at the workspace's edge with
//!   the stiff gains, (b) the impact-agnostic plan with the same stiff gains, (c) the
//!   impact-aware plan with its own stiffness profile. Measured: peak contact force, contact
//!   time, whether the hand still touches the object at the end, the object's final speed and
//!   position, and whether it is halted (at rest with its face inside the workspace).
//! - **sweep**: `halt_and_push` over its workspace limits and targets, planning only: α₋₁,
//!   α₊₁, planned peak force, contact duration and planning time.
//!
//! The stiff gains are the task's upper α: `K = α_max² M`, `D = 2√(M K)`, what the robot holds
//! with when nobody plans its stiffness. Planning times are medians of `repeat` solves.

use std::path::Path;

use dcm_core::impact::{Approach, ImpactMethod, ImpactPlan, ImpactSettings, plan_impact};
use dcm_core::{Scenario, State, Task, Vec2};
use dcm_sim::{Compliance, comply, execute};
use serde::Serialize;

pub use dcm_server::sim::{CONTACT, SETTLE, STEP, execution_settings, stiff_gains};

/// Speed below which the object counts as at rest (m/s).
pub const AT_REST: f64 = 0.005;
/// A hand further than this from the face after the first touch has lost contact (m).
pub const KEPT: f64 = 0.005;

/// One method at one speed.
#[derive(Clone, Debug, Serialize)]
pub struct HaltRow {
    /// The task (scenario/variant).
    pub task: String,
    /// Arrival speed (m/s).
    pub speed: f64,
    /// `compliance`, `impact_agnostic` or `impact_aware`.
    pub method: String,
    /// Largest measured contact force (N).
    pub peak_force: f64,
    /// The plan's largest contact force (N); none for compliance.
    pub planned_peak_force: Option<f64>,
    /// The plan's end-effector velocity against the object's where it meets it (m/s); for
    /// compliance, the object's speed (the hand waits still).
    pub impact_velocity: f64,
    /// Total time with a measured contact force (s).
    pub contact_duration: f64,
    /// Whether the hand stayed on the object from the first touch to the end: never more than
    /// [`KEPT`] off its face in the samples every 10 ms (a bounce or a knock breaks it).
    pub kept_contact: bool,
    /// Largest distance between hand and face after the first touch (m).
    pub largest_gap: f64,
    /// The object's speed at the end (m/s).
    pub final_speed: f64,
    /// The object's velocity along the line of approach at the end (m/s; positive: away from
    /// the robot).
    pub final_velocity: f64,
    /// The object's final x (m).
    pub final_x: f64,
    /// At rest with its face inside the workspace.
    pub halted: bool,
    /// Median planning time (ms); none for compliance.
    pub plan_ms: Option<f64>,
    /// Whether the plan converged; none for compliance.
    pub converged: Option<bool>,
    /// `[α₋₁, α₊₁]` of the aware plan.
    pub alpha: Option<[f64; 2]>,
    /// Simulated time (s).
    pub simulated: f64,
}

/// One task of the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    /// The task (scenario/variant).
    pub task: String,
    /// How far the end-effector can give way: the workspace's length along the line (m).
    pub workspace_limit: f64,
    /// The push target (object x, m).
    pub target: f64,
    /// α of the absorbing stage.
    pub alpha_absorb: f64,
    /// α of the pushing stage.
    pub alpha_push: f64,
    /// The plan's largest contact force (N).
    pub peak_force: f64,
    /// Planned contact time (s).
    pub contact_duration: f64,
    /// Median planning time (ms).
    pub plan_ms: f64,
    /// Whether the plan converged.
    pub converged: bool,
}

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct ImpactReport {
    /// Solves per planning time.
    pub repeat: usize,
    /// The halting comparison.
    pub halt: Vec<HaltRow>,
    /// The halt-and-push sweep.
    pub sweep: Vec<SweepRow>,
}

/// Plans `task` with `method` `repeat` times; the last plan and the median time.
pub fn plan_timed(task: &Task, method: ImpactMethod, repeat: usize) -> Result<(ImpactPlan, f64), String> {
    let settings = ImpactSettings::for_task(task, method);
    let mut ms = Vec::with_capacity(repeat.max(1));
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let plan = plan_impact(task, &settings).map_err(|e| format!("{}: {e}", task.full_name()))?;
        ms.push(plan.plan_ms);
        last = Some(plan);
    }
    let plan = last.ok_or("no plan")?;
    Ok((plan, super::percentile(ms, 0.5)))
}

/// The largest gap between hand and face, along the line, in the samples after `first`.
fn largest_gap(approach: &Approach, hand_radius: f64, contacts: &[dcm_sim::ContactSample], first: Option<f64>) -> f64 {
    let Some(first) = first else { return f64::INFINITY };
    contacts
        .iter()
        .filter(|c| c.t >= first)
        .map(|c| {
            let s = |p: Vec2| (p - approach.origin).dot(approach.axis);
            let face = s(Vec2::new(c.object.x, c.object.z)) - approach.half_width;
            face - (s(c.hands[0]) + hand_radius)
        })
        .fold(0.0, f64::max)
}

/// Scores a final state against the approach.
fn outcome(approach: &Approach, end: State) -> (f64, f64, f64, bool) {
    let velocity = Vec2::new(end.velocity.x, end.velocity.z);
    let speed = velocity.norm();
    let along = velocity.dot(approach.axis);
    let s = (Vec2::new(end.pose.x, end.pose.z) - approach.origin).dot(approach.axis);
    let face = s - approach.half_width;
    let [lo, hi] = approach.workspace;
    let inside = face >= lo - 0.01 && face <= hi + 0.01;
    (speed, along, end.pose.x, speed < AT_REST && inside)
}

/// The three methods on one halting task.
pub fn compare(task: &Task, repeat: usize) -> Result<Vec<HaltRow>, String> {
    let approach = Approach::of(task).map_err(|e| format!("{}: {e}", task.full_name()))?;
    let settings = execution_settings(&approach);
    let name = task.full_name();
    let mut rows = Vec::new();
    // (a) Compliance: the hand waits at the workspace's edge, as the planned end-effectors
    // start; simulated until the object would have been brought to rest by the aware plan,
    // and then as long again as the plans settle.
    let (aware, aware_ms) = plan_timed(task, ImpactMethod::Aware, repeat)?;
    let horizon = aware.plan.span().map_or(5.0, |(a, b)| b - a) + SETTLE;
    let (k, d) = stiff_gains(&approach);
    let hand = approach.point(approach.start) - approach.axis.scale(settings.hand_radius);
    let run = comply(
        &task.object,
        0.0,
        task.start,
        &Compliance { position: hand, stiffness: k, damping: d, duration: horizon },
        &settings,
    )
    .map_err(|e| format!("{name}: compliance: {e}"))?;
    let (final_speed, final_velocity, final_x, halted) = outcome(&approach, run.touch.final_state);
    let gap = largest_gap(&approach, settings.hand_radius, &run.contacts, run.touch.first[0]);
    rows.push(HaltRow {
        task: name.clone(),
        speed: approach.speed,
        method: "compliance".into(),
        peak_force: run.peak_contact_force,
        planned_peak_force: None,
        impact_velocity: approach.speed,
        contact_duration: run.touch.duration[0],
        kept_contact: gap <= KEPT,
        largest_gap: gap,
        final_speed,
        final_velocity,
        final_x,
        halted,
        plan_ms: None,
        converged: None,
        alpha: None,
        simulated: horizon,
    });
    // (b) and (c): the plans, executed.
    let (agnostic, agnostic_ms) = plan_timed(task, ImpactMethod::Agnostic, repeat)?;
    for (plan, ms) in [(agnostic, agnostic_ms), (aware, aware_ms)] {
        let trace = execute(&plan.plan, &task.object, 0.0, None, &settings)
            .map_err(|e| format!("{name}: {}: {e}", plan.method.name()))?;
        let (final_speed, final_velocity, final_x, halted) = outcome(&approach, trace.touch.final_state);
        let gap = largest_gap(&approach, settings.hand_radius, &trace.contacts, trace.touch.first[0]);
        rows.push(HaltRow {
            task: name.clone(),
            speed: approach.speed,
            method: plan.method.name().into(),
            peak_force: trace.peak_contact_force,
            planned_peak_force: Some(plan.peak_force),
            impact_velocity: plan.impact_velocity.abs(),
            contact_duration: trace.touch.duration[0],
            kept_contact: gap <= KEPT,
            largest_gap: gap,
            final_speed,
            final_velocity,
            final_x,
            halted,
            plan_ms: Some(ms),
            converged: Some(plan.converged()),
            alpha: plan.alpha,
            simulated: plan.plan.span().map_or(0.0, |(a, b)| b - a) + SETTLE,
        });
    }
    Ok(rows)
}

/// The sweep row of one halt-and-push task.
pub fn sweep_row(task: &Task, repeat: usize) -> Result<SweepRow, String> {
    let (plan, ms) = plan_timed(task, ImpactMethod::Aware, repeat)?;
    let [lo, hi] = plan.approach.workspace;
    let [alpha_absorb, alpha_push] = plan.alpha.ok_or("the aware plan has no α")?;
    let target = match task.impact.map(|i| i.objective) {
        Some(dcm_core::ImpactObjective::HaltAndPush { target }) => target,
        _ => return Err(format!("{}: not a halt-and-push task", task.full_name())),
    };
    Ok(SweepRow {
        task: task.full_name(),
        workspace_limit: hi - lo,
        target,
        alpha_absorb,
        alpha_push,
        peak_force: plan.peak_force,
        contact_duration: plan.contact_duration,
        plan_ms: ms,
        converged: plan.converged(),
    })
}

/// The whole report: every task of the two scenarios.
pub fn run(halt: &Path, push: &Path, repeat: usize) -> Result<ImpactReport, String> {
    if repeat == 0 {
        return Err("--repeat: at least 1".into());
    }
    let halt_scenario = Scenario::load(halt).map_err(|e| e.to_string())?;
    let push_scenario = Scenario::load(push).map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for task in halt_scenario.tasks() {
        rows.extend(compare(task, repeat)?);
    }
    let sweep = push_scenario.tasks().iter().map(|t| sweep_row(t, repeat)).collect::<Result<_, _>>()?;
    Ok(ImpactReport { repeat, halt: rows, sweep })
}

/// The report as tables.
pub fn table(report: &ImpactReport) -> String {
    let mut out = String::from("Halting a 20 kg box sliding without friction (dcm-sim, rapier2d)\n");
    out += &format!(
        "{:<40} {:>5} {:<16} {:>9} {:>9} {:>8} {:>5} {:>8} {:>7} {:>8} {:>9}\n",
        "task", "m/s", "method", "peak N", "plan N", "touch s", "kept", "v_end", "x_end", "halted", "plan ms"
    );
    for r in &report.halt {
        let opt = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |v| format!("{v:.p$}"));
        out += &format!(
            "{:<40} {:>5.2} {:<16} {:>9.1} {:>9} {:>8.3} {:>5} {:>8.3} {:>7.3} {:>8} {:>9}{}\n",
            r.task,
            r.speed,
            r.method,
            r.peak_force,
            opt(r.planned_peak_force, 1),
            r.contact_duration,
            if r.kept_contact { "yes" } else { "no" },
            r.final_velocity,
            r.final_x,
            if r.halted { "yes" } else { "no" },
            opt(r.plan_ms, 2),
            match (r.converged, r.alpha) {
                (Some(false), _) => "  NOT CONVERGED".to_string(),
                (_, Some([a, b])) => format!("  α = {a:.2}, {b:.2}"),
                _ => String::new(),
            }
        );
    }
    let mut tasks: Vec<&str> = Vec::new();
    for r in &report.halt {
        if !tasks.contains(&r.task.as_str()) {
            tasks.push(&r.task);
        }
    }
    for task in tasks {
        let of = |m: &str| report.halt.iter().find(|r| r.task == task && r.method == m).map(|r| r.peak_force);
        if let (Some(c), Some(g), Some(a)) = (of("compliance"), of("impact_agnostic"), of("impact_aware")) {
            out += &format!("{task}: peak force, aware / compliance = {:.3}, aware / agnostic = {:.3}\n", a / c, a / g);
        }
    }
    out += "\nHalt and push back (planning only, impact-aware)\n";
    out += &format!(
        "{:<30} {:>9} {:>7} {:>7} {:>7} {:>8} {:>8} {:>9}\n",
        "task", "limit m", "target", "α₋₁", "α₊₁", "peak N", "touch s", "plan ms"
    );
    for r in &report.sweep {
        out += &format!(
            "{:<30} {:>9.2} {:>7.2} {:>7.2} {:>7.2} {:>8.1} {:>8.2} {:>9.2}{}\n",
            r.task,
            r.workspace_limit,
            r.target,
            r.alpha_absorb,
            r.alpha_push,
            r.peak_force,
            r.contact_duration,
            r.plan_ms,
            if r.converged { "" } else { "  NOT CONVERGED" }
        );
    }
    out
}

#[cfg(test)]
mod tests;
