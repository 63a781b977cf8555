//! The scalar type that geometry, friction and dynamics are generic over: [`dcm_nlp::Scalar`],
//! `f64` or any dual number of `num-dual` over it, so the code that evaluates a residual also
//! yields its exact derivatives.

pub use dcm_nlp::scalar::{DualNum, Scalar};
