//! The friction cone in vertex form (SPEC §1): `f = a₁·v₁ + a₂·v₂`, `a ≥ 0`.

use crate::geometry::Vec2;
use crate::scalar::Scalar;

/// A planar Coulomb friction cone with coefficient `mu`, written by its two edges so that any
/// non-negative combination of them is unilateral and inside the cone by construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionCone {
    /// Friction coefficient μ > 0.
    pub mu: f64,
}

impl FrictionCone {
    /// A cone with coefficient `mu`.
    pub fn new(mu: f64) -> Self {
        Self { mu }
    }

    /// The two edges `v₁, v₂` at a contact with outward unit normal `normal`: the inward normal
    /// turned by +atan(μ) and −atan(μ). They are unit vectors.
    pub fn edges<T: Scalar>(&self, normal: Vec2<T>) -> [Vec2<T>; 2] {
        let inward = -normal;
        let c = 1.0 / (1.0 + self.mu * self.mu).sqrt();
        let s = self.mu * c;
        // Rotation by ±θ with cos θ = c, sin θ = s.
        let turn = |sign: f64| Vec2::new(inward.x * c - inward.z * (s * sign), inward.x * (s * sign) + inward.z * c);
        [turn(1.0), turn(-1.0)]
    }

    /// The wrench `[f_x, f_z, τ]` on the object per unit of each cone coefficient at a contact
    /// at `point` (from the centre of mass) with outward unit normal `normal`: the grasp
    /// matrix's two columns for the contact in vertex form.
    pub fn edge_wrenches(&self, point: Vec2, normal: Vec2) -> [[f64; 3]; 2] {
        self.edges(normal).map(|v| [v.x, v.z, point.cross(v)])
    }

    /// The force `a₁·v₁ + a₂·v₂` the agent applies to the object.
    pub fn force<T: Scalar>(&self, normal: Vec2<T>, a: [T; 2]) -> Vec2<T> {
        let [v1, v2] = self.edges(normal);
        v1.scale(a[0]) + v2.scale(a[1])
    }

    /// Whether a force is inside the cone at a contact with outward normal `normal`, up to
    /// `tolerance` newtons: pushing (`f·n ≤ 0`) and `|f·t| ≤ μ·|f·n|`.
    pub fn contains(&self, normal: Vec2, force: Vec2, tolerance: f64) -> bool {
        let pressing = -force.dot(normal);
        let shear = force.dot(normal.perp()).abs();
        pressing >= -tolerance && shear <= self.mu * pressing + tolerance
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn every_nonnegative_combination_is_inside_the_cone(
            angle in 0.0f64..std::f64::consts::TAU,
            mu in 0.05f64..2.0,
            a1 in 0.0f64..100.0,
            a2 in 0.0f64..100.0,
        ) {
            let cone = FrictionCone::new(mu);
            let n = Vec2::polar(angle);
            let f = cone.force(n, [a1, a2]);
            prop_assert!(cone.contains(n, f, 1e-9));
            let [v1, v2] = cone.edges(n);
            // Edges are unit, and exactly on the cone's boundary.
            for v in [v1, v2] {
                prop_assert!((v.norm() - 1.0).abs() < 1e-12);
                let pressing = -v.dot(n);
                prop_assert!((v.dot(n.perp()).abs() - mu * pressing).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_pulling_or_too_tangential_force_is_outside() {
        let cone = FrictionCone::new(0.5);
        let n = Vec2::new(1.0, 0.0);
        assert!(!cone.contains(n, Vec2::new(1.0, 0.0), 1e-9)); // pulling
        assert!(!cone.contains(n, Vec2::new(-1.0, 0.6), 1e-9)); // |t| > μ|n|
        assert!(cone.contains(n, Vec2::new(-1.0, 0.4), 1e-9));
    }
}
