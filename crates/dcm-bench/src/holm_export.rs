//! The HOLM bench's tasks as JSON, for the CasADi + IPOPT baseline in `bench/holm_casadi.py`:
//! everything the transcription reads (object spline, dynamics, bounds, weights, start) so the
//! baseline can build the same NLP.

use dcm_core::transcription::{EndEffectorStart, Primitive, SegmentSpec, TranscriptionOptions};

use crate::tasks::{PrimitiveTask, primitive_spec};
use serde_json::{Value, json};

/// One group: a primitive on one reference object, with the goals of its tasks. The NLP of a
/// group is the same for all its tasks but for the goal (a parameter).
pub fn group(primitive: Primitive, tasks: &[PrimitiveTask], options: &TranscriptionOptions) -> Value {
    let spec = primitive_spec(primitive, &tasks[0]);
    json!({
        "primitive": primitive.name(),
        "object_name": tasks[0].object.name(),
        "segment": segment(&spec, options),
        "goals": tasks.iter().map(|t| [t.goal.x, t.goal.z, t.goal.phi]).collect::<Vec<_>>(),
    })
}

/// A segment's data (the goal pose is the partner's goal too; both come with the task).
pub fn segment(spec: &SegmentSpec, options: &TranscriptionOptions) -> Value {
    let spline = spec.object.shape.spline();
    let w = options.weights;
    let partner = spec.partner.map(|p| {
        json!({
            "goal_velocity": p.goal_velocity.to_array(),
            "stiffness": p.stiffness,
            "damping": p.damping,
        })
    });
    let starts: Vec<Value> = spec
        .start
        .end_effectors
        .iter()
        .map(|e| match *e {
            EndEffectorStart::Contact { beta } => json!({"contact": true, "beta": beta}),
            EndEffectorStart::Free { beta, rho } => json!({"contact": false, "beta": beta, "rho": rho}),
        })
        .collect();
    json!({
        "spline": {
            "knots": spline.knots(),
            "coefficients": spline.coefficients(),
            "max_radius": spline.max_radius(),
        },
        "mass": spec.object.mass,
        "inertia": spec.object.inertia,
        "friction": spec.object.friction,
        "gravity": spec.gravity,
        "partner": partner,
        "workspace": {"x": spec.workspace.x, "z": spec.workspace.z},
        "free_margin": spec.free_margin,
        "max_force": spec.max_force,
        "sides": spec.sides.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        "structure": spec.structure.rows.iter().map(|r| r.in_contact.clone()).collect::<Vec<_>>(),
        "time": {
            "max_total": spec.time.max_total,
            "max_contact_phase": spec.time.max_contact_phase,
            "max_free_phase": spec.time.max_free_phase,
            "min_phase": spec.time.min_phase,
        },
        "start": {
            "pose": spec.start.state.pose.to_array(),
            "velocity": spec.start.state.velocity.to_array(),
            "end_effectors": starts,
        },
        "goal_velocity": spec.goal.velocity.to_array(),
        "knots_per_phase": options.knots_per_phase,
        "zero_force_at_switch": options.zero_force_at_switch,
        "max_rate": options.max_rate,
        "weights": {
            "goal_position": w.goal_position,
            "goal_angle": w.goal_angle,
            "goal_velocity": w.goal_velocity,
            "force": w.force,
            "object_path": w.object_path,
            "free_path": w.free_path,
        },
    })
}
