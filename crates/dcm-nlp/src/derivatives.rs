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

/// One block's derivatives against central finite differences of its own residual.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BlockCheck {
    /// The block's name.
    pub name: String,
    /// Whether it is a constraint block or a cost term.
    pub cost: bool,
    /// Largest relative error of its Jacobian (a cost term's: its gradient):
    /// |analytic − fd| / max(1, |analytic|, |fd|) over every entry.
    pub jacobian_error: f64,
    /// Largest relative error of its weighted Hessian Σ wᵢ∇²rᵢ over every pair of its local
    /// variables, declared or not: a pair the block leaves out, or a block declared linear
    /// that is not, shows here. 0 for a block with no second derivative at all.
    pub hessian_error: f64,
    /// Where the Jacobian's largest error is: (row of the block, position of the variable among
    /// the block's local variables).
    pub jacobian_worst: (usize, usize),
    /// Where the Hessian's largest error is: the pair of local variable positions.
    pub hessian_worst: (usize, usize),
}

fn relative_error(analytic: f64, finite_difference: f64) -> f64 {
    (analytic - finite_difference).abs() / 1f64.max(analytic.abs()).max(finite_difference.abs())
}

/// Every block of `problem` checked on its own at `x`: its Jacobian against central
/// differences of its values, and its weighted Hessian (weights `weights` on a constraint's
/// rows, 1 on a cost) against central differences of its exact gradient, over all pairs of its
/// local variables. Step `step`. Derivatives with respect to fixed variables (equal bounds) are
/// left out: neither solver uses them, and a fixed variable may sit where the residual is only
/// one-sidedly smooth (a contact angle fixed at a knot of the boundary spline).
pub fn check_blocks(problem: &Problem, x: &[f64], weights: &[f64], step: f64) -> Result<Vec<BlockCheck>, NonFinite> {
    let h = step;
    let mut out = Vec::new();
    for (block, row) in problem.blocks() {
        let local: Vec<f64> = block.vars().iter().map(|&v| x[v]).collect();
        let (n, rows) = (local.len(), block.rows());
        let (lower, upper) = problem.variable_bounds();
        let free: Vec<bool> = block.vars().iter().map(|&v| lower[v] != upper[v]).collect();
        let w: Vec<f64> = match row {
            Some(r) => weights[r..r + rows].to_vec(),
            None => vec![1.0],
        };
        let non_finite = |what| NonFinite { block: block.name().to_string(), what };
        let shifted = |j: usize, by: f64| {
            let mut y = local.clone();
            y[j] += by;
            y
        };
        // The exact Jacobian (dual numbers) at a point, row-major rows × n, and the values.
        let jacobian_at = |y: &[f64]| -> Result<(Vec<f64>, Vec<f64>), NonFinite> {
            let (mut values, mut jac) = (vec![0.0; rows], vec![0.0; rows * n]);
            block.jacobian(y, &mut values, &mut jac);
            if values.iter().chain(&jac).any(|v| !v.is_finite()) {
                return Err(non_finite("derivative"));
            }
            Ok((values, jac))
        };
        let (_, jac) = jacobian_at(&local)?;
        let mut jacobian_error = 0.0f64;
        let mut jacobian_worst = (0, 0);
        let (mut plus, mut minus) = (vec![0.0; rows], vec![0.0; rows]);
        for j in (0..n).filter(|&j| free[j]) {
            block.value(&shifted(j, h), &mut plus);
            block.value(&shifted(j, -h), &mut minus);
            if plus.iter().chain(&minus).any(|v| !v.is_finite()) {
                return Err(non_finite("value"));
            }
            for i in 0..rows {
                let error = relative_error(jac[i * n + j], (plus[i] - minus[i]) / (2.0 * h));
                if error > jacobian_error {
                    (jacobian_error, jacobian_worst) = (error, (i, j));
                }
            }
        }
        // The declared Hessian over the block's Hessian variables, spread over all n.
        let hv = block.hessian_vars();
        let mut declared = vec![0.0; hv.len() * hv.len()];
        if !block.is_linear() {
            block.weighted_hessian(&local, &w, &mut declared);
        }
        let mut analytic = vec![0.0; n * n];
        for (a, &va) in hv.iter().enumerate() {
            for (b, &vb) in hv.iter().enumerate() {
                analytic[va * n + vb] = declared[a * hv.len() + b];
            }
        }
        let weighted_gradient = |y: &[f64]| -> Result<Vec<f64>, NonFinite> {
            let (_, jac) = jacobian_at(y)?;
            Ok((0..n).map(|a| (0..rows).map(|i| w[i] * jac[i * n + a]).sum()).collect())
        };
        let mut hessian_error = 0.0f64;
        let mut hessian_worst = (0, 0);
        for b in (0..n).filter(|&b| free[b]) {
            let (gp, gm) = (weighted_gradient(&shifted(b, h))?, weighted_gradient(&shifted(b, -h))?);
            for a in (0..n).filter(|&a| free[a]) {
                let error = relative_error(analytic[a * n + b], (gp[a] - gm[a]) / (2.0 * h));
                if error > hessian_error {
                    (hessian_error, hessian_worst) = (error, (a.min(b), a.max(b)));
                }
            }
        }
        out.push(BlockCheck {
            name: block.name().to_string(),
            cost: row.is_none(),
            jacobian_error,
            hessian_error,
            jacobian_worst,
            hessian_worst,
        });
    }
    Ok(out)
}
