//! Plan playback (SPEC §2, accuracy): the plan's forces applied feed-forward to the simulated
//! object at the planned contact points, and the simulated trajectory compared with the plan.

use dcm_core::model::PartnerParams;
use dcm_core::{Object, Plan, Pose};

use crate::object2d::{BodyForce, ObjectSim2d};

/// Why a playback cannot run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The plan is empty or broken.
    #[error("plan: {0}")]
    Plan(String),
    /// The plan was made for another object.
    #[error("the plan is for object `{plan}`, the simulation has `{object}`")]
    OtherObject {
        /// The plan's object.
        plan: String,
        /// The simulation's.
        object: String,
    },
    /// A setting out of range.
    #[error("{field}: {problem}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// Settings of a playback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaybackSettings {
    /// Simulation step (s); the default is 1 ms.
    pub step: f64,
}

impl Default for PlaybackSettings {
    fn default() -> Self {
        Self { step: 1e-3 }
    }
}

/// Root-mean-square error per degree of freedom over the plan's knots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rmse {
    /// x (m).
    pub x: f64,
    /// z (m).
    pub z: f64,
    /// φ (degrees).
    pub phi_deg: f64,
}

/// The outcome of a playback.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaybackTrace {
    /// Knot times (s).
    pub times: Vec<f64>,
    /// Simulated object pose at each knot time.
    pub poses: Vec<Pose>,
    /// RMSE against the plan's poses at the knots.
    pub rmse: Rmse,
    /// Final position error (m) and angle error (degrees).
    pub final_error: (f64, f64),
}

/// Plays `plan` back on `object` (the plan must have been made for it), in 2D.
pub fn playback_2d(
    plan: &Plan,
    object: &Object,
    gravity: f64,
    partner: Option<PartnerParams>,
    settings: &PlaybackSettings,
) -> Result<PlaybackTrace, SimError> {
    let fingerprint = object.fingerprint();
    if plan.object != fingerprint {
        return Err(SimError::OtherObject { plan: plan.object.clone(), object: fingerprint });
    }
    if !(settings.step > 0.0 && settings.step <= 0.1) {
        return Err(SimError::Setting {
            field: "step",
            problem: format!("must be in (0, 0.1] s, got {}", settings.step),
        });
    }
    let (first, last) = match (plan.knots.first(), plan.knots.last()) {
        (Some(f), Some(l)) if plan.knots.len() >= 2 => (f, l),
        _ => return Err(SimError::Plan("needs at least two knots".into())),
    };
    let mut sim = ObjectSim2d::new(object, gravity, first.pose, first.velocity, settings.step, partner);
    let (t0, t_end) = (first.t, last.t);
    let steps = ((t_end - t0) / settings.step).round() as usize;
    let mut times = Vec::with_capacity(plan.knots.len());
    let mut poses = Vec::with_capacity(plan.knots.len());
    let mut next_knot = 0;
    for i in 0..=steps {
        let t = t0 + i as f64 * settings.step;
        // Record the state at the step nearest to each knot.
        while next_knot < plan.knots.len() && plan.knots[next_knot].t <= t + 0.5 * settings.step {
            times.push(plan.knots[next_knot].t);
            poses.push(sim.pose());
            next_knot += 1;
        }
        if i == steps {
            break;
        }
        // Forces at the middle of the step, at the planned contact points; both are kept in the
        // object frame (a hand's contact force turns with the object it holds), which also
        // keeps open-loop playback from feeding an angle error back into the torque.
        let tm = (t + 0.5 * settings.step).min(t_end);
        let sample = plan.at(tm).map_err(|e| SimError::Plan(e.to_string()))?;
        let forces: Vec<BodyForce> = sample
            .forces
            .iter()
            .zip(&sample.object_frame_positions)
            .zip(&sample.in_contact)
            .filter(|(_, contact)| **contact)
            .map(|((f, p), _)| BodyForce { point: *p, force: sample.pose.direction_to_object_frame(*f) })
            .collect();
        sim.step(&forces);
    }
    while poses.len() < plan.knots.len() {
        times.push(plan.knots[poses.len()].t);
        poses.push(sim.pose());
    }
    let n = plan.knots.len() as f64;
    let mut sq = [0.0f64; 3];
    for (k, p) in plan.knots.iter().zip(&poses) {
        sq[0] += (k.pose.x - p.x).powi(2);
        sq[1] += (k.pose.z - p.z).powi(2);
        sq[2] += (k.pose.phi - p.phi).powi(2);
    }
    let rmse = Rmse { x: (sq[0] / n).sqrt(), z: (sq[1] / n).sqrt(), phi_deg: (sq[2] / n).sqrt().to_degrees() };
    let end = poses.last().copied().unwrap_or_default();
    let final_error = ((last.pose.x - end.x).hypot(last.pose.z - end.z), (last.pose.phi - end.phi).abs().to_degrees());
    Ok(PlaybackTrace { times, poses, rmse, final_error })
}
