//! Verified plans: a plan executed in dcm-sim the way a robot would carry it out (impedance
//! hands along the planned end-effector motion, real contacts with friction, the task's
//! partner with its switches), its executed figures set beside the planned ones and held to
//! tolerances. A plan whose execution misses them is `verified: false` with the reason.
//!
//! One executor for every task: the defaults of [`crate::sim::execution_settings_for`], nothing
//! tuned per scenario, forces measured from rapier's contact impulses.

use std::time::Instant;

use dcm_core::{Plan, Pose, Task};
use dcm_sim::{Rmse, SimPartner, wrap_angle};
use serde::Serialize;

/// What an executed plan must meet to be verified.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Tolerances {
    /// Largest distance of the executed final position from the goal (m).
    pub position_m: f64,
    /// Largest executed final angle error against the goal (degrees).
    pub angle_deg: f64,
    /// Least share of the planned pushing time with a measured contact.
    pub contact_kept: f64,
    /// The executed peak force may be at most `peak_ratio` × the planned peak + `peak_margin_n`.
    pub peak_ratio: f64,
    /// See `peak_ratio` (N).
    pub peak_margin_n: f64,
}

impl Default for Tolerances {
    /// 2 cm, 2°, 95 % of the contact kept, peaks at most 1.5 × planned + 10 N.
    fn default() -> Self {
        Self { position_m: 0.02, angle_deg: 2.0, contact_kept: 0.95, peak_ratio: 1.5, peak_margin_n: 10.0 }
    }
}

/// The executed figures of a plan beside the planned ones, and whether they meet the tolerances.
#[derive(Clone, Debug, Serialize)]
pub struct Verification {
    /// Whether the execution met every tolerance.
    pub verified: bool,
    /// Which tolerances it missed, in words (none when verified).
    pub reason: Option<String>,
    /// Plan duration (s).
    pub duration_s: f64,
    /// Largest distance of the executed object position from the straight way between its
    /// start and its goal (through each later goal, when the goal switches) (m).
    pub max_deviation_m: f64,
    /// The same for the planned motion (m).
    pub planned_max_deviation_m: f64,
    /// Executed RMSE against the plan per DoF, over the knots.
    pub rmse: Rmse,
    /// Largest measured contact force of any hand (N), over dcm-sim's 10 ms window (a force
    /// sensor's filter; docs/sim.md).
    pub peak_force: f64,
    /// Largest contact force of any one 1 ms simulation step (N): where a hand meets the object,
    /// the collision's impulse over the step.
    pub peak_step_force: f64,
    /// Largest planned contact force (N).
    pub planned_peak_force: f64,
    /// Share of the time the plan pushes with a measured contact (planned breaks excluded).
    pub contact_kept: f64,
    /// Executed final position against the (last) goal (m).
    pub final_position_error_m: f64,
    /// Executed final orientation against the (last) goal (degrees, the shorter way round).
    pub final_angle_error_deg: f64,
    /// The planned final pose against the goal, for comparison: position (m).
    pub planned_final_position_error_m: f64,
    /// And angle (degrees).
    pub planned_final_angle_error_deg: f64,
    /// Wall time of the simulation (ms).
    pub sim_ms: f64,
    /// The tolerances held to.
    pub tolerances: Tolerances,
}

/// The task's last goal (after every switch).
pub fn final_goal(task: &Task) -> Pose {
    task.goal_at(f64::INFINITY)
}

/// The straight way the object is expected to take: its start, then each goal in turn.
fn way(task: &Task) -> Vec<[f64; 2]> {
    let mut points = vec![[task.start.pose.x, task.start.pose.z], [task.goal.pose.x, task.goal.pose.z]];
    points.extend(task.goal_switches.iter().map(|(_, p)| [p.x, p.z]));
    points
}

/// Distance of `p` from the polyline `way`.
fn distance_from(way: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let segment = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dz * dz;
        let s = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (p[0] - a[0] - s * dx).hypot(p[1] - a[1] - s * dz)
    };
    way.windows(2).map(|w| segment(w[0], w[1])).fold(f64::INFINITY, f64::min)
}

/// Largest distance of the poses from the task's straight way (m).
pub fn max_deviation<'a>(task: &Task, poses: impl Iterator<Item = &'a Pose>) -> f64 {
    let way = way(task);
    poses.map(|p| distance_from(&way, [p.x, p.z])).fold(0.0, f64::max)
}

/// Executes `plan` for `task` in dcm-sim (rapier2d) and holds it to `tolerances`.
pub fn verify(task: &Task, plan: &Plan, tolerances: &Tolerances) -> Result<Verification, String> {
    verify_trace(task, plan, tolerances).map(|(v, _)| v)
}

/// [`verify`], with the simulated trace (for recordings).
pub fn verify_trace(
    task: &Task,
    plan: &Plan,
    tolerances: &Tolerances,
) -> Result<(Verification, dcm_sim::ExecutionTrace), String> {
    let started = Instant::now();
    let settings = crate::sim::execution_settings_for(task);
    let partner = task.partner.clone().map(SimPartner::new);
    let trace = dcm_sim::execute(plan, &task.object, task.gravity.acceleration(), partner, &settings)
        .map_err(|e| format!("dcm-sim: {e}"))?;
    let sim_ms = started.elapsed().as_secs_f64() * 1e3;
    let goal = final_goal(task);
    let error = |p: &Pose| ((p.x - goal.x).hypot(p.z - goal.z), wrap_angle(p.phi - goal.phi).abs().to_degrees());
    let executed_end = trace.motion.poses.last().copied().ok_or("dcm-sim recorded no knot")?;
    let planned_end = plan.knots.last().map(|k| k.pose).ok_or("the plan is empty")?;
    let (final_position, final_angle) = error(&executed_end);
    let (planned_position, planned_angle) = error(&planned_end);
    let peak_force = trace.peak_contact_force;
    let planned_peak_force = crate::sim::plan_peak(plan);
    // False for NaN: a figure that is not a number misses its tolerance.
    let at_most = |value: f64, limit: f64| value <= limit;
    let mut missed = Vec::new();
    if !at_most(final_position, tolerances.position_m) {
        missed.push(format!(
            "ends {:.1} cm from the goal (tolerance {:.1} cm)",
            final_position * 100.0,
            tolerances.position_m * 100.0
        ));
    }
    if !at_most(final_angle, tolerances.angle_deg) {
        missed.push(format!(
            "ends {final_angle:.1}° off the goal's orientation (tolerance {:.1}°)",
            tolerances.angle_deg
        ));
    }
    if !at_most(tolerances.contact_kept, trace.contact_kept) {
        missed.push(format!(
            "keeps contact {:.0} % of the planned time (at least {:.0} %)",
            trace.contact_kept * 100.0,
            tolerances.contact_kept * 100.0
        ));
    }
    let peak_limit = tolerances.peak_ratio * planned_peak_force + tolerances.peak_margin_n;
    if !at_most(peak_force, peak_limit) {
        let (at, hand) = trace.peak_at;
        let side = plan.end_effectors.get(hand).map_or_else(|| format!("hand {hand}"), |s| format!("{s} hand"));
        missed.push(format!(
            "peaks at {peak_force:.0} N ({side}, t = {at:.2} s) against {planned_peak_force:.0} N planned (at most {peak_limit:.0} N)"
        ));
    }
    let verification = Verification {
        verified: missed.is_empty(),
        reason: (!missed.is_empty()).then(|| missed.join("; ")),
        duration_s: plan.span().map_or(0.0, |(a, b)| b - a),
        max_deviation_m: max_deviation(task, trace.motion.trajectory.iter().map(|(_, p)| p)),
        planned_max_deviation_m: max_deviation(task, plan.knots.iter().map(|k| &k.pose)),
        rmse: trace.motion.rmse,
        peak_force,
        peak_step_force: trace.peak_step_force,
        planned_peak_force,
        contact_kept: trace.contact_kept,
        final_position_error_m: final_position,
        final_angle_error_deg: final_angle,
        planned_final_position_error_m: planned_position,
        planned_final_angle_error_deg: planned_angle,
        sim_ms,
        tolerances: *tolerances,
    };
    Ok((verification, trace))
}

/// The verification in words.
pub fn describe(v: &Verification) -> String {
    let r = v.rmse;
    let mut out = format!(
        "executed in dcm-sim: {} — ends {:.1} cm and {:.1}° from the goal, RMSE x {:.1} cm, z {:.1} cm, φ {:.1}°, contact kept {:.0} %, peak {:.0} N (planned {:.0} N), {:.1} cm off the straight way at most\n",
        if v.verified { "verified" } else { "NOT verified" },
        v.final_position_error_m * 100.0,
        v.final_angle_error_deg,
        r.x * 100.0,
        r.z * 100.0,
        r.phi_deg,
        v.contact_kept * 100.0,
        v.peak_force,
        v.planned_peak_force,
        v.max_deviation_m * 100.0
    );
    if let Some(why) = &v.reason {
        out += &format!("not verified: {why}\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_from_the_way_is_to_the_nearest_segment() {
        let way = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        assert!((distance_from(&way, [0.5, 0.3]) - 0.3).abs() < 1e-12);
        assert!((distance_from(&way, [1.4, 0.5]) - 0.4).abs() < 1e-12);
        // Beyond the ends: the distance to the end point.
        assert!((distance_from(&way, [-0.3, -0.4]) - 0.5).abs() < 1e-12);
        // A way of one point (a turn in place).
        assert!((distance_from(&[[0.0, 0.0], [0.0, 0.0]], [0.3, 0.4]) - 0.5).abs() < 1e-12);
    }
}
