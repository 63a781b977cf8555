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

use crate::sparse::SymmetricSystem;

use crate::problem::{NonFinite, Problem};
use crate::settings::Settings;
use crate::solution::{
    InteriorPointIteration, IterationStats, KktResiduals, MethodIteration, Multipliers, SolveResult, Status, elapsed_ms,
};
use crate::solver::Solver;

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
    system: SymmetricSystem<Source>,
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
        Ok(Self { system: SymmetricSystem::new(nw + m, triplets)? })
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
        let values = &mut self.system.matrix.nzval;
        values.iter_mut().for_each(|v| *v = 0.0);
        let entry = |e: RowEntry, r: usize| match e {
            RowEntry::Jacobian(k) => jacobian[k] * row_scale[r],
            RowEntry::Slack => -1.0,
        };
        for &(at, source) in &self.system.sources {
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
        self.system.factorise()
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        self.system.factor.solve(rhs);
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

/// Values at an iterate, in the scaled problem.
struct Values {
    f: f64,
    /// Scaled constraint values.
    c: Vec<f64>,
}

/// The scaling of the problem (objective and rows) and the bounds of the primals in it.
struct Scaling {
    objective: f64,
    rows: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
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
    fn safeguard_bound_multipliers(&mut self, w: &[f64], lo: &[f64], hi: &[f64], mu: f64, kappa_sigma: f64) {
        for j in 0..w.len() {
            if lo[j].is_finite() {
                let gap = w[j] - lo[j];
                self.z_lower[j] = self.z_lower[j].clamp(mu / (kappa_sigma * gap), kappa_sigma * mu / gap);
            }
            if hi[j].is_finite() {
                let gap = hi[j] - w[j];
                self.z_upper[j] = self.z_upper[j].clamp(mu / (kappa_sigma * gap), kappa_sigma * mu / gap);
            }
        }
    }
}

/// What the iterations carry besides the iterate: the barrier parameter, the filter, the last
/// regularisation of the Newton system, and the acceptable iterations in a row.
struct Barrier {
    mu: f64,
    filter: Vec<(f64, f64)>,
    delta_w_last: f64,
    rho_last: f64,
    acceptable_count: usize,
    /// The filter's bounds on the violation, from the start's: 10⁴·max(1, θ₀) and 10⁻⁴·max(1, θ₀).
    theta_max: f64,
    theta_min: f64,
}

/// The Newton systems of a run: the sparse one, and in the careful mode the augmented one that
/// takes the steps.
struct Systems<'s> {
    plain: &'s mut KktSystem,
    augmented: Option<&'s mut KktSystem>,
}

impl Systems<'_> {
    /// The system the steps are solved with.
    fn stepping(&mut self) -> &mut KktSystem {
        match self.augmented.as_deref_mut() {
            Some(a) => a,
            None => self.plain,
        }
    }
}

/// The Newton step's right-hand side at an iterate: −(∇φ + Jᵀλ) − ρJᵀr over the primals, −r
/// over the rows.
struct Newton<'a> {
    jac: &'a [f64],
    row_scale: &'a [f64],
    barrier_grad: Vec<f64>,
    jt_lambda: Vec<f64>,
    rho: f64,
}

/// A trial point the filter accepted: the iterate, its scaled objective, whether the step was
/// an f-type one (the filter is then left alone), and the step length.
struct Accepted {
    trial: Iterate,
    f: f64,
    f_type: bool,
    alpha: f64,
}

/// The primal-dual step of an iteration with what the line search needs of it.
struct Direction {
    w_now: Vec<f64>,
    dw: Vec<f64>,
    dl: Vec<f64>,
    dzl: Vec<f64>,
    dzu: Vec<f64>,
    alpha_max: f64,
    alpha_z: f64,
    residual: Vec<f64>,
    tau: f64,
}

/// Why feasibility restoration did not return to the filter.
enum Restoration {
    /// The violation is at a stationary point: no step reduces it to first order.
    LocallyInfeasible(String),
    /// Anything else (no decrease found, a singular system, a non-finite value).
    Failed(String),
}

/// A restoration that fails while its last step's linearisation leaves at least this share of
/// the violation has met a stationary point of the violation (to first order no step reduces
/// it by more than a tenth; on the corridor test the restoration crept from 0.1260 to 0.1256
/// in 50 steps with the linearisation promising 0.1175): the problem is locally infeasible.
const LINEAR_PROGRESS: f64 = 0.9;

/// A reason the solve ends, for `finish`.
type End = (Status, String);

/// What one solve carries from iteration to iteration: the KKT systems, the current point and
/// its scaling, the barrier and filter, the Hessian's values, the statistics so far.
struct Progress<'s> {
    systems: Systems<'s>,
    point: Evaluated,
    sc: Scaling,
    barrier: Barrier,
    hessian: Vec<f64>,
    stats: Vec<IterationStats>,
    start: Instant,
}

/// The interior-point solver for one problem; keep it to solve again from other starts (the
/// KKT pattern and its ordering are reused).
pub struct InteriorPoint<'p> {
    problem: &'p Problem,
    settings: Settings,
    unknowns: Unknowns,
    kkt: Option<KktPair>,
}

impl Solver for InteriorPoint<'_> {
    fn problem(&self) -> &Problem {
        self.problem
    }

    fn settings(&self) -> &Settings {
        &self.settings
    }

    /// With multipliers, a warm start as IPOPT's `warm_start_init_point`: the given
    /// multipliers instead of least-squares ones, bound multipliers from them floored at
    /// `warm_start_mult_bound_push`, the primals pushed `warm_start_bound_push` inside their
    /// bounds.
    fn solve_checked(&mut self, x0: &[f64], multipliers: Option<Multipliers<'_>>, start: Instant) -> SolveResult {
        let p = self.problem;
        let n = p.num_variables();
        let early = |message: String| SolveResult::failed(p, Status::NumericalError, message, vec![0.0; n], start);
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
        let mut result = self.run(Systems { plain: &mut kkt.plain, augmented: None }, x0, multipliers, start);
        if matches!(result.status, Status::NumericalError | Status::Infeasible) {
            let mut augmented = match kkt.augmented.take() {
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
            let systems = Systems { plain: &mut kkt.plain, augmented: Some(&mut augmented) };
            result = self.run(systems, x0, multipliers, Instant::now());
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
}

impl<'p> InteriorPoint<'p> {
    /// A solver for `problem`: the common settings and `settings.interior_point` apply.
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

    /// One solve: the fast mode, or the careful one when the augmented system is given.
    fn run(&self, systems: Systems, x0: &[f64], warm: Option<Multipliers>, start: Instant) -> SolveResult {
        let p = self.problem;
        let (point, scaling) = match self.start_point(systems.plain, x0, warm) {
            Ok(started) => started,
            Err((message, x)) => return SolveResult::failed(p, Status::NumericalError, message, x, start),
        };
        let theta0 = self.theta(&self.scaled_residual(&point.c, &scaling.rows, &point.it.s));
        let barrier = Barrier {
            mu: self.settings.interior_point.mu_init,
            filter: Vec::new(),
            delta_w_last: 0.0,
            rho_last: 1e-3,
            acceptable_count: 0,
            theta_max: 1e4 * theta0.max(1.0),
            theta_min: 1e-4 * theta0.max(1.0),
        };
        let hessian = vec![0.0; p.hessian_nonzeros()];
        let mut run = Progress { systems, point, sc: scaling, barrier, hessian, stats: Vec::new(), start };
        for k in 0..self.settings.max_iterations {
            if let Err((status, message)) = self.iteration(k, &mut run) {
                return self.finish(status, message, run.point.it, &run.sc, run.stats, start);
            }
        }
        let message = format!("iteration limit ({}) reached", self.settings.max_iterations);
        self.finish(Status::MaxIterations, message, run.point.it, &run.sc, run.stats, start)
    }

    /// The start: inside the bounds (IPOPT's bound push), the objective and rows scaled by
    /// their gradients there, slacks at the rows' values, and multipliers: least-squares ones
    /// and unit bound multipliers, or for a warm start the given ones.
    #[allow(clippy::type_complexity)]
    fn start_point(
        &self,
        plain: &mut KktSystem,
        x0: &[f64],
        warm: Option<Multipliers>,
    ) -> Result<(Evaluated, Scaling), (String, Vec<f64>)> {
        let p = self.problem;
        let s = &self.settings.interior_point;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let nx = self.unknowns.variables.len();
        let nw = self.unknowns.count();
        let (xl, xu) = p.variable_bounds();
        let (kappa_1, kappa_2) = match warm {
            Some(_) => (s.warm_start_bound_push, s.warm_start_bound_push),
            None => (s.bound_push, s.bound_frac),
        };
        let push = |v: f64, lo: f64, hi: f64| -> f64 {
            let width = hi - lo;
            let pl = if lo.is_finite() { (kappa_1 * lo.abs().max(1.0)).min(kappa_2 * width) } else { 0.0 };
            let pu = if hi.is_finite() { (kappa_1 * hi.abs().max(1.0)).min(kappa_2 * width) } else { 0.0 };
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
        let mut g = vec![0.0; n];
        let mut c = vec![0.0; m];
        let mut jac = vec![0.0; p.jacobian_nonzeros()];
        if let Err(e) = p.objective_gradient(&x, &mut g).and_then(|_| p.constraint_jacobian(&x, &mut c, &mut jac)) {
            return Err((format!("{e} at the start point"), x));
        }
        let scaling = self.scaling(&g, &jac);
        let s0: Vec<f64> = self
            .unknowns
            .slack_rows
            .iter()
            .enumerate()
            .map(|(k, &i)| push(c[i] * scaling.rows[i], scaling.lo[nx + k], scaling.hi[nx + k]))
            .collect();
        let z_init = |b: f64| if b.is_finite() { 1.0 } else { 0.0 };
        let mut it = Iterate {
            x,
            s: s0,
            lambda: vec![0.0; m],
            z_lower: scaling.lo.iter().map(|&b| z_init(b)).collect(),
            z_upper: scaling.hi.iter().map(|&b| z_init(b)).collect(),
        };
        match warm {
            Some(given) => self.warm_multipliers(&mut it, given, &scaling),
            None => {
                // Least-squares multipliers at the start (IPOPT's constr_mult_init).
                if let Some(lambda) = self.least_squares_multipliers(plain, &g, &jac, &scaling, &it) {
                    it.lambda = lambda;
                }
            }
        }
        debug_assert_eq!(it.z_lower.len(), nw);
        let f = p.objective(&it.x).unwrap_or(f64::NAN) * scaling.objective;
        Ok((Evaluated { it, f, g, c, jac }, scaling))
    }

    /// Gradient-based scaling of the objective and rows at the start (IPOPT's
    /// `nlp_scaling_method = gradient-based`), and the bounds of the primals in the scaled
    /// problem.
    fn scaling(&self, g: &[f64], jac: &[f64]) -> Scaling {
        let p = self.problem;
        let max_gradient = self.settings.interior_point.nlp_scaling_max_gradient;
        let (xl, xu) = p.variable_bounds();
        let (cl, cu) = p.constraint_bounds();
        let nx = self.unknowns.variables.len();
        let nw = self.unknowns.count();
        let gmax = self.unknowns.variables.iter().fold(0.0f64, |a, &j| a.max(g[j].abs()));
        let objective = if gmax > max_gradient { max_gradient / gmax } else { 1.0 };
        let mut row_max = vec![0.0f64; p.num_constraints()];
        for (k, (&r, &v)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            if self.unknowns.primal_of_variable[v].is_some() {
                row_max[r] = row_max[r].max(jac[k].abs());
            }
        }
        let rows: Vec<f64> = row_max.iter().map(|&g| if g > max_gradient { max_gradient / g } else { 1.0 }).collect();
        let mut lo = vec![f64::NEG_INFINITY; nw];
        let mut hi = vec![f64::INFINITY; nw];
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            lo[w] = xl[j];
            hi[w] = xu[j];
        }
        for (s, &i) in self.unknowns.slack_rows.iter().enumerate() {
            lo[nx + s] = cl[i] * rows[i];
            hi[nx + s] = cu[i] * rows[i];
        }
        Scaling { objective, rows, lo, hi }
    }

    /// A warm start's multipliers in the scaled problem: λ̃ = σ_f λ / d; a variable's bound
    /// multipliers from ζ = (z_U − z_L)/σ_f, a slack's from λ̃ (its stationarity), each floored
    /// at `warm_start_mult_bound_push` where there is a bound.
    fn warm_multipliers(&self, it: &mut Iterate, given: Multipliers, sc: &Scaling) {
        let floor = self.settings.interior_point.warm_start_mult_bound_push;
        let nx = self.unknowns.variables.len();
        it.lambda = given.constraints.iter().zip(&sc.rows).map(|(l, d)| l * sc.objective / d).collect();
        let mut split = |w: usize, signed: f64| {
            it.z_upper[w] = if sc.hi[w].is_finite() { signed.max(0.0).max(floor) } else { 0.0 };
            it.z_lower[w] = if sc.lo[w].is_finite() { (-signed).max(0.0).max(floor) } else { 0.0 };
        };
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            split(w, given.bounds[j] * sc.objective);
        }
        for (s, &i) in self.unknowns.slack_rows.iter().enumerate() {
            split(nx + s, it.lambda[i]);
        }
    }

    /// Iteration `k`: the Newton step on the barrier problem from one factorisation with the
    /// right inertia, a filter line search with second-order corrections, or feasibility
    /// restoration when it finds nothing. `Err`: the solve ends (the iteration recorded or
    /// not, as the reason requires).
    fn iteration(&self, k: usize, run: &mut Progress) -> Result<(), End> {
        let p = self.problem;
        let Progress { systems, point, sc, barrier, hessian, stats, start } = run;
        let (sc, start) = (&*sc, *start);
        let t_deriv = Instant::now();
        // g, c, jac are at point.it.x.
        let grad = self.scaled_gradient(&point.g, sc.objective);
        let residual = self.scaled_residual(&point.c, &sc.rows, &point.it.s);
        let jt_lambda = self.jacobian_transpose(&point.jac, &sc.rows, &point.it.lambda);
        let kkt_now = self.optimality_error(&grad, &jt_lambda, &residual, &point.it, &sc.lo, &sc.hi, 0.0);
        let own = InteriorPointIteration { barrier: barrier.mu, ..Default::default() };
        let objective = point.f / sc.objective;
        let violation = self.unscaled_violation(&point.c);
        let mut stat = IterationStats::start(k, objective, violation, kkt_now, MethodIteration::InteriorPoint(own));
        self.stopping(k, &kkt_now, barrier, start)?;
        self.update_barrier(&grad, &jt_lambda, &residual, &point.it, sc, barrier);
        stat.interior_point_mut().barrier = barrier.mu;
        let mu = barrier.mu;
        let tau = self.settings.interior_point.tau_min.max(1.0 - mu);

        // Hessian of the scaled Lagrangian.
        let multipliers: Vec<f64> = point.it.lambda.iter().zip(&sc.rows).map(|(l, d)| l * d).collect();
        if let Err(e) = p.lagrangian_hessian(&point.it.x, sc.objective, &multipliers, hessian) {
            stats.push(stat);
            return Err((Status::NumericalError, format!("{e} at iteration {k}")));
        }
        stat.derivatives_ms += elapsed_ms(t_deriv);

        // Σ and the barrier gradient.
        let w_now = self.primals(&point.it);
        let sigma = point.it.barrier_curvature(&w_now, &sc.lo, &sc.hi);
        let mut barrier_grad = grad;
        for w in 0..self.unknowns.count() {
            if sc.lo[w].is_finite() {
                barrier_grad[w] -= mu / (w_now[w] - sc.lo[w]);
            }
            if sc.hi[w].is_finite() {
                barrier_grad[w] += mu / (sc.hi[w] - w_now[w]);
            }
        }
        let t_factor = Instant::now();
        let factorised = self.factorise(systems, hessian, &point.jac, sc, &sigma, barrier);
        stat.step_ms += elapsed_ms(t_factor);
        stat.interior_point_mut().factorisations = factorised.factorisations;
        let Some(rho) = factorised.rho else {
            stats.push(stat);
            let why = format!("the Newton system could not be given the right inertia (iteration {k})");
            return Err((Status::NumericalError, why));
        };
        if factorised.delta_w > 0.0 {
            barrier.delta_w_last = factorised.delta_w;
        }
        stat.regularization = factorised.delta_w;
        stat.augmentation = rho;
        let newton = Newton { jac: &point.jac, row_scale: &sc.rows, barrier_grad, jt_lambda, rho };
        let system = systems.stepping();
        let mut step = self.newton_rhs(&newton, &residual);
        system.solve(&mut step);
        if step.iter().any(|v| !v.is_finite()) {
            stats.push(stat);
            return Err((Status::NumericalError, format!("non-finite Newton step at iteration {k}")));
        }
        let dir = self.direction(step, w_now, &point.it, sc, mu, tau, residual);

        // Filter line search on (θ, φ).
        let t_ls = Instant::now();
        let theta = self.theta(&dir.residual);
        let phi = self.barrier_value(point.f, &dir.w_now, &sc.lo, &sc.hi, mu);
        let slope: f64 = newton.barrier_grad.iter().zip(&dir.dw).map(|(a, b)| a * b).sum();
        let search = Search { newton: &newton, dir: &dir, it: &point.it, sc, mu, theta, phi, slope, barrier };
        let accepted = self.filter_line_search(system, &search, &mut stat);
        stat.line_search_ms += elapsed_ms(t_ls);
        let Some(accepted) = accepted else {
            return self.recover(k, run, (kkt_now, theta, phi, tau), stat);
        };
        self.accept(k, run, accepted, &dir, (theta, phi), stat)
    }

    /// Whether the solve ends before iteration `k`: converged, acceptable for
    /// `acceptable_iter` iterations in a row, or out of time.
    fn stopping(&self, k: usize, kkt_now: &KktResiduals, barrier: &mut Barrier, start: Instant) -> Result<(), End> {
        if kkt_now.max() <= self.settings.tolerance {
            return Err((Status::Converged, format!("converged in {k} iterations")));
        }
        if kkt_now.max() <= self.settings.acceptable_tolerance {
            barrier.acceptable_count += 1;
            let needed = self.settings.interior_point.acceptable_iter;
            if barrier.acceptable_count >= needed {
                let why = format!("residuals acceptable for {needed} iterations (at iteration {k})");
                return Err((Status::Acceptable, why));
            }
        } else {
            barrier.acceptable_count = 0;
        }
        if start.elapsed().as_secs_f64() > self.settings.max_time {
            return Err((Status::TimeLimit, format!("time limit ({} s) reached", self.settings.max_time)));
        }
        Ok(())
    }

    /// The monotone barrier update: μ lowered while the barrier problem's error is below
    /// κ_ε·μ, the filter reset with each lowering.
    fn update_barrier(
        &self,
        grad: &[f64],
        jt_lambda: &[f64],
        residual: &[f64],
        it: &Iterate,
        sc: &Scaling,
        barrier: &mut Barrier,
    ) {
        let s = &self.settings.interior_point;
        loop {
            let mu = barrier.mu;
            let e = self.optimality_error(grad, jt_lambda, residual, it, &sc.lo, &sc.hi, mu);
            let floor = self.settings.tolerance / 10.0;
            if e.max() > s.barrier_tol_factor * mu || mu <= floor {
                break;
            }
            barrier.mu = (s.mu_linear_decrease_factor * mu).min(mu.powf(s.mu_superlinear_decrease_power)).max(floor);
            barrier.filter.clear();
        }
    }

    /// Factorises [H + Σ + ρJᵀJ + δ_w I, Jᵀ; J, −δ_c I]. With δ_c > 0 it is quasi-definite
    /// (so QDLDL's LDLᵀ without pivoting is stable and shows the inertia) exactly when the
    /// primal block is positive definite. The fast mode has ρ = 0 (the sparser system) and
    /// shifts by δ_w where needed; the careful one raises the augmentation ρJᵀJ first, which
    /// leaves the step unchanged and makes the primal block positive definite whenever H + Σ
    /// is on the null space of J.
    fn factorise(
        &self,
        systems: &mut Systems,
        hessian: &[f64],
        jac: &[f64],
        sc: &Scaling,
        sigma: &[f64],
        barrier: &mut Barrier,
    ) -> Factorised {
        let s = &self.settings.interior_point;
        let nw = self.unknowns.count();
        let mu = barrier.mu;
        let delta_c = s.jacobian_regularization_value * mu.powf(s.jacobian_regularization_exponent);
        let (mut rho, mut delta_w) = (0.0f64, 0.0f64);
        let mut factorisations = 0u32;
        let mut inertia_ok = false;
        let delta_w_last = barrier.delta_w_last;
        let next_shift = |delta_w: f64| {
            if delta_w == 0.0 {
                if delta_w_last == 0.0 {
                    s.first_hessian_perturbation
                } else {
                    (delta_w_last / s.perturb_dec_fact).max(s.min_hessian_perturbation)
                }
            } else if delta_w_last == 0.0 {
                delta_w * s.perturb_inc_fact_first
            } else {
                delta_w * s.perturb_inc_fact
            }
        };
        if let Some(augmented) = systems.augmented.as_deref_mut() {
            // The augmented system: ρ raised ×100 up to its limit, then δ_w.
            let rho_start = (barrier.rho_last / 10.0).max(s.augmentation_min);
            rho = rho_start;
            while delta_w <= s.max_hessian_perturbation {
                factorisations += 1;
                let shift = Shift { delta_w, delta_c, rho };
                if augmented.factorise(hessian, jac, &sc.rows, sigma, shift) == Some(nw) {
                    inertia_ok = true;
                    break;
                }
                if rho < s.augmentation_max {
                    rho = (rho * 100.0).min(s.augmentation_max);
                } else {
                    delta_w = next_shift(delta_w);
                }
            }
            barrier.rho_last = if delta_w > 0.0 { rho_start } else { rho };
        } else {
            // The sparse system, shifted by δ_w where needed.
            while delta_w <= s.max_hessian_perturbation {
                factorisations += 1;
                let shift = Shift { delta_w, delta_c, rho: 0.0 };
                if systems.plain.factorise(hessian, jac, &sc.rows, sigma, shift) == Some(nw) {
                    inertia_ok = true;
                    break;
                }
                delta_w = next_shift(delta_w);
            }
        }
        Factorised { rho: inertia_ok.then_some(rho), delta_w, factorisations }
    }

    /// Right-hand side of the Newton system for the residual `r`: −(∇φ + Jᵀλ) − ρJᵀr, −r.
    fn newton_rhs(&self, newton: &Newton, r: &[f64]) -> Vec<f64> {
        let nw = self.unknowns.count();
        let m = r.len();
        let jt_r = self.jacobian_transpose(newton.jac, newton.row_scale, r);
        let mut rhs = vec![0.0; nw + m];
        for w in 0..nw {
            rhs[w] = -(newton.barrier_grad[w] + newton.jt_lambda[w]) - newton.rho * jt_r[w];
        }
        for i in 0..m {
            rhs[nw + i] = -r[i];
        }
        rhs
    }

    /// The primal-dual step from the solved Newton system: the primal and row parts, the
    /// bound multipliers' steps, and the fractions to the boundary.
    #[allow(clippy::too_many_arguments)]
    fn direction(
        &self,
        step: Vec<f64>,
        w_now: Vec<f64>,
        it: &Iterate,
        sc: &Scaling,
        mu: f64,
        tau: f64,
        residual: Vec<f64>,
    ) -> Direction {
        let nw = self.unknowns.count();
        let (dw, dl) = step.split_at(nw);
        let (dw, dl) = (dw.to_vec(), dl.to_vec());
        let (lo, hi) = (&sc.lo, &sc.hi);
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
        let alpha_max = fraction_to_boundary(&w_now, &dw, lo, hi, tau);
        let alpha_z =
            fraction_to_boundary_z(&it.z_lower, &dzl, tau).min(fraction_to_boundary_z(&it.z_upper, &dzu, tau));
        Direction { w_now, dw, dl, dzl, dzu, alpha_max, alpha_z, residual, tau }
    }

    /// Backtracking from the largest step along the direction until a trial point is
    /// acceptable to the filter (Wächter & Biegler's Algorithm A, steps ), with
    /// second-order corrections at the first trial when it raised the violation.
    fn filter_line_search(
        &self,
        system: &mut KktSystem,
        search: &Search,
        stat: &mut IterationStats,
    ) -> Option<Accepted> {
        let s = &self.settings.interior_point;
        let (theta, slope) = (search.theta, search.slope);
        let alpha_min = s.alpha_min_frac
            * if slope < 0.0 {
                s.gamma_theta
                    .min(s.gamma_phi * theta / -slope)
                    .min(s.delta * theta.powf(s.s_theta) / (-slope).powf(s.s_phi))
            } else {
                s.gamma_theta
            };
        let nx = self.unknowns.variables.len();
        let dir = search.dir;
        let mut alpha = dir.alpha_max;
        let mut tried_soc = false;
        while alpha >= alpha_min {
            let trial = self.moved(search.it, &dir.dw, alpha, nx);
            let Ok(values) = self.values(&trial, search.sc.objective, &search.sc.rows) else {
                alpha *= 0.5;
                continue;
            };
            let w_trial = self.primals(&trial);
            let trial_residual = self.scaled_residual_from(&values.c, &search.sc.rows, &trial.s);
            let theta_t = self.theta(&trial_residual);
            let phi_t = self.barrier_value(values.f, &w_trial, &search.sc.lo, &search.sc.hi, search.mu);
            let switching = slope < 0.0 && alpha * (-slope).powf(s.s_phi) > s.delta * theta.powf(s.s_theta);
            if let Some(f_type) = self.judge(search, alpha, switching, theta_t, phi_t) {
                return Some(Accepted { trial, f: values.f, f_type, alpha });
            }
            // Second-order corrections on the first trial, when the violation went up.
            if alpha == dir.alpha_max && !tried_soc && theta_t >= theta {
                tried_soc = true;
                let first = (alpha, switching, theta_t, trial_residual);
                if let Some(found) = self.second_order_corrections(system, search, first) {
                    stat.second_order_correction = true;
                    return Some(found);
                }
            }
            alpha *= 0.5;
        }
        None
    }

    /// Whether a trial point with violation `theta_t` and barrier value `phi_t` at step length
    /// `alpha` is accepted: sufficient decrease (Armijo on φ in the switching case, else of θ
    /// or φ) and acceptable to the filter. `Some(f_type)` when accepted.
    fn judge(&self, search: &Search, alpha: f64, switching: bool, theta_t: f64, phi_t: f64) -> Option<bool> {
        let s = &self.settings.interior_point;
        let (theta, phi) = (search.theta, search.phi);
        let theta_min = search.barrier.theta_min;
        let armijo = phi_t <= phi + s.eta_phi * alpha * search.slope;
        let ok = if theta <= theta_min && switching {
            armijo
        } else {
            theta_t <= (1.0 - s.gamma_theta) * theta || phi_t <= phi - s.gamma_phi * theta
        };
        // Beyond IPOPT's absolute θ_max: no step may multiply the violation by more than
        // `violation_growth_max`.
        let theta_cap = search.barrier.theta_max.min((s.violation_growth_max * theta).max(theta_min));
        let to_filter =
            theta_t <= theta_cap && search.barrier.filter.iter().all(|&(ft, fp)| theta_t < ft || phi_t < fp);
        (ok && phi_t.is_finite() && to_filter).then_some(theta <= theta_min && switching && armijo)
    }

    /// Up to `max_soc` second-order corrections of the first trial (step length, switching
    /// condition, violation and residual there): the Newton system solved again for the
    /// accumulated residual, stopped when the violation falls by less than κ_soc.
    fn second_order_corrections(
        &self,
        system: &mut KktSystem,
        search: &Search,
        first: (f64, bool, f64, Vec<f64>),
    ) -> Option<Accepted> {
        let s = &self.settings.interior_point;
        let (alpha, switching, theta_t, mut trial_c) = first;
        let (theta, dir, sc) = (search.theta, search.dir, search.sc);
        let nw = self.unknowns.count();
        let nx = self.unknowns.variables.len();
        let mut c_soc: Vec<f64> = dir.residual.iter().map(|r| alpha * r).collect();
        let mut theta_prev = theta;
        let mut theta_soc = theta_t;
        for _ in 0..s.max_soc {
            if theta_soc >= theta_prev * s.kappa_soc && theta_prev != theta {
                break;
            }
            c_soc.iter_mut().zip(&trial_c).for_each(|(a, b)| *a += b);
            let mut rhs = self.newton_rhs(search.newton, &c_soc);
            system.solve(&mut rhs);
            let dw_soc = &rhs[..nw];
            let a_soc = fraction_to_boundary(&dir.w_now, dw_soc, &sc.lo, &sc.hi, dir.tau);
            let trial_soc = self.moved(search.it, dw_soc, a_soc, nx);
            let Ok(v) = self.values(&trial_soc, sc.objective, &sc.rows) else { break };
            let w_soc = self.primals(&trial_soc);
            let r_soc = self.scaled_residual_from(&v.c, &sc.rows, &trial_soc.s);
            let th = self.theta(&r_soc);
            let ph = self.barrier_value(v.f, &w_soc, &sc.lo, &sc.hi, search.mu);
            // The Armijo condition of a correction is on the first trial's step length.
            if let Some(f_type) = self.judge(search, alpha, switching, th, ph) {
                return Some(Accepted { trial: trial_soc, f: v.f, f_type, alpha: a_soc });
            }
            theta_prev = theta_soc;
            theta_soc = th;
            trial_c = r_soc;
        }
        None
    }

    /// No acceptable step: acceptable residuals end the solve; otherwise feasibility
    /// restoration from here, the current point joining the filter so that the solve does not
    /// come back to it.
    fn recover(
        &self,
        k: usize,
        run: &mut Progress,
        (kkt_now, theta, phi, tau): (KktResiduals, f64, f64, f64),
        mut stat: IterationStats,
    ) -> Result<(), End> {
        let Progress { systems, point, sc, barrier, stats, .. } = run;
        let sc = &*sc;
        if kkt_now.max() <= self.settings.acceptable_tolerance {
            stats.push(stat);
            return Err((Status::Acceptable, format!("no further progress at iteration {k}; residuals acceptable")));
        }
        let careful = systems.augmented.is_some();
        barrier.filter.push((theta, phi));
        let mut restored = Evaluated {
            it: point.it.clone(),
            f: point.f,
            g: point.g.clone(),
            c: point.c.clone(),
            jac: point.jac.clone(),
        };
        let t_restore = Instant::now();
        let outcome = self.restore(systems.plain, &mut restored, sc, barrier, tau, careful);
        stat.line_search_ms += elapsed_ms(t_restore);
        stat.interior_point_mut().restoration = true;
        stats.push(stat);
        match outcome {
            Ok(()) => {}
            Err(Restoration::LocallyInfeasible(why)) => {
                return Err((Status::Infeasible, format!("locally infeasible at iteration {k}: {why}")));
            }
            Err(Restoration::Failed(why)) => {
                let why = format!("the line search found no acceptable step at iteration {k} and {why}");
                return Err((Status::NumericalError, why));
            }
        }
        *point = restored;
        // Multipliers that fit the new point (IPOPT resets them after restoration too): least
        // squares, else zero; large bound multipliers back to 1. (The careful mode, whose
        // restoration stays closer, keeps them.)
        if !careful {
            let m = self.problem.num_constraints();
            point.it.lambda = self
                .least_squares_multipliers(systems.plain, &point.g, &point.jac, sc, &point.it)
                .unwrap_or_else(|| vec![0.0; m]);
            let largest = self.settings.interior_point.constr_mult_init_max;
            for z in point.it.z_lower.iter_mut().chain(point.it.z_upper.iter_mut()) {
                if *z > largest {
                    *z = 1.0;
                }
            }
        }
        Ok(())
    }

    /// Takes the accepted step: the filter augmented unless it was an f-type step, λ moved with
    /// the primal step and the bound multipliers with their own (then safeguarded), the
    /// derivatives evaluated at the new point.
    fn accept(
        &self,
        k: usize,
        run: &mut Progress,
        accepted: Accepted,
        dir: &Direction,
        (theta, phi): (f64, f64),
        mut stat: IterationStats,
    ) -> Result<(), End> {
        let Progress { point, sc, barrier, stats, .. } = run;
        let s = &self.settings.interior_point;
        let p = self.problem;
        let Accepted { mut trial, f, f_type, alpha } = accepted;
        if !f_type {
            barrier.filter.push(((1.0 - s.gamma_theta) * theta, phi - s.gamma_phi * theta));
        }
        stat.step_length = alpha;
        let it = &point.it;
        trial.lambda = it.lambda.iter().zip(&dir.dl).map(|(l, d)| l + alpha * d).collect();
        for w in 0..self.unknowns.count() {
            trial.z_lower[w] = it.z_lower[w] + dir.alpha_z * dir.dzl[w];
            trial.z_upper[w] = it.z_upper[w] + dir.alpha_z * dir.dzu[w];
        }
        trial.safeguard_bound_multipliers(&self.primals(&trial), &sc.lo, &sc.hi, barrier.mu, s.kappa_sigma);
        let t_deriv = Instant::now();
        let derivatives = p
            .objective_gradient(&trial.x, &mut point.g)
            .and_then(|_| p.constraint_jacobian(&trial.x, &mut point.c, &mut point.jac));
        stat.derivatives_ms += elapsed_ms(t_deriv);
        stats.push(stat);
        point.it = trial;
        point.f = f;
        derivatives.map_err(|e| (Status::NumericalError, format!("{e} at iteration {k}")))
    }

    /// Row multipliers minimising the dual residual ‖∇f + Jᵀλ − z_L + z_U‖ (IPOPT's
    /// initialisation), unless they come out above `constr_mult_init_max`.
    fn least_squares_multipliers(
        &self,
        kkt: &mut KktSystem,
        g: &[f64],
        jac: &[f64],
        sc: &Scaling,
        it: &Iterate,
    ) -> Option<Vec<f64>> {
        let nw = self.unknowns.count();
        let m = self.problem.num_constraints();
        let identity = vec![1.0; nw];
        let zero_hessian = vec![0.0; self.problem.hessian_nonzeros()];
        let shift = Shift { delta_w: 0.0, delta_c: 1e-8, rho: 0.0 };
        if kkt.factorise(&zero_hessian, jac, &sc.rows, &identity, shift) != Some(nw) {
            return None;
        }
        let grad = self.scaled_gradient(g, sc.objective);
        let mut rhs = vec![0.0; nw + m];
        for w in 0..nw {
            rhs[w] = -(grad[w] - it.z_lower[w] + it.z_upper[w]);
        }
        kkt.solve(&mut rhs);
        let lambda = rhs.split_off(nw);
        let largest = lambda.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        (largest.is_finite() && largest <= self.settings.interior_point.constr_mult_init_max).then_some(lambda)
    }

    /// Feasibility restoration, simpler than IPOPT's: Newton steps towards `r(w) = 0` of least
    /// norm in the metric Σ + ζI (the barrier's curvature keeps them inside the bounds, ζ keeps
    /// the system definite), each backtracked until the violation θ decreases, until θ has
    /// fallen by a tenth and the point is acceptable to the filter.
    fn restore(
        &self,
        kkt: &mut KktSystem,
        point: &mut Evaluated,
        sc: &Scaling,
        barrier: &Barrier,
        tau: f64,
        careful: bool,
    ) -> Result<(), Restoration> {
        let p = self.problem;
        let s = &self.settings.interior_point;
        let mu = barrier.mu;
        // Whether the last step's linearisation could reduce the violation at all: when it
        // cannot (Jᵀr ≈ 0 in the restoration's metric, r orthogonal to what the constraints can
        // move), the violation is at a stationary point and the problem locally infeasible.
        let mut stuck = false;
        let (nw, m) = (self.unknowns.count(), p.num_constraints());
        let (lo, hi) = (&sc.lo, &sc.hi);
        let zero_hessian = vec![0.0; p.hessian_nonzeros()];
        // Proximity to the point where the restoration starts: strong enough that it does
        // not wander off to a far (and costly) feasible point.
        let proximity = if careful { mu.sqrt() } else { s.restoration_proximity };
        let mut theta_start = None;
        for _ in 0..s.restoration_max_iterations {
            let residual = self.scaled_residual(&point.c, &sc.rows, &point.it.s);
            let theta = self.theta(&residual);
            let theta_start = *theta_start.get_or_insert(theta);
            let w_now = self.primals(&point.it);
            let mut metric = point.it.barrier_curvature(&w_now, lo, hi);
            metric.iter_mut().for_each(|v| *v += proximity);
            let delta_c = s.jacobian_regularization_value * mu.powf(s.jacobian_regularization_exponent);
            let shift = Shift { delta_w: 0.0, delta_c, rho: 0.0 };
            if kkt.factorise(&zero_hessian, &point.jac, &sc.rows, &metric, shift) != Some(nw) {
                return Err(Restoration::Failed("the restoration's system is singular".into()));
            }
            let mut step = vec![0.0; nw + m];
            for i in 0..m {
                step[nw + i] = -residual[i];
            }
            kkt.solve(&mut step);
            let predicted = self.theta(&self.linearised_residual(&residual, &point.jac, &sc.rows, &step[..nw]));
            stuck = predicted >= LINEAR_PROGRESS * theta && theta > self.settings.tolerance;
            let Some((mut trial, f, theta_t)) = self.restoration_step(point, &step[..nw], &w_now, sc, theta, tau)
            else {
                return Err(if stuck {
                    Restoration::LocallyInfeasible(format!(
                        "the violation {theta:.2e} cannot be reduced: no step reduces it to first order (the linearised violation {predicted:.2e})"
                    ))
                } else {
                    Restoration::Failed(format!(
                        "the restoration phase could not reduce the violation below {theta:.2e}"
                    ))
                });
            };
            // Bound multipliers stay within the safeguard of the new slacks.
            let w_trial = self.primals(&trial);
            trial.safeguard_bound_multipliers(&w_trial, lo, hi, mu, s.kappa_sigma);
            p.objective_gradient(&trial.x, &mut point.g)
                .and_then(|_| p.constraint_jacobian(&trial.x, &mut point.c, &mut point.jac))
                .map_err(|e| Restoration::Failed(format!("the restoration phase met {e}")))?;
            point.it = trial;
            point.f = f;
            let phi = self.barrier_value(f, &w_trial, lo, hi, mu);
            if theta_t <= 0.9 * theta_start
                && theta_t <= barrier.theta_max
                && barrier.filter.iter().all(|&(ft, fp)| theta_t < ft || phi < fp)
            {
                return Ok(());
            }
        }
        let why = format!(
            "the restoration phase did not return to the filter in {} iterations",
            s.restoration_max_iterations
        );
        Err(if stuck {
            Restoration::LocallyInfeasible(format!(
                "{why}, and its last step could not reduce the violation to first order"
            ))
        } else {
            Restoration::Failed(why)
        })
    }

    /// The scaled residual `r + J·dw` the step `dw` over the primals predicts (slacks enter
    /// with −1).
    fn linearised_residual(&self, residual: &[f64], jac: &[f64], row_scale: &[f64], dw: &[f64]) -> Vec<f64> {
        let p = self.problem;
        let mut out = residual.to_vec();
        for (k, (&r, &v)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            if let Some(w) = self.unknowns.primal_of_variable[v] {
                out[r] += jac[k] * row_scale[r] * dw[w];
            }
        }
        let nx = self.unknowns.variables.len();
        for (s, &r) in self.unknowns.slack_rows.iter().enumerate() {
            out[r] -= dw[nx + s];
        }
        out
    }

    /// One restoration step backtracked from the fraction to the boundary until θ decreases:
    /// the trial iterate, its scaled objective and violation.
    fn restoration_step(
        &self,
        point: &Evaluated,
        dw: &[f64],
        w_now: &[f64],
        sc: &Scaling,
        theta: f64,
        tau: f64,
    ) -> Option<(Iterate, f64, f64)> {
        let nx = self.unknowns.variables.len();
        let mut alpha = fraction_to_boundary(w_now, dw, &sc.lo, &sc.hi, tau);
        while alpha > 1e-10 {
            let trial = self.moved(&point.it, dw, alpha, nx);
            if let Ok(v) = self.values(&trial, sc.objective, &sc.rows) {
                let theta_t = self.theta(&self.scaled_residual_from(&v.c, &sc.rows, &trial.s));
                if theta_t <= (1.0 - 1e-4 * alpha) * theta {
                    return Some((trial, v.f, theta_t));
                }
            }
            alpha *= 0.5;
        }
        None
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
        let s_max = self.settings.interior_point.s_max;
        let s_d = (s_max.max((lambda_sum + z_sum) / ((m + z_count).max(1) as f64))) / s_max;
        let s_c = (s_max.max(z_sum / (z_count.max(1) as f64))) / s_max;
        let primal = residual.iter().fold(0.0f64, |a, r| a.max(r.abs()));
        KktResiduals { primal, dual: dual / s_d, complementarity: compl / s_c }
    }

    fn unscaled_violation(&self, c: &[f64]) -> f64 {
        let (cl, cu) = self.problem.constraint_bounds();
        c.iter().enumerate().fold(0.0f64, |a, (i, &v)| a.max((cl[i] - v).max(v - cu[i]).max(0.0)))
    }

    fn finish(
        &self,
        status: Status,
        message: String,
        it: Iterate,
        sc: &Scaling,
        iterations: Vec<IterationStats>,
        start: Instant,
    ) -> SolveResult {
        let p = self.problem;
        let n = p.num_variables();
        // Multipliers of the problem as given: λ_i = d_i λ̃_i / σ_f; ζ = (z_U − z_L) / σ_f.
        let constraint_multipliers: Vec<f64> =
            it.lambda.iter().zip(&sc.rows).map(|(l, d)| l * d / sc.objective).collect();
        let mut bound_multipliers = vec![0.0; n];
        for (w, &j) in self.unknowns.variables.iter().enumerate() {
            bound_multipliers[j] = (it.z_upper[w] - it.z_lower[w]) / sc.objective;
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

/// How the factorisation went: the augmentation ρ it took (`None`: no shift gave the right
/// inertia), the shift δ_w, and how many factorisations it took.
struct Factorised {
    rho: Option<f64>,
    delta_w: f64,
    factorisations: u32,
}

/// What the filter line search of an iteration looks at.
struct Search<'a> {
    newton: &'a Newton<'a>,
    dir: &'a Direction,
    it: &'a Iterate,
    sc: &'a Scaling,
    mu: f64,
    /// Violation θ and barrier value φ at the iterate, and φ's slope along the step.
    theta: f64,
    phi: f64,
    slope: f64,
    barrier: &'a Barrier,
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
