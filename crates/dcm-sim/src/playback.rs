//! Plan playback (SPEC §2, accuracy): the plan's forces applied feed-forward to the simulated
//! object at the planned contact points, and the simulated trajectory compared with the plan.

use dcm_core::{Object, Plan, Pose, State};

use crate::common::{Backend, BodyForce, SimError, SimPartner, WorldSetup};

/// Settings of a playback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaybackSettings {
    /// Simulation step (s); the default is 1 ms.
    pub step: f64,
    /// Which rapier backend.
    pub backend: Backend,
    /// Extrusion depth in 3D (m).
    pub depth: f64,
    /// Interval of the recorded trajectory (s), besides the knots.
    pub record_every: f64,
}

impl Default for PlaybackSettings {
    fn default() -> Self {
        Self { step: 1e-3, backend: Backend::TwoD, depth: 0.2, record_every: 0.01 }
    }
}

/// Root-mean-square error per degree of freedom over the plan's knots.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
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
    /// The simulated trajectory every `record_every` (time, pose).
    pub trajectory: Vec<(f64, Pose)>,
    /// RMSE against the plan's poses at the knots.
    pub rmse: Rmse,
    /// Final position error (m) and angle error (degrees).
    pub final_error: (f64, f64),
}

/// Refuses plans that are broken or for another object; returns the first and last knot times.
pub(crate) fn admit(plan: &Plan, object: &Object) -> Result<(f64, f64), SimError> {
    plan.validate().map_err(|e| SimError::Plan(e.to_string()))?;
    let fingerprint = object.fingerprint();
    if plan.object != fingerprint {
        return Err(SimError::OtherObject { plan: plan.object.clone(), object: fingerprint });
    }
    match (plan.knots.first(), plan.knots.last()) {
        (Some(f), Some(l)) if plan.knots.len() >= 2 => Ok((f.t, l.t)),
        _ => Err(SimError::Plan("needs at least two knots".into())),
    }
}

/// Records the simulated pose at the plan's knots and every `record_every`, and scores it.
pub(crate) struct Recorder<'a> {
    plan: &'a Plan,
    record_every: f64,
    next_knot: usize,
    next_sample: f64,
    pub times: Vec<f64>,
    pub poses: Vec<Pose>,
    pub trajectory: Vec<(f64, Pose)>,
}

impl<'a> Recorder<'a> {
    pub fn new(plan: &'a Plan, record_every: f64) -> Self {
        let n = plan.knots.len();
        Self {
            plan,
            record_every,
            next_knot: 0,
            next_sample: plan.knots[0].t,
            times: Vec::with_capacity(n),
            poses: Vec::with_capacity(n),
            trajectory: Vec::new(),
        }
    }

    /// Called at every step's time `t` (before the step) with the pose then.
    pub fn observe(&mut self, t: f64, step: f64, pose: Pose) {
        while self.next_knot < self.plan.knots.len() && self.plan.knots[self.next_knot].t <= t + 0.5 * step {
            self.times.push(self.plan.knots[self.next_knot].t);
            self.poses.push(pose);
            self.next_knot += 1;
        }
        if t + 0.5 * step >= self.next_sample {
            self.trajectory.push((t, pose));
            self.next_sample += self.record_every;
        }
    }

    pub fn finish(mut self, pose: Pose) -> PlaybackTrace {
        while self.poses.len() < self.plan.knots.len() {
            self.times.push(self.plan.knots[self.poses.len()].t);
            self.poses.push(pose);
        }
        let n = self.plan.knots.len() as f64;
        let mut sq = [0.0f64; 3];
        for (k, p) in self.plan.knots.iter().zip(&self.poses) {
            sq[0] += (k.pose.x - p.x).powi(2);
            sq[1] += (k.pose.z - p.z).powi(2);
            sq[2] += (k.pose.phi - p.phi).powi(2);
        }
        let rmse = Rmse { x: (sq[0] / n).sqrt(), z: (sq[1] / n).sqrt(), phi_deg: (sq[2] / n).sqrt().to_degrees() };
        let last = self.plan.knots.last().map(|k| k.pose).unwrap_or_default();
        let end = self.poses.last().copied().unwrap_or_default();
        let final_error = ((last.x - end.x).hypot(last.z - end.z), (last.phi - end.phi).abs().to_degrees());
        PlaybackTrace { times: self.times, poses: self.poses, trajectory: self.trajectory, rmse, final_error }
    }
}

pub(crate) fn check_step(step: f64, record_every: f64) -> Result<(), SimError> {
    if !(step > 0.0 && step <= 0.1) {
        return Err(SimError::Setting { field: "step", problem: format!("must be in (0, 0.1] s, got {step}") });
    }
    if !(record_every > 0.0 && record_every.is_finite()) {
        return Err(SimError::Setting {
            field: "record_every",
            problem: format!("must be positive, got {record_every}"),
        });
    }
    Ok(())
}

/// Plays `plan` back on `object` (the plan must have been made for it) with gravity `gravity`
/// and, optionally, a simulated partner.
pub fn playback(
    plan: &Plan,
    object: &Object,
    gravity: f64,
    partner: Option<SimPartner>,
    settings: &PlaybackSettings,
) -> Result<PlaybackTrace, SimError> {
    let (t0, t_end) = admit(plan, object)?;
    check_step(settings.step, settings.record_every)?;
    let first = &plan.knots[0];
    let setup = WorldSetup {
        object: object.clone(),
        gravity,
        start: State { pose: first.pose, velocity: first.velocity },
        start_time: t0,
        step: settings.step,
        partner,
        hands: Vec::new(),
        depth: settings.depth,
    };
    let mut world = settings.backend.world(&setup)?;
    let steps = ((t_end - t0) / settings.step).round() as usize;
    let mut recorder = Recorder::new(plan, settings.record_every);
    for i in 0..=steps {
        let t = t0 + i as f64 * settings.step;
        recorder.observe(t, settings.step, world.pose());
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
        world.step(&forces, &[]);
    }
    Ok(recorder.finish(world.pose()))
}
