//! The scalar type that geometry, friction and dynamics are generic over.
//!
//! `f64` and every dual number of `num-dual` built on `f64` (first and second order, scalar and
//! vector) implement it, so the code that evaluates a residual also yields its exact
//! derivatives.

pub use num_dual::DualNum;

/// A real number or a dual number over `f64`.
///
/// Arithmetic with plain `f64` works on the right-hand side (`x * 2.0`, `x + 1.0`); use
/// `T::from(v)` to lift a constant.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}
