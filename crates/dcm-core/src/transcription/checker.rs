//! An independent checker: re-evaluates the constraints of a finished plan from the `Plan`
//! itself (knot times, poses, velocities, end-effector positions, forces and contact flags) and
//! the physics of the task, without the solver's variables or residuals.

use serde::{Deserialize, Serialize};

use super::SegmentSpec;
use crate::dynamics::{AppliedForce, object_acceleration};
use crate::geometry::Vec2;
use crate::plan::Plan;

/// The largest violation of each kind of constraint (0 where everything holds).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    /// Integration of pose and velocity (exact for accelerations linear between knots) with
    /// the accelerations that the plan's forces, gravity and the partner produce (m, m/s, rad, rad/s).
    pub dynamics: f64,
    /// Forces outside the friction cone or above the force bound (N).
    pub friction: f64,
    /// In-contact end-effectors off the surface (m).
    pub surface: f64,
    /// Contact points that slide during a contact run (rad).
    pub sticking: f64,
    /// Free end-effectors closer to the surface than the margin (m).
    pub clearance: f64,
    /// End-effectors outside the workspace (m).
    pub workspace: f64,
    /// Phase durations outside their bounds, or the total beyond its bound (s).
    pub time: f64,
    /// Difference between the first knot and the start state.
    pub start: f64,
    /// Why the plan could not be checked at all (wrong object, inconsistent plan).
    pub refused: Option<String>,
}

impl CheckReport {
    /// The largest violation and its name.
    pub fn worst(&self) -> (&'static str, f64) {
        [
            ("dynamics", self.dynamics),
            ("friction", self.friction),
            ("surface", self.surface),
            ("sticking", self.sticking),
            ("clearance", self.clearance),
            ("workspace", self.workspace),
            ("time", self.time),
            ("start", self.start),
        ]
        .into_iter()
        .fold(("none", 0.0), |a, b| if b.1 > a.1 { b } else { a })
    }

    /// Whether every violation is at or below `tolerance` and the plan could be checked.
    pub fn passes(&self, tolerance: f64) -> bool {
        self.refused.is_none() && self.worst().1 <= tolerance
    }
}

/// Tolerances for [`check_plan`] (the default is 1e-6 everywhere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckTolerances {
    /// Violation accepted.
    pub tolerance: f64,
}

impl Default for CheckTolerances {
    fn default() -> Self {
        Self { tolerance: 1e-6 }
    }
}

fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// Checks `plan` against the physics and limits of `spec`.
pub fn check_plan(plan: &Plan, spec: &SegmentSpec) -> CheckReport {
    let mut r = CheckReport::default();
    if let Err(e) = plan.validate() {
        r.refused = Some(format!("inconsistent plan: {e}"));
        return r;
    }
    if plan.object != spec.object.fingerprint() {
        r.refused = Some(format!("the plan is for another object ({})", plan.object));
        return r;
    }
    if plan.end_effectors != spec.sides {
        r.refused = Some("the plan's end-effectors differ from the task's".into());
        return r;
    }
    r.dynamics = dynamics_residual(plan, spec);
    check_end_effectors(plan, spec, &mut r);
    r.time = time_violation(plan, spec);
    r.start = start_error(plan, spec);
    r
}

/// The largest residual of the object's integration between knots, with the accelerations
/// the plan's forces and the partner give (exact for an acceleration linear in time).
fn dynamics_residual(plan: &Plan, spec: &SegmentSpec) -> f64 {
    let object = &spec.object;
    let acceleration = |k: usize| -> [f64; 3] {
        let knot = &plan.knots[k];
        let contacts: Vec<AppliedForce<f64>> = knot
            .end_effectors
            .iter()
            .filter(|e| e.in_contact)
            .map(|e| AppliedForce { point: e.position, force: e.force })
            .collect();
        let partner = spec.partner.map_or([0.0; 3], |p| p.wrench(knot.pose.to_array(), knot.velocity.to_array()));
        object_acceleration(
            object.mass,
            object.inertia,
            spec.gravity,
            Vec2::new(knot.pose.x, knot.pose.z),
            &contacts,
            partner,
        )
    };

    let n = plan.knots.len();
    let mut worst = 0.0f64;
    let accelerations: Vec<[f64; 3]> = (0..n).map(acceleration).collect();
    for i in 0..n.saturating_sub(1) {
        let (a, b) = (&plan.knots[i], &plan.knots[i + 1]);
        let h = b.t - a.t;
        let (ya, yb, va, vb) = (a.pose.to_array(), b.pose.to_array(), a.velocity.to_array(), b.velocity.to_array());
        for d in 0..3 {
            // Exact for an acceleration linear in time over the interval.
            let pose_residual =
                yb[d] - ya[d] - h * va[d] - h * h / 6.0 * (2.0 * accelerations[i][d] + accelerations[i + 1][d]);
            let velocity_residual = vb[d] - va[d] - 0.5 * h * (accelerations[i][d] + accelerations[i + 1][d]);
            worst = worst.max(pose_residual.abs()).max(velocity_residual.abs());
        }
    }

    worst
}

/// Per end-effector and knot: inside the workspace; in contact on the surface, sticking, in
/// the friction cone within the force bound; free clear of the surface and without force.
fn check_end_effectors(plan: &Plan, spec: &SegmentSpec, r: &mut CheckReport) {
    let spline = spec.object.shape.spline();
    let cone = spec.object.friction_cone();
    let n = plan.knots.len();
    // Object-frame position and polar angle of each end-effector at each knot.
    let local = |k: usize, e: usize| -> (Vec2, f64) {
        let knot = &plan.knots[k];
        let q = (knot.end_effectors[e].position - Vec2::new(knot.pose.x, knot.pose.z)).rotated(-knot.pose.phi);
        (q, q.z.atan2(q.x))
    };
    let ws = spec.workspace;
    for e in 0..spec.sides.len() {
        let mut run_angle: Option<f64> = None;
        for k in 0..n {
            let ee = &plan.knots[k].end_effectors[e];
            let p = ee.position;
            let outside = (ws.x[0] - p.x).max(p.x - ws.x[1]).max(ws.z[0] - p.z).max(p.z - ws.z[1]).max(0.0);
            r.workspace = r.workspace.max(outside);
            let (q, beta) = local(k, e);
            if ee.in_contact {
                r.surface = r.surface.max((q.norm() - spline.radius(beta)).abs());
                match run_angle {
                    Some(b0) => r.sticking = r.sticking.max(angle_difference(beta, b0)),
                    None => run_angle = Some(beta),
                }
                let normal = spline.boundary(beta).normal.rotated(plan.knots[k].pose.phi);
                let pressing = -ee.force.dot(normal);
                let shear = ee.force.dot(normal.perp()).abs();
                let cone_violation = (-pressing).max(shear - cone.mu * pressing).max(0.0);
                // The two cone coefficients: solve f = a₁v₁ + a₂v₂.
                let [v1, v2] = cone.edges(normal);
                let det = v1.cross(v2);
                let a1 = ee.force.cross(v2) / det;
                let a2 = v1.cross(ee.force) / det;
                let bound_violation = (a1 - spec.max_force).max(a2 - spec.max_force).max(0.0);
                r.friction = r.friction.max(cone_violation).max(bound_violation);
            } else {
                run_angle = None;
                // The first knot may be a given free start, which is not required to be clear.
                if k > 0 {
                    let gap = q.norm() - spline.radius(beta);
                    r.clearance = r.clearance.max(spec.free_margin - gap);
                }
                if ee.force.norm() > 0.0 {
                    r.friction = r.friction.max(ee.force.norm());
                }
            }
        }
    }
    r.clearance = r.clearance.max(0.0);
}

/// The largest violation of the phase bounds and the total time, and of the phases tiling the
/// knots' span.
fn time_violation(plan: &Plan, spec: &SegmentSpec) -> f64 {
    let n = plan.knots.len();
    let mut worst = 0.0f64;
    let mut total = 0.0;
    for p in &plan.phases {
        let max = if p.in_contact.iter().all(|c| *c) { spec.time.max_contact_phase } else { spec.time.max_free_phase };
        worst = worst.max(spec.time.min_phase - p.duration).max(p.duration - max);
        total += p.duration;
    }
    worst = worst.max(total - spec.time.max_total).max(0.0);

    // The phases tile the knots' span.
    if let (Some(first_phase), Some(last_phase)) = (plan.phases.first(), plan.phases.last()) {
        let (t0, t1) = (plan.knots[0].t, plan.knots[n - 1].t);
        worst = worst.max((first_phase.start - t0).abs()).max((last_phase.start + last_phase.duration - t1).abs());
        for w in plan.phases.windows(2) {
            worst = worst.max((w[0].start + w[0].duration - w[1].start).abs());
        }
    }

    worst
}

/// How far the plan's first knot is from the segment's start: the object's state and where
/// the end-effectors are.
fn start_error(plan: &Plan, spec: &SegmentSpec) -> f64 {
    let spline = spec.object.shape.spline();
    let mut worst = 0.0f64;
    let first = &plan.knots[0];
    let (s, v) = (spec.start.state.pose.to_array(), spec.start.state.velocity.to_array());
    for d in 0..3 {
        worst = worst.max((first.pose.to_array()[d] - s[d]).abs()).max((first.velocity.to_array()[d] - v[d]).abs());
    }
    // The end-effectors start where the segment says they are.
    let start_pose = spec.start.state.pose;
    for (e, start) in spec.start.end_effectors.iter().enumerate() {
        let local = match *start {
            super::EndEffectorStart::Contact { beta } => spline.point(beta),
            super::EndEffectorStart::Free { beta, rho } => Vec2::polar(beta).scale(rho),
        };
        let expected = Vec2::new(start_pose.x, start_pose.z) + local.rotated(start_pose.phi);
        worst = worst.max((first.end_effectors[e].position - expected).norm());
    }
    worst
}
