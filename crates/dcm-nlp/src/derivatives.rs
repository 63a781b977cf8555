//! A derivative test in the manner of IPOPT's `derivative_test`: a problem's objective gradient,
//! constraint Jacobian and declared Hessian pairs of the Lagrangian against central finite
//! differences at a point. A block whose residual declares the wrong sparsity, or a Hessian pair
//! left out, shows up as a mismatch.

use crate::problem::{NonFinite, Problem};

/// Which derivative an entry belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DerivativeTerm {
    /// ∂f/∂x_col (row 0).
    Gradient,
    /// ∂c_row/∂x_col.
    Jacobian,
    /// ∂²L/∂x_row∂x_col, L = f + wᵀc.
    Hessian,
}

/// One entry whose derivative disagrees with central finite differences.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DerivativeMismatch {
    /// The derivative it belongs to.
    pub term: DerivativeTerm,
    /// Row (constraint, or Hessian row; 0 for the gradient).
    pub row: usize,
    /// Column (variable).
    pub col: usize,
    /// The problem's own value (from dual numbers).
    pub analytic: f64,
    /// The central finite difference.
    pub finite_difference: f64,
}

/// The entries of the objective gradient, the constraint Jacobian and the Lagrangian's Hessian
/// (weights `weights` on the constraints, 1 on the objective) at `x` that differ from central
/// differences of step `step` by more than `tolerance × (1 + |analytic|)`. The Hessian is
/// checked on its declared pairs, by differences of the gradient of the Lagrangian.
pub fn check_derivatives(
    problem: &Problem,
    x: &[f64],
    weights: &[f64],
    step: f64,
    tolerance: f64,
) -> Result<Vec<DerivativeMismatch>, NonFinite> {
    let (n, m, h) = (problem.num_variables(), problem.num_constraints(), step);
    let mut out = Vec::new();
    let mut judge = |term, row, col, analytic: f64, finite_difference: f64| {
        if (finite_difference - analytic).abs() > tolerance * (1.0 + analytic.abs()) {
            out.push(DerivativeMismatch { term, row, col, analytic, finite_difference });
        }
    };
    let shifted = |col: usize, by: f64| {
        let mut y = x.to_vec();
        y[col] += by;
        y
    };
    let mut gradient = vec![0.0; n];
    problem.objective_gradient(x, &mut gradient)?;
    for (j, &g) in gradient.iter().enumerate() {
        let fd = (problem.objective(&shifted(j, h))? - problem.objective(&shifted(j, -h))?) / (2.0 * h);
        judge(DerivativeTerm::Gradient, 0, j, g, fd);
    }
    let mut values = vec![0.0; m];
    let mut jacobian = vec![0.0; problem.jacobian_nonzeros()];
    problem.constraint_jacobian(x, &mut values, &mut jacobian)?;
    let (plus, minus) = (&mut vec![0.0; m], &mut vec![0.0; m]);
    for (k, (&r, &col)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
        problem.constraints(&shifted(col, h), plus)?;
        problem.constraints(&shifted(col, -h), minus)?;
        judge(DerivativeTerm::Jacobian, r, col, jacobian[k], (plus[r] - minus[r]) / (2.0 * h));
    }
    let lagrangian_gradient = |y: &[f64]| -> Result<Vec<f64>, NonFinite> {
        let mut g = vec![0.0; n];
        problem.objective_gradient(y, &mut g)?;
        let (mut c, mut jac) = (vec![0.0; m], vec![0.0; problem.jacobian_nonzeros()]);
        problem.constraint_jacobian(y, &mut c, &mut jac)?;
        for (k, (&r, &col)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
            g[col] += weights[r] * jac[k];
        }
        Ok(g)
    };
    let mut hessian = vec![0.0; problem.hessian_nonzeros()];
    problem.lagrangian_hessian(x, 1.0, weights, &mut hessian)?;
    for (k, (&r, &col)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
        let fd = (lagrangian_gradient(&shifted(col, h))?[r] - lagrangian_gradient(&shifted(col, -h))?[r]) / (2.0 * h);
        judge(DerivativeTerm::Hessian, r, col, hessian[k], fd);
    }
    Ok(out)
}
