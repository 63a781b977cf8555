//! Quasi-static checks of a discrete state (SPEC §4, rules 3–5): can two hands hold the
//! object's weight with forces inside their friction cones and under their force bounds, and
//! what torque is left for the partner when one hand holds alone.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use dcm_core::{FrictionCone, Vec2};

/// A contact in the object frame: where it is and its outward normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Point (m, from the centre of mass).
    pub point: Vec2,
    /// Outward unit normal.
    pub normal: Vec2,
}

impl Contact {
    /// The contact with the object turned by `phi` (rad): in the world frame of that pose.
    pub fn rotated(self, phi: f64) -> Self {
        Self { point: self.point.rotated(phi), normal: self.normal.rotated(phi) }
    }
}

/// Whether two contacts can hold the object against `load` (the force the hands must supply
/// together, object frame) and `torque` (what they must supply about the centre, N·m: zero
/// with only the weight on it) with each hand's force `a₁v₁ + a₂v₂` in the vertex form of
/// `cone`, `0 ≤ aᵢ ≤ max_force`.
///
/// Three equations in four unknowns: with full rank the solutions are a line `a = p + t n`,
/// and the bounds cut it to an interval in t; otherwise a small LP decides (Clarabel).
pub fn two_hands_can_hold(contacts: [Contact; 2], cone: FrictionCone, max_force: f64, load: Vec2, torque: f64) -> bool {
    // Columns: each hand's two cone edges as (f_x, f_z, τ).
    let mut a = [[0.0f64; 4]; 3];
    for (h, c) in contacts.iter().enumerate() {
        for (k, column) in cone.edge_wrenches(c.point, c.normal).into_iter().enumerate() {
            for (row, value) in a.iter_mut().zip(column) {
                row[2 * h + k] = value;
            }
        }
    }
    let b = [load.x, load.z, torque];
    let det3 = |a: &[[f64; 4]; 3], cols: [usize; 3]| -> f64 {
        let m = |r: usize, c: usize| a[r][cols[c]];
        m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)) - m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0))
            + m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0))
    };
    let others = |j: usize| -> [usize; 3] {
        let mut o = [0; 3];
        let mut k = 0;
        for i in 0..4 {
            if i != j {
                o[k] = i;
                k += 1;
            }
        }
        o
    };
    // The null vector by cofactors.
    let n: [f64; 4] = std::array::from_fn(|j| if j % 2 == 0 { 1.0 } else { -1.0 } * det3(&a, others(j)));
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    let (j, nj) =
        n.iter().enumerate().fold((0, 0.0f64), |best, (j, v)| if v.abs() > best.1.abs() { (j, *v) } else { best });
    if nj.abs() <= 1e-9 * scale.powi(3) {
        return lp_can_hold(&a, &b, max_force);
    }
    // A particular solution with a_j = 0, by Cramer's rule on the other three columns.
    let cols = others(j);
    let d = det3(&a, cols);
    let mut p = [0.0; 4];
    for &col in &cols {
        let mut replaced = a;
        for (row, bi) in replaced.iter_mut().zip(b) {
            row[col] = bi;
        }
        p[col] = det3(&replaced, cols) / d;
    }
    // 0 ≤ p + t n ≤ max_force for every coefficient.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let tol = 1e-9 * max_force.max(1.0);
    for i in 0..4 {
        if n[i].abs() < 1e-15 {
            if p[i] < -tol || p[i] > max_force + tol {
                return false;
            }
            continue;
        }
        let (t0, t1) = ((-p[i]) / n[i], (max_force - p[i]) / n[i]);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    lo <= hi + tol / nj.abs().max(1e-12)
}

/// The same question as a feasibility LP, for the rank-deficient cases.
fn lp_can_hold(a: &[[f64; 4]; 3], b: &[f64; 3], max_force: f64) -> bool {
    // Rows: A a = b (zero cone), −a ≤ 0 and a ≤ max (non-negative cone on s = h − G a).
    let mut colptr = vec![0usize];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for j in 0..4 {
        for (r, row) in a.iter().enumerate() {
            if row[j] != 0.0 {
                rowval.push(r);
                nzval.push(row[j]);
            }
        }
        rowval.push(3 + j);
        nzval.push(-1.0);
        rowval.push(7 + j);
        nzval.push(1.0);
        colptr.push(rowval.len());
    }
    let g = CscMatrix::new(11, 4, colptr, rowval, nzval);
    let p = CscMatrix::zeros((4, 4));
    let q = [0.0; 4];
    let mut h = vec![b[0], b[1], b[2]];
    h.extend([0.0; 4]);
    h.extend([max_force; 4]);
    let cones = [SupportedConeT::ZeroConeT(3), SupportedConeT::NonnegativeConeT(8)];
    let Ok(settings) = DefaultSettingsBuilder::default().verbose(false).build() else { return false };
    let Ok(mut solver) = DefaultSolver::new(&p, &q, &g, &h, &cones, settings) else { return false };
    solver.solve();
    matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// The least forces (sum of squared cone coefficients) with which hands at `contacts` (world
/// frame: points from the centre of mass, outward normals) hold the object at rest against
/// `load` (the force they must supply together, world frame) and `torque` (N·m about the
/// centre), each inside `cone` with coefficients in `[0, max_force]` that sum to at least
/// `min_force` per hand (a least squeeze keeps every hand on the object, not only those the
/// load needs); `None` if they cannot. A small QP (Clarabel), for a plan that holds still where
/// it ended.
pub fn holding_forces(
    contacts: &[Contact],
    cone: FrictionCone,
    [min_force, max_force]: [f64; 2],
    load: Vec2,
    torque: f64,
) -> Option<Vec<Vec2>> {
    let n = 2 * contacts.len();
    if n == 0 {
        return None;
    }
    let edges: Vec<[Vec2; 2]> = contacts.iter().map(|c| cone.edges(c.normal)).collect();
    // Rows: the three equilibrium equations (zero cone), then −a ≤ 0, a ≤ max and, per hand,
    // −(a₁ + a₂) ≤ −min.
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    let columns: Vec<[[f64; 3]; 2]> = contacts.iter().map(|c| cone.edge_wrenches(c.point, c.normal)).collect();
    for j in 0..n {
        for (r, value) in columns[j / 2][j % 2].into_iter().enumerate().filter(|(_, v)| *v != 0.0) {
            rowval.push(r);
            nzval.push(value);
        }
        rowval.push(3 + j);
        nzval.push(-1.0);
        rowval.push(3 + n + j);
        nzval.push(1.0);
        rowval.push(3 + 2 * n + j / 2);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    let hands = contacts.len();
    let g = CscMatrix::new(3 + 2 * n + hands, n, colptr, rowval, nzval);
    let p = CscMatrix::identity(n);
    let q = vec![0.0; n];
    let mut h = vec![load.x, load.z, torque];
    h.extend(std::iter::repeat_n(0.0, n));
    h.extend(std::iter::repeat_n(max_force, n));
    h.extend(std::iter::repeat_n(-min_force, hands));
    let cones = [SupportedConeT::ZeroConeT(3), SupportedConeT::NonnegativeConeT(2 * n + hands)];
    let settings = DefaultSettingsBuilder::default().verbose(false).build().ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &g, &h, &cones, settings).ok()?;
    solver.solve();
    if !matches!(solver.solution.status, SolverStatus::Solved) {
        return None;
    }
    let a = &solver.solution.x;
    Some(
        (0..contacts.len())
            .map(|k| edges[k][0].scale(a[2 * k].max(0.0)) + edges[k][1].scale(a[2 * k + 1].max(0.0)))
            .collect(),
    )
}

/// The partner's wrench on the object while a hand holds alone, as bounds per component
/// (world frame: N, N, N·m; infinite where nothing bounds it). With SPEC §1's spring-damper at
/// rest this is `K_p ⊙ (y* − y)` over the poses the object may take (its corridor round the
/// node): an interval that need not contain zero, since the partner pulls towards its own goal
/// whether or not that helps the lone hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartnerWrench {
    /// Least λ_x, λ_z (N), λ_τ (N·m).
    pub lower: [f64; 3],
    /// Largest.
    pub upper: [f64; 3],
}

/// Whether one hand at `contact` (world frame: point from the centre of mass and outward
/// normal) can hold the object against `load` (the force needed, world frame, e.g. the
/// weight's opposite) with its force in the vertex form of `cone`, `0 ≤ aᵢ ≤ max_force`, the
/// partner's wrench anywhere within `partner`, and no torque left about the centre.
///
/// The partner's wrench is what is left: `λ_f = load − f(a)`, `λ_τ = −p × f(a)`, each linear in
/// the two cone coefficients. So the question is whether the square `[0, max_force]²` meets six
/// half-planes: clip the square by each (Sutherland–Hodgman) and see whether anything is left.
/// Exact, and a few hundred flops: cheap enough to ask at every successor.
pub fn one_hand_can_hold(
    contact: Contact,
    cone: FrictionCone,
    max_force: f64,
    load: Vec2,
    partner: PartnerWrench,
) -> bool {
    let [v1, v2] = cone.edges(contact.normal);
    let (p1, p2) = (contact.point.cross(v1), contact.point.cross(v2));
    // Rows g·a within [lo, hi].
    let rows = [
        ([v1.x, v2.x], load.x - partner.upper[0], load.x - partner.lower[0]),
        ([v1.z, v2.z], load.z - partner.upper[1], load.z - partner.lower[1]),
        ([p1, p2], -partner.upper[2], -partner.lower[2]),
    ];
    let mut polygon = vec![[0.0, 0.0], [max_force, 0.0], [max_force, max_force], [0.0, max_force]];
    for (g, lo, hi) in rows {
        let scale = 1.0 + max_force * g[0].abs().max(g[1].abs());
        let tolerance = 1e-9 * scale.max(lo.abs().min(1e9)).max(hi.abs().min(1e9));
        if lo.is_finite() {
            polygon = clip(&polygon, |a| g[0] * a[0] + g[1] * a[1] - lo + tolerance);
        }
        if hi.is_finite() {
            polygon = clip(&polygon, |a| hi - g[0] * a[0] - g[1] * a[1] + tolerance);
        }
        if polygon.is_empty() {
            return false;
        }
    }
    true
}

/// The part of a convex polygon where `inside(a) ≥ 0` (`inside` affine).
fn clip(polygon: &[[f64; 2]], inside: impl Fn([f64; 2]) -> f64) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(polygon.len() + 1);
    for (k, &a) in polygon.iter().enumerate() {
        let b = polygon[(k + 1) % polygon.len()];
        let (sa, sb) = (inside(a), inside(b));
        if sa >= 0.0 {
            out.push(a);
        }
        if (sa >= 0.0) != (sb >= 0.0) {
            let t = sa / (sa - sb);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn side(x: f64) -> Contact {
        Contact { point: Vec2::new(x, 0.0), normal: Vec2::new(x.signum(), 0.0) }
    }

    #[test]
    fn two_side_contacts_hold_a_weight_that_friction_can_carry() {
        let cone = FrictionCone::new(0.5);
        // Each hand carries half of 9.81 N by friction: needs a normal force ≥ 9.81 N, the
        // cone edges then reach (9.81 / cos) per coefficient — under 50 N, not under 5 N.
        assert!(two_hands_can_hold([side(-0.18), side(0.18)], cone, 50.0, Vec2::new(0.0, 9.81), 0.0));
        assert!(!two_hands_can_hold([side(-0.18), side(0.18)], cone, 5.0, Vec2::new(0.0, 9.81), 0.0));
        // Without friction, side contacts cannot lift anything.
        assert!(!two_hands_can_hold(
            [side(-0.18), side(0.18)],
            FrictionCone::new(1e-6),
            1e3,
            Vec2::new(0.0, 9.81),
            0.0
        ));
        // Two contacts underneath at ±0.1 m hold it; two on top cannot (they only push down).
        let under = |x: f64| Contact { point: Vec2::new(x, -0.32), normal: Vec2::new(0.0, -1.0) };
        let over = |x: f64| Contact { point: Vec2::new(x, 0.32), normal: Vec2::new(0.0, 1.0) };
        assert!(two_hands_can_hold([under(-0.1), under(0.1)], cone, 50.0, Vec2::new(0.0, 9.81), 0.0));
        assert!(!two_hands_can_hold([over(-0.1), over(0.1)], cone, 50.0, Vec2::new(0.0, 9.81), 0.0));
    }

    #[test]
    fn holding_forces_balance_the_load_inside_the_cones() {
        let cone = FrictionCone::new(0.5);
        let contacts = [side(-0.18), side(0.18)];
        // The weight and a 1 N·m twist: the forces sum to the load, their torque to the twist.
        let (load, torque) = (Vec2::new(0.0, 9.81), 1.0);
        let f = holding_forces(&contacts, cone, [0.0, 50.0], load, torque).expect("side hands hold it");
        let sum = f[0] + f[1];
        let moment = contacts[0].point.cross(f[0]) + contacts[1].point.cross(f[1]);
        assert!((sum - load).norm() < 1e-6 && (moment - torque).abs() < 1e-6, "{f:?}");
        for (c, f) in contacts.iter().zip(&f) {
            let (normal, tangential) = (-f.dot(c.normal), f.cross(c.normal).abs());
            assert!(normal > 0.0 && tangential <= 0.5 * normal + 1e-6, "{f:?} outside the cone");
        }
        // Symmetric: each hand carries half the weight.
        let even = holding_forces(&contacts, cone, [0.0, 50.0], load, 0.0).expect("holds");
        assert!((even[0].z - even[1].z).abs() < 1e-6 && (even[0].z - 4.905).abs() < 1e-6, "{even:?}");
        // A hand under the centre carries it alone; with a least squeeze the one on top pushes
        // too (its coefficients summing to at least 2 N: a normal force of 2 cos θ or more).
        let under = Contact { point: Vec2::new(0.0, -0.32), normal: Vec2::new(0.0, -1.0) };
        let over = Contact { point: Vec2::new(0.0, 0.32), normal: Vec2::new(0.0, 1.0) };
        let pair = [over, under];
        let loose = holding_forces(&pair, cone, [0.0, 50.0], load, 0.0).expect("holds");
        assert!(loose[0].norm() < 1e-4, "{loose:?}");
        let squeezed = holding_forces(&pair, cone, [2.0, 50.0], load, 0.0).expect("holds");
        assert!(-squeezed[0].dot(pair[0].normal) >= 2.0 * 0.5f64.atan().cos() - 1e-6, "{squeezed:?}");
        let sum = squeezed[0] + squeezed[1];
        assert!((sum - load).norm() < 1e-6, "{squeezed:?}");
        // A hand at the side cannot be squeezed against one underneath (its push through the
        // centre needs the other's friction, whose torque needs more of its own, without end).
        assert_eq!(holding_forces(&[side(-0.18), under], cone, [2.0, 50.0], load, 0.0), None);
        // What the cones cannot carry: no forces.
        assert_eq!(holding_forces(&contacts, cone, [0.0, 50.0], load, 9.0), None);
        assert_eq!(holding_forces(&[], cone, [0.0, 50.0], load, 0.0), None);
    }

    #[test]
    fn side_contacts_resist_a_torque_up_to_what_friction_gives() {
        // Each hand's friction at 0.18 m, with one cone edge at its bound: 2 · 0.18 · 50 · sin θ,
        // tan θ = μ (8.05 N·m at μ = 0.5), either way round; weightless.
        let cone = FrictionCone::new(0.5);
        let most = 2.0 * 0.18 * 50.0 * 0.5f64.atan().sin();
        for sign in [1.0, -1.0] {
            assert!(two_hands_can_hold([side(-0.18), side(0.18)], cone, 50.0, Vec2::new(0.0, 0.0), sign * 0.99 * most));
            assert!(!two_hands_can_hold(
                [side(-0.18), side(0.18)],
                cone,
                50.0,
                Vec2::new(0.0, 0.0),
                sign * 1.01 * most
            ));
        }
    }

    #[test]
    fn one_hand_holds_from_below_but_not_from_the_side_unless_the_partner_carries_enough() {
        let cone = FrictionCone::new(0.5);
        let weight = Vec2::new(0.0, 9.81);
        let within = |b: [f64; 3]| PartnerWrench { lower: b.map(|v| -v), upper: b };
        let weak = within([3.6, 3.6, 1.0]);
        let under = Contact { point: Vec2::new(0.0, -0.32), normal: Vec2::new(0.0, -1.0) };
        assert!(one_hand_can_hold(under, cone, 50.0, weight, weak));
        // Off centre below: the partner's 1 N·m and a sideways friction force (its torque about
        // the centre, 0.32 m above, balanced by the partner's 3.6 N) take a lever of 0.1 m or
        // 0.2 m of the weight, not 0.4 m.
        let off = |x: f64| Contact { point: Vec2::new(x, -0.32), normal: Vec2::new(0.0, -1.0) };
        assert!(one_hand_can_hold(off(0.1), cone, 50.0, weight, weak));
        assert!(one_hand_can_hold(off(0.2), cone, 50.0, weight, weak));
        assert!(!one_hand_can_hold(off(0.4), cone, 50.0, weight, weak));
        // On the side, friction carries at most μ times a normal force the partner must
        // balance: a weak partner cannot; an unbounded one can.
        assert!(!one_hand_can_hold(side(0.18), cone, 50.0, weight, weak));
        let strong = within([f64::INFINITY; 3]);
        assert!(one_hand_can_hold(side(0.18), cone, 50.0, weight, strong));
        // On top a hand only pushes down.
        let over = Contact { point: Vec2::new(0.0, 0.32), normal: Vec2::new(0.0, 1.0) };
        assert!(!one_hand_can_hold(over, cone, 50.0, weight, weak));
        // No partner at all: only a hand right under the centre holds.
        let none = within([0.0; 3]);
        assert!(one_hand_can_hold(under, cone, 50.0, weight, none));
        assert!(!one_hand_can_hold(off(0.05), cone, 50.0, weight, none));
        // A partner pulling the object round (2 N·m/rad towards a goal 90° on): a hand 20 cm
        // under the centre resists that torque only with a sideways force the partner's
        // 3.6 N cannot balance; a sixth of it, it can.
        let pulling = |tau: f64| PartnerWrench { lower: [-3.6, -3.6, tau - 0.1], upper: [3.6, 3.6, tau + 0.1] };
        let low = Contact { point: Vec2::new(0.0, -0.2), normal: Vec2::new(0.0, -1.0) };
        assert!(!one_hand_can_hold(low, cone, 50.0, weight, pulling(std::f64::consts::PI)));
        assert!(one_hand_can_hold(low, cone, 50.0, weight, pulling(0.5)));
    }

    proptest! {
        /// Whatever force a fine grid of cone coefficients finds that holds the object with the
        /// partner's wrench in its bounds, the clipping finds too.
        #[test]
        fn a_lone_hold_a_grid_finds_is_found(
            b in 0.0f64..std::f64::consts::TAU, r in 0.1f64..0.4, mu in 0.1f64..1.0, max in 5.0f64..60.0,
            lo in proptest::array::uniform3(-8.0f64..2.0), width in proptest::array::uniform3(0.0f64..8.0),
        ) {
            let contact = Contact { point: Vec2::polar(b).scale(r), normal: Vec2::polar(b) };
            let cone = FrictionCone::new(mu);
            let partner = PartnerWrench { lower: lo, upper: std::array::from_fn(|d| lo[d] + width[d]) };
            let load = Vec2::new(0.0, 9.81);
            let [v1, v2] = cone.edges(contact.normal);
            let steps = 60;
            let found = (0..=steps).any(|i| (0..=steps).any(|j| {
                let (a1, a2) = (max * i as f64 / steps as f64, max * j as f64 / steps as f64);
                let f = v1.scale(a1) + v2.scale(a2);
                let lambda = [load.x - f.x, load.z - f.z, -contact.point.cross(f)];
                (0..3).all(|d| lambda[d] >= partner.lower[d] && lambda[d] <= partner.upper[d])
            }));
            if found {
                prop_assert!(one_hand_can_hold(contact, cone, max, load, partner));
            }
        }

        /// The interval test agrees with the LP on random contacts, loads and torques.
        #[test]
        fn the_interval_test_agrees_with_the_lp(
            b1 in 0.0f64..std::f64::consts::TAU, b2 in 0.0f64..std::f64::consts::TAU,
            r1 in 0.1f64..0.4, r2 in 0.1f64..0.4,
            lx in -10.0f64..10.0, lz in -10.0f64..10.0, tau in -4.0f64..4.0, mu in 0.1f64..1.0, max in 1.0f64..60.0,
        ) {
            let c = |b: f64, r: f64| Contact { point: Vec2::polar(b).scale(r), normal: Vec2::polar(b) };
            let contacts = [c(b1, r1), c(b2, r2)];
            let cone = FrictionCone::new(mu);
            let mut a = [[0.0f64; 4]; 3];
            for (h, ct) in contacts.iter().enumerate() {
                for (k, v) in cone.edges(ct.normal).iter().enumerate() {
                    a[0][2 * h + k] = v.x;
                    a[1][2 * h + k] = v.z;
                    a[2][2 * h + k] = ct.point.cross(*v);
                }
            }
            let fast = two_hands_can_hold(contacts, cone, max, Vec2::new(lx, lz), tau);
            let lp = lp_can_hold(&a, &[lx, lz, tau], max);
            // Near the boundary of feasibility the two may differ by the LP's tolerance.
            if fast != lp {
                let shrunk = two_hands_can_hold(contacts, cone, max * 0.999, Vec2::new(lx, lz), tau);
                let grown = two_hands_can_hold(contacts, cone, max * 1.001, Vec2::new(lx, lz), tau);
                prop_assert!(shrunk != grown, "fast {fast}, lp {lp}");
            }
        }
    }
}
