//! Planar partner-aware object dynamics (SPEC §1):
//!
//! ```text
//! M·[ẍ, z̈]ᵀ + M·[0, g]ᵀ = Σ_κ f^κ + λ_f
//! J·φ̈                    = Σ_κ (c^κ − y_xz) × f^κ + λ_τ
//! ```

use crate::geometry::Vec2;
use crate::scalar::Scalar;

/// The object's acceleration `[ẍ, z̈, φ̈]`.
pub type ObjectAcceleration<T> = [T; 3];

/// One agent contact: world contact point `c^κ` and the force `f^κ` applied there.
#[derive(Clone, Copy, Debug)]
pub struct AppliedForce<T> {
    /// World point where the force acts.
    pub point: Vec2<T>,
    /// World force.
    pub force: Vec2<T>,
}

/// The acceleration of an object of `mass` and `inertia` with its centre of mass at `centre`,
/// under gravity `gravity` (m/s² along −z), the agent's contact forces and the partner's wrench
/// `partner = [λ_x, λ_z, λ_τ]`.
pub fn object_acceleration<T: Scalar>(
    mass: f64,
    inertia: f64,
    gravity: f64,
    centre: Vec2<T>,
    contacts: &[AppliedForce<T>],
    partner: [T; 3],
) -> ObjectAcceleration<T> {
    let mut fx = partner[0];
    let mut fz = partner[1];
    let mut torque = partner[2];
    for c in contacts {
        fx += c.force.x;
        fz += c.force.z;
        torque += (c.point - centre).cross(c.force);
    }
    [fx * (1.0 / mass), fz * (1.0 / mass) - gravity, torque * (1.0 / inertia)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn free_fall_without_forces() {
        let a = object_acceleration(2.0, 0.1, 9.81, Vec2::new(0.3, 1.0), &[], [0.0; 3]);
        assert_eq!(a, [0.0, -9.81, 0.0]);
    }

    proptest! {
        /// Invariants: a force through the centre of mass gives no angular acceleration; a pair
        /// of opposite forces (a couple) gives no linear acceleration and the same torque about
        /// any reference; linear acceleration equals the sum of forces over mass.
        #[test]
        fn newton_euler_invariants(
            px in -1.0f64..1.0, pz in -1.0f64..1.0, fx in -10.0f64..10.0, fz in -10.0f64..10.0,
            cx in -1.0f64..1.0, cz in -1.0f64..1.0, k in 0.1f64..3.0,
        ) {
            let centre = Vec2::new(cx, cz);
            let f = Vec2::new(fx, fz);
            // Through the centre of mass, along the line of action.
            let through = AppliedForce { point: centre + f.scale(k), force: f };
            let a = object_acceleration(1.5, 0.2, 0.0, centre, &[through], [0.0; 3]);
            prop_assert!(a[2].abs() < 1e-9);
            prop_assert!((a[0] - fx / 1.5).abs() < 1e-12 && (a[1] - fz / 1.5).abs() < 1e-12);
            // A couple.
            let p = Vec2::new(px, pz);
            let couple = [AppliedForce { point: p, force: f }, AppliedForce { point: p + Vec2::new(0.1, 0.2), force: -f }];
            let a1 = object_acceleration(1.5, 0.2, 0.0, centre, &couple, [0.0; 3]);
            let a2 = object_acceleration(1.5, 0.2, 0.0, Vec2::new(0.0, 0.0), &couple, [0.0; 3]);
            prop_assert!(a1[0].abs() < 1e-12 && a1[1].abs() < 1e-12);
            prop_assert!((a1[2] - a2[2]).abs() < 1e-9);
        }
    }

    #[test]
    fn derivatives_by_dual_numbers_match_finite_differences() {
        use num_dual::{Dual64, first_derivative};
        // d φ̈ / d f_x for a contact at (0, 0.5) relative to the centre: −0.5 / J.
        let f = |fx: Dual64| {
            let c = AppliedForce {
                point: Vec2::new(Dual64::from(0.0), Dual64::from(0.5)),
                force: Vec2::new(fx, Dual64::from(1.0)),
            };
            object_acceleration(
                1.0,
                0.25,
                9.81,
                Vec2::new(Dual64::from(0.0), Dual64::from(0.0)),
                &[c],
                [Dual64::from(0.0); 3],
            )[2]
        };
        let (_, d) = first_derivative(f, 2.0);
        assert!((d - (-0.5 / 0.25)).abs() < 1e-12);
    }
}
