use serde::{Deserialize, Serialize};

use super::pose::{Pose, Twist};
use crate::scalar::Scalar;

/// The partner's behaviour θ_p: a spring-damper pulling the object towards the partner's own
/// goal, per degree of freedom (SPEC §1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartnerParams {
    /// The partner's intended pose y*.
    pub goal: Pose,
    /// The partner's intended velocity ẏ* (usually zero).
    pub goal_velocity: Twist,
    /// K_p per DoF `[x (N/m), z (N/m), φ (N·m/rad)]`; 0 is a follower.
    pub stiffness: [f64; 3],
    /// D_p per DoF `[x (N·s/m), z (N·s/m), φ (N·m·s/rad)]`.
    pub damping: [f64; 3],
}

impl PartnerParams {
    /// The wrench `λ = K_p ⊙ (y* − y) + D_p ⊙ (ẏ* − ẏ)` as `[f_x, f_z, τ]`.
    pub fn wrench<T: Scalar>(&self, pose: [T; 3], velocity: [T; 3]) -> [T; 3] {
        let goal = self.goal.to_array();
        let goal_velocity = self.goal_velocity.to_array();
        std::array::from_fn(|i| {
            (-pose[i] + goal[i]) * self.stiffness[i] + (-velocity[i] + goal_velocity[i]) * self.damping[i]
        })
    }
}

/// The partner over the task: parameters from the start, changed at given times (the
/// non-stationary partner).
#[derive(Clone, Debug, PartialEq)]
pub struct Partner {
    /// Parameters at t = 0.
    pub initial: PartnerParams,
    /// `(t, parameters from t on)`, strictly increasing in t.
    pub switches: Vec<(f64, PartnerParams)>,
}

impl Partner {
    /// The parameters in force at time `t`.
    pub fn params_at(&self, t: f64) -> &PartnerParams {
        self.switches.iter().rev().find(|(at, _)| *at <= t).map_or(&self.initial, |(_, p)| p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrench_is_a_spring_damper_per_dof() {
        let p = PartnerParams {
            goal: Pose::new(1.0, 0.0, 0.5),
            goal_velocity: Twist::default(),
            stiffness: [10.0, 0.0, 2.0],
            damping: [1.0, 3.0, 0.0],
        };
        let w: [f64; 3] = p.wrench([0.5, 0.2, 0.0], [0.1, -0.2, 4.0]);
        let expected: [f64; 3] = [10.0 * 0.5 - 0.1, 3.0 * 0.2, 2.0 * 0.5];
        for (a, b) in w.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{w:?} vs {expected:?}");
        }
    }

    #[test]
    fn switches_take_effect_at_their_time() {
        let base = PartnerParams {
            goal: Pose::default(),
            goal_velocity: Twist::default(),
            stiffness: [1.0; 3],
            damping: [0.0; 3],
        };
        let later = PartnerParams { stiffness: [5.0; 3], ..base };
        let partner = Partner { initial: base, switches: vec![(2.0, later)] };
        assert_eq!(partner.params_at(1.99).stiffness, [1.0; 3]);
        assert_eq!(partner.params_at(2.0).stiffness, [5.0; 3]);
    }
}
