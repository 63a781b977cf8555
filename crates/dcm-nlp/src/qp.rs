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
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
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

/// What a term of the augmentation belongs to.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Member {
    Row(usize),
    Variable(usize),
}

/// One row of the QP (before the elastic slacks' own rows), in the layout's order.
#[derive(Clone, Copy, Debug)]
pub(crate) enum QpRow {
    /// Equality constraint row `i`: `J_i d = lo_i − c_i`.
    Equality(usize),
    /// Fixed variable `j`: `d_j = x_lo − x_j`.
    Fixed(usize),
    /// Upper side of constraint row `i`: `J_i d ≤ hi_i − c_i`.
    Upper(usize),
    /// Lower side of constraint row `i`: `−J_i d ≤ c_i − lo_i`.
    Lower(usize),
    /// Upper bound of variable `j`.
    VariableUpper(usize),
    /// Lower bound of variable `j`.
    VariableLower(usize),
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

    /// The rows in order — the single source of the row order for A, b and the duals.
    pub fn qp_rows(&self) -> impl Iterator<Item = QpRow> + '_ {
        self.eq_rows
            .iter()
            .map(|&i| QpRow::Equality(i))
            .chain(self.fixed_vars.iter().map(|&j| QpRow::Fixed(j)))
            .chain(self.up_rows.iter().map(|&i| QpRow::Upper(i)))
            .chain(self.lo_rows.iter().map(|&i| QpRow::Lower(i)))
            .chain(self.ub_vars.iter().map(|&j| QpRow::VariableUpper(j)))
            .chain(self.lb_vars.iter().map(|&j| QpRow::VariableLower(j)))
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
    /// The Hessian of the Lagrangian in the problem's pattern order, as the SQP wrote it.
    hess: Vec<f64>,
    /// For each Hessian nonzero, its index in `p`'s values.
    hess_to_p: Vec<usize>,
    /// For the augmentation ρ·JᵀJ: per term, the `p` index, the two Jacobian nonzeros (or
    /// `usize::MAX` for a variable's unit row) and which row or variable it belongs to.
    jtj: Vec<(usize, usize, usize, Member)>,
    /// The augmentation in the data last composed.
    rho: f64,
    /// Rows and variables in the augmentation last composed.
    augmented_rows: Vec<bool>,
    /// The equality rows whose pairs are in P's pattern: those the augmentation can act on.
    augmentable_rows: Vec<bool>,
    augmented_vars: Vec<bool>,
    /// Jacobian nonzeros by constraint row: (column, nonzero index).
    by_row: Vec<Vec<(usize, usize)>>,
    /// For each variable, the index of its diagonal entry in `p`.
    p_diagonal: Vec<usize>,
    pub q: Vec<f64>,
    pub b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// P's symbolic LDLᵀ for the convexity checks, made on the first, and every index of P's
    /// values (what those checks update).
    p_factor: Option<QDLDLFactorisation<f64>>,
    p_entries: Vec<usize>,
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

/// The pattern of P: the Hessian's, joined (when augmented) by that of J_Eᵀ J_E, with where
/// each source lands.
struct HessianLayout {
    p: CscMatrix<f64>,
    hess_to_p: Vec<usize>,
    jtj: Vec<(usize, usize, usize, Member)>,
    p_diagonal: Vec<usize>,
}

/// A = the linearised constraints, one QP row per [`QpRow`], then the elastic slacks' own
/// nonnegativity rows.
fn constraint_matrix(layout: &Layout, by_row: &[Vec<(usize, usize)>], elastic: bool) -> (CscMatrix<f64>, Vec<Source>) {
    let (n, cols) = (layout.n, layout.columns());
    let mut t: Vec<(usize, usize, Source)> = Vec::new();
    let mut row = 0;
    let mut slack = n;
    for kind in layout.qp_rows() {
        match kind {
            QpRow::Equality(i) => {
                t.extend(by_row[i].iter().map(|&(c, k)| (row, c, Source::Jacobian(k, 1.0))));
                if elastic {
                    t.push((row, slack, Source::Constant(1.0)));
                    t.push((row, slack + 1, Source::Constant(-1.0)));
                    slack += 2;
                }
            }
            QpRow::Upper(i) | QpRow::Lower(i) => {
                let sign = if matches!(kind, QpRow::Upper(_)) { 1.0 } else { -1.0 };
                t.extend(by_row[i].iter().map(|&(c, k)| (row, c, Source::Jacobian(k, sign))));
                if elastic {
                    t.push((row, slack, Source::Constant(-1.0)));
                    slack += 1;
                }
            }
            QpRow::Fixed(j) | QpRow::VariableUpper(j) => t.push((row, j, Source::Constant(1.0))),
            QpRow::VariableLower(j) => t.push((row, j, Source::Constant(-1.0))),
        }
        row += 1;
    }
    for s in n..cols {
        t.push((row, s, Source::Constant(-1.0)));
        row += 1;
    }
    csc_from_triplets(layout.rows(), cols, t)
}

/// P: the Hessian pattern, joined (when `augmented`) by the pattern of J_Eᵀ J_E over the
/// equality rows and the fixed variables, upper triangular, column-major, padded with empty
/// slack columns.
fn hessian_layout(
    problem: &Problem,
    layout: &Layout,
    by_row: &[Vec<(usize, usize)>],
    augmentable_rows: Option<&[bool]>,
) -> HessianLayout {
    let cols = layout.columns();
    // Every source's (column, row): the Hessian's nonzeros first, then the augmentation's.
    let mut entries: Vec<(usize, usize)> =
        problem.hess_rows.iter().zip(&problem.hess_cols).map(|(&r, &c)| (c, r)).collect();
    let hessian_entries = entries.len();
    // Terms of the augmentation: per augmentable equality row, every pair of its Jacobian
    // nonzeros; per variable, its diagonal. (Inequality rows stay out of the pattern: every
    // pair they added would make the KKT system denser.) Which rows and variables take part
    // is decided per composition.
    let mut jtj_terms: Vec<(usize, usize, Member)> = Vec::new();
    if let Some(augmentable) = augmentable_rows {
        for &i in layout.eq_rows.iter().filter(|&&i| augmentable[i]) {
            let row = &by_row[i];
            for &(c1, k1) in row {
                for &(c2, k2) in row {
                    if c1 <= c2 {
                        entries.push((c2, c1));
                        jtj_terms.push((k1, k2, Member::Row(i)));
                    }
                }
            }
        }
        for j in 0..layout.n {
            entries.push((j, j));
            jtj_terms.push((usize::MAX, usize::MAX, Member::Variable(j)));
        }
    }
    // The pattern by columns (a counting sort: the Gram pairs of a transcription number in
    // the hundred thousands), each column's rows sorted and merged; where each entry lands.
    let mut start = vec![0usize; cols + 1];
    for &(c, _) in &entries {
        start[c + 1] += 1;
    }
    for c in 0..cols {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut by_column = vec![0usize; entries.len()];
    for (e, &(c, _)) in entries.iter().enumerate() {
        by_column[next[c]] = e;
        next[c] += 1;
    }
    let mut colptr = vec![0usize; cols + 1];
    let mut rowval = Vec::new();
    let mut position = vec![0usize; entries.len()];
    let mut p_diagonal = vec![usize::MAX; layout.n];
    for c in 0..cols {
        let column = &mut by_column[start[c]..start[c + 1]];
        column.sort_unstable_by_key(|&e| entries[e].1);
        let mut last = None;
        for &e in column.iter() {
            let r = entries[e].1;
            if last != Some(r) {
                rowval.push(r);
                last = Some(r);
                if r == c && c < layout.n {
                    p_diagonal[c] = rowval.len() - 1;
                }
            }
            position[e] = rowval.len() - 1;
        }
        colptr[c + 1] = rowval.len();
    }
    let nonzeros = rowval.len();
    HessianLayout {
        hess_to_p: position[..hessian_entries].to_vec(),
        jtj: jtj_terms
            .into_iter()
            .enumerate()
            .map(|(t, (k1, k2, member))| (position[hessian_entries + t], k1, k2, member))
            .collect(),
        p_diagonal,
        p: CscMatrix::new(cols, cols, colptr, rowval, vec![0.0; nonzeros]),
    }
}

impl StepQp {
    /// The QP of `problem` (`elastic`: its Sℓ1QP form), with Clarabel's tolerance, iteration
    /// limit and refinement. `augmentation_entries`: P's pattern holds the augmentation's
    /// pairs over the equality rows with at most this many Jacobian entries (`None`: no
    /// augmentation at all).
    pub fn new(
        problem: &Problem,
        elastic: bool,
        augmentation_entries: Option<usize>,
        tolerance: f64,
        max_iterations: u32,
        refinement: bool,
    ) -> Result<Self, String> {
        let layout = Layout::new(problem, elastic);
        let cols = layout.columns();
        // Jacobian nonzeros by constraint row.
        let mut by_row: Vec<Vec<(usize, usize)>> = vec![Vec::new(); problem.num_constraints()];
        for (k, (&r, &c)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
            by_row[r].push((c, k));
        }
        let (a, a_sources) = constraint_matrix(&layout, &by_row, elastic);
        let mut augmentable_rows = vec![false; problem.num_constraints()];
        if let Some(most) = augmentation_entries {
            layout.eq_rows.iter().filter(|&&i| by_row[i].len() <= most).for_each(|&i| augmentable_rows[i] = true);
        }
        let HessianLayout { p, hess_to_p, jtj, p_diagonal } =
            hessian_layout(problem, &layout, &by_row, augmentation_entries.map(|_| augmentable_rows.as_slice()));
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
            .iterative_refinement_enable(refinement)
            .build()
            .map_err(|e| format!("QP settings: {e}"))?;
        Ok(Self {
            q: vec![0.0; cols],
            b: vec![0.0; layout.rows()],
            layout,
            a,
            a_sources,
            hess: vec![0.0; problem.hess_rows.len()],
            hess_to_p,
            jtj,
            rho: 0.0,
            augmented_rows: vec![false; problem.num_constraints()],
            augmentable_rows,
            augmented_vars: vec![false; problem.num_variables()],
            by_row,
            p_diagonal,
            p_entries: (0..p.nzval.len()).collect(),
            p_factor: None,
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

    /// The Hessian values in the problem's pattern order (length = Hessian nonzeros).
    pub fn hessian_mut(&mut self) -> &mut [f64] {
        &mut self.hess
    }

    /// The Hessian values as last written.
    pub fn hessian_values(&self) -> &[f64] {
        &self.hess
    }

    /// A as last filled (QP rows × columns, the elastic slacks' columns and rows last).
    pub fn constraint_matrix(&self) -> &CscMatrix<f64> {
        &self.a
    }

    /// The constraint rows the augmentation can act on: the equalities whose pairs are in P's
    /// pattern.
    pub fn augmentable_rows(&self) -> &[bool] {
        &self.augmentable_rows
    }

    /// Composes the QP's P from the Hessian, the shift δ·I and, with `rho > 0`, the
    /// augmentation ρ·Σ J_iᵀ J_i over the rows `rows` marks (and ρ·e_jᵀ e_j over the variables
    /// `vars` marks). On the part of the QP's feasible set where those rows and variables stay
    /// at their bounds the augmentation is constant, so the step is that of the un-augmented
    /// QP; it makes P positive definite when H + δ·I is positive definite on the null space of
    /// those rows (Finsler's lemma).
    pub fn compose(&mut self, rho: f64, delta: f64, jacobian: &[f64], rows: &[bool], vars: &[bool]) {
        self.p.nzval.iter_mut().for_each(|v| *v = 0.0);
        for (h, &at) in self.hess.iter().zip(&self.hess_to_p) {
            self.p.nzval[at] += h;
        }
        for &at in &self.p_diagonal {
            self.p.nzval[at] += delta;
        }
        self.rho = if self.jtj.is_empty() { 0.0 } else { rho };
        // A row outside P's pattern cannot take part (its pairs have nowhere to go).
        let rho = self.rho;
        self.augmented_rows
            .iter_mut()
            .zip(rows)
            .zip(&self.augmentable_rows)
            .for_each(|((a, r), in_pattern)| *a = *r && *in_pattern && rho > 0.0);
        self.augmented_vars.iter_mut().zip(vars).for_each(|(a, v)| *a = *v && self.rho > 0.0);
        if self.rho > 0.0 {
            for &(at, k1, k2, member) in &self.jtj {
                let v = match member {
                    Member::Row(i) if self.augmented_rows[i] => jacobian[k1] * jacobian[k2],
                    Member::Variable(j) if self.augmented_vars[j] => 1.0,
                    _ => continue,
                };
                self.p.nzval[at] += self.rho * v;
            }
        }
    }

    /// Whether the P last composed is positive definite: an LDLᵀ factorisation (QDLDL, no
    /// regularisation) succeeds with only positive pivots. P's pattern never changes, so its
    /// AMD order and symbolic factorisation are made once and only the values refactorised
    /// (the search for ρ and δ checks up to dozens of P per iteration).
    pub fn is_positive_definite(&mut self) -> bool {
        if self.p_factor.is_none() {
            let settings = QDLDLSettingsBuilder::<f64>::default().regularize_enable(false).logical(true).build();
            let Ok(settings) = settings else { return false };
            let Ok(f) = QDLDLFactorisation::new(&self.p, Some(settings)) else { return false };
            self.p_factor = Some(f);
        }
        let (f, entries) = (self.p_factor.as_mut().expect("built above"), &self.p_entries);
        f.update_values(entries, &self.p.nzval);
        f.refactor().is_ok() && f.positive_inertia() == self.p.n && f.D.iter().all(|d| *d > 0.0 && d.is_finite())
    }

    /// Fills q and b for the point with objective gradient `g`, constraint values `c` (the
    /// second-order correction passes re-linearised ones) and variables `x`.
    pub fn set_point(&mut self, problem: &Problem, g: &[f64], c: &[f64], x: &[f64], elastic_weight: f64) {
        let (lo, hi) = problem.constraint_bounds();
        let (xl, xu) = problem.variable_bounds();
        let l = &self.layout;
        self.q[..l.n].copy_from_slice(g);
        self.q[l.n..].iter_mut().for_each(|v| *v = elastic_weight);
        let mut row = 0;
        for kind in l.qp_rows() {
            self.b[row] = match kind {
                QpRow::Equality(i) => lo[i] - c[i],
                QpRow::Fixed(j) => xl[j] - x[j],
                QpRow::Upper(i) => hi[i] - c[i],
                QpRow::Lower(i) => c[i] - lo[i],
                QpRow::VariableUpper(j) => xu[j] - x[j],
                QpRow::VariableLower(j) => x[j] - xl[j],
            };
            row += 1;
        }
        for v in &mut self.b[row..] {
            *v = 0.0;
        }
    }

    /// Clarabel's tolerance on the duality gap and feasibility from the next solve on, the
    /// solver updated in place.
    pub fn set_tolerance(&mut self, tolerance: f64) -> Result<(), String> {
        if self.settings.tol_feas == tolerance {
            return Ok(());
        }
        let s = &mut self.settings;
        (s.tol_gap_abs, s.tol_gap_rel, s.tol_feas, s.tol_ktratio) =
            (tolerance, tolerance, tolerance, tolerance.max(1e-10));
        if let Some(solver) = self.solver.as_mut() {
            solver.update_settings(self.settings.clone()).map_err(|e| format!("QP settings: {e}"))?;
        }
        Ok(())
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
    /// multipliers ζ (per variable), with the convention ∇f + Jᵀλ + ζ = 0. With an
    /// augmentation, its gradient ρ·Jᵢᵀ(Jᵢ d) (and ρ·d_j) is part of them: `d` is the step and
    /// `jacobian` the values the QP was built with.
    pub fn multipliers(&self, z: &[f64], m: usize, d: &[f64], jacobian: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut lambda, mut zeta) = self.split_duals(z, m);
        if self.rho > 0.0 {
            for (i, entries) in self.by_row.iter().enumerate() {
                if self.augmented_rows[i] {
                    let jd: f64 = entries.iter().map(|&(c, k)| jacobian[k] * d[c]).sum();
                    lambda[i] += self.rho * jd;
                }
            }
            for j in 0..self.layout.n {
                if self.augmented_vars[j] {
                    zeta[j] += self.rho * d[j];
                }
            }
        }
        (lambda, zeta)
    }

    /// The QP duals as constraint multipliers λ and bound multipliers ζ, as they stand (no
    /// augmentation to account for: the active-set step's duals).
    pub fn split_duals(&self, z: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
        let l = &self.layout;
        let mut lambda = vec![0.0; m];
        let mut zeta = vec![0.0; l.n];
        for (row, kind) in l.qp_rows().enumerate() {
            match kind {
                QpRow::Equality(i) | QpRow::Upper(i) => lambda[i] += z[row],
                QpRow::Lower(i) => lambda[i] -= z[row],
                QpRow::Fixed(j) | QpRow::VariableUpper(j) => zeta[j] += z[row],
                QpRow::VariableLower(j) => zeta[j] -= z[row],
            }
        }
        (lambda, zeta)
    }
}
