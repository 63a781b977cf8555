//! # dcm-nlp
//!
//! The NLP layer and its two solvers under every trajectory optimisation in dcm. It depends on
//! no other dcm crate: a [`Problem`] is variable sets, residual blocks and cost terms, whatever
//! they model.
//!
//! - [`ProblemBuilder`] assembles a problem from variable sets, constraint blocks and cost
//!   terms; each block is a [`Residual`] on a few local variables, written once for every
//!   [`crate::Scalar`], so its exact first and second derivatives come from dual numbers.
//!   [`Locals`] declares a block's variables as it is assembled, so the positions its residual
//!   reads and its Hessian pairs come from one declaration.
//! - Two methods solve it behind one [`Solver`] trait, both warm-startable from a primal point
//!   and multipliers ([`Solver::solve_from`]); [`solver_for`] picks the one the settings name.
//! - [`Sqp`]: exact Hessian of the Lagrangian; the step from the EQP on the predicted active
//!   set (one factorisation) where that is the QP's solution, otherwise from a Clarabel QP
//!   made convex (built once, updated in place; [`Sqp::rebind`] carries it to a problem of the
//!   same structure); a filter line search with second-order corrections, elastic mode for
//!   inconsistent linearisations.
//! - [`InteriorPoint`]: IPOPT's method, a barrier on the bounds,
//!   one sparse LDLᵀ (QDLDL, Clarabel's) of the primal-dual system per iteration, inertia
//!   correction with an augmentation ρJᵀJ that keeps the system quasi-definite, a filter line
//!   search with second-order corrections. The transcriptions use it by default
//!   ([`Method`]).
//! - [`Settings`] (with a builder: what both methods share, [`SqpSettings`] and
//!   [`InteriorPointSettings`] with IPOPT's names and defaults) and [`SolveResult`] (status,
//!   solution, multipliers, KKT residuals, per-iteration [`IterationStats`] with each method's
//!   own part) are separate types, as in Clarabel.
//! - [`check_derivatives`] tests a problem's derivatives against finite differences, as
//!   IPOPT's `derivative_test`; [`check_blocks`] does it block by block, the full local
//!   Hessian included, so a second derivative a block leaves out of its declared pairs shows.
//!
//! ```
//! use dcm_nlp::{InteriorPoint, ProblemBuilder, Settings, Solver, Sqp, Status};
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
//!
//! // The same problem by the interior point, warm-started from the SQP's solution.
//! let mut interior = InteriorPoint::new(&problem, Settings::default());
//! let warm = interior.solve_from(&result.x, Some(result.multipliers()));
//! assert_eq!(warm.status, Status::Converged);
//! assert!((warm.x[1] - 1.0).abs() < 1e-6);
//! ```

mod active_set;
mod derivatives;
pub mod hock_schittkowski;
mod interior;
#[cfg(test)]
mod interior_tests;
mod locals;
mod problem;
mod qp;
pub mod scalar;
mod settings;
mod solution;
mod solver;
mod sparse;
mod sqp;
#[cfg(test)]
mod tests;

pub use derivatives::{BlockCheck, DerivativeMismatch, DerivativeTerm, check_blocks, check_derivatives};
pub use interior::InteriorPoint;
pub use locals::{Locals, pairs_between, pairs_within};
pub use problem::{NonFinite, Problem, ProblemBuilder, ProblemError, Residual, VarRange};
pub use scalar::Scalar;
pub use settings::{
    Convexification, Globalisation, InteriorPointSettings, Method, Settings, SettingsBuilder, SettingsError,
    SqpSettings, TrustUpdate,
};
pub use solution::{
    InteriorPointIteration, IterationStats, KktResiduals, MethodIteration, Multipliers, SolveResult, SqpIteration,
    Status, StepSource,
};
pub use solver::{Solver, solver_for};
pub use sqp::{Sqp, SqpWorkspace};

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
