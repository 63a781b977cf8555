//! The QP of one SQP step in Clarabel's form, built once per problem and updated in place.
//!
//! ```text
//! minimise ½ dᵀ H d + gᵀ d (+ ν Σ slacks in elastic mode)
//! s.t.     J_E d (+ p − n)  = c_E − c            (zero cone)
//!          J_I d (− s_u)    ≤ c_U − c            (non-negative cone, rows with a finite upper bound)
//!         −J_I d (− s_l)    ≤ c − c_L            (rows with a finite lower bound)
//!          d ≤ x_U − x,  −d ≤ x − x_L            (finite variable bounds)
//!          slacks ≥ 0                            (elastic mode)
//! ```

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::problem::Problem;

/// Where an entry of A takes its value from.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// `sign ×` the Jacobian nonzero of that index.
    Jacobian(usize, f64),
    /// A constant.
    Constant(f64),
}

/// Row kinds of the QP, in order.
pub(crate) struct Layout {
    pub n: usize,
    pub eq_rows: Vec<usize>,
    /// Variables with equal bounds: one equality row each instead of two inequalities.
    pub fixed_vars: Vec<usize>,
    pub up_rows: Vec<usize>,
    pub lo_rows: Vec<usize>,
    pub ub_vars: Vec<usize>,
    pub lb_vars: Vec<usize>,
    /// Number of slack columns in elastic mode.
    pub slacks: usize,
}

impl Layout {
    pub fn new(problem: &Problem, elastic: bool) -> Self {
        let (lo, hi) = problem.constraint_bounds();
        let (xl, xu) = problem.variable_bounds();
        let mut eq_rows = Vec::new();
        let mut up_rows = Vec::new();
        let mut lo_rows = Vec::new();
        for i in 0..lo.len() {
            if lo[i] == hi[i] {
                eq_rows.push(i);
            } else {
                if hi[i].is_finite() {
                    up_rows.push(i);
                }
                if lo[i].is_finite() {
                    lo_rows.push(i);
                }
            }
        }
        let fixed_vars = (0..xu.len()).filter(|&j| xl[j] == xu[j]).collect();
        let ub_vars = (0..xu.len()).filter(|&j| xu[j].is_finite() && xl[j] != xu[j]).collect();
        let lb_vars = (0..xl.len()).filter(|&j| xl[j].is_finite() && xl[j] != xu[j]).collect();
        let slacks = if elastic { 2 * eq_rows.len() + up_rows.len() + lo_rows.len() } else { 0 };
        Self { n: problem.num_variables(), eq_rows, fixed_vars, up_rows, lo_rows, ub_vars, lb_vars, slacks }
    }

    pub fn columns(&self) -> usize {
        self.n + self.slacks
    }

    /// Rows in the zero cone: equality constraints, then fixed variables.
    pub fn equalities(&self) -> usize {
        self.eq_rows.len() + self.fixed_vars.len()
    }

    pub fn rows(&self) -> usize {
        self.equalities()
            + self.up_rows.len()
            + self.lo_rows.len()
            + self.ub_vars.len()
            + self.lb_vars.len()
            + self.slacks
    }
}

/// QP data and its Clarabel solver, created on first use and updated in place afterwards.
pub(crate) struct StepQp {
    pub layout: Layout,
    a: CscMatrix<f64>,
    a_sources: Vec<Source>,
    p: CscMatrix<f64>,
    /// For each Hessian nonzero (pattern order), its index in `p`'s values.
    pub q: Vec<f64>,
    pub b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// Number of Clarabel solvers built (1 when updating in place works).
    pub builds: usize,
}

/// The outcome of one QP solve.
pub(crate) struct QpOutcome {
    pub status: SolverStatus,
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub iterations: u32,
}

fn csc_from_triplets<S: Copy>(rows: usize, cols: usize, mut t: Vec<(usize, usize, S)>) -> (CscMatrix<f64>, Vec<S>) {
    t.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; cols + 1];
    for &(_, c, _) in &t {
        colptr[c + 1] += 1;
    }
    for c in 0..cols {
        colptr[c + 1] += colptr[c];
    }
    let rowval = t.iter().map(|&(r, _, _)| r).collect();
    let sources = t.iter().map(|&(_, _, s)| s).collect();
    let nnz = t.len();
    (CscMatrix::new(rows, cols, colptr, rowval, vec![0.0; nnz]), sources)
}

impl StepQp {
    pub fn new(problem: &Problem, elastic: bool, tolerance: f64, max_iterations: u32) -> Result<Self, String> {
        let layout = Layout::new(problem, elastic);
        let (n, cols) = (layout.n, layout.columns());
        // Jacobian nonzeros by constraint row.
        let mut by_row: Vec<Vec<(usize, usize)>> = vec![Vec::new(); problem.num_constraints()];
        for (k, (&r, &c)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
            by_row[r].push((c, k));
        }
        let mut t: Vec<(usize, usize, Source)> = Vec::new();
        let mut row = 0;
        let mut slack = n;
        for &i in &layout.eq_rows {
            t.extend(by_row[i].iter().map(|&(c, k)| (row, c, Source::Jacobian(k, 1.0))));
            if elastic {
                t.push((row, slack, Source::Constant(1.0)));
                t.push((row, slack + 1, Source::Constant(-1.0)));
                slack += 2;
            }
            row += 1;
        }
        for &j in &layout.fixed_vars {
            t.push((row, j, Source::Constant(1.0)));
            row += 1;
        }
        for &i in &layout.up_rows {
            t.extend(by_row[i].iter().map(|&(c, k)| (row, c, Source::Jacobian(k, 1.0))));
            if elastic {
                t.push((row, slack, Source::Constant(-1.0)));
                slack += 1;
            }
            row += 1;
        }
        for &i in &layout.lo_rows {
            t.extend(by_row[i].iter().map(|&(c, k)| (row, c, Source::Jacobian(k, -1.0))));
            if elastic {
                t.push((row, slack, Source::Constant(-1.0)));
                slack += 1;
            }
            row += 1;
        }
        for &j in &layout.ub_vars {
            t.push((row, j, Source::Constant(1.0)));
            row += 1;
        }
        for &j in &layout.lb_vars {
            t.push((row, j, Source::Constant(-1.0)));
            row += 1;
        }
        for s in n..cols {
            t.push((row, s, Source::Constant(-1.0)));
            row += 1;
        }
        let (a, a_sources) = csc_from_triplets(layout.rows(), cols, t);
        // P: the Hessian pattern (already upper triangular, column-major order) padded with
        // empty slack columns.
        let mut colptr = vec![0usize; cols + 1];
        for &c in &problem.hess_cols {
            colptr[c + 1] += 1;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        let p = CscMatrix::new(cols, cols, colptr, problem.hess_rows.clone(), vec![0.0; problem.hess_rows.len()]);
        let mut cones = Vec::new();
        if layout.equalities() > 0 {
            cones.push(SupportedConeT::ZeroConeT(layout.equalities()));
        }
        let nonneg = layout.rows() - layout.equalities();
        if nonneg > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(nonneg));
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .tol_gap_abs(tolerance)
            .tol_gap_rel(tolerance)
            .tol_feas(tolerance)
            .tol_ktratio(tolerance.max(1e-10))
            .max_iter(max_iterations)
            .build()
            .map_err(|e| format!("QP settings: {e}"))?;
        Ok(Self {
            q: vec![0.0; cols],
            b: vec![0.0; layout.rows()],
            layout,
            a,
            a_sources,
            p,
            cones,
            settings,
            solver: None,
            builds: 0,
        })
    }

    /// Fills A from the Jacobian's nonzeros.
    pub fn set_jacobian(&mut self, jacobian: &[f64]) {
        for (v, s) in self.a.nzval.iter_mut().zip(&self.a_sources) {
            *v = match *s {
                Source::Jacobian(k, sign) => sign * jacobian[k],
                Source::Constant(c) => c,
            };
        }
    }

    /// The Hessian values in pattern order (length = Hessian nonzeros).
    pub fn hessian_mut(&mut self) -> &mut [f64] {
        &mut self.p.nzval
    }

    /// The Hessian values as last written.
    pub fn hessian_values(&self) -> &[f64] {
        &self.p.nzval
    }

    /// Fills q and b for the point with objective gradient `g`, constraint values `c`
    /// (`c_offset` replaces them in a second-order correction) and variables `x`.
    pub fn set_point(&mut self, problem: &Problem, g: &[f64], c: &[f64], x: &[f64], elastic_weight: f64) {
        let (lo, hi) = problem.constraint_bounds();
        let (xl, xu) = problem.variable_bounds();
        let l = &self.layout;
        self.q[..l.n].copy_from_slice(g);
        self.q[l.n..].iter_mut().for_each(|v| *v = elastic_weight);
        let mut row = 0;
        for &i in &l.eq_rows {
            self.b[row] = lo[i] - c[i];
            row += 1;
        }
        for &j in &l.fixed_vars {
            self.b[row] = xl[j] - x[j];
            row += 1;
        }
        for &i in &l.up_rows {
            self.b[row] = hi[i] - c[i];
            row += 1;
        }
        for &i in &l.lo_rows {
            self.b[row] = c[i] - lo[i];
            row += 1;
        }
        for &j in &l.ub_vars {
            self.b[row] = xu[j] - x[j];
            row += 1;
        }
        for &j in &l.lb_vars {
            self.b[row] = x[j] - xl[j];
            row += 1;
        }
        for v in &mut self.b[row..] {
            *v = 0.0;
        }
    }

    /// Solves with the current data: builds the Clarabel solver the first time, updates it in
    /// place afterwards.
    pub fn solve(&mut self) -> Result<QpOutcome, String> {
        match self.solver.as_mut() {
            Some(solver) => {
                solver
                    .update_data(&self.p.nzval, &self.q, &self.a.nzval, &self.b)
                    .map_err(|e| format!("QP update: {e}"))?;
            }
            None => {
                let solver = DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &self.cones, self.settings.clone())
                    .map_err(|e| format!("QP setup: {e}"))?;
                self.solver = Some(solver);
                self.builds += 1;
            }
        }
        let solver = self.solver.as_mut().ok_or("QP solver missing")?;
        solver.solve();
        let s = &solver.solution;
        Ok(QpOutcome { status: s.status, x: s.x.clone(), z: s.z.clone(), iterations: s.iterations })
    }

    /// Splits the QP duals into constraint multipliers λ (per constraint row) and bound
    /// multipliers ζ (per variable), with the convention ∇f + Jᵀλ + ζ = 0.
    pub fn multipliers(&self, z: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
        let l = &self.layout;
        let mut lambda = vec![0.0; m];
        let mut zeta = vec![0.0; l.n];
        let mut row = 0;
        for &i in &l.eq_rows {
            lambda[i] = z[row];
            row += 1;
        }
        for &j in &l.fixed_vars {
            zeta[j] = z[row];
            row += 1;
        }
        for &i in &l.up_rows {
            lambda[i] += z[row];
            row += 1;
        }
        for &i in &l.lo_rows {
            lambda[i] -= z[row];
            row += 1;
        }
        for &j in &l.ub_vars {
            zeta[j] += z[row];
            row += 1;
        }
        for &j in &l.lb_vars {
            zeta[j] -= z[row];
            row += 1;
        }
        (lambda, zeta)
    }
}
