//! Sequential quadratic programming over Clarabel.
//!
//! Each iteration linearises the constraints, builds the exact Hessian of the Lagrangian from
//! the blocks' second derivatives (convexified per block where it is not positive definite),
//! solves the step's QP with Clarabel (built once, then updated in place), and globalises with
//! an ℓ1 merit function, Armijo backtracking and a second-order correction against the
//! Maratos effect. When the linearised constraints are inconsistent it switches to the elastic
//! (ℓ1-penalised, Sℓ1QP) form of the QP; if even that can no longer reduce the violation the
//! problem is declared locally infeasible.

use std::time::Instant;

use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, SymmetricEigen};

use super::problem::{NonFinite, Problem, scatter_upper};
use super::qp::StepQp;
use super::settings::{Convexification, Settings};

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Status {
    /// KKT residuals at or below `tolerance`.
    Converged,
    /// Stopped (iteration or time limit, or no further progress) with residuals at or below
    /// `acceptable_tolerance`.
    Acceptable,
    /// Iteration limit reached.
    MaxIterations,
    /// Time limit reached.
    TimeLimit,
    /// The constraints cannot be satisfied (a stationary point of the constraint violation).
    Infeasible,
    /// The objective decreases without bound on the feasible set.
    Unbounded,
    /// A block returned NaN or infinity, or the QP solver failed.
    NumericalError,
}

impl Status {
    /// The name, e.g. `Converged`.
    pub fn name(self) -> &'static str {
        match self {
            Status::Converged => "Converged",
            Status::Acceptable => "Acceptable",
            Status::MaxIterations => "MaxIterations",
            Status::TimeLimit => "TimeLimit",
            Status::Infeasible => "Infeasible",
            Status::Unbounded => "Unbounded",
            Status::NumericalError => "NumericalError",
        }
    }

    /// Converged or acceptable.
    pub fn is_success(self) -> bool {
        matches!(self, Status::Converged | Status::Acceptable)
    }
}

/// Scaled KKT residuals (as in IPOPT: dual and complementarity divided by a multiplier scale).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KktResiduals {
    /// Largest constraint violation.
    pub primal: f64,
    /// Largest entry of the Lagrangian's gradient, scaled.
    pub dual: f64,
    /// Largest complementarity product (and multiplier sign violation), scaled.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the three.
    pub fn max(&self) -> f64 {
        self.primal.max(self.dual).max(self.complementarity)
    }
}

/// What one iteration did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationStats {
    /// Iteration number, from 0.
    pub iteration: usize,
    /// Objective at the start of the iteration.
    pub objective: f64,
    /// ℓ∞ constraint violation at the start of the iteration.
    pub constraint_violation: f64,
    /// KKT residuals at the start of the iteration.
    pub kkt: KktResiduals,
    /// Accepted step length α.
    pub step_length: f64,
    /// Merit penalty ν.
    pub penalty: f64,
    /// Whether the QP was the elastic one.
    pub elastic: bool,
    /// Whether the accepted step came from a second-order correction.
    pub second_order_correction: bool,
    /// Wall time in QP solves (ms), including Clarabel's setup or update.
    pub qp_ms: f64,
    /// Clarabel iterations, summed over the iteration's QPs.
    pub qp_iterations: u32,
    /// Wall time evaluating gradients, Jacobian and Hessian (ms).
    pub derivatives_ms: f64,
    /// Wall time evaluating values in the line search (ms).
    pub line_search_ms: f64,
    /// δ added to the exact Hessian's diagonal for the step.
    pub regularization: f64,
    /// ρ of the augmentation ρ·J_Eᵀ J_E for the step.
    pub augmentation: f64,
    /// Whether the step used the per-block convexified Hessian.
    pub convexified: bool,
    /// Wall time making the QP convex: factorisations while searching ρ and δ (ms).
    pub convexification_ms: f64,
    /// The barrier parameter μ (interior point; 0 for the SQP).
    #[serde(default)]
    pub barrier: f64,
    /// Whether the interior point went through feasibility restoration in this iteration.
    #[serde(default)]
    pub restoration: bool,
}

/// The result of a solve. A solve that did not converge says so in `status`; `x` is then the
/// last iterate, not a solution.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolveResult {
    /// How the solve ended.
    pub status: Status,
    /// A sentence on why (which block returned NaN, which limit was hit, …).
    pub message: String,
    /// Final iterate.
    pub x: Vec<f64>,
    /// Constraint multipliers λ, one per row (∇f + Jᵀλ + ζ = 0; λ > 0 at an active upper bound).
    pub constraint_multipliers: Vec<f64>,
    /// Bound multipliers ζ, one per variable.
    pub bound_multipliers: Vec<f64>,
    /// Objective at `x`.
    pub objective: f64,
    /// Final KKT residuals.
    pub kkt: KktResiduals,
    /// Per-iteration statistics.
    pub iterations: Vec<IterationStats>,
    /// Total wall time (ms).
    pub solve_ms: f64,
    /// How many Clarabel solvers were built during this solve (the rest were updated in place).
    pub qp_builds: usize,
}

impl SolveResult {
    /// A solve that ended before its first iteration: no multipliers, NaN residuals.
    pub(crate) fn failed(problem: &Problem, status: Status, message: String, x: Vec<f64>, start: Instant) -> Self {
        Self {
            status,
            message,
            objective: problem.objective(&x).unwrap_or(f64::NAN),
            x,
            constraint_multipliers: vec![0.0; problem.num_constraints()],
            bound_multipliers: vec![0.0; problem.num_variables()],
            kkt: KktResiduals { primal: f64::NAN, dual: f64::NAN, complementarity: f64::NAN },
            iterations: Vec::new(),
            solve_ms: elapsed_ms(start),
            qp_builds: 0,
        }
    }

    /// Number of SQP iterations.
    pub fn iteration_count(&self) -> usize {
        self.iterations.len()
    }

    /// Total time in QP solves (ms).
    pub fn qp_ms(&self) -> f64 {
        self.iterations.iter().map(|i| i.qp_ms).sum()
    }

    /// Total time evaluating derivatives (ms).
    pub fn derivatives_ms(&self) -> f64 {
        self.iterations.iter().map(|i| i.derivatives_ms).sum()
    }

    /// Total time making the QPs convex (ms).
    pub fn convexification_ms(&self) -> f64 {
        self.iterations.iter().map(|i| i.convexification_ms).sum()
    }
}

/// The SQP solver for one problem. Keep it to solve the same problem again from other starts:
/// its QP solvers are reused and updated in place.
pub struct Sqp<'p> {
    problem: &'p Problem,
    settings: Settings,
    qp: Option<StepQp>,
    elastic_qp: Option<StepQp>,
    diagonal: Vec<usize>,
}

/// Evaluated problem functions at a point.
struct Point {
    x: Vec<f64>,
    f: f64,
    g: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
}

fn elapsed_ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl<'p> Sqp<'p> {
    /// A solver for `problem`.
    pub fn new(problem: &'p Problem, settings: Settings) -> Self {
        let diagonal = problem
            .hess_rows
            .iter()
            .zip(&problem.hess_cols)
            .enumerate()
            .filter(|(_, (r, c))| r == c)
            .map(|(k, _)| k)
            .collect();
        Self { problem, settings, qp: None, elastic_qp: None, diagonal }
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Solves from the problem's initial point.
    pub fn solve(&mut self) -> SolveResult {
        let x0 = self.problem.initial_point().to_vec();
        self.solve_from(&x0, None)
    }

    /// Solves from `x0`, optionally warm-started with constraint and bound multipliers.
    pub fn solve_from(&mut self, x0: &[f64], multipliers: Option<(&[f64], &[f64])>) -> SolveResult {
        let start = Instant::now();
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let fail = |status: Status, message: String, x: Vec<f64>| SolveResult::failed(p, status, message, x, start);
        if x0.len() != n || x0.iter().any(|v| !v.is_finite()) {
            return fail(Status::NumericalError, format!("the start point needs {n} finite values"), vec![0.0; n]);
        }
        let (mut lambda, mut zeta) = match multipliers {
            Some((l, z)) if l.len() == m && z.len() == n && l.iter().chain(z).all(|v| v.is_finite()) => {
                (l.to_vec(), z.to_vec())
            }
            Some(_) => {
                return fail(
                    Status::NumericalError,
                    format!("warm-start multipliers need {m} + {n} finite values"),
                    x0.to_vec(),
                );
            }
            None => (vec![0.0; m], vec![0.0; n]),
        };
        let (xl, xu) = p.variable_bounds();
        let x: Vec<f64> = x0.iter().enumerate().map(|(j, v)| v.clamp(xl[j], xu[j])).collect();
        let mut point = match self.evaluate(x) {
            Ok(pt) => pt,
            Err((e, x)) => return fail(Status::NumericalError, format!("{e} at the start point"), x),
        };
        if let Err(e) = self.ensure_qps() {
            return fail(Status::NumericalError, e, point.x);
        }
        let mut builds_before = self.qp_builds();
        let mut stats: Vec<IterationStats> = Vec::new();
        let mut penalty = self.settings.initial_penalty;
        let mut regularization = 0.0f64;
        let mut status = Status::MaxIterations;
        let mut message = format!("iteration limit ({}) reached", self.settings.max_iterations);
        let mut kkt = self.kkt(&point, &lambda, &zeta);
        let mut stalls = 0usize;
        let mut exact_delta = 0.0f64;
        let mut augmentation = 1.0f64;
        // A Levenberg–Marquardt shift, raised when the line search has to shorten the step and
        // lowered when full steps are accepted: it plays the part of a trust region (a floor on
        // δ with the exact Hessian, a shift of the convexified one otherwise).
        let mut trust_delta = 0.0f64;
        // Ends the solve with the loop's current state.
        macro_rules! finish {
            ($status:expr, $message:expr) => {
                return self.finish($status, $message, point, lambda, zeta, kkt, stats, start, builds_before)
            };
        }
        for k in 0..self.settings.max_iterations {
            kkt = self.kkt(&point, &lambda, &zeta);
            if kkt.max() <= self.settings.tolerance {
                status = Status::Converged;
                message = format!("converged in {k} iterations");
                break;
            }
            if start.elapsed().as_secs_f64() > self.settings.max_time {
                status = Status::TimeLimit;
                message = format!("time limit ({} s) reached", self.settings.max_time);
                break;
            }
            if point.f < self.settings.unbounded_objective && kkt.primal <= self.settings.tolerance {
                status = Status::Unbounded;
                message = format!("objective {} is below the unboundedness threshold", point.f);
                break;
            }
            let mut it = IterationStats {
                iteration: k,
                objective: point.f,
                constraint_violation: kkt.primal,
                kkt,
                penalty,
                convexified: self.settings.convexification == Convexification::BlockEigenvalues,
                ..Default::default()
            };

            // Hessian of the Lagrangian into the QP. `Exact`: the exact Hessian, augmented by
            // ρ·J_Eᵀ J_E (which leaves the step unchanged) and, if that is not enough, shifted by
            // δ·I, with ρ and δ raised until Clarabel solves the QP with positive curvature along
            // the step; per-block convexification when neither helps. `BlockEigenvalues`: the
            // convexified Hessian at once.
            let mut exact = self.settings.convexification == Convexification::Exact;
            let mut unbounded_probe: Option<super::qp::QpOutcome> = None;
            let mut probed = false;
            let t = Instant::now();
            // With per-block convexification the trust-region shift is added to the Hessian
            // itself (with `Exact` it is a floor on δ, below).
            let block_shift = if exact { 0.0 } else { trust_delta };
            if let Err(e) = self.assemble_hessian(&point.x, &lambda, regularization + block_shift, exact) {
                finish!(Status::NumericalError, format!("{e} at iteration {k}"));
            }
            // Equalities and fixed variables take part in the augmentation. (Active inequalities
            // and bounds do not: a constant ρ on them holds the iterate at a bound it should
            // leave.)
            let (c_lo, c_hi) = p.constraint_bounds();
            let (v_lo, v_hi) = p.variable_bounds();
            let active_rows: Vec<bool> = (0..m).map(|i| c_lo[i] == c_hi[i]).collect();
            let active_vars: Vec<bool> = (0..n).map(|j| v_lo[j] == v_hi[j]).collect();
            // Without equalities or fixed variables the augmentation is empty: only δ can help.
            let augmented_anything = active_rows.iter().chain(&active_vars).any(|a| *a);
            it.derivatives_ms += elapsed_ms(t);
            let t = Instant::now();
            let qp = self.qp.as_mut().expect("QP built by ensure_qps");
            qp.set_jacobian(&point.jac);
            if exact {
                // The smallest shift δ (from the last iteration's, ÷4) for which some
                // augmentation ρ ≤ 1e6 makes P positive definite (checked by factorisation),
                // and the smallest such ρ (from the last iteration's, ÷10).
                let rho_start = augmentation;
                let (mut rho, mut delta) = (rho_start, exact_delta.max(trust_delta));
                loop {
                    qp.compose(rho, delta, &point.jac, &active_rows, &active_vars);
                    if qp.is_positive_definite() {
                        break;
                    }
                    if rho < 1e6 && augmented_anything {
                        rho *= 10.0;
                    } else if delta == 0.0 && !probed {
                        // Before shifting: is the QP unbounded as it stands? Then the problem
                        // may be, and the shift would only hide it.
                        qp.compose(rho_start, 0.0, &point.jac, &active_rows, &active_vars);
                        qp.set_point(p, &point.g, &point.c, &point.x, 0.0);
                        let t = Instant::now();
                        let probe = qp.solve();
                        it.qp_ms += elapsed_ms(t);
                        match probe {
                            Ok(o)
                                if matches!(
                                    o.status,
                                    SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible
                                ) =>
                            {
                                unbounded_probe = Some(o);
                                break;
                            }
                            Ok(o) => it.qp_iterations += o.iterations,
                            Err(_) => {}
                        }
                        rho = rho_start;
                        delta = 1e-4;
                        probed = true;
                    } else if delta < 1e4 {
                        rho = rho_start;
                        delta = if delta == 0.0 { 1e-4 } else { delta * 10.0 };
                    } else {
                        exact = false;
                        break;
                    }
                }
                if exact {
                    it.regularization = delta;
                    it.augmentation = rho;
                    augmentation = (rho / 10.0).max(1e-2);
                    exact_delta = if delta > 1e-12 { delta / 4.0 } else { 0.0 };
                } else {
                    // No shift and augmentation up to the limits made P convex: this iteration
                    // uses the per-block convexified Hessian.
                    it.convexified = true;
                    augmentation = 1.0;
                    exact_delta = 0.0;
                }
            }
            if !exact {
                // Falling back from the exact Hessian: assemble the convexified one (with
                // per-block convexification throughout it is already there).
                if self.settings.convexification == Convexification::Exact
                    && let Err(e) = self.assemble_hessian(&point.x, &lambda, regularization + trust_delta, false)
                {
                    finish!(Status::NumericalError, format!("{e} at iteration {k}"));
                }
                let qp = self.qp.as_mut().expect("QP built by ensure_qps");
                qp.compose(0.0, 0.0, &point.jac, &active_rows, &active_vars);
            }
            // The search for ρ and δ (factorisations, and the one unbounded probe's QP, which
            // is also counted in the QP time).
            it.convexification_ms += elapsed_ms(t);
            let qp = self.qp.as_mut().expect("QP built by ensure_qps");
            let outcome = match unbounded_probe {
                Some(o) => o,
                None => {
                    qp.set_point(p, &point.g, &point.c, &point.x, 0.0);
                    let t = Instant::now();
                    let outcome = match qp.solve() {
                        Ok(o) => o,
                        Err(e) => {
                            finish!(Status::NumericalError, e);
                        }
                    };
                    it.qp_ms += elapsed_ms(t);
                    it.qp_iterations += outcome.iterations;
                    outcome
                }
            };
            let qp = self.qp.as_mut().expect("QP built by ensure_qps");
            let violation = l1_violation(p, &point.c);
            let (d, lambda_qp, zeta_qp, linear_violation) = match outcome.status {
                SolverStatus::Solved | SolverStatus::AlmostSolved => {
                    let (l, z) = qp.multipliers(&outcome.z, m, &outcome.x[..n], &point.jac);
                    (outcome.x[..n].to_vec(), l, z, 0.0)
                }
                SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                    it.elastic = true;
                    match self.elastic_step(&point, &lambda, &mut penalty, violation, &mut it) {
                        Ok(Some(step)) => step,
                        Ok(None) => {
                            stats.push(it);
                            finish!(
                                Status::Infeasible,
                                format!(
                                    "locally infeasible: at iteration {k} no step reduces the constraint violation ({:.3e}) any further",
                                    kkt.primal
                                )
                            );
                        }
                        Err(e) => {
                            finish!(Status::NumericalError, e);
                        }
                    }
                }
                SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                    // The QP is unbounded along a direction; see whether the NLP is too.
                    let direction = outcome.x[..n].to_vec();
                    if self.unbounded_along(&point, &direction, violation) {
                        stats.push(it);
                        finish!(
                            Status::Unbounded,
                            format!("the objective decreases without bound along a feasible direction (iteration {k})")
                        );
                    }
                    regularization = (regularization * 100.0).max(1e-6);
                    stats.push(it);
                    continue;
                }
                other => {
                    regularization = (regularization * 100.0).max(1e-8);
                    stalls += 1;
                    stats.push(it);
                    if stalls > 5 {
                        finish!(
                            Status::NumericalError,
                            format!("the QP solver failed repeatedly ({other:?}) at iteration {k}")
                        );
                    }
                    continue;
                }
            };

            // Merit penalty: large enough for the step to be a descent direction.
            let lambda_max = lambda_qp.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if penalty < 1.1 * lambda_max {
                penalty = (1.5 * lambda_max).max(penalty);
            }
            it.penalty = penalty;
            let merit0 = point.f + penalty * violation;
            let slope = dot(&point.g, &d) + penalty * (linear_violation - violation);
            let tiny = 1e-14 * (1.0 + merit0.abs());

            // Backtracking line search on the ℓ1 merit, with one second-order correction.
            let t = Instant::now();
            let mut alpha = 1.0;
            let mut accepted: Option<(Vec<f64>, f64, Vec<f64>)> = None;
            let mut last_non_finite: Option<NonFinite> = None;
            let mut soc_tried = !self.settings.second_order_correction;
            while alpha >= self.settings.min_step {
                let trial = step(&point.x, &d, alpha, xl, xu);
                match self.values(&trial) {
                    Ok((f, c)) => {
                        let merit = f + penalty * l1_violation(p, &c);
                        if merit <= merit0 + self.settings.armijo * alpha * slope.min(0.0) + tiny {
                            accepted = Some((trial, f, c));
                            break;
                        }
                        if alpha == 1.0 && !soc_tried {
                            soc_tried = true;
                            if let Some(found) =
                                self.second_order_correction(&point, &d, &c, penalty, merit0, slope, &mut it)
                            {
                                accepted = Some(found);
                                it.second_order_correction = true;
                                break;
                            }
                        }
                    }
                    Err(e) => last_non_finite = Some(e),
                }
                alpha *= 0.5;
            }
            it.line_search_ms += elapsed_ms(t);
            let Some((x_new, f_new, c_new)) = accepted else {
                stats.push(it);
                if kkt.max() <= self.settings.acceptable_tolerance {
                    finish!(Status::Acceptable, format!("no further progress at iteration {k}; residuals acceptable"));
                }
                if regularization < 1e4 {
                    // Shorten the next step by regularising the QP, as a trust region would.
                    regularization = (regularization * 100.0).max(1e-4);
                    continue;
                }
                let why = match last_non_finite {
                    Some(e) => format!("{e} at every trial point of the line search (iteration {k})"),
                    None => format!("the line search found no decrease of the merit function (iteration {k})"),
                };
                finish!(Status::NumericalError, why);
            };
            it.step_length = if it.second_order_correction { 1.0 } else { alpha };
            if self.settings.convexification != Convexification::None {
                if it.step_length < 1.0 {
                    trust_delta = trust_delta.max(it.regularization).max(1e-6) * 4.0;
                } else {
                    trust_delta = if trust_delta > 1e-8 { trust_delta / 4.0 } else { 0.0 };
                }
            }

            // Move, and evaluate derivatives at the new point.
            let t = Instant::now();
            let mut g = vec![0.0; n];
            let mut jac = vec![0.0; p.jacobian_nonzeros()];
            let mut c_check = vec![0.0; m];
            let derivatives = p
                .objective_gradient(&x_new, &mut g)
                .and_then(|_| p.constraint_jacobian(&x_new, &mut c_check, &mut jac));
            it.derivatives_ms += elapsed_ms(t);
            stats.push(it);
            if let Err(e) = derivatives {
                finish!(Status::NumericalError, format!("{e} at iteration {k}"));
            }
            point = Point { x: x_new, f: f_new, g, c: c_new, jac };
            lambda = lambda_qp;
            zeta = zeta_qp;
            regularization = if regularization > 1e-12 { regularization / 10.0 } else { 0.0 };
        }
        if status == Status::MaxIterations || status == Status::TimeLimit {
            kkt = self.kkt(&point, &lambda, &zeta);
            if kkt.max() <= self.settings.tolerance {
                status = Status::Converged;
                message = format!("converged in {} iterations", stats.len());
            } else if kkt.max() <= self.settings.acceptable_tolerance {
                message = format!("{message}; residuals acceptable ({:.1e})", kkt.max());
                status = Status::Acceptable;
            }
        }
        builds_before = builds_before.min(self.qp_builds());
        self.finish(status, message, point, lambda, zeta, kkt, stats, start, builds_before)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        status: Status,
        message: String,
        point: Point,
        lambda: Vec<f64>,
        zeta: Vec<f64>,
        kkt: KktResiduals,
        iterations: Vec<IterationStats>,
        start: Instant,
        builds_before: usize,
    ) -> SolveResult {
        let kkt = if status == Status::Converged || status == Status::Acceptable {
            kkt
        } else {
            self.kkt(&point, &lambda, &zeta)
        };
        SolveResult {
            status,
            message,
            objective: point.f,
            x: point.x,
            constraint_multipliers: lambda,
            bound_multipliers: zeta,
            kkt,
            iterations,
            solve_ms: elapsed_ms(start),
            qp_builds: self.qp_builds() - builds_before,
        }
    }

    fn qp_builds(&self) -> usize {
        self.qp.as_ref().map_or(0, |q| q.builds) + self.elastic_qp.as_ref().map_or(0, |q| q.builds)
    }

    fn ensure_qps(&mut self) -> Result<(), String> {
        if self.qp.is_none() {
            self.qp = Some(StepQp::new(
                self.problem,
                false,
                self.settings.convexification == Convexification::Exact,
                self.settings.qp_tolerance,
                self.settings.qp_max_iterations,
                self.settings.qp_iterative_refinement,
            )?);
        }
        Ok(())
    }

    fn evaluate(&self, x: Vec<f64>) -> Result<Point, (NonFinite, Vec<f64>)> {
        let p = self.problem;
        let mut g = vec![0.0; p.num_variables()];
        let mut c = vec![0.0; p.num_constraints()];
        let mut jac = vec![0.0; p.jacobian_nonzeros()];
        let f = match p.objective_gradient(&x, &mut g) {
            Ok(f) => f,
            Err(e) => return Err((e, x)),
        };
        if let Err(e) = p.constraint_jacobian(&x, &mut c, &mut jac) {
            return Err((e, x));
        }
        Ok(Point { x, f, g, c, jac })
    }

    fn values(&self, x: &[f64]) -> Result<(f64, Vec<f64>), NonFinite> {
        let mut c = vec![0.0; self.problem.num_constraints()];
        let f = self.problem.objective(x)?;
        self.problem.constraints(x, &mut c)?;
        Ok((f, c))
    }

    /// Writes the convexified Hessian of the Lagrangian plus `regularization·I` into the QP.
    fn assemble_hessian(
        &mut self,
        x: &[f64],
        lambda: &[f64],
        regularization: f64,
        exact: bool,
    ) -> Result<(), NonFinite> {
        let convexify_blocks = !exact && self.settings.convexification != Convexification::None;
        let floor = self.settings.min_curvature;
        let qp = self.qp.as_mut().expect("QP built by ensure_qps");
        let hess = qp.hessian_mut();
        hess.iter_mut().for_each(|h| *h = 0.0);
        self.problem.for_each_hessian_block(x, 1.0, lambda, |local, map, sparse| {
            if convexify_blocks {
                convexify(local, floor, sparse);
            }
            scatter_upper(local, map, hess);
        })?;
        for &k in &self.diagonal {
            hess[k] += regularization;
        }
        Ok(())
    }

    /// Solves the elastic QP; `Ok(None)` when no step can reduce the violation.
    #[allow(clippy::type_complexity)]
    fn elastic_step(
        &mut self,
        point: &Point,
        lambda: &[f64],
        penalty: &mut f64,
        violation: f64,
        it: &mut IterationStats,
    ) -> Result<Option<(Vec<f64>, Vec<f64>, Vec<f64>, f64)>, String> {
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        if self.elastic_qp.is_none() {
            self.elastic_qp = Some(StepQp::new(
                p,
                true,
                false,
                self.settings.qp_tolerance,
                self.settings.qp_max_iterations,
                self.settings.qp_iterative_refinement,
            )?);
        }
        // The elastic QP has no augmentation to rely on: it always gets the convexified Hessian.
        if self.settings.convexification == Convexification::Exact {
            self.assemble_hessian(&point.x, lambda, 0.0, false).map_err(|e| e.to_string())?;
        }
        let hess = self.qp.as_ref().expect("QP built").hessian_values().to_vec();
        let eqp = self.elastic_qp.as_mut().expect("elastic QP built");
        eqp.hessian_mut().copy_from_slice(&hess);
        eqp.set_jacobian(&point.jac);
        eqp.compose(0.0, 0.0, &point.jac, &[], &[]);
        let mut weight = (*penalty).max(1.0) * 10.0;
        let mut shift = 0.0;
        loop {
            eqp.set_point(p, &point.g, &point.c, &point.x, weight);
            let t = Instant::now();
            let outcome = eqp.solve()?;
            it.qp_ms += elapsed_ms(t);
            it.qp_iterations += outcome.iterations;
            if matches!(outcome.status, SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible)
                && shift < 1.0
            {
                // Directions without curvature: bound the step with a proximal term.
                shift = if shift == 0.0 { 1e-6 } else { shift * 100.0 };
                let mut shifted = hess.clone();
                for &k in &self.diagonal {
                    shifted[k] += shift;
                }
                eqp.hessian_mut().copy_from_slice(&shifted);
                eqp.compose(0.0, 0.0, &point.jac, &[], &[]);
                continue;
            }
            if !matches!(outcome.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                return Err(format!("the elastic QP failed ({:?})", outcome.status));
            }
            let slack: f64 = outcome.x[n..].iter().map(|s| s.max(0.0)).sum();
            let reduction = violation - slack;
            if slack <= 1e-9 * (1.0 + violation) || reduction > 1e-6 * violation.max(1e-12) {
                *penalty = (*penalty).max(weight);
                let (l, z) = eqp.multipliers(&outcome.z, m, &outcome.x[..n], &point.jac);
                return Ok(Some((outcome.x[..n].to_vec(), l, z, slack)));
            }
            if weight >= self.settings.max_penalty {
                return Ok(None);
            }
            weight *= 10.0;
        }
    }

    /// One second-order correction: the QP with the constraints re-linearised at `x + d`.
    #[allow(clippy::too_many_arguments)]
    fn second_order_correction(
        &mut self,
        point: &Point,
        d: &[f64],
        c_trial: &[f64],
        penalty: f64,
        merit0: f64,
        slope: f64,
        it: &mut IterationStats,
    ) -> Option<(Vec<f64>, f64, Vec<f64>)> {
        let p = self.problem;
        let n = p.num_variables();
        // c_soc = c(x + d) − J d, so that the QP asks for c(x + d) + J (d̂ − d) within bounds.
        let mut c_soc = c_trial.to_vec();
        for (k, (&r, &col)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            c_soc[r] -= point.jac[k] * d[col];
        }
        let qp = self.qp.as_mut()?;
        qp.set_point(p, &point.g, &c_soc, &point.x, 0.0);
        let t = Instant::now();
        let outcome = qp.solve().ok()?;
        it.qp_ms += elapsed_ms(t);
        it.qp_iterations += outcome.iterations;
        if !matches!(outcome.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return None;
        }
        let (xl, xu) = p.variable_bounds();
        let trial = step(&point.x, &outcome.x[..n], 1.0, xl, xu);
        let (f, c) = self.values(&trial).ok()?;
        let merit = f + penalty * l1_violation(p, &c);
        (merit <= merit0 + self.settings.armijo * slope.min(0.0)).then_some((trial, f, c))
    }

    /// Whether the objective goes below the unboundedness threshold along `direction` without
    /// the constraint violation growing.
    fn unbounded_along(&self, point: &Point, direction: &[f64], violation: f64) -> bool {
        let scale = direction.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if scale == 0.0 || !scale.is_finite() {
            return false;
        }
        let (xl, xu) = self.problem.variable_bounds();
        let u: Vec<f64> = direction.iter().map(|v| v / scale).collect();
        let mut t = 1.0;
        let mut previous = point.f;
        for _ in 0..30 {
            let trial = step(&point.x, &u, t, xl, xu);
            let Ok((f, c)) = self.values(&trial) else { return false };
            if l1_violation(self.problem, &c) > violation * (1.0 + 1e-6) + self.settings.tolerance || f >= previous {
                return false;
            }
            if f < self.settings.unbounded_objective {
                return true;
            }
            previous = f;
            t *= 10.0;
        }
        false
    }

    fn kkt(&self, point: &Point, lambda: &[f64], zeta: &[f64]) -> KktResiduals {
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let mut grad = point.g.clone();
        for (k, (&r, &c)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
            grad[c] += point.jac[k] * lambda[r];
        }
        for j in 0..n {
            grad[j] += zeta[j];
        }
        let dual = grad.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let (lo, hi) = p.constraint_bounds();
        let primal = (0..m).map(|i| (lo[i] - point.c[i]).max(point.c[i] - hi[i]).max(0.0)).fold(0.0, f64::max);
        let mut comp = 0.0f64;
        for i in 0..m {
            if lo[i] == hi[i] {
                continue;
            }
            comp = comp.max(complementarity(lambda[i], point.c[i], lo[i], hi[i]));
        }
        let (xl, xu) = p.variable_bounds();
        for j in 0..n {
            comp = comp.max(complementarity(zeta[j], point.x[j], xl[j], xu[j]));
        }
        let s_max: f64 = 100.0;
        let mean = (lambda.iter().chain(zeta).map(|v| v.abs()).sum::<f64>()) / ((m + n) as f64);
        let scale = s_max.max(mean) / s_max;
        KktResiduals { primal, dual: dual / scale, complementarity: comp / scale }
    }
}

/// Complementarity of multiplier `mu` (positive: upper side, negative: lower side) with value
/// `v` in `[lo, hi]`; a multiplier on a side without a bound counts in full.
fn complementarity(mu: f64, v: f64, lo: f64, hi: f64) -> f64 {
    if mu > 0.0 {
        if hi.is_finite() { mu * (hi - v).abs() } else { mu }
    } else if mu < 0.0 {
        if lo.is_finite() { -mu * (v - lo).abs() } else { -mu }
    } else {
        0.0
    }
}

fn l1_violation(p: &Problem, c: &[f64]) -> f64 {
    let (lo, hi) = p.constraint_bounds();
    c.iter().enumerate().map(|(i, v)| (lo[i] - v).max(v - hi[i]).max(0.0)).sum()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn step(x: &[f64], d: &[f64], alpha: f64, xl: &[f64], xu: &[f64]) -> Vec<f64> {
    x.iter().zip(d).enumerate().map(|(j, (xi, di))| (xi + alpha * di).clamp(xl[j], xu[j])).collect()
}

/// Makes a symmetric `k × k` block positive definite; leaves it untouched when it already is
/// (eigenvalues at or above `floor`). A dense block gets its eigenvalues replaced by their
/// absolute value (floored); a sparse block, whose pattern must be kept, is shifted on its
/// diagonal until it is diagonally dominant.
fn convexify(local: &mut [f64], floor: f64, sparse: bool) {
    let k = local.len().isqrt();
    if k == 1 {
        if local[0] < floor {
            local[0] = local[0].abs().max(floor);
        }
        return;
    }
    let matrix = DMatrix::from_row_slice(k, k, local);
    let eigen = SymmetricEigen::new(matrix);
    if eigen.eigenvalues.iter().all(|&e| e >= floor) {
        return;
    }
    if sparse {
        for a in 0..k {
            let off: f64 = (0..k).filter(|&c| c != a).map(|c| local[a * k + c].abs()).sum();
            local[a * k + a] = local[a * k + a].max(off + floor);
        }
        return;
    }
    let clipped = eigen.eigenvalues.map(|e| e.abs().max(floor));
    let rebuilt = &eigen.eigenvectors * DMatrix::from_diagonal(&clipped) * eigen.eigenvectors.transpose();
    for a in 0..k {
        for c in 0..k {
            local[a * k + c] = rebuilt[(a, c)];
        }
    }
}
