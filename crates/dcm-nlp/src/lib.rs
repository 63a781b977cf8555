//! # dcm-nlp
//!
//! The NLP layer and its two solvers under every trajectory optimisation in dcm. It depends on
//! no other dcm crate: a [`Problem`] is variable sets, residual blocks and cost terms, whatever
//! they model.
//!
//! - [`ProblemBuilder`] assembles a problem from variable sets, constraint blocks and cost
//!   terms; each block is a [`Residual`] on a few local variables, written once for every
//!   [`crate::Scalar`], so its exact first and second derivatives come from dual numbers.
//! - [`Sqp`] solves it: exact Hessian of the Lagrangian (convexified per block where needed),
//!   one Clarabel QP per iteration (built once, updated in place), ℓ1 merit line search with a
//!   second-order correction, elastic mode for inconsistent linearisations.
//! - [`InteriorPoint`] solves the same problem by IPOPT's method: a barrier on the bounds,
//!   one sparse LDLᵀ (QDLDL, Clarabel's) of the primal-dual system per iteration, inertia
//!   correction with an augmentation ρJᵀJ that keeps the system quasi-definite, a filter line
//!   search with second-order corrections. The transcriptions use it by default
//!   ([`Method`]).
//! - [`Settings`] (with a builder) and [`SolveResult`] (status, solution, multipliers, KKT
//!   residuals, per-iteration statistics) are separate types, as in Clarabel.
//!
//! ```
//! use dcm_nlp::{ProblemBuilder, Settings, Sqp, Status};
//! use dcm_nlp::residual;
//!
//! // minimise (x − 1)² + (y − 2)²  subject to  x + y ≤ 1
//! residual!(Distance, |v| [(v[0] - 1.0).powi(2) + (v[1] - 2.0).powi(2)]);
//! residual!(linear Sum, |v| [v[0] + v[1]]);
//! let mut b = ProblemBuilder::new();
//! let xy = b.add_free_variables("xy", 2, 0.0);
//! b.add_cost("distance", &xy.indices(), Distance);
//! b.add_constraint("sum", &xy.indices(), &[f64::NEG_INFINITY], &[1.0], Sum);
//! let problem = b.build().unwrap();
//! let result = Sqp::new(&problem, Settings::default()).solve();
//! assert_eq!(result.status, Status::Converged);
//! assert!((result.x[0] - 0.0).abs() < 1e-8 && (result.x[1] - 1.0).abs() < 1e-8);
//! ```

mod derivatives;
pub mod hock_schittkowski;
mod interior;
#[cfg(test)]
mod interior_tests;
mod problem;
mod qp;
pub mod scalar;
mod settings;
mod sqp;
#[cfg(test)]
mod tests;

pub use derivatives::{DerivativeMismatch, DerivativeTerm, check_derivatives};
pub use interior::InteriorPoint;
pub use problem::{NonFinite, Problem, ProblemBuilder, ProblemError, Residual, VarRange};
pub use scalar::Scalar;
pub use settings::{Convexification, Method, Settings, SettingsBuilder, SettingsError};
pub use sqp::{IterationStats, KktResiduals, SolveResult, Sqp, Status};

/// Defines a unit struct implementing [`Residual`] from an array of expressions in the local
/// variables: `residual!(Name, |x| [expr, …])`, or `residual!(linear Name, |x| [...])` for an
/// affine residual (its Hessian is skipped). Write `f64` constants on the right of operators
/// (`x[0] * 2.0`, `-x[0] + 1.0`).
#[macro_export]
macro_rules! residual {
    (linear $name:ident, |$x:ident| [$($e:expr),+ $(,)?]) => {
        $crate::residual!(@define $name, true, |$x| [$($e),+]);
    };
    ($name:ident, |$x:ident| [$($e:expr),+ $(,)?]) => {
        $crate::residual!(@define $name, false, |$x| [$($e),+]);
    };
    (@define $name:ident, $linear:expr, |$x:ident| [$($e:expr),+]) => {
        #[derive(Clone, Copy, Debug)]
        #[allow(missing_docs)]
        pub struct $name;
        impl $crate::Residual for $name {
            #[allow(unused_variables, clippy::all)]
            fn eval<T: $crate::Scalar>(&self, $x: &[T], out: &mut [T]) {
                let values = [$($e),+];
                out.copy_from_slice(&values);
            }
            fn is_linear(&self) -> bool {
                $linear
            }
        }
    };
}
