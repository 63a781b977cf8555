use serde::{Deserialize, Serialize};

/// An object pose in the plane: position of the centre of mass and rotation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Horizontal position (m).
    pub x: f64,
    /// Vertical position (m).
    pub z: f64,
    /// Rotation about the out-of-plane axis (rad), counter-clockwise.
    pub phi: f64,
}

/// A planar velocity: linear (m/s) and angular (rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Horizontal velocity (m/s).
    pub x: f64,
    /// Vertical velocity (m/s).
    pub z: f64,
    /// Angular velocity (rad/s).
    pub phi: f64,
}

macro_rules! planar_dof {
    ($t:ty) => {
        impl $t {
            /// A value from its three components.
            pub const fn new(x: f64, z: f64, phi: f64) -> Self {
                Self { x, z, phi }
            }

            /// `[x, z, φ]`.
            pub fn to_array(self) -> [f64; 3] {
                [self.x, self.z, self.phi]
            }

            /// From `[x, z, φ]`.
            pub fn from_array(a: [f64; 3]) -> Self {
                Self::new(a[0], a[1], a[2])
            }

            /// Whether every component is finite.
            pub fn is_finite(self) -> bool {
                self.to_array().iter().all(|v| v.is_finite())
            }
        }
    };
}

planar_dof!(Pose);
planar_dof!(Twist);

impl Pose {
    /// A world point in the object frame (from the centre, turned by −φ).
    pub fn to_object_frame(self, p: crate::geometry::Vec2) -> crate::geometry::Vec2 {
        let (s, c) = self.phi.sin_cos();
        let (dx, dz) = (p.x - self.x, p.z - self.z);
        crate::geometry::Vec2::new(c * dx + s * dz, -s * dx + c * dz)
    }

    /// A world direction (a force) in the object frame.
    pub fn direction_to_object_frame(self, v: crate::geometry::Vec2) -> crate::geometry::Vec2 {
        let (s, c) = self.phi.sin_cos();
        crate::geometry::Vec2::new(c * v.x + s * v.z, -s * v.x + c * v.z)
    }
}

/// The object's state: pose and velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Pose.
    pub pose: Pose,
    /// Velocity.
    pub velocity: Twist,
}
