//! The HOLM bench's task set (SPEC §3): seeded goals for the three reference objects, the
//! reference examples' partner, and the segment each primitive is solved on for a task.

use dcm_core::transcription::{EndEffectorStart, Primitive, SegmentSpec, SegmentStart};
use dcm_core::{Goal, Gravity, PartnerParams, Pose, ReferenceObject, Side, State, TimeBounds, Twist, Workspace};

/// One task of the HOLM bench (SPEC §3): move a reference object from rest at the origin to
/// `goal`, with the goal only in the cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimitiveTask {
    /// The object.
    pub object: ReferenceObject,
    /// The segment's goal (and the partner's).
    pub goal: Pose,
}

/// The partner of the bench tasks, as in the reference examples: it pulls the object towards
/// the goal in translation (K = 10 N/m, D = 10 N·s/m) and only damps the rotation (K_φ = 0,
/// D_φ = 10 N·m·s/rad), so the robot has to do the turning.
pub fn bench_partner(goal: Pose) -> PartnerParams {
    PartnerParams { goal, goal_velocity: Twist::default(), stiffness: [10.0, 10.0, 0.0], damping: [10.0, 10.0, 10.0] }
}

/// A seeded task set: `per_object` tasks for each reference object, translations of 0–1 m in
/// any direction and rotations of 0–180°. The same seed gives the same tasks on every machine.
pub fn bench_tasks(per_object: usize, seed: u64) -> Vec<PrimitiveTask> {
    let mut rng = dcm_core::rng::SplitMix64::new(seed);
    let mut tasks = Vec::with_capacity(3 * per_object);
    for object in ReferenceObject::ALL {
        for _ in 0..per_object {
            let distance = rng.unit();
            let heading = rng.unit() * std::f64::consts::TAU;
            let rotation = rng.unit() * std::f64::consts::PI;
            let goal = Pose::new(distance * heading.cos(), distance * heading.sin(), rotation);
            tasks.push(PrimitiveTask { object, goal });
        }
    }
    tasks
}

/// The segment of `primitive` for a bench task: vertical plane, the bench partner, a
/// 2 × 2 m workspace around the start, cone coefficients up to 20 N, the reference's phase
/// bounds. One arm starts under the object (β = 270°, as in the reference examples); two
/// arms start at its sides (left 180°, right 0°). An arm that starts free is 5 cm off the
/// surface at the same angle.
pub fn primitive_spec(primitive: Primitive, task: &PrimitiveTask) -> SegmentSpec {
    use std::f64::consts::PI;
    let object = task.object.object();
    let structure = primitive.structure();
    let sides: Vec<Side> = structure.rows.iter().map(|r| r.end_effector).collect();
    let spline = object.shape.spline();
    let end_effectors = structure
        .rows
        .iter()
        .map(|row| {
            let beta = match (primitive.right, row.end_effector) {
                (None, _) => 1.5 * PI,
                (Some(_), Side::Left) => PI,
                (Some(_), Side::Right) => 0.0,
            };
            if row.in_contact[0] {
                EndEffectorStart::Contact { beta }
            } else {
                EndEffectorStart::Free { beta, rho: spline.radius(beta) + 0.05 }
            }
        })
        .collect();
    SegmentSpec {
        task: format!("bench/{}/{}", primitive.name(), task.object.name()),
        object,
        gravity: Gravity::VerticalPlane.acceleration(),
        partner: Some(bench_partner(task.goal)),
        workspace: Workspace { x: [-2.0, 2.0], z: [-2.0, 2.0] },
        free_margin: 0.01,
        max_force: 20.0,
        sides,
        structure,
        time: TimeBounds::default(),
        start: SegmentStart { state: State::default(), end_effectors },
        goal: Goal { pose: task.goal, velocity: Twist::default(), as_constraint: false },
        contact_targets: Vec::new(),
        contact_windows: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_tasks_are_reproducible_and_in_range() {
        let a = bench_tasks(15, 7);
        assert_eq!(a.len(), 45);
        assert_eq!(a, bench_tasks(15, 7));
        assert_ne!(a, bench_tasks(15, 8));
        for object in ReferenceObject::ALL {
            assert_eq!(a.iter().filter(|t| t.object == object).count(), 15);
        }
        for t in &a {
            let d = t.goal.x.hypot(t.goal.z);
            assert!((0.0..=1.0).contains(&d) && (0.0..=std::f64::consts::PI).contains(&t.goal.phi), "{t:?}");
        }
    }
}
