//! Pure compliance control, the baseline of SPEC §6: one hand waits still under a constant
//! impedance and the object runs into it. No plan: the hand's target is a fixed world point.

use dcm_core::{Object, State, Vec2};

use crate::common::{HandCommand, HandSetup, SimError, WorldSetup};
use crate::execute::{ContactSample, ExecuteSettings, Touch};

/// A hand holding still.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compliance {
    /// Where the hand's centre is held (world, m).
    pub position: Vec2,
    /// Stiffness (N/m).
    pub stiffness: f64,
    /// Damping (N·s/m).
    pub damping: f64,
    /// How long to simulate (s).
    pub duration: f64,
}

/// The outcome of a compliance run.
#[derive(Clone, Debug, PartialEq)]
pub struct ComplianceTrace {
    /// Contact forces and the hand every `record_every` (the plan's force is zero).
    pub contacts: Vec<ContactSample>,
    /// Largest measured contact force at any step (N).
    pub peak_contact_force: f64,
    /// Contact as measured, and the object's final state.
    pub touch: Touch,
}

/// Runs `object`, starting in `start`, against a hand held still by `compliance`, with the
/// hand, step and backend of `settings` (its gains and plan-related settings are not used).
pub fn comply(
    object: &Object,
    gravity: f64,
    start: State,
    compliance: &Compliance,
    settings: &ExecuteSettings,
) -> Result<ComplianceTrace, SimError> {
    crate::playback::check_step(settings.step, settings.record_every)?;
    for (field, v) in [("stiffness", compliance.stiffness), ("damping", compliance.damping)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SimError::Setting { field, problem: format!("must be finite and ≥ 0, got {v}") });
        }
    }
    if !(compliance.duration > 0.0 && compliance.duration <= 600.0) {
        return Err(SimError::Setting {
            field: "duration",
            problem: format!("must be in (0, 600] s, got {}", compliance.duration),
        });
    }
    if !compliance.position.is_finite() {
        return Err(SimError::Setting { field: "position", problem: "must be finite".into() });
    }
    let (r, m) = (settings.hand_radius, settings.hand_mass);
    let setup = WorldSetup {
        object: object.clone(),
        gravity,
        start,
        start_time: 0.0,
        step: settings.step,
        partner: None,
        hands: vec![HandSetup { start: compliance.position, radius: r, mass: m, inertia: settings.hand_inertia }],
        depth: settings.depth,
    };
    let mut world = settings.backend.world(&setup)?;
    let dt = settings.step;
    let steps = (compliance.duration / dt).round() as usize;
    let (mut peak, mut next_record, mut contacts, mut touch) = (0.0f64, 0.0, Vec::new(), Touch::new(1));
    for step in 0..steps {
        let t = step as f64 * dt;
        let hand = world.hand(0);
        let force = (compliance.position - hand.position) * compliance.stiffness - hand.velocity * compliance.damping;
        // The wrist holds the hand's orientation.
        let (w, inertia) = (settings.wrist_frequency, settings.hand_inertia);
        let torque = -inertia * w * w * hand.angle - 2.0 * inertia * w * hand.angular_velocity;
        let measured = world.step(&[], &[HandCommand { force, torque }]);
        touch.observe(t + dt, dt, &measured, settings.contact_threshold);
        peak = peak.max(measured[0].norm());
        if t + 0.5 * dt >= next_record {
            contacts.push(ContactSample {
                t,
                measured: measured.clone(),
                planned: vec![Vec2::default()],
                hands: vec![world.hand(0).position],
                object: world.pose(),
            });
            next_record += settings.record_every;
        }
    }
    touch.final_state = State { pose: world.pose(), velocity: world.velocity() };
    Ok(ComplianceTrace { contacts, peak_contact_force: peak, touch })
}
