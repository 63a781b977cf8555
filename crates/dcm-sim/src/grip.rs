//! The grasp's share of the object's own impedance (docs/sim.md): forces for the hands that
//! hold the object that make a wrench on it, each inside its friction cone, as near to the
//! forces the hands would apply anyway as that allows. The executor asks for the plan's wrench
//! plus a spring-damper towards the planned state, from the object's measured pose: without
//! it, an object off its plan had its hands dragged across its surface rather than pushed
//! back.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use dcm_core::{FrictionCone, Vec2};

/// A contact that holds the object now.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct HeldContact {
    /// The contact point from the object's centre of mass (world frame, m).
    pub point: Vec2,
    /// The outward surface normal there (world frame, unit).
    pub normal: Vec2,
    /// The force this hand would apply if nothing were corrected (N, world frame).
    pub preferred: Vec2,
}

/// Forces at `contacts` that make `wrench` (`[f_x, f_z, τ]` about the centre of mass) on the
/// object, each inside `cone`, pushing at least `least_push` (N) along its inward normal and,
/// with `max_force`, with each cone coefficient at most that (the plan's force bound), as
/// close to its preferred force as that allows. The wrench is a soft target (a slack
/// weighted 10⁴ to 1 against the change of the forces, the torque at `radius` as a force),
/// since the hands that hold may not be able to make all of it (one point contact cannot make a
/// torque about itself). `None` when the solver fails, and the caller keeps the preferred forces.
pub(crate) fn distribute(
    contacts: &[HeldContact],
    cone: FrictionCone,
    wrench: [f64; 3],
    least_push: f64,
    max_force: Option<f64>,
    radius: f64,
) -> Option<Vec<Vec2>> {
    const WRENCH_WEIGHT: f64 = 1e4;
    let h = contacts.len();
    if h == 0 {
        return Some(Vec::new());
    }
    // Variables: two cone coefficients per hand (f = a₁v₁ + a₂v₂, a ≥ 0), then the wrench's
    // slack (3).
    let n = 2 * h + 3;
    let edges: Vec<[Vec2; 2]> = contacts.iter().map(|c| cone.edges(c.normal)).collect();
    // ½ Σ |Va − f_pref|² + ½ w (s_x² + s_z² + s_τ²/r²): P upper triangle, column by column.
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    for j in 0..2 * h {
        let v = edges[j / 2];
        if j % 2 == 1 {
            rowval.push(j - 1);
            nzval.push(v[0].dot(v[1]));
        }
        rowval.push(j);
        nzval.push(v[j % 2].dot(v[j % 2]));
        colptr.push(rowval.len());
    }
    let scale = radius.max(1e-3);
    for (d, w) in [WRENCH_WEIGHT, WRENCH_WEIGHT, WRENCH_WEIGHT / (scale * scale)].into_iter().enumerate() {
        rowval.push(2 * h + d);
        nzval.push(w);
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let mut q = vec![0.0; n];
    for (k, c) in contacts.iter().enumerate() {
        q[2 * k] = -edges[k][0].dot(c.preferred);
        q[2 * k + 1] = -edges[k][1].dot(c.preferred);
    }
    // Rows: the wrench, G V a − s = wrench (zero cone); then −a ≤ 0, per hand
    // −(a₁ + a₂) cos θ ≤ −least_push (its push along the inward normal), and a ≤ max_force.
    let cos = 1.0 / (1.0 + cone.mu * cone.mu).sqrt();
    let bounded = max_force.is_some();
    let rows = 3 + 3 * h + if bounded { 2 * h } else { 0 };
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    let columns: Vec<[[f64; 3]; 2]> = contacts.iter().map(|c| cone.edge_wrenches(c.point, c.normal)).collect();
    for j in 0..2 * h {
        for (r, value) in columns[j / 2][j % 2].into_iter().enumerate().filter(|(_, v)| *v != 0.0) {
            rowval.push(r);
            nzval.push(value);
        }
        rowval.push(3 + j);
        nzval.push(-1.0);
        rowval.push(3 + 2 * h + j / 2);
        nzval.push(-cos);
        if bounded {
            rowval.push(3 + 3 * h + j);
            nzval.push(1.0);
        }
        colptr.push(rowval.len());
    }
    for d in 0..3 {
        rowval.push(d);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows, n, colptr, rowval, nzval);
    let mut b = wrench.to_vec();
    b.extend(std::iter::repeat_n(0.0, 2 * h));
    b.extend(std::iter::repeat_n(-least_push, h));
    if let Some(max) = max_force {
        b.extend(std::iter::repeat_n(max, 2 * h));
    }
    let cones = [SupportedConeT::ZeroConeT(3), SupportedConeT::NonnegativeConeT(rows - 3)];
    let settings = DefaultSettingsBuilder::default().verbose(false).build().ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return None;
    }
    let x = &solver.solution.x;
    Some((0..h).map(|k| edges[k][0].scale(x[2 * k].max(0.0)) + edges[k][1].scale(x[2 * k + 1].max(0.0))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wrench_of(contacts: &[HeldContact], forces: &[Vec2]) -> [f64; 3] {
        let mut w = [0.0; 3];
        for (c, f) in contacts.iter().zip(forces) {
            w[0] += f.x;
            w[1] += f.z;
            w[2] += c.point.cross(*f);
        }
        w
    }

    fn inside(cone: FrictionCone, c: &HeldContact, f: Vec2, least_push: f64) -> bool {
        let push = -f.dot(c.normal);
        let across = (f + c.normal.scale(push)).norm();
        push >= least_push - 1e-6 && across <= cone.mu * push + 1e-6
    }

    /// Two hands squeezing a box 0.36 m wide from its sides.
    fn squeeze(preferred: f64) -> Vec<HeldContact> {
        vec![
            HeldContact {
                point: Vec2::new(-0.18, 0.0),
                normal: Vec2::new(-1.0, 0.0),
                preferred: Vec2::new(preferred, 0.0),
            },
            HeldContact {
                point: Vec2::new(0.18, 0.0),
                normal: Vec2::new(1.0, 0.0),
                preferred: Vec2::new(-preferred, 0.0),
            },
        ]
    }

    #[test]
    fn a_wrench_the_grasp_can_make_is_made_inside_the_cones() {
        let cone = FrictionCone::new(0.4);
        let contacts = squeeze(5.0);
        // Hold the weight (9.81 N up) and turn (0.5 N·m): friction alone, so the hands must
        // squeeze harder than the 5 N they would.
        let target = [0.0, 9.81, 0.5];
        let forces = distribute(&contacts, cone, target, 0.5, None, 0.3).expect("solved");
        let made = wrench_of(&contacts, &forces);
        for d in 0..3 {
            assert!((made[d] - target[d]).abs() < 0.05, "{made:?} against {target:?}");
        }
        for (c, f) in contacts.iter().zip(&forces) {
            assert!(inside(cone, c, *f, 0.5), "{f:?} outside the cone at {c:?}");
        }
        // The weight shared by friction needs at least 9.81 / (2 · 0.4) N of squeeze per hand.
        assert!(forces.iter().all(|f| f.x.abs() > 12.0), "{forces:?}");
    }

    #[test]
    fn a_wrench_beyond_the_force_bound_is_made_as_far_as_the_bound_allows() {
        // 60 N of load held by friction from the sides: with each cone coefficient at most
        // 40 N, a hand lifts at most 40 sin θ (all of it on the upper edge of its cone), so
        // the two make 2 · 40 sin θ = 29.7 N and the rest is left.
        let cone = FrictionCone::new(0.4);
        let contacts = squeeze(5.0);
        let forces = distribute(&contacts, cone, [0.0, 60.0, 0.0], 0.5, Some(40.0), 0.3).expect("solved");
        for (contact, f) in contacts.iter().zip(&forces) {
            assert!(inside(cone, contact, *f, 0.5), "{f:?}");
            assert!(f.norm() <= 40.0 + 1e-3, "{f:?}");
        }
        let most = 2.0 * 40.0 * 0.4 / (1.0f64 + 0.16).sqrt();
        let made = wrench_of(&contacts, &forces);
        assert!((made[1] - most).abs() < 0.1, "{made:?} against {most}");
    }

    #[test]
    fn with_nothing_to_correct_the_hands_keep_their_forces() {
        let contacts = squeeze(5.0);
        let forces = distribute(&contacts, FrictionCone::new(0.4), [0.0; 3], 0.5, None, 0.3).expect("solved");
        for (c, f) in contacts.iter().zip(&forces) {
            assert!((*f - c.preferred).norm() < 1e-3, "{f:?} against {:?}", c.preferred);
        }
    }

    #[test]
    fn one_contact_makes_what_it_can_and_still_only_pushes() {
        // One hand under the centre cannot make a torque about it, nor pull the object down.
        let cone = FrictionCone::new(0.4);
        let contacts = [HeldContact {
            point: Vec2::new(0.0, -0.2),
            normal: Vec2::new(0.0, -1.0),
            preferred: Vec2::new(0.0, 9.81),
        }];
        let forces = distribute(&contacts, cone, [0.0, -5.0, 1.0], 0.5, None, 0.3).expect("solved");
        assert!(inside(cone, &contacts[0], forces[0], 0.5), "{forces:?}");
        assert!(forces[0].z < 1.0, "it gives up its push rather than pull: {forces:?}");
    }
}
