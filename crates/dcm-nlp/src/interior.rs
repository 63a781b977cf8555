//! A primal-dual interior-point solver for the same [`Problem`]: the method of IPOPT (Wächter &
//! Biegler 2006) — a logarithmic barrier on the bounds, Newton steps on the primal-dual
//! equations from one sparse LDLᵀ factorisation per iteration (QDLDL, the factorisation under
//! Clarabel), inertia correction, fraction-to-the-boundary, a filter line search with
//! second-order corrections, and the monotone barrier update.
//!
//! Inequality rows get a slack (`c(x) − s = 0`, `c_L ≤ s ≤ c_U`); fixed variables are left out
//! of the Newton system. The objective and each constraint row are scaled so their gradients at
//! the start are at most 100 (IPOPT's gradient-based scaling); the residuals it reports and the
//! multipliers it returns are those of the problem as given.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};

use super::problem::{NonFinite, Problem};
use super::settings::Settings;
use super::sqp::{IterationStats, KktResiduals, SolveResult, Status};

// IPOPT's defaults (Wächter & Biegler 2006, Table 1, and the implementation's options).
const BOUND_PUSH: f64 = 1e-2;
const MU_INIT: f64 = 0.1;
const KAPPA_EPSILON: f64 = 10.0;
const KAPPA_MU: f64 = 0.2;
const THETA_MU: f64 = 1.5;
const TAU_MIN: f64 = 0.99;
const KAPPA_SIGMA: f64 = 1e10;
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_PHI: f64 = 1e-8;
const DELTA_SWITCH: f64 = 1.0;
const S_THETA: f64 = 1.1;
const S_PHI: f64 = 2.3;
const ETA_PHI: f64 = 1e-8;
const GAMMA_ALPHA: f64 = 0.05;
const MAX_SOC: usize = 4;
const KAPPA_SOC: f64 = 0.99;
const S_MAX: f64 = 100.0;
const GRADIENT_SCALE_MAX: f64 = 100.0;
const MULTIPLIER_INIT_MAX: f64 = 1e3;
const ACCEPTABLE_ITERATIONS: usize = 15;
const RHO_MAX: f64 = 1e4;
const RHO_MIN: f64 = 1e-4;
const THETA_GROWTH: f64 = 4.0;
const RESTORATION_ITERATIONS: usize = 50;
const RESTORATION_PROXIMITY: f64 = 100.0;

/// Where an entry of the KKT matrix takes its value from.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// The Lagrangian Hessian's nonzero `k`.
    Hessian(usize),
    /// The Jacobian nonzero `k`, times its row's scale.
    Jacobian(usize, usize),
    /// −1: the slack's column in its row.
    Slack,
    /// The diagonal of primal `j`: Σ_j + δ_w.
    PrimalDiagonal(usize),
    /// The diagonal of row `i`: −δ_c.
    RowDiagonal,
    /// A term of the augmentation ρ·JᵀJ: the product of two entries of row `row`.
    Gram(RowEntry, RowEntry, usize),
}

/// An entry of a row of the (scaled) Jacobian over the primals.
#[derive(Clone, Copy, Debug)]
enum RowEntry {
    /// Jacobian nonzero `k`.
    Jacobian(usize),
    /// The slack's −1.
    Slack,
}

/// What is added to the Newton system to make it quasi-definite: δ_w on the primal diagonal,
/// −δ_c on the rows', and the augmentation ρJᵀJ.
#[derive(Clone, Copy, Debug)]
struct Shift {
    delta_w: f64,
    delta_c: f64,
    rho: f64,
}

/// The primal unknowns of the Newton system: free problem variables, then slacks.
struct Unknowns {
    /// Problem variable of each free primal.
    variables: Vec<usize>,
    /// Constraint row of each slack.
    slack_rows: Vec<usize>,
    /// Per constraint row, its slack's primal index (inequality rows).
    slack_of_row: Vec<Option<usize>>,
    /// Per problem variable, its primal index (not fixed).
    primal_of_variable: Vec<Option<usize>>,
}

impl Unknowns {
    fn count(&self) -> usize {
        self.variables.len() + self.slack_rows.len()
    }
}

/// The KKT matrix (upper triangle) with the sources of its entries and its factorisation.
struct KktSystem {
    matrix: CscMatrix<f64>,
    sources: Vec<(usize, Source)>,
    factor: QDLDLFactorisation<f64>,
    all_entries: Vec<usize>,
}

impl KktSystem {
    fn new(problem: &Problem, unknowns: &Unknowns, augmented: bool) -> Result<Self, String> {
        let nw = unknowns.count();
        let m = problem.num_constraints();
        let mut triplets: Vec<(usize, usize, Source)> = Vec::new();
        for j in 0..nw {
            triplets.push((j, j, Source::PrimalDiagonal(j)));
        }
        for (k, (&a, &b)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
            if let (Some(pa), Some(pb)) = (unknowns.primal_of_variable[a], unknowns.primal_of_variable[b]) {
                triplets.push((pa.min(pb), pa.max(pb), Source::Hessian(k)));
            }
        }
        for (k, (&r, &v)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
            if let Some(pv) = unknowns.primal_of_variable[v] {
                triplets.push((pv, nw + r, Source::Jacobian(k, r)));
            }
        }
        for (s, &r) in unknowns.slack_rows.iter().enumerate() {
            triplets.push((unknowns.variables.len() + s, nw + r, Source::Slack));
        }
        for i in 0..m {
            triplets.push((nw + i, nw + i, Source::RowDiagonal));
        }
        // ρ·JᵀJ couples the primals of each row.
        let mut rows: Vec<Vec<(usize, RowEntry)>> = vec![Vec::new(); m];
        for (k, (&r, &v)) in problem.jac_rows.iter().zip(&problem.jac_cols).enumerate() {
            if let Some(pv) = unknowns.primal_of_variable[v] {
                rows[r].push((pv, RowEntry::Jacobian(k)));
            }
        }
        for (s, &r) in unknowns.slack_rows.iter().enumerate() {
            rows[r].push((unknowns.variables.len() + s, RowEntry::Slack));
        }
        for (r, entries) in rows.iter().enumerate().filter(|_| augmented) {
            for (i, &(a, ea)) in entries.iter().enumerate() {
                for &(b, eb) in &entries[i..] {
                    triplets.push((a.min(b), a.max(b), Source::Gram(ea, eb, r)));
                }
            }
        }
        triplets.sort_by_key(|&(r, c, _)| (c, r));
        let dim = nw + m;
        let mut colptr = vec![0usize; dim + 1];
        let mut rowval = Vec::new();
        let mut sources = Vec::with_capacity(triplets.len());
        let mut last: Option<(usize, usize)> = None;
        for &(r, c, source) in &triplets {
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            sources.push((rowval.len() - 1, source));
        }
        for c in 0..dim {
            colptr[c + 1] += colptr[c];
        }
        let nnz = rowval.len();
        let matrix = CscMatrix::new(dim, dim, colptr, rowval, vec![1.0; nnz]);
        let settings = QDLDLSettingsBuilder::<f64>::default()
            .regularize_enable(false)
            .logical(true)
            .build()
            .map_err(|e| format!("factorisation settings: {e}"))?;
        let factor = QDLDLFactorisation::new(&matrix, Some(settings)).map_err(|e| format!("KKT pattern: {e}"))?;
        Ok(Self { matrix, sources, factor, all_entries: (0..nnz).collect() })
    }

    /// Fills the values and factorises; returns the number of positive pivots, or `None` when a
    /// pivot is zero.
    fn factorise(
        &mut self,
        hessian: &[f64],
        jacobian: &[f64],
        row_scale: &[f64],
        sigma: &[f64],
        shift: Shift,
    ) -> Option<usize> {
        let Shift { delta_w, delta_c, rho } = shift;
        let values = &mut self.matrix.nzval;
        values.iter_mut().for_each(|v| *v = 0.0);
        let entry = |e: RowEntry, r: usize| match e {
            RowEntry::Jacobian(k) => jacobian[k] * row_scale[r],
            RowEntry::Slack => -1.0,
        };
        for &(at, source) in &self.sources {
            values[at] += match source {
                Source::Gram(a, b, r) => {
                    if rho == 0.0 {
                        continue;
                    }
                    // Off-diagonal pairs appear once in the upper triangle; a diagonal pair
                    // (an entry with itself) once too.
                    rho * entry(a, r) * entry(b, r)
                }
                Source::Hessian(k) => hessian[k],
                Source::Jacobian(k, r) => jacobian[k] * row_scale[r],
                Source::Slack => -1.0,
                Source::PrimalDiagonal(j) => sigma[j] + delta_w,
                Source::RowDiagonal => -delta_c,
            };
        }
        self.factor.update_values(&self.all_entries, values);
        self.factor.refactor().ok()?;
        self.factor.D.iter().all(|d| *d != 0.0 && d.is_finite()).then(|| self.factor.positive_inertia())
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        self.factor.solve(rhs);
    }
}

/// The Newton system without the augmentation (sparser, the fast mode) and, once the careful
/// mode has been needed, with it.
struct KktPair {
    plain: KktSystem,
    augmented: Option<KktSystem>,
}

/// The iterate: primals, multipliers of the rows, and of the lower and upper bounds.
#[derive(Clone)]
struct Iterate {
    /// Problem variables (fixed ones at their value).
    x: Vec<f64>,
    /// Slacks (scaled rows).
    s: Vec<f64>,
    lambda: Vec<f64>,
    z_lower: Vec<f64>,
    z_upper: Vec<f64>,
}

/// An iterate with its objective (scaled) and unscaled derivatives.
struct Evaluated {
    it: Iterate,
    f: f64,
    g: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
}

/// The scaling of the problem and the bounds of the primals.
struct Scales<'a> {
    objective: f64,
    rows: &'a [f64],
    lo: &'a [f64],
    hi: &'a [f64],
}

impl Iterate {
    /// Σ = z_L/(w − l) + z_U/(u − w): the barrier's curvature at the primals `w`.
    fn barrier_curvature(&self, w: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
        (0..w.len())
            .map(|j| {
                let lower = if lo[j].is_finite() { self.z_lower[j] / (w[j] - lo[j]) } else { 0.0 };
                let upper = if hi[j].is_finite() { self.z_upper[j] / (hi[j] - w[j]) } else { 0.0 };
                lower + upper
            })
            .collect()
    }

    /// Keeps each bound multiplier within a factor κ_Σ of μ/slack at the primals `w`.
    fn safeguard_bound_multipliers(&mut self, w: &[f64], lo: &[f64], hi: &[f64], mu: f64) {
        for j in 0..w.len() {
            if lo[j].is_finite() {
                let gap = w[j] - lo[j];
                self.z_lower[j] = self.z_lower[j].clamp(mu / (KAPPA_SIGMA * gap), KAPPA_SIGMA * mu / gap);
            }
            if hi[j].is_finite() {
                let gap = hi[j] - w[j];
                self.z_upper[j] = self.z_upper[j].clamp(mu / (KAPPA_SIGMA * gap), KAPPA_SIGMA * mu / gap);
            }
        }
    }
}

/// Values at an iterate, in the scaled problem.
struct Values {
    f: f64,
    /// Scaled constraint values.
    c: Vec<f64>,
}

/// The interior-point solver for one problem; keep it to solve again from other starts (the
/// KKT pattern and its ordering are reused).
pub struct InteriorPoint<'p> {
    problem: &'p Problem,
    settings: Settings,
    unknowns: Unknowns,
    kkt: Option<KktPair>,
}

fn elapsed_ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl<'p> InteriorPoint<'p> {
    /// A solver for `problem` (the SQP's [`Settings`]: tolerances and limits apply; the
    /// SQP-specific ones are ignored).
    pub fn new(problem: &'p Problem, settings: Settings) -> Self {
        let (xl, xu) = problem.variable_bounds();
        let (cl, cu) = problem.constraint_bounds();
        let n = problem.num_variables();
        let mut variables = Vec::new();
        let mut primal_of_variable = vec![None; n];
        for j in 0..n {
            if xl[j] != xu[j] {
                primal_of_variable[j] = Some(variables.len());
                variables.push(j);
            }
        }
        let mut slack_rows = Vec::new();
        let mut slack_of_row = vec![None; cl.len()];
        for i in 0..cl.len() {
            if cl[i] != cu[i] {
                slack_of_row[i] = Some(variables.len() + slack_rows.len());
                slack_rows.push(i);
            }
        }
        let unknowns = Unknowns { variables, slack_rows, slack_of_row, primal_of_variable };
        Self { problem, settings, unknowns, kkt: None }
    }

    /// Solves from the problem's initial point.
    pub fn solve(&mut self) -> SolveResult {
        let x0 = self.problem.initial_point().to_vec();
        self.solve_from(&x0)
    }

    /// Solves from `x0` (moved inside the bounds first).
    pub fn solve_from(&mut self, x0: &[f64]) -> SolveResult {
        let start = Instant::now();
        let p = self.problem;
        let n = p.num_variables();
        let early = |message: String| SolveResult::failed(p, Status::NumericalError, message, vec![0.0; n], start);
        if x0.len() != n || x0.iter().any(|v| !v.is_finite()) {
            return early(format!("the start point needs {n} finite values"));
        }
        let mut kkt = match self.kkt.take() {
            Some(k) => k,
            None => match KktSystem::new(p, &self.unknowns, false) {
                Ok(plain) => KktPair { plain, augmented: None },
                Err(e) => return early(e),
            },
        };
        // The fast mode first; a solve that breaks down there (not one that reaches the
        // caller's limits) is run again in the careful mode (the exact Newton step on the
        // null space of the constraints, by augmentation, rather than a shift of the whole
        // Hessian), and says so.
        let mut result = self.run(&mut kkt.plain, None, x0, start);
        if matches!(result.status, Status::NumericalError | Status::Infeasible) {
            let augmented = match kkt.augmented.take() {
                Some(a) => a,
                None => match KktSystem::new(p, &self.unknowns, true) {
                    Ok(a) => a,
                    Err(e) => {
                        result.message = format!("{} (the careful mode could not start: {e})", result.message);
                        self.kkt = Some(kkt);
                        return result;
                    }
                },
            };
            let first = result;
            let mut augmented = augmented;
            result = self.run(&mut kkt.plain, Some(&mut augmented), x0, Instant::now());
            kkt.augmented = Some(augmented);
            result.message = format!(
                "{} (after a first attempt with the shifted Newton system: {} after {} iterations)",
                result.message,
                first.status.name(),
                first.iteration_count()
            );
            let mut iterations = first.iterations;
            iterations.append(&mut result.iterations);
            result.iterations = iterations;
            result.solve_ms = elapsed_ms(start);
        }
        self.kkt = Some(kkt);
        result
    }

    /// One solve: the fast mode, or the careful one when the augmented system is given.
    fn run(
        &self,
        plain: &mut KktSystem,
        mut augmented: Option<&mut KktSystem>,
        x0: &[f64],
        start: Instant,
    ) -> SolveResult {
        let careful = augmented.is_some();
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let nx = self.unknowns.variables.len();
        let nw = self.unknowns.count();
        let fail = |status: Status, message: String, x: Vec<f64>| SolveResult::failed(p, status, message, x, start);
        let (xl, xu) = p.variable_bounds();
        let (cl, cu) = p.constraint_bounds();

        // Start inside the bounds (IPOPT's bound push).
        let push = |v: f64, lo: f64, hi: f64| -> f64 {
            let width = hi - lo;
            let pl = if lo.is_finite() { (BOUND_PUSH * lo.abs().max(1.0)).min(BOUND_PUSH * width) } else { 0.0 };
            let pu = if hi.is_finite() { (BOUND_PUSH * hi.abs().max(1.0)).min(BOUND_PUSH * width) } else { 0.0 };
            let mut v = v;
            if lo.is_finite() {
                v = v.max(lo + pl);
            }
            if hi.is_finite() {
                v = v.min(hi - pu);
            }
            v
        };
        let mut x: Vec<f64> = x0.iter().enumerate().map(|(j, &v)| v.clamp(xl[j], xu[j])).collect();
        for &j in &self.unknowns.variables {
            x[j] = push(x[j], xl[j], xu[j]);
        }

        // Gradient-based scaling of the objective and rows at the start.
        let mut g = vec![0.0; n];
        let mut c = vec![0.0; m];
        let mut jac = vec![0.0; p.jacobian_nonzeros()];
        if let Err(e) = p.objective_gradient(&x, &mut g).and_then(|_| p.constraint_jacobian(&x, &mut c, &mut jac)) {
            return fail(Status::NumericalError, format!("{e} at the start point"), x);
        }
        let gmax = self.unknowns.variables.iter().fold(0.0f64, |a, &j| a.max(g[j].abs()));
        let obj_scale = if gmax > GRADIENT_SCALE_MAX { GRADIENT_SCALE_MAX / gmax } else { 1.0 };
        let mut row_max = vec![0.0f64; m];
        for (k, (&r, &v)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            if self.unknowns.primal_of_variable[v].is_some() {
                row_max[r] = row_max[r].max(jac[k].abs());
            }
        }
        let row_scale: Vec<f64> =
            row_max.iter().map(|&g| if g > GRADIENT_SCALE_MAX { GRADIENT_SCALE_MAX / g } else { 1.0 }).collect();

        // Bounds of the primals in the scaled problem.
        let mut lo = vec![f64::NEG_INFINITY; nw];
        let mut hi = vec![f64::INFINITY; nw];
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            lo[w] = xl[j];
            hi[w] = xu[j];
        }
        for (s, &i) in self.unknowns.slack_rows.iter().enumerate() {
            lo[nx + s] = cl[i] * row_scale[i];
            hi[nx + s] = cu[i] * row_scale[i];
        }
        let s0: Vec<f64> = self
            .unknowns
            .slack_rows
            .iter()
            .enumerate()
            .map(|(s, &i)| push(c[i] * row_scale[i], lo[nx + s], hi[nx + s]))
            .collect();
        let z_init = |b: f64| if b.is_finite() { 1.0 } else { 0.0 };
        let mut it = Iterate {
            x,
            s: s0,
            lambda: vec![0.0; m],
            z_lower: lo.iter().map(|&b| z_init(b)).collect(),
            z_upper: hi.iter().map(|&b| z_init(b)).collect(),
        };

        let mut hessian = vec![0.0; p.hessian_nonzeros()];
        let mut stats: Vec<IterationStats> = Vec::new();
        let mut mu = MU_INIT;
        let mut delta_w_last = 0.0f64;
        let mut rho_last = 1e-3f64;
        let mut filter: Vec<(f64, f64)> = Vec::new();
        let mut acceptable_count = 0usize;
        let mut status = Status::MaxIterations;
        let mut message = format!("iteration limit ({}) reached", self.settings.max_iterations);

        // Least-squares multipliers at the start (IPOPT's constr_mult_init).
        if let Some(lambda) = self.least_squares_multipliers(plain, &g, &jac, obj_scale, &row_scale, &it) {
            it.lambda = lambda;
        }

        let theta0 = self.theta(&self.scaled_residual(&c, &row_scale, &it.s));
        let theta_max = 1e4 * theta0.max(1.0);
        let theta_min = 1e-4 * theta0.max(1.0);
        let mut f = p.objective(&it.x).unwrap_or(f64::NAN) * obj_scale;

        for k in 0..self.settings.max_iterations {
            let t_deriv = Instant::now();
            // g, c, jac are at it.x.
            let grad = self.scaled_gradient(&g, obj_scale);
            let residual = self.scaled_residual(&c, &row_scale, &it.s);
            let jt_lambda = self.jacobian_transpose(&jac, &row_scale, &it.lambda);
            let kkt_now = self.optimality_error(&grad, &jt_lambda, &residual, &it, &lo, &hi, 0.0);
            let mut stat = IterationStats {
                iteration: k,
                objective: f / obj_scale,
                constraint_violation: self.unscaled_violation(&c),
                kkt: kkt_now,
                barrier: mu,
                ..Default::default()
            };
            if kkt_now.max() <= self.settings.tolerance {
                status = Status::Converged;
                message = format!("converged in {k} iterations");
                break;
            }
            if kkt_now.max() <= self.settings.acceptable_tolerance {
                acceptable_count += 1;
                if acceptable_count >= ACCEPTABLE_ITERATIONS {
                    status = Status::Acceptable;
                    message = format!("residuals acceptable for {ACCEPTABLE_ITERATIONS} iterations (at iteration {k})");
                    break;
                }
            } else {
                acceptable_count = 0;
            }
            if start.elapsed().as_secs_f64() > self.settings.max_time {
                status = Status::TimeLimit;
                message = format!("time limit ({} s) reached", self.settings.max_time);
                break;
            }
            // Barrier update (monotone).
            loop {
                let e = self.optimality_error(&grad, &jt_lambda, &residual, &it, &lo, &hi, mu);
                let floor = self.settings.tolerance / 10.0;
                if e.max() > KAPPA_EPSILON * mu || mu <= floor {
                    break;
                }
                mu = (KAPPA_MU * mu).min(mu.powf(THETA_MU)).max(floor);
                filter.clear();
            }
            stat.barrier = mu;
            let tau = TAU_MIN.max(1.0 - mu);

            // Hessian of the scaled Lagrangian.
            let multipliers: Vec<f64> = it.lambda.iter().zip(&row_scale).map(|(l, d)| l * d).collect();
            if let Err(e) = p.lagrangian_hessian(&it.x, obj_scale, &multipliers, &mut hessian) {
                stats.push(stat);
                return self.finish(
                    Status::NumericalError,
                    format!("{e} at iteration {k}"),
                    it,
                    obj_scale,
                    &row_scale,
                    stats,
                    start,
                );
            }
            stat.derivatives_ms += elapsed_ms(t_deriv);

            // Σ and the barrier gradient.
            let w_now = self.primals(&it);
            let sigma = it.barrier_curvature(&w_now, &lo, &hi);
            let mut barrier_grad = grad.clone();
            for w in 0..nw {
                if lo[w].is_finite() {
                    barrier_grad[w] -= mu / (w_now[w] - lo[w]);
                }
                if hi[w].is_finite() {
                    barrier_grad[w] += mu / (hi[w] - w_now[w]);
                }
            }
            // Factorise [H + Σ + ρJᵀJ + δ_w I, Jᵀ; J, −δ_c I]. With δ_c > 0 it is quasi-definite
            // (so QDLDL's LDLᵀ without pivoting is stable and shows the inertia) exactly when the
            // primal block is positive definite. The fast mode has ρ = 0 (the sparser system)
            // and shifts by δ_w where needed; the careful one raises the augmentation ρJᵀJ
            // first, which leaves the step unchanged and makes the primal block positive
            // definite whenever H + Σ is on the null space of J.
            let t_factor = Instant::now();
            let delta_c = 1e-8 * mu.powf(0.25);
            let (mut rho, mut delta_w) = (0.0f64, 0.0f64);
            let mut factorisations = 0u32;
            let mut inertia_ok = false;
            let next_shift = |delta_w: f64| {
                if delta_w == 0.0 {
                    if delta_w_last == 0.0 { 1e-4 } else { (delta_w_last / 3.0).max(1e-20) }
                } else if delta_w_last == 0.0 {
                    delta_w * 100.0
                } else {
                    delta_w * 8.0
                }
            };
            if let Some(augmented) = augmented.as_deref_mut() {
                // The augmented system: ρ raised ×100 up to its limit, then δ_w.
                let rho_start = (rho_last / 10.0).max(RHO_MIN);
                rho = rho_start;
                while delta_w <= 1e40 {
                    factorisations += 1;
                    let shift = Shift { delta_w, delta_c, rho };
                    if augmented.factorise(&hessian, &jac, &row_scale, &sigma, shift) == Some(nw) {
                        inertia_ok = true;
                        break;
                    }
                    if rho < RHO_MAX {
                        rho = (rho * 100.0).min(RHO_MAX);
                    } else {
                        delta_w = next_shift(delta_w);
                    }
                }
                rho_last = if delta_w > 0.0 { rho_start } else { rho };
            } else {
                // The sparse system, shifted by δ_w where needed.
                while delta_w <= 1e40 {
                    factorisations += 1;
                    let shift = Shift { delta_w, delta_c, rho: 0.0 };
                    if plain.factorise(&hessian, &jac, &row_scale, &sigma, shift) == Some(nw) {
                        inertia_ok = true;
                        break;
                    }
                    delta_w = next_shift(delta_w);
                }
            }
            let system: &mut KktSystem = match augmented.as_deref_mut() {
                Some(a) => a,
                None => &mut *plain,
            };
            stat.qp_ms += elapsed_ms(t_factor);
            stat.qp_iterations = factorisations;
            if !inertia_ok {
                stats.push(stat);
                return self.finish(
                    Status::NumericalError,
                    format!("the Newton system could not be given the right inertia (iteration {k})"),
                    it,
                    obj_scale,
                    &row_scale,
                    stats,
                    start,
                );
            }
            if delta_w > 0.0 {
                delta_w_last = delta_w;
            }
            stat.regularization = delta_w;
            stat.augmentation = rho;
            // Right-hand side: −(∇φ + Jᵀλ) − ρJᵀr, −r.
            let newton_rhs = |r: &[f64]| -> Vec<f64> {
                let jt_r = self.jacobian_transpose(&jac, &row_scale, r);
                let mut rhs = vec![0.0; nw + m];
                for w in 0..nw {
                    rhs[w] = -(barrier_grad[w] + jt_lambda[w]) - rho * jt_r[w];
                }
                for i in 0..m {
                    rhs[nw + i] = -r[i];
                }
                rhs
            };
            let mut direction = newton_rhs(&residual);
            system.solve(&mut direction);
            if direction.iter().any(|v| !v.is_finite()) {
                stats.push(stat);
                return self.finish(
                    Status::NumericalError,
                    format!("non-finite Newton step at iteration {k}"),
                    it,
                    obj_scale,
                    &row_scale,
                    stats,
                    start,
                );
            }
            let (dw, dl) = direction.split_at(nw);
            let dw = dw.to_vec();
            let dl = dl.to_vec();
            // Bound multiplier steps.
            let mut dzl = vec![0.0; nw];
            let mut dzu = vec![0.0; nw];
            for w in 0..nw {
                if lo[w].is_finite() {
                    let gap = w_now[w] - lo[w];
                    dzl[w] = mu / gap - it.z_lower[w] - it.z_lower[w] / gap * dw[w];
                }
                if hi[w].is_finite() {
                    let gap = hi[w] - w_now[w];
                    dzu[w] = mu / gap - it.z_upper[w] + it.z_upper[w] / gap * dw[w];
                }
            }
            let alpha_max = fraction_to_boundary(&w_now, &dw, &lo, &hi, tau);
            let alpha_z =
                fraction_to_boundary_z(&it.z_lower, &dzl, tau).min(fraction_to_boundary_z(&it.z_upper, &dzu, tau));

            // Filter line search on (θ, φ).
            let t_ls = Instant::now();
            let theta = self.theta(&residual);
            let phi = self.barrier_value(f, &w_now, &lo, &hi, mu);
            let slope: f64 = barrier_grad.iter().zip(&dw).map(|(a, b)| a * b).sum();
            let alpha_min = GAMMA_ALPHA
                * if slope < 0.0 {
                    GAMMA_THETA
                        .min(GAMMA_PHI * theta / -slope)
                        .min(DELTA_SWITCH * theta.powf(S_THETA) / (-slope).powf(S_PHI))
                } else {
                    GAMMA_THETA
                };
            // Beyond IPOPT's absolute θ_max: no step may multiply the violation by more than
            // THETA_GROWTH (4). On the transcription a short step that trades a little objective for
            // a thousand times the violation (a free hand's angle crossing a corner of the
            // spline) leaves the filter with nowhere to go.
            let theta_cap = theta_max.min((THETA_GROWTH * theta).max(theta_min));
            let acceptable_to_filter = |th: f64, ph: f64, filter: &[(f64, f64)]| {
                th <= theta_cap && filter.iter().all(|&(ft, fp)| th < ft || ph < fp)
            };
            let mut alpha = alpha_max;
            let mut accepted: Option<(Iterate, f64, bool, f64)> = None;
            let mut tried_soc = false;
            while alpha >= alpha_min {
                let trial = self.moved(&it, &dw, alpha, nx);
                let values = match self.values(&trial, obj_scale, &row_scale) {
                    Ok(v) => v,
                    Err(_) => {
                        alpha *= 0.5;
                        continue;
                    }
                };
                let w_trial = self.primals(&trial);
                let theta_t = self.theta(&self.scaled_residual_from(&values.c, &row_scale, &trial.s));
                let phi_t = self.barrier_value(values.f, &w_trial, &lo, &hi, mu);
                let switching = slope < 0.0 && alpha * (-slope).powf(S_PHI) > DELTA_SWITCH * theta.powf(S_THETA);
                let armijo = phi_t <= phi + ETA_PHI * alpha * slope;
                let ok = if theta <= theta_min && switching {
                    armijo
                } else {
                    theta_t <= (1.0 - GAMMA_THETA) * theta || phi_t <= phi - GAMMA_PHI * theta
                };
                if ok && phi_t.is_finite() && acceptable_to_filter(theta_t, phi_t, &filter) {
                    let f_type = theta <= theta_min && switching && armijo;
                    accepted = Some((trial, values.f, f_type, alpha));
                    break;
                }
                // Second-order corrections on the first trial, when the violation went up.
                if alpha == alpha_max && !tried_soc && theta_t >= theta {
                    tried_soc = true;
                    let mut c_soc: Vec<f64> = residual.iter().map(|r| alpha * r).collect();
                    let mut theta_prev = theta;
                    let mut theta_soc = theta_t;
                    let mut trial_c = self.scaled_residual_from(&values.c, &row_scale, &trial.s);
                    for _ in 0..MAX_SOC {
                        if theta_soc >= theta_prev * KAPPA_SOC && theta_prev != theta {
                            break;
                        }
                        c_soc.iter_mut().zip(&trial_c).for_each(|(a, b)| *a += b);
                        let mut rhs = newton_rhs(&c_soc);
                        system.solve(&mut rhs);
                        let dw_soc = &rhs[..nw];
                        let a_soc = fraction_to_boundary(&w_now, dw_soc, &lo, &hi, tau);
                        let trial_soc = self.moved(&it, dw_soc, a_soc, nx);
                        let Ok(v) = self.values(&trial_soc, obj_scale, &row_scale) else { break };
                        let w_soc = self.primals(&trial_soc);
                        let r_soc = self.scaled_residual_from(&v.c, &row_scale, &trial_soc.s);
                        let th = self.theta(&r_soc);
                        let ph = self.barrier_value(v.f, &w_soc, &lo, &hi, mu);
                        let ok = if theta <= theta_min && switching {
                            ph <= phi + ETA_PHI * alpha * slope
                        } else {
                            th <= (1.0 - GAMMA_THETA) * theta || ph <= phi - GAMMA_PHI * theta
                        };
                        if ok && ph.is_finite() && acceptable_to_filter(th, ph, &filter) {
                            let f_type = theta <= theta_min && switching && ph <= phi + ETA_PHI * alpha * slope;
                            stat.second_order_correction = true;
                            accepted = Some((trial_soc, v.f, f_type, a_soc));
                            break;
                        }
                        theta_prev = theta_soc;
                        theta_soc = th;
                        trial_c = r_soc;
                    }
                    if accepted.is_some() {
                        break;
                    }
                }
                alpha *= 0.5;
            }
            stat.line_search_ms += elapsed_ms(t_ls);
            let Some((mut trial, f_new, f_type, alpha_taken)) = accepted else {
                if kkt_now.max() <= self.settings.acceptable_tolerance {
                    stats.push(stat);
                    let why = format!("no further progress at iteration {k}; residuals acceptable");
                    return self.finish(Status::Acceptable, why, it, obj_scale, &row_scale, stats, start);
                }
                // Feasibility restoration from here; the current point joins the filter so
                // that the solve does not come back to it.
                filter.push((theta, phi));
                let mut point = Evaluated { it: it.clone(), f, g: g.clone(), c: c.clone(), jac: jac.clone() };
                let scales = Scales { objective: obj_scale, rows: &row_scale, lo: &lo, hi: &hi };
                let t_restore = Instant::now();
                let outcome = self.restore(plain, &mut point, &scales, mu, tau, theta_max, &filter, careful);
                stat.line_search_ms += elapsed_ms(t_restore);
                stat.restoration = true;
                stats.push(stat);
                match outcome {
                    Ok(()) => {
                        Evaluated { it, f, g, c, jac } = point;
                        // Multipliers that fit the new point (IPOPT resets them after
                        // restoration too): least squares, else zero; large bound multipliers
                        // back to 1. (The careful mode, whose restoration stays closer, keeps
                        // them.)
                        if careful {
                            continue;
                        }
                        it.lambda = self
                            .least_squares_multipliers(plain, &g, &jac, obj_scale, &row_scale, &it)
                            .unwrap_or_else(|| vec![0.0; m]);
                        for z in it.z_lower.iter_mut().chain(it.z_upper.iter_mut()) {
                            if *z > MULTIPLIER_INIT_MAX {
                                *z = 1.0;
                            }
                        }
                        continue;
                    }
                    Err(why) => {
                        let why = format!("the line search found no acceptable step at iteration {k} and {why}");
                        return self.finish(Status::NumericalError, why, it, obj_scale, &row_scale, stats, start);
                    }
                }
            };
            if !f_type {
                filter.push(((1.0 - GAMMA_THETA) * theta, phi - GAMMA_PHI * theta));
            }
            stat.step_length = alpha_taken;
            // Multipliers: λ with the primal step, z with its own.
            let a_lambda = if stat.second_order_correction { alpha_taken } else { alpha };
            trial.lambda = it.lambda.iter().zip(&dl).map(|(l, d)| l + a_lambda * d).collect();
            for w in 0..nw {
                trial.z_lower[w] = it.z_lower[w] + alpha_z * dzl[w];
                trial.z_upper[w] = it.z_upper[w] + alpha_z * dzu[w];
            }
            trial.safeguard_bound_multipliers(&self.primals(&trial), &lo, &hi, mu);
            // Derivatives at the new point.
            let t_deriv = Instant::now();
            let derivatives =
                p.objective_gradient(&trial.x, &mut g).and_then(|_| p.constraint_jacobian(&trial.x, &mut c, &mut jac));
            stat.derivatives_ms += elapsed_ms(t_deriv);
            stats.push(stat);
            if let Err(e) = derivatives {
                return self.finish(
                    Status::NumericalError,
                    format!("{e} at iteration {k}"),
                    trial,
                    obj_scale,
                    &row_scale,
                    stats,
                    start,
                );
            }
            f = f_new;
            it = trial;
        }
        self.finish(status, message, it, obj_scale, &row_scale, stats, start)
    }

    /// Row multipliers minimising the dual residual ‖∇f + Jᵀλ − z_L + z_U‖ (IPOPT's
    /// initialisation), unless they come out above 1e3.
    fn least_squares_multipliers(
        &self,
        kkt: &mut KktSystem,
        g: &[f64],
        jac: &[f64],
        obj_scale: f64,
        row_scale: &[f64],
        it: &Iterate,
    ) -> Option<Vec<f64>> {
        let nw = self.unknowns.count();
        let m = self.problem.num_constraints();
        let identity = vec![1.0; nw];
        let zero_hessian = vec![0.0; self.problem.hessian_nonzeros()];
        let shift = Shift { delta_w: 0.0, delta_c: 1e-8, rho: 0.0 };
        if kkt.factorise(&zero_hessian, jac, row_scale, &identity, shift) != Some(nw) {
            return None;
        }
        let grad = self.scaled_gradient(g, obj_scale);
        let mut rhs = vec![0.0; nw + m];
        for w in 0..nw {
            rhs[w] = -(grad[w] - it.z_lower[w] + it.z_upper[w]);
        }
        kkt.solve(&mut rhs);
        let lambda = rhs.split_off(nw);
        let largest = lambda.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        (largest.is_finite() && largest <= MULTIPLIER_INIT_MAX).then_some(lambda)
    }

    /// Feasibility restoration, simpler than IPOPT's: Newton steps towards `r(w) = 0` of least
    /// norm in the metric Σ + ζI (the barrier's curvature keeps them inside the bounds, ζ keeps
    /// the system definite), each backtracked until the violation θ decreases, until θ has
    /// fallen by a tenth and the point is acceptable to the filter.
    #[allow(clippy::too_many_arguments)]
    fn restore(
        &self,
        kkt: &mut KktSystem,
        point: &mut Evaluated,
        scales: &Scales,
        mu: f64,
        tau: f64,
        theta_max: f64,
        filter: &[(f64, f64)],
        careful: bool,
    ) -> Result<(), String> {
        let p = self.problem;
        let (nw, m, nx) = (self.unknowns.count(), p.num_constraints(), self.unknowns.variables.len());
        let (lo, hi) = (scales.lo, scales.hi);
        let zero_hessian = vec![0.0; p.hessian_nonzeros()];
        // Proximity to the point where the restoration starts: strong enough that it does
        // not wander off to a far (and costly) feasible point.
        let proximity = if careful { mu.sqrt() } else { RESTORATION_PROXIMITY };
        let mut theta_start = None;
        for _ in 0..RESTORATION_ITERATIONS {
            let residual = self.scaled_residual(&point.c, scales.rows, &point.it.s);
            let theta = self.theta(&residual);
            let theta_start = *theta_start.get_or_insert(theta);
            let w_now = self.primals(&point.it);
            let mut metric = point.it.barrier_curvature(&w_now, lo, hi);
            metric.iter_mut().for_each(|v| *v += proximity);
            let shift = Shift { delta_w: 0.0, delta_c: 1e-8 * mu.powf(0.25), rho: 0.0 };
            if kkt.factorise(&zero_hessian, &point.jac, scales.rows, &metric, shift) != Some(nw) {
                return Err("the restoration's system is singular".into());
            }
            let mut step = vec![0.0; nw + m];
            for i in 0..m {
                step[nw + i] = -residual[i];
            }
            kkt.solve(&mut step);
            let dw = &step[..nw];
            let mut alpha = fraction_to_boundary(&w_now, dw, lo, hi, tau);
            let mut moved = None;
            while alpha > 1e-10 {
                let trial = self.moved(&point.it, dw, alpha, nx);
                if let Ok(v) = self.values(&trial, scales.objective, scales.rows) {
                    let theta_t = self.theta(&self.scaled_residual_from(&v.c, scales.rows, &trial.s));
                    if theta_t <= (1.0 - 1e-4 * alpha) * theta {
                        moved = Some((trial, v.f, theta_t));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            let Some((mut trial, f, theta_t)) = moved else {
                return Err(format!("the restoration phase could not reduce the violation below {theta:.2e}"));
            };
            // Bound multipliers stay within the safeguard of the new slacks.
            let w_trial = self.primals(&trial);
            trial.safeguard_bound_multipliers(&w_trial, lo, hi, mu);
            p.objective_gradient(&trial.x, &mut point.g)
                .and_then(|_| p.constraint_jacobian(&trial.x, &mut point.c, &mut point.jac))
                .map_err(|e| format!("the restoration phase met {e}"))?;
            point.it = trial;
            point.f = f;
            let phi = self.barrier_value(f, &w_trial, lo, hi, mu);
            if theta_t <= 0.9 * theta_start
                && theta_t <= theta_max
                && filter.iter().all(|&(ft, fp)| theta_t < ft || phi < fp)
            {
                return Ok(());
            }
        }
        Err(format!("the restoration phase did not return to the filter in {RESTORATION_ITERATIONS} iterations"))
    }

    /// Primals of the Newton system at an iterate.
    fn primals(&self, it: &Iterate) -> Vec<f64> {
        self.unknowns.variables.iter().map(|&j| it.x[j]).chain(it.s.iter().copied()).collect()
    }

    fn moved(&self, it: &Iterate, dw: &[f64], alpha: f64, nx: usize) -> Iterate {
        let mut trial = it.clone();
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            trial.x[j] += alpha * dw[w];
        }
        for s in 0..trial.s.len() {
            trial.s[s] += alpha * dw[nx + s];
        }
        trial
    }

    fn values(&self, it: &Iterate, obj_scale: f64, row_scale: &[f64]) -> Result<Values, NonFinite> {
        let f = self.problem.objective(&it.x)? * obj_scale;
        let mut c = vec![0.0; self.problem.num_constraints()];
        self.problem.constraints(&it.x, &mut c)?;
        c.iter_mut().zip(row_scale).for_each(|(v, d)| *v *= d);
        Ok(Values { f, c })
    }

    /// Objective gradient over the primals (zero for slacks), scaled.
    fn scaled_gradient(&self, g: &[f64], obj_scale: f64) -> Vec<f64> {
        let mut out: Vec<f64> = self.unknowns.variables.iter().map(|&j| g[j] * obj_scale).collect();
        out.resize(self.unknowns.count(), 0.0);
        out
    }

    /// Scaled residual of every row from unscaled constraint values: `d(c − c_L)` for
    /// equalities, `d·c − s` for inequality rows.
    fn scaled_residual(&self, c: &[f64], row_scale: &[f64], s: &[f64]) -> Vec<f64> {
        let scaled: Vec<f64> = c.iter().zip(row_scale).map(|(v, d)| v * d).collect();
        self.scaled_residual_from(&scaled, row_scale, s)
    }

    /// The same from scaled constraint values.
    fn scaled_residual_from(&self, c_scaled: &[f64], row_scale: &[f64], s: &[f64]) -> Vec<f64> {
        let (cl, _) = self.problem.constraint_bounds();
        let nx = self.unknowns.variables.len();
        (0..c_scaled.len())
            .map(|i| match self.unknowns.slack_of_row[i] {
                Some(w) => c_scaled[i] - s[w - nx],
                None => c_scaled[i] - cl[i] * row_scale[i],
            })
            .collect()
    }

    fn theta(&self, residual: &[f64]) -> f64 {
        residual.iter().map(|r| r.abs()).sum()
    }

    fn barrier_value(&self, f: f64, w: &[f64], lo: &[f64], hi: &[f64], mu: f64) -> f64 {
        let mut phi = f;
        for j in 0..w.len() {
            if lo[j].is_finite() {
                phi -= mu * (w[j] - lo[j]).ln();
            }
            if hi[j].is_finite() {
                phi -= mu * (hi[j] - w[j]).ln();
            }
        }
        phi
    }

    /// Jᵀλ over the primals (scaled Jacobian; −λ for slacks).
    fn jacobian_transpose(&self, jac: &[f64], row_scale: &[f64], lambda: &[f64]) -> Vec<f64> {
        let p = self.problem;
        let mut out = vec![0.0; self.unknowns.count()];
        for (k, (&r, &v)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            if let Some(w) = self.unknowns.primal_of_variable[v] {
                out[w] += jac[k] * row_scale[r] * lambda[r];
            }
        }
        for (s, &r) in self.unknowns.slack_rows.iter().enumerate() {
            out[self.unknowns.variables.len() + s] -= lambda[r];
        }
        out
    }

    /// IPOPT's scaled optimality error E_μ (dual, primal, complementarity).
    #[allow(clippy::too_many_arguments)]
    fn optimality_error(
        &self,
        grad: &[f64],
        jt_lambda: &[f64],
        residual: &[f64],
        it: &Iterate,
        lo: &[f64],
        hi: &[f64],
        mu: f64,
    ) -> KktResiduals {
        let nw = self.unknowns.count();
        let jt = jt_lambda;
        let w = self.primals(it);
        let mut dual = 0.0f64;
        let mut compl = 0.0f64;
        let (mut z_sum, mut z_count) = (0.0, 0usize);
        for j in 0..nw {
            dual = dual.max((grad[j] + jt[j] - it.z_lower[j] + it.z_upper[j]).abs());
            if lo[j].is_finite() {
                compl = compl.max(((w[j] - lo[j]) * it.z_lower[j] - mu).abs());
                z_sum += it.z_lower[j].abs();
                z_count += 1;
            }
            if hi[j].is_finite() {
                compl = compl.max(((hi[j] - w[j]) * it.z_upper[j] - mu).abs());
                z_sum += it.z_upper[j].abs();
                z_count += 1;
            }
        }
        let lambda_sum: f64 = it.lambda.iter().map(|l| l.abs()).sum();
        let m = it.lambda.len();
        let s_d = (S_MAX.max((lambda_sum + z_sum) / ((m + z_count).max(1) as f64))) / S_MAX;
        let s_c = (S_MAX.max(z_sum / (z_count.max(1) as f64))) / S_MAX;
        let primal = residual.iter().fold(0.0f64, |a, r| a.max(r.abs()));
        KktResiduals { primal, dual: dual / s_d, complementarity: compl / s_c }
    }

    fn unscaled_violation(&self, c: &[f64]) -> f64 {
        let (cl, cu) = self.problem.constraint_bounds();
        c.iter().enumerate().fold(0.0f64, |a, (i, &v)| a.max((cl[i] - v).max(v - cu[i]).max(0.0)))
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        status: Status,
        message: String,
        it: Iterate,
        obj_scale: f64,
        row_scale: &[f64],
        iterations: Vec<IterationStats>,
        start: Instant,
    ) -> SolveResult {
        let p = self.problem;
        let n = p.num_variables();
        // Multipliers of the problem as given: λ_i = d_i λ̃_i / σ_f; ζ = (z_U − z_L) / σ_f.
        let constraint_multipliers: Vec<f64> =
            it.lambda.iter().zip(row_scale).map(|(l, d)| l * d / obj_scale).collect();
        let mut bound_multipliers = vec![0.0; n];
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            bound_multipliers[j] = (it.z_upper[w] - it.z_lower[w]) / obj_scale;
        }
        let kkt = iterations.last().map(|s| s.kkt).unwrap_or_default();
        SolveResult {
            status,
            message,
            objective: p.objective(&it.x).unwrap_or(f64::NAN),
            x: it.x,
            constraint_multipliers,
            bound_multipliers,
            kkt,
            iterations,
            solve_ms: elapsed_ms(start),
            qp_builds: 0,
        }
    }
}

/// Largest α ≤ 1 with `w + α·dw` keeping a share `1 − τ` of its distance to each bound.
fn fraction_to_boundary(w: &[f64], dw: &[f64], lo: &[f64], hi: &[f64], tau: f64) -> f64 {
    let mut alpha = 1.0f64;
    for j in 0..w.len() {
        if dw[j] < 0.0 && lo[j].is_finite() {
            alpha = alpha.min(-tau * (w[j] - lo[j]) / dw[j]);
        }
        if dw[j] > 0.0 && hi[j].is_finite() {
            alpha = alpha.min(tau * (hi[j] - w[j]) / dw[j]);
        }
    }
    alpha
}

/// The same for multipliers that must stay positive.
fn fraction_to_boundary_z(z: &[f64], dz: &[f64], tau: f64) -> f64 {
    let mut alpha = 1.0f64;
    for j in 0..z.len() {
        if dz[j] < 0.0 && z[j] > 0.0 {
            alpha = alpha.min(-tau * z[j] / dz[j]);
        }
    }
    alpha
}
