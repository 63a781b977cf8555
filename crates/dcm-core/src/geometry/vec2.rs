use std::ops::{Add, Mul, Neg, Sub};

use serde::{Deserialize, Serialize};

use crate::scalar::Scalar;

/// A vector in the plane of motion: `x` horizontal, `z` vertical (or, in the object frame, the
/// object's own axes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vec2<T = f64> {
    /// Horizontal component.
    pub x: T,
    /// Vertical component.
    pub z: T,
}

impl<T> Vec2<T> {
    /// A vector from its components.
    pub const fn new(x: T, z: T) -> Self {
        Self { x, z }
    }
}

impl<T: Scalar> Vec2<T> {
    /// The unit vector at polar angle `angle`: `[cos, sin]`.
    pub fn polar(angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        Self::new(c, s)
    }

    /// Dot product.
    pub fn dot(self, other: Self) -> T {
        self.x * other.x + self.z * other.z
    }

    /// The planar cross product `self × other` (the out-of-plane component).
    pub fn cross(self, other: Self) -> T {
        self.x * other.z - self.z * other.x
    }

    /// Euclidean length.
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }

    /// This vector rotated by +90° (counter-clockwise).
    pub fn perp(self) -> Self {
        Self::new(-self.z, self.x)
    }

    /// This vector rotated by `angle` (counter-clockwise).
    pub fn rotated(self, angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        Self::new(self.x * c - self.z * s, self.x * s + self.z * c)
    }

    /// This vector scaled by `k`.
    pub fn scale(self, k: T) -> Self {
        Self::new(self.x * k, self.z * k)
    }

    /// The value part of each component.
    pub fn value(self) -> Vec2<f64> {
        Vec2::new(self.x.re(), self.z.re())
    }

    /// Lifts an `f64` vector into this scalar type (derivative parts zero).
    pub fn lift(v: Vec2<f64>) -> Self {
        Self::new(T::from(v.x), T::from(v.z))
    }
}

impl Vec2<f64> {
    /// Whether both components are finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.z.is_finite()
    }
}

impl<T: Scalar> Add for Vec2<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.z + o.z)
    }
}

impl<T: Scalar> Sub for Vec2<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.z - o.z)
    }
}

impl<T: Scalar> Neg for Vec2<T> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.z)
    }
}

impl<T: Scalar> Mul<T> for Vec2<T> {
    type Output = Self;
    fn mul(self, k: T) -> Self {
        self.scale(k)
    }
}
