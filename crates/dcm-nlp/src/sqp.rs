//! Sequential quadratic programming over Clarabel.
//!
//! Each iteration linearises the constraints and builds the exact Hessian of the Lagrangian
//! from the blocks' second derivatives. The step is the QP's: first the EQP on the last QP's
//! active set (`active_set.rs`: one factorisation, the Hessian as it is plus the shift its
//! system needs), accepted when it is the QP's solution; otherwise Clarabel's solution of the QP made
//! convex (augmentation on the equalities and held bounds, a shift where that is not enough;
//! built once, updated in place), refined by the EQP on the active set it identifies. A
//! filter line search (or the ℓ1 merit with Armijo backtracking) with a second-order
//! correction against the Maratos effect accepts the step, and a Levenberg–Marquardt trust
//! shift shortens the next one after a short step. When the linearised constraints are
//! inconsistent it switches to the elastic (ℓ1-penalised, Sℓ1QP) form of the QP; if even that
//! can no longer reduce the violation the problem is declared locally infeasible.

use std::time::Instant;

use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, SymmetricEigen};

use crate::active_set::{ActiveSetKkt, ActiveSetStep};
use crate::problem::{NonFinite, Problem, scatter_upper};
use crate::qp::{QpOutcome, QpRow, StepQp};
use crate::settings::{Convexification, Globalisation, Settings, SqpSettings, TrustUpdate};
use crate::solution::{
    IterationStats, KktResiduals, MethodIteration, Multipliers, SolveResult, SqpIteration, Status, StepSource,
    elapsed_ms,
};
use crate::solver::Solver;

/// The SQP solver for one problem. Keep it to solve the same problem again from other starts:
/// its QP solvers are reused and updated in place.
pub struct Sqp<'p> {
    problem: &'p Problem,
    settings: Settings,
    qp: Option<StepQp>,
    elastic_qp: Option<StepQp>,
    /// The unshifted QP of the probe, without the augmentation's pattern in P: its solution
    /// only names an active set (or says the QP is unbounded), and the pattern made it several
    /// times as costly (built at the first probe).
    probe_qp: Option<StepQp>,
    /// The EQP's system on an active set (`active_set_steps`), built with the QP.
    active_set: Option<ActiveSetKkt>,
    /// The QP rows the last QP held active: the prediction for the next step.
    working_set: Option<Vec<bool>>,
    /// The shift δ of this iteration's step when it is an EQP's (its second-order correction
    /// is then an EQP too), `None` when it is Clarabel's.
    eqp_delta: Option<f64>,
    /// This iteration's tolerance for Clarabel's QPs whose solution may only name an active
    /// set (the probe and the main QP): see [`QP_FORCING`].
    qp_tolerance: f64,
    diagonal: Vec<usize>,
}

/// An SQP solver's set-up kept without its problem ([`Sqp::into_workspace`]).
pub struct SqpWorkspace {
    structure: u64,
    settings: Settings,
    qp: Option<StepQp>,
    elastic_qp: Option<StepQp>,
    probe_qp: Option<StepQp>,
    active_set: Option<ActiveSetKkt>,
    qp_tolerance: f64,
    diagonal: Vec<usize>,
}

impl SqpWorkspace {
    /// The solver again, for `problem`: with its QPs when `problem` has the structure of the
    /// one it was set up for ([`Problem::same_structure`]), else set up anew at the next solve.
    pub fn resume(self, problem: &Problem) -> Sqp<'_> {
        if problem.structure_key() != self.structure {
            return Sqp::new(problem, self.settings);
        }
        Sqp {
            problem,
            settings: self.settings,
            qp: self.qp,
            elastic_qp: self.elastic_qp,
            probe_qp: self.probe_qp,
            active_set: self.active_set,
            working_set: None,
            eqp_delta: None,
            qp_tolerance: self.qp_tolerance,
            diagonal: self.diagonal,
        }
    }

    /// The settings the solver runs with.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// This workspace with other settings (an iteration limit per tick after a first solve to
    /// convergence, say); its QPs are kept.
    pub fn with_settings(mut self, settings: Settings) -> Self {
        self.qp_tolerance = settings.sqp.qp_tolerance;
        self.settings = settings;
        self
    }
}

/// Evaluated problem functions at a point.
struct Point {
    x: Vec<f64>,
    f: f64,
    g: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
}

/// What one solve carries from iteration to iteration besides the iterate.
struct Carry {
    /// The ℓ1 merit's penalty ν.
    penalty: f64,
    /// A shift of the QP's Hessian after a failed QP or line search (÷10 per good step).
    regularization: f64,
    /// QP failures so far.
    stalls: usize,
    /// The last iteration's δ for the exact Hessian (÷4).
    exact_delta: f64,
    /// The augmentation ρ to start from.
    augmentation: f64,
    /// A Levenberg–Marquardt shift, raised when the line search has to shorten the step and
    /// lowered when full steps are accepted: it plays the part of a trust region (a floor on
    /// δ with the exact Hessian, a shift of the convexified one otherwise).
    trust_delta: f64,
    /// The filter line search's filter (`Globalisation::Filter`).
    filter: Filter,
}

/// Why an iteration ends the solve, and whether the iteration is recorded.
struct Stop {
    status: Status,
    message: String,
    record: bool,
}

impl Stop {
    fn new(status: Status, message: String) -> Self {
        Self { status, message, record: false }
    }

    fn recorded(status: Status, message: String) -> Self {
        Self { status, message, record: true }
    }
}

/// How an iteration went on: a step to move by, or another try with more regularisation.
enum Next {
    /// The step, the QP's multipliers, and the linearised violation it leaves.
    Step { d: Vec<f64>, lambda: Vec<f64>, zeta: Vec<f64>, linear_violation: f64 },
    /// Recorded and retried with the carried state changed.
    Retry,
}

/// The rows and variables the augmentation ρ·J_Eᵀ J_E acts on: equalities and fixed variables,
/// and (`held_bound_augmentation`) the variables the last QP's multipliers hold at a bound.
/// (Inequality rows do not take part, to keep P sparse; a bound without a multiplier does
/// not either: ρ on it would hold the iterate at a bound it should leave.)
struct Augmented {
    rows: Vec<bool>,
    vars: Vec<bool>,
    /// Without equalities or fixed variables the augmentation is empty: only δ can help.
    anything: bool,
}

impl Augmented {
    /// The same, with the variables the last QP held at a bound (a multiplier beyond
    /// `threshold` and the variable at that bound) taking part too: the step is unchanged
    /// while they stay there, and the curvature the Lagrangian lacks in them (forces at zero
    /// with bilinear terms) no longer needs a shift of every variable.
    fn with_held_bounds(&self, p: &Problem, x: &[f64], zeta: &[f64], threshold: f64) -> Self {
        let (lo, hi) = p.variable_bounds();
        let at = |v: f64, bound: f64| bound.is_finite() && (v - bound).abs() <= 1e-9 * (1.0 + bound.abs());
        let vars: Vec<bool> = (0..x.len())
            .map(|j| {
                self.vars[j] || (zeta[j] < -threshold && at(x[j], lo[j])) || (zeta[j] > threshold && at(x[j], hi[j]))
            })
            .collect();
        let anything = self.anything || vars.iter().any(|v| *v);
        Self { rows: self.rows.clone(), vars, anything }
    }

    /// The equalities among `augmentable` rows (those whose pairs are in the QP's pattern) and
    /// the fixed variables.
    fn of(p: &Problem, augmentable: &[bool]) -> Self {
        let (v_lo, v_hi) = p.variable_bounds();
        let rows = augmentable.to_vec();
        let vars: Vec<bool> = (0..p.num_variables()).map(|j| v_lo[j] == v_hi[j]).collect();
        let anything = rows.iter().chain(&vars).any(|a| *a);
        Self { rows, vars, anything }
    }
}

impl Solver for Sqp<'_> {
    fn problem(&self) -> &Problem {
        self.problem
    }

    fn settings(&self) -> &Settings {
        &self.settings
    }

    fn solve_checked(&mut self, x0: &[f64], multipliers: Option<Multipliers<'_>>, start: Instant) -> SolveResult {
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let fail = |status: Status, message: String, x: Vec<f64>| SolveResult::failed(p, status, message, x, start);
        let (lambda, zeta) = match multipliers {
            Some(given) => (given.constraints.to_vec(), given.bounds.to_vec()),
            None => (vec![0.0; m], vec![0.0; n]),
        };
        let (xl, xu) = p.variable_bounds();
        let x: Vec<f64> = x0.iter().enumerate().map(|(j, v)| v.clamp(xl[j], xu[j])).collect();
        let point = match self.evaluate(x) {
            Ok(pt) => pt,
            Err((e, x)) => return fail(Status::NumericalError, format!("{e} at the start point"), x),
        };
        if let Err(e) = self.ensure_qps() {
            return fail(Status::NumericalError, e, point.x);
        }
        // A warm start's multipliers name the active set of the first step's EQP.
        self.working_set = multipliers.is_some().then(|| self.held_by(&lambda, &zeta)).flatten();
        let estimated = multipliers.is_some();
        self.iterate(point, lambda, zeta, estimated, start)
    }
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
        Self {
            problem,
            qp_tolerance: settings.sqp.qp_tolerance,
            settings,
            qp: None,
            elastic_qp: None,
            probe_qp: None,
            active_set: None,
            working_set: None,
            eqp_delta: None,
            diagonal,
        }
    }

    /// This solver for `problem`, a problem of the same structure ([`Problem::same_structure`])
    /// with other values — a segment shifted in time, say: its Clarabel QPs and active-set
    /// system are kept and updated in place (`SolveResult::qp_builds` counts none). For a
    /// problem of another structure they are set up again at the next solve.
    pub fn rebind<'q>(self, problem: &'q Problem) -> Sqp<'q> {
        if !self.problem.same_structure(problem) {
            return Sqp::new(problem, self.settings);
        }
        Sqp {
            problem,
            settings: self.settings,
            qp: self.qp,
            elastic_qp: self.elastic_qp,
            probe_qp: self.probe_qp,
            active_set: self.active_set,
            working_set: None,
            eqp_delta: None,
            qp_tolerance: self.qp_tolerance,
            diagonal: self.diagonal,
        }
    }

    /// This solver's set-up without its problem (its Clarabel QPs and active-set system), to
    /// be kept while the problem changes in place and [resumed](SqpWorkspace::resume) on it or
    /// on another of the same structure: what a controller keeps between ticks (a solver
    /// borrows its problem, and Rust lets a problem change only while none does).
    pub fn into_workspace(self) -> SqpWorkspace {
        SqpWorkspace {
            structure: self.problem.structure_key(),
            settings: self.settings,
            qp: self.qp,
            elastic_qp: self.elastic_qp,
            probe_qp: self.probe_qp,
            active_set: self.active_set,
            qp_tolerance: self.qp_tolerance,
            diagonal: self.diagonal,
        }
    }

    /// The QP rows multipliers hold active: the equalities, and each inequality side or bound
    /// whose multiplier is beyond the tolerance with its sign. `None` without active-set steps.
    fn held_by(&self, lambda: &[f64], zeta: &[f64]) -> Option<Vec<bool>> {
        self.active_set.as_ref()?;
        let qp = self.qp.as_ref()?;
        let threshold = self.settings.tolerance;
        Some(
            qp.layout
                .qp_rows()
                .map(|row| match row {
                    QpRow::Equality(_) | QpRow::Fixed(_) => true,
                    QpRow::Upper(i) => lambda[i] > threshold,
                    QpRow::Lower(i) => lambda[i] < -threshold,
                    QpRow::VariableUpper(j) => zeta[j] > threshold,
                    QpRow::VariableLower(j) => zeta[j] < -threshold,
                })
                .collect(),
        )
    }

    /// The iterations from an evaluated start, to the end of the solve; `estimated`: whether
    /// the start's multipliers are an estimate (a warm start's), not zeros.
    fn iterate(
        &mut self,
        mut point: Point,
        mut lambda: Vec<f64>,
        mut zeta: Vec<f64>,
        mut estimated: bool,
        start: Instant,
    ) -> SolveResult {
        let mut builds_before = self.qp_builds();
        let mut stats: Vec<IterationStats> = Vec::new();
        let mut carry = Carry {
            penalty: self.settings.sqp.initial_penalty,
            regularization: 0.0,
            stalls: 0,
            exact_delta: 0.0,
            augmentation: 1.0,
            trust_delta: 0.0,
            filter: Filter::new(self.settings.sqp.violation_growth_max),
        };
        let augmented =
            Augmented::of(self.problem, self.qp.as_ref().expect("QP built by ensure_qps").augmentable_rows());
        let mut status = Status::MaxIterations;
        let mut message = format!("iteration limit ({}) reached", self.settings.max_iterations);
        let mut kkt = self.kkt(&point, &lambda, &zeta);
        for k in 0..self.settings.max_iterations {
            kkt = self.kkt(&point, &lambda, &zeta);
            if let Some((s, why)) = self.stopping(k, &point, &kkt, start) {
                (status, message) = (s, why);
                break;
            }
            let own = SqpIteration {
                penalty: carry.penalty,
                convexified: self.settings.sqp.convexification == Convexification::BlockEigenvalues,
                ..Default::default()
            };
            let mut it = IterationStats::start(k, point.f, kkt.primal, kkt, MethodIteration::Sqp(own));
            let held_bounds;
            let held = if self.settings.sqp.held_bound_augmentation {
                held_bounds = augmented.with_held_bounds(self.problem, &point.x, &zeta, self.settings.tolerance);
                &held_bounds
            } else {
                &augmented
            };
            let next =
                self.direction(k, &point, &lambda, &zeta, &kkt, held, &mut carry, &mut it).and_then(
                    |next| match next {
                        Next::Retry => Ok(None),
                        Next::Step { d, lambda, zeta, linear_violation } => self
                            .advance(k, &point, &d, &lambda, linear_violation, &kkt, &mut carry, &mut it)
                            .map(|moved| moved.map(|p| (p, lambda, zeta))),
                    },
                );
            match next {
                Err(stop) => {
                    if stop.record {
                        stats.push(it);
                    }
                    return self.finish(
                        stop.status,
                        stop.message,
                        point,
                        lambda,
                        zeta,
                        kkt,
                        stats,
                        start,
                        builds_before,
                    );
                }
                Ok(None) => stats.push(it),
                Ok(Some((moved, lambda_qp, zeta_qp))) => {
                    // A cold start's zeros are no estimate to move from: its first step takes
                    // the QP's multipliers whole (`changes_4`: 49 iterations otherwise, 43 so).
                    let alpha = if estimated { it.step_length } else { 1.0 };
                    estimated = true;
                    stats.push(it);
                    point = moved;
                    // The multipliers move with the step, λ + α(λ_QP − λ) (the line-search SQP
                    // of Nocedal & Wright, 18.3): after a shortened step the QP's multipliers
                    // belong to a point the iterate did not reach, and the next Hessian would
                    // carry their curvature (`goal_60`: 81 iterations taking them whole, 40 so).
                    for (l, q) in lambda.iter_mut().zip(&lambda_qp) {
                        *l += alpha * (q - *l);
                    }
                    for (z, q) in zeta.iter_mut().zip(&zeta_qp) {
                        *z += alpha * (q - *z);
                    }
                    carry.regularization = if carry.regularization > 1e-12 { carry.regularization / 10.0 } else { 0.0 };
                }
            }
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

    /// Whether the solve ends before iteration `k`: converged, out of time, or unbounded.
    fn stopping(&self, k: usize, point: &Point, kkt: &KktResiduals, start: Instant) -> Option<(Status, String)> {
        if kkt.max() <= self.settings.tolerance {
            return Some((Status::Converged, format!("converged in {k} iterations")));
        }
        if start.elapsed().as_secs_f64() > self.settings.max_time {
            return Some((Status::TimeLimit, format!("time limit ({} s) reached", self.settings.max_time)));
        }
        if point.f < self.settings.sqp.unbounded_objective && kkt.primal <= self.settings.tolerance {
            return Some((Status::Unbounded, format!("objective {} is below the unboundedness threshold", point.f)));
        }
        None
    }

    /// The step of iteration `k`: the Hessian made convex for the QP, the QP solved (elastic
    /// when its linearisation is inconsistent), its outcome judged.
    #[allow(clippy::too_many_arguments)]
    #[allow(clippy::too_many_arguments)]
    fn direction(
        &mut self,
        k: usize,
        point: &Point,
        lambda: &[f64],
        zeta: &[f64],
        kkt: &KktResiduals,
        augmented: &Augmented,
        carry: &mut Carry,
        it: &mut IterationStats,
    ) -> Result<Next, Stop> {
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        self.eqp_delta = None;
        let tight = self.settings.sqp.qp_tolerance;
        self.qp_tolerance = (QP_FORCING * kkt.max()).clamp(tight, LOOSEST_QP_TOLERANCE.max(tight));
        if let Some(next) = self.predicted_step(k, point, lambda, zeta, carry, it)? {
            return Ok(next);
        }
        let probe = self.convex_qp(k, point, lambda, augmented, carry, it)?;
        // The probe solved the QP as it stands (not convex, so Clarabel's solution is only a
        // guess): if the EQP on the set it names is the QP's solution, that is the step, and
        // the shifted QP need not be solved.
        if let Probe::Solved(o) = &probe
            && let Some(next) = self.refined_step(o, carry, it)
        {
            return Ok(next);
        }
        let qp = self.qp.as_mut().expect("QP built by ensure_qps");
        let outcome = match probe {
            Probe::Unbounded(o) => o,
            Probe::Solved(_) | Probe::None => {
                qp.set_point(p, &point.g, &point.c, &point.x, 0.0);
                let t = Instant::now();
                qp.set_tolerance(self.qp_tolerance).map_err(|e| Stop::new(Status::NumericalError, e))?;
                let outcome = qp.solve().map_err(|e| Stop::new(Status::NumericalError, e))?;
                it.step_ms += elapsed_ms(t);
                it.sqp_mut().qp_iterations += outcome.iterations;
                outcome
            }
        };
        let violation = l1_violation(p, &point.c);
        match outcome.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                if let Some(next) = self.refined_step(&outcome, carry, it) {
                    return Ok(next);
                }
                let qp = self.qp.as_ref().expect("QP built by ensure_qps");
                let (l, z) = qp.multipliers(&outcome.z, m, &outcome.x[..n], &point.jac);
                Ok(Next::Step { d: outcome.x[..n].to_vec(), lambda: l, zeta: z, linear_violation: 0.0 })
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                self.working_set = None;
                it.sqp_mut().elastic = true;
                match self.elastic_step(point, lambda, &mut carry.penalty, violation, it) {
                    Ok(Some((d, lambda, zeta, linear_violation))) => {
                        Ok(Next::Step { d, lambda, zeta, linear_violation })
                    }
                    Ok(None) => Err(Stop::recorded(
                        Status::Infeasible,
                        format!(
                            "locally infeasible: at iteration {k} no step reduces the constraint violation ({:.3e}) any further",
                            kkt.primal
                        ),
                    )),
                    Err(e) => Err(Stop::new(Status::NumericalError, e)),
                }
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                // The QP is unbounded along a direction; see whether the NLP is too.
                let direction = outcome.x[..n].to_vec();
                if self.unbounded_along(point, &direction, violation) {
                    return Err(Stop::recorded(
                        Status::Unbounded,
                        format!("the objective decreases without bound along a feasible direction (iteration {k})"),
                    ));
                }
                carry.regularization = (carry.regularization * 100.0).max(1e-6);
                Ok(Next::Retry)
            }
            other => {
                self.working_set = None;
                // Clarabel could not solve the QP as it stands (an ill-conditioned P): the
                // elastic QP, convexified per block and without augmentation, gives the step.
                if let Ok(Some((d, lambda, zeta, linear_violation))) =
                    self.elastic_step(point, lambda, &mut carry.penalty, violation, it)
                {
                    it.sqp_mut().elastic = true;
                    carry.augmentation = 1.0;
                    return Ok(Next::Step { d, lambda, zeta, linear_violation });
                }
                carry.regularization = (carry.regularization * 100.0).max(1e-8);
                carry.stalls += 1;
                if carry.stalls > 5 {
                    return Err(Stop::recorded(
                        Status::NumericalError,
                        format!("the QP solver failed repeatedly ({other:?}) at iteration {k}"),
                    ));
                }
                Ok(Next::Retry)
            }
        }
    }

    /// The EQP step on the last QP's active set, before any Clarabel solve: the Hessian (as
    /// the QP takes it, not made convex), the Jacobian and the point into the QP's data, and
    /// the EQP's solution when it is the QP's. When the last set fails, the set the current
    /// multipliers hold (`lambda`, `zeta`): the last set may hold rows that were active with
    /// no multiplier and that the step cannot meet together with the others at the new point
    /// (more rows than the step has freedom). At a cold start, the set of the equalities and
    /// the rows the start violates, which on the HOLM bench names the first step without a
    /// Clarabel QP in most tasks (docs/nlp.md). `None`: no prediction, or both failed.
    fn predicted_step(
        &mut self,
        k: usize,
        point: &Point,
        lambda: &[f64],
        zeta: &[f64],
        carry: &Carry,
        it: &mut IterationStats,
    ) -> Result<Option<Next>, Stop> {
        // A cold start has no set yet: its first EQP is on the equalities and the rows the
        // start violates (named below, once the QP holds the point), before any Clarabel QP.
        let cold = k == 0 && self.working_set.is_none() && self.active_set.is_some();
        let Some(mut active) = self.working_set.take().or_else(|| cold.then(Vec::new)) else { return Ok(None) };
        // (At a cold start the multipliers are zero: their set is the equalities alone, which
        // seldom holds and cost a second failed attempt on the two-switch primitives.)
        let held = if cold { None } else { self.held_by(lambda, zeta).filter(|held| *held != active) };
        let t = Instant::now();
        let exact = self.settings.sqp.convexification == Convexification::Exact;
        let shift = if exact { carry.regularization } else { carry.regularization + carry.trust_delta };
        self.assemble_hessian(&point.x, lambda, shift, exact)
            .map_err(|e| Stop::new(Status::NumericalError, format!("{e} at iteration {k}")))?;
        it.derivatives_ms += elapsed_ms(t);
        let t = Instant::now();
        let tolerance = self.active_set_tolerance();
        let qp = self.qp.as_mut().expect("QP built by ensure_qps");
        qp.set_jacobian(&point.jac);
        qp.set_point(self.problem, &point.g, &point.c, &point.x, 0.0);
        let kkt = self.active_set.as_mut().expect("built with the QP");
        if cold {
            // The rows the zero step violates, with no multipliers: identify's rule at d = 0.
            let (n, rows) = (self.problem.num_variables(), qp.layout.rows());
            active = kkt.identify(qp, &vec![0.0; n], &vec![0.0; rows], 0.0);
        }
        let delta = if exact { carry.trust_delta } else { 0.0 };
        let history = kkt.history();
        let sets = if cold { COLD_START_SETS } else { ACTIVE_SET_CHANGES };
        let mut step = kkt.solve(qp, &mut active, delta, 1e4, tolerance, sets);
        if step.is_none()
            && let Some(mut held) = held
        {
            step = kkt.solve(qp, &mut held, delta, 1e4, tolerance, ACTIVE_SET_CHANGES);
            active = held;
        }
        if cold && step.is_none() {
            // A failed first attempt leaves no trace: the δ it reached would otherwise start
            // the next EQP's search, and change the whole path (on `rotate_ball_bimanual`, 35
            // iterations became 50; on `partner_goal_swing/goal_60`, 81 became 17 to a worse
            // optimum).
            kkt.restore(history);
        }
        it.step_ms += elapsed_ms(t);
        let Some(step) = step else { return Ok(None) };
        // The probe this step replaces would have said whether the QP as it stands is
        // unbounded. When the EQP needed a shift it may be, and then the step (long as 1/δ
        // along the directions without curvature) points where: is the NLP unbounded there?
        if cold && step.delta > 0.0 && self.unbounded_along(point, &step.d, l1_violation(self.problem, &point.c)) {
            return Err(Stop::recorded(
                Status::Unbounded,
                format!("the objective decreases without bound along a feasible direction (iteration {k})"),
            ));
        }
        self.working_set = Some(active);
        Ok(Some(self.active_set_next(step, StepSource::PredictedActiveSet, it)))
    }

    /// After Clarabel solved the QP: the EQP on the active set its solution identifies, with
    /// the Hessian as the QP took it before any augmentation or shift, when that is the QP's
    /// solution (so the step takes the Hessian as it is, not the convexified one).
    /// The identified set becomes the next prediction either way.
    fn refined_step(&mut self, outcome: &QpOutcome, carry: &Carry, it: &mut IterationStats) -> Option<Next> {
        let n = self.problem.num_variables();
        let tolerance = self.active_set_tolerance();
        let kkt = self.active_set.as_mut()?;
        let qp = self.qp.as_ref().expect("QP built by ensure_qps");
        let mut active = kkt.identify(qp, &outcome.x[..n], &outcome.z, 0.0);
        if it.sqp().is_some_and(|own| own.convexified) {
            // The Hessian in the QP is already the convexified one: nothing to refine.
            self.working_set = Some(active);
            return None;
        }
        let t = Instant::now();
        let step = kkt.solve(qp, &mut active, carry.trust_delta, 1e4, tolerance, ACTIVE_SET_CHANGES);
        self.working_set = Some(active);
        it.step_ms += elapsed_ms(t);
        Some(self.active_set_next(step?, StepSource::ActiveSet, it))
    }

    /// The step and multipliers of an EQP solution that held.
    fn active_set_next(&mut self, step: ActiveSetStep, source: StepSource, it: &mut IterationStats) -> Next {
        let m = self.problem.num_constraints();
        let qp = self.qp.as_ref().expect("QP built by ensure_qps");
        let (lambda, zeta) = qp.split_duals(&step.z, m);
        it.regularization = step.delta;
        it.augmentation = 0.0;
        it.sqp_mut().step_source = source;
        self.eqp_delta = Some(step.delta);
        Next::Step { d: step.d, lambda, zeta, linear_violation: 0.0 }
    }

    /// dᵀ (H + δD) d with the Hessian as the QP last took it (before augmentation): D is the
    /// EQP's scaling of its shift after an EQP step, I after a Clarabel step.
    fn curvature(&self, d: &[f64], delta: f64) -> f64 {
        let p = self.problem;
        let hess = self.qp.as_ref().expect("QP built by ensure_qps").hessian_values();
        let mut total = match (self.eqp_delta, self.active_set.as_ref()) {
            (Some(_), Some(kkt)) => delta * d.iter().zip(kkt.shift_scale()).map(|(v, w)| w * v * v).sum::<f64>(),
            _ => delta * dot(d, d),
        };
        for (k, (&r, &c)) in p.hess_rows.iter().zip(&p.hess_cols).enumerate() {
            total += if r == c { hess[k] * d[r] * d[r] } else { 2.0 * hess[k] * d[r] * d[c] };
        }
        total
    }

    /// How closely an EQP's solution must satisfy the QP's optimality conditions.
    fn active_set_tolerance(&self) -> f64 {
        (10.0 * self.settings.sqp.qp_tolerance).max(1e-12)
    }

    /// The Hessian of the Lagrangian into the QP, made convex. `Exact`: the exact Hessian,
    /// augmented by ρ·J_Eᵀ J_E (which leaves the step unchanged) and, if that is not enough,
    /// shifted by δ·I, with ρ and δ raised until a factorisation shows P positive definite;
    /// per-block convexification when neither helps. `BlockEigenvalues`: the convexified
    /// Hessian at once. Returns the outcome of the unbounded probe when it found the QP
    /// unbounded as it stands.
    fn convex_qp(
        &mut self,
        k: usize,
        point: &Point,
        lambda: &[f64],
        augmented: &Augmented,
        carry: &mut Carry,
        it: &mut IterationStats,
    ) -> Result<Probe, Stop> {
        let mut exact = self.settings.sqp.convexification == Convexification::Exact;
        let t = Instant::now();
        // With per-block convexification the trust-region shift is added to the Hessian
        // itself (with `Exact` it is a floor on δ, below).
        let block_shift = if exact { 0.0 } else { carry.trust_delta };
        self.assemble_hessian(&point.x, lambda, carry.regularization + block_shift, exact)
            .map_err(|e| Stop::new(Status::NumericalError, format!("{e} at iteration {k}")))?;
        it.derivatives_ms += elapsed_ms(t);
        let t = Instant::now();
        let qp = self.qp.as_mut().expect("QP built by ensure_qps");
        qp.set_jacobian(&point.jac);
        let mut probe = Probe::None;
        if exact {
            match self.exact_shift(point, augmented, carry, it) {
                Shifted::Convex(p) => probe = p,
                Shifted::GaveUp => {
                    // No shift and augmentation up to the limits made P convex: this iteration
                    // uses the per-block convexified Hessian.
                    it.sqp_mut().convexified = true;
                    carry.augmentation = 1.0;
                    carry.exact_delta = 0.0;
                    exact = false;
                }
            }
        }
        if !exact {
            // Falling back from the exact Hessian: assemble the convexified one (with
            // per-block convexification throughout it is already there).
            if self.settings.sqp.convexification == Convexification::Exact {
                self.assemble_hessian(&point.x, lambda, carry.regularization + carry.trust_delta, false)
                    .map_err(|e| Stop::new(Status::NumericalError, format!("{e} at iteration {k}")))?;
            }
            let qp = self.qp.as_mut().expect("QP built by ensure_qps");
            qp.compose(0.0, 0.0, &point.jac, &augmented.rows, &augmented.vars);
        }
        // The search for ρ and δ (factorisations, and the one unbounded probe's QP, which
        // is also counted in the QP time).
        it.sqp_mut().convexification_ms += elapsed_ms(t);
        Ok(probe)
    }

    /// The smallest shift δ (from the last iteration's, ÷4) for which some augmentation
    /// ρ ≤ 1e6 makes P positive definite (checked by factorisation), and the smallest such ρ
    /// (from the last iteration's, ÷10). Before the first shift, a probe: is the QP unbounded
    /// as it stands? Then the problem may be, and the shift would only hide it. The probe's QP
    /// has no augmentation (a Clarabel solver of its own): −6.8 % of Cnt2Cnt's instructions for
    /// the same sets (docs/nlp.md).
    fn exact_shift(
        &mut self,
        point: &Point,
        augmented: &Augmented,
        carry: &mut Carry,
        it: &mut IterationStats,
    ) -> Shifted {
        let p = self.problem;
        let qp = self.qp.as_mut().expect("QP built by ensure_qps");
        let rho_start = carry.augmentation;
        let (mut rho, mut delta) = (rho_start, carry.exact_delta.max(carry.trust_delta));
        let mut probed = false;
        let mut probe = Probe::None;
        const RHO_MAX: f64 = 1e6;
        loop {
            // Whether any ρ up to the largest makes P convex at this δ (positive definiteness
            // grows with ρ): one factorisation instead of the whole ladder when none does.
            let reachable = !augmented.anything || rho >= RHO_MAX || {
                qp.compose(RHO_MAX, delta, &point.jac, &augmented.rows, &augmented.vars);
                qp.is_positive_definite()
            };
            if reachable {
                let convex = loop {
                    qp.compose(rho, delta, &point.jac, &augmented.rows, &augmented.vars);
                    if qp.is_positive_definite() {
                        break true;
                    }
                    if rho >= RHO_MAX || !augmented.anything {
                        break false;
                    }
                    rho *= 10.0;
                };
                if convex {
                    break;
                }
            }
            if delta == 0.0 && !probed {
                // The QP as it stands, P = H: on a QP of its own, without the augmentation's
                // pattern (which leaves the QP's solutions as they are). The point goes into
                // the main QP too, for the EQP on the set the probe names.
                qp.set_point(p, &point.g, &point.c, &point.x, 0.0);
                if self.probe_qp.is_none() {
                    self.probe_qp = step_qp(p, &self.settings.sqp, false, false).ok();
                }
                let t = Instant::now();
                let outcome = match self.probe_qp.as_mut() {
                    Some(probe_qp) => {
                        probe_qp.hessian_mut().copy_from_slice(qp.hessian_values());
                        probe_qp.set_jacobian(&point.jac);
                        probe_qp.compose(0.0, 0.0, &point.jac, &[], &[]);
                        probe_qp.set_point(p, &point.g, &point.c, &point.x, 0.0);
                        probe_qp.set_tolerance(self.qp_tolerance).and_then(|()| probe_qp.solve())
                    }
                    None => Err("the probe's QP could not be set up".to_string()),
                };
                it.step_ms += elapsed_ms(t);
                match outcome {
                    Ok(o) if matches!(o.status, SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible) => {
                        probe = Probe::Unbounded(o);
                        break;
                    }
                    Ok(o) => {
                        it.sqp_mut().qp_iterations += o.iterations;
                        if matches!(o.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                            probe = Probe::Solved(o);
                        }
                    }
                    Err(_) => {}
                }
                rho = rho_start;
                delta = 1e-4;
                probed = true;
            } else if delta < 1e4 {
                rho = rho_start;
                delta = if delta == 0.0 { 1e-4 } else { delta * 10.0 };
            } else {
                return Shifted::GaveUp;
            }
        }
        it.regularization = delta;
        it.augmentation = rho;
        carry.augmentation = (rho / 10.0).max(1e-2);
        carry.exact_delta = if delta > 1e-12 { delta / 4.0 } else { 0.0 };
        Shifted::Convex(probe)
    }

    /// The merit penalty raised for the step, a backtracking line search on the ℓ1 merit with
    /// second-order corrections, the trust shift adapted, and the new point evaluated.
    /// `None`: no acceptable step, retried with more regularisation.
    #[allow(clippy::too_many_arguments)]
    fn advance(
        &mut self,
        k: usize,
        point: &Point,
        d: &[f64],
        lambda_qp: &[f64],
        linear_violation: f64,
        kkt: &KktResiduals,
        carry: &mut Carry,
        it: &mut IterationStats,
    ) -> Result<Option<Point>, Stop> {
        let p = self.problem;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let violation = l1_violation(p, &point.c);
        // Merit penalty: large enough for the step to be a descent direction.
        let lambda_max = lambda_qp.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if carry.penalty < 1.1 * lambda_max {
            carry.penalty = (1.5 * lambda_max).max(carry.penalty);
        }
        it.sqp_mut().penalty = carry.penalty;
        let merit0 = point.f + carry.penalty * violation;
        let slope = dot(&point.g, d) + carry.penalty * (linear_violation - violation);
        let t = Instant::now();
        let judge = match self.settings.sqp.globalisation {
            Globalisation::MeritLineSearch => {
                Judge::Merit { penalty: carry.penalty, merit0, slope, armijo: self.settings.sqp.armijo }
            }
            Globalisation::Filter => {
                carry.filter.start_at(violation);
                Judge::Filter { filter: &mut carry.filter, theta: violation, f: point.f, slope: dot(&point.g, d) }
            }
        };
        let (accepted, alpha, last_non_finite) = self.line_search(point, d, judge, it);
        it.line_search_ms += elapsed_ms(t);
        // With the filter, a step that no longer finds one the filter accepts gives way to a
        // restoration step (as IPOPT's restoration phase, in one elastic QP): the violation
        // cut, the current point into the filter so that the solve does not come back to it.
        let accepted = match accepted {
            None if self.settings.sqp.globalisation == Globalisation::Filter => {
                let restored = self.restoration_step(point, lambda_qp, &mut carry.filter, it);
                if restored.is_some() {
                    it.sqp_mut().restoration = true;
                }
                restored
            }
            other => other,
        };
        let Some((x_new, f_new, c_new)) = accepted else {
            if kkt.max() <= self.settings.acceptable_tolerance {
                let why = format!("no further progress at iteration {k}; residuals acceptable");
                return Err(Stop::recorded(Status::Acceptable, why));
            }
            if carry.regularization < 1e4 {
                // Shorten the next step by regularising the QP, as a trust region would.
                carry.regularization = (carry.regularization * 100.0).max(1e-4);
                return Ok(None);
            }
            let why = match last_non_finite {
                Some(e) => format!("{e} at every trial point of the line search (iteration {k})"),
                None => match self.settings.sqp.globalisation {
                    Globalisation::MeritLineSearch => {
                        format!("the line search found no decrease of the merit function (iteration {k})")
                    }
                    Globalisation::Filter => {
                        format!("the line search found no step the filter accepts (iteration {k})")
                    }
                },
            };
            return Err(Stop::recorded(Status::NumericalError, why));
        };
        it.step_length = if it.second_order_correction { 1.0 } else { alpha };
        if self.settings.sqp.convexification != Convexification::None {
            let used = carry.trust_delta.max(it.regularization);
            carry.trust_delta = match self.settings.sqp.trust_update {
                // ×2 (measured against ×1.5, ×3 and ×4, docs/nlp.md).
                TrustUpdate::StepLength if it.step_length < 1.0 => used.max(1e-6) * 2.0,
                TrustUpdate::StepLength => {
                    if carry.trust_delta > 1e-8 {
                        carry.trust_delta / 4.0
                    } else {
                        0.0
                    }
                }
                TrustUpdate::Ratio => {
                    let merit = f_new + carry.penalty * l1_violation(p, &c_new);
                    let predicted = -(dot(&point.g, d) + 0.5 * self.curvature(d, it.regularization))
                        + carry.penalty * (violation - linear_violation);
                    trust_ratio_update(
                        carry.trust_delta,
                        used,
                        alpha,
                        it.second_order_correction,
                        (merit0 - merit) / predicted,
                    )
                }
            };
        }
        // Move, and evaluate derivatives at the new point.
        let t = Instant::now();
        let mut g = vec![0.0; n];
        let mut jac = vec![0.0; p.jacobian_nonzeros()];
        let mut c_check = vec![0.0; m];
        let derivatives =
            p.objective_gradient(&x_new, &mut g).and_then(|_| p.constraint_jacobian(&x_new, &mut c_check, &mut jac));
        it.derivatives_ms += elapsed_ms(t);
        derivatives.map_err(|e| Stop::recorded(Status::NumericalError, format!("{e} at iteration {k}")))?;
        Ok(Some(Point { x: x_new, f: f_new, g, c: c_new, jac }))
    }

    /// Backtracking from the full step until `judge` accepts the trial point, with up to
    /// `max_soc` second-order corrections at the full step (where the judge asks for one),
    /// each from the last corrected step (one only after a Clarabel step: each is a QP): the
    /// accepted point (with its objective and constraints), the last step length tried, and
    /// the last non-finite value met.
    #[allow(clippy::type_complexity)]
    fn line_search(
        &mut self,
        point: &Point,
        d: &[f64],
        mut judge: Judge<'_>,
        it: &mut IterationStats,
    ) -> (Option<(Vec<f64>, f64, Vec<f64>)>, f64, Option<NonFinite>) {
        let p = self.problem;
        let (xl, xu) = p.variable_bounds();
        let alpha_min = judge.min_step().max(self.settings.sqp.min_step);
        let mut alpha = 1.0;
        let mut last_non_finite: Option<NonFinite> = None;
        let mut soc_tried = self.settings.sqp.max_soc == 0;
        while alpha >= alpha_min {
            let trial = step(&point.x, d, alpha, xl, xu);
            match self.values(&trial) {
                Ok((f, c)) => {
                    let theta_t = l1_violation(p, &c);
                    if judge.accepts(alpha, f, theta_t) {
                        return (Some((trial, f, c)), alpha, last_non_finite);
                    }
                    if alpha == 1.0 && !soc_tried && judge.wants_correction(theta_t) {
                        soc_tried = true;
                        // Each correction from the last corrected step, while it cuts the
                        // violation by 1 % (IPOPT's κ_soc = 0.99).
                        let (mut corrected, mut c_corrected, mut theta_corrected) = (d.to_vec(), c.clone(), theta_t);
                        for _ in 0..self.settings.sqp.max_soc {
                            let Some(Corrected { x, f, c: c_next, d: d_next }) =
                                self.second_order_correction(point, &corrected, &c_corrected, it)
                            else {
                                break;
                            };
                            let theta_next = l1_violation(p, &c_next);
                            if judge.accepts_correction(f, theta_next) {
                                it.second_order_correction = true;
                                return (Some((x, f, c_next)), alpha, last_non_finite);
                            }
                            // A correction of a step that came from Clarabel is a Clarabel QP:
                            // only one.
                            if theta_next >= 0.99 * theta_corrected || self.eqp_delta.is_none() {
                                break;
                            }
                            (corrected, c_corrected, theta_corrected) = (d_next, c_next, theta_next);
                        }
                    }
                }
                Err(e) => last_non_finite = Some(e),
            }
            alpha *= 0.5;
        }
        (None, alpha, last_non_finite)
    }

    /// A step that reduces the violation alone: the elastic QP with the violation weighted far
    /// above the objective, backtracked until θ falls by a margin and the point is acceptable
    /// to the filter once the current one has joined it. `None` when the point is feasible
    /// already or no such step is found.
    #[allow(clippy::type_complexity)]
    fn restoration_step(
        &mut self,
        point: &Point,
        lambda: &[f64],
        filter: &mut Filter,
        it: &mut IterationStats,
    ) -> Option<(Vec<f64>, f64, Vec<f64>)> {
        let p = self.problem;
        let theta = l1_violation(p, &point.c);
        if theta <= self.settings.tolerance {
            return None;
        }
        let gradient = point.g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut weight = 1e4 * (1.0 + gradient);
        let (d, _, _, _) = self.elastic_step(point, lambda, &mut weight, theta, it).ok()??;
        filter.add(theta, point.f);
        let (xl, xu) = p.variable_bounds();
        let mut alpha = 1.0;
        while alpha >= 1e-4 {
            let trial = step(&point.x, &d, alpha, xl, xu);
            if let Ok((f, c)) = self.values(&trial) {
                let theta_t = l1_violation(p, &c);
                if theta_t <= (1.0 - 1e-4 * alpha) * theta && filter.acceptable(theta_t, f) {
                    it.step_length = alpha;
                    return Some((trial, f, c));
                }
            }
            alpha *= 0.5;
        }
        None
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
        [&self.qp, &self.elastic_qp, &self.probe_qp].iter().map(|q| q.as_ref().map_or(0, |q| q.builds)).sum()
    }

    fn ensure_qps(&mut self) -> Result<(), String> {
        if self.qp.is_none() {
            self.qp = Some(step_qp(
                self.problem,
                &self.settings.sqp,
                false,
                self.settings.sqp.convexification == Convexification::Exact,
            )?);
        }
        if self.settings.sqp.active_set_steps && self.active_set.is_none() {
            let qp = self.qp.as_ref().expect("QP built above");
            self.active_set = Some(ActiveSetKkt::new(self.problem, qp)?);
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
        let convexify_blocks = !exact && self.settings.sqp.convexification != Convexification::None;
        let floor = self.settings.sqp.min_curvature;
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
            self.elastic_qp = Some(step_qp(p, &self.settings.sqp, true, false)?);
        }
        // The elastic QP has no augmentation to rely on: it always gets the convexified Hessian.
        if self.settings.sqp.convexification == Convexification::Exact {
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
            it.step_ms += elapsed_ms(t);
            it.sqp_mut().qp_iterations += outcome.iterations;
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
            if weight >= self.settings.sqp.max_penalty {
                return Ok(None);
            }
            weight *= 10.0;
        }
    }

    /// One second-order correction: the QP with the constraints re-linearised at `x + d`; the
    /// corrected trial point with its objective, constraints and step (the caller judges it).
    /// After an EQP step, the EQP on the step's own active set and shift, solved once with the
    /// step's factorisation (its right-hand side alone changes), as IPOPT solves its
    /// corrections: the active-set loop that confirmed the set for the step is not run again
    /// (it cost 5–9 % of the bench's instructions for the same iterations, docs/nlp.md).
    fn second_order_correction(
        &mut self,
        point: &Point,
        d: &[f64],
        c_trial: &[f64],
        it: &mut IterationStats,
    ) -> Option<Corrected> {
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
        let corrected = match self.eqp_delta {
            // The step was an EQP's: so is its correction, on the same active set and shift
            // (Clarabel's P was not composed for this iteration).
            Some(delta) => {
                let active = self.working_set.as_ref()?;
                self.active_set.as_mut()?.solve_on(qp, active, delta)
            }
            None => {
                let outcome = qp.solve().ok()?;
                it.sqp_mut().qp_iterations += outcome.iterations;
                matches!(outcome.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
                    .then(|| outcome.x[..n].to_vec())
            }
        };
        it.step_ms += elapsed_ms(t);
        let corrected = corrected?;
        let (xl, xu) = p.variable_bounds();
        let trial = step(&point.x, &corrected, 1.0, xl, xu);
        let (f, c) = self.values(&trial).ok()?;
        Some(Corrected { x: trial, f, c, d: corrected })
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
            if f < self.settings.sqp.unbounded_objective {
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

/// How the line search judges a trial point.
enum Judge<'f> {
    /// Armijo on the ℓ1 merit f + ν·θ from `merit0` with the merit's `slope`.
    Merit { penalty: f64, merit0: f64, slope: f64, armijo: f64 },
    /// The filter on (θ, f) from the current point's (Wächter & Biegler's Algorithm A on the
    /// objective instead of the barrier function: Armijo on f where the step is f-type, else a
    /// decrease of θ or f by a margin of θ). No penalty to choose: a merit whose penalty had to
    /// grow with a transient multiplier keeps cutting steps long after (docs/nlp.md).
    Filter { filter: &'f mut Filter, theta: f64, f: f64, slope: f64 },
}

impl Judge<'_> {
    fn min_step(&self) -> f64 {
        match self {
            Judge::Merit { .. } => 0.0,
            Judge::Filter { filter, theta, slope, .. } => filter.min_step(*theta, *slope),
        }
    }

    fn accepts(&mut self, alpha: f64, f_t: f64, theta_t: f64) -> bool {
        match self {
            Judge::Merit { penalty, merit0, slope, armijo } => {
                let tiny = 1e-14 * (1.0 + merit0.abs());
                f_t + *penalty * theta_t <= *merit0 + *armijo * alpha * slope.min(0.0) + tiny
            }
            Judge::Filter { filter, theta, f, slope } => filter.accepts(*theta, *f, *slope, alpha, theta_t, f_t),
        }
    }

    /// A corrected full step is judged as the full step, without the merit's round-off slack.
    fn accepts_correction(&mut self, f_t: f64, theta_t: f64) -> bool {
        match self {
            Judge::Merit { penalty, merit0, slope, armijo } => {
                f_t + *penalty * theta_t <= *merit0 + *armijo * slope.min(0.0)
            }
            Judge::Filter { .. } => self.accepts(1.0, f_t, theta_t),
        }
    }

    /// Whether a rejected full step deserves a second-order correction: always on the merit;
    /// with the filter, when it raised the violation (the Maratos effect's mark).
    fn wants_correction(&self, theta_t: f64) -> bool {
        match self {
            Judge::Merit { .. } => true,
            Judge::Filter { theta, .. } => theta_t >= *theta,
        }
    }
}

/// The filter of the SQP's filter line search: (θ, f) pairs no trial may be dominated by, and
/// the bounds on θ set from the start. The constants are Wächter & Biegler's (IPOPT's
/// defaults, as the interior point's).
struct Filter {
    entries: Vec<(f64, f64)>,
    /// `violation_growth_max`.
    growth: f64,
    /// θ_max = 10⁴·max(1, θ₀) and θ_min = 10⁻⁴·max(1, θ₀), once started.
    bounds: Option<(f64, f64)>,
}

impl Filter {
    const GAMMA_THETA: f64 = 1e-5;
    const GAMMA_F: f64 = 1e-8;
    const DELTA: f64 = 1.0;
    const S_THETA: f64 = 1.1;
    const S_F: f64 = 2.3;
    const ETA_F: f64 = 1e-8;
    const ALPHA_MIN_FRAC: f64 = 0.05;

    fn new(growth: f64) -> Self {
        Self { entries: Vec::new(), growth, bounds: None }
    }

    fn start_at(&mut self, theta: f64) {
        if self.bounds.is_none() {
            self.bounds = Some((1e4 * theta.max(1.0), 1e-4 * theta.max(1.0)));
        }
    }

    /// Whether no filter entry dominates (θ_t, f_t).
    fn acceptable(&self, theta_t: f64, f_t: f64) -> bool {
        self.entries.iter().all(|&(ft, ff)| theta_t < ft || f_t < ff)
    }

    /// The point (θ, f) joins the filter, with the margins.
    fn add(&mut self, theta: f64, f: f64) {
        self.entries.push(((1.0 - Self::GAMMA_THETA) * theta, f - Self::GAMMA_F * theta));
    }

    /// The smallest step length worth trying (Wächter & Biegler's α_min).
    fn min_step(&self, theta: f64, slope: f64) -> f64 {
        Self::ALPHA_MIN_FRAC
            * if slope < 0.0 {
                Self::GAMMA_THETA
                    .min(Self::GAMMA_F * theta / -slope)
                    .min(Self::DELTA * theta.powf(Self::S_THETA) / (-slope).powf(Self::S_F))
            } else {
                Self::GAMMA_THETA
            }
    }

    /// Whether the trial (θ_t, f_t) at step length `alpha` from (θ, f) with slope gᵀd is
    /// accepted; an accepted θ-type step enters the filter.
    fn accepts(&mut self, theta: f64, f: f64, slope: f64, alpha: f64, theta_t: f64, f_t: f64) -> bool {
        let (theta_max, theta_min) = self.bounds.unwrap_or((f64::INFINITY, 0.0));
        // Beyond θ_max, as the interior point: no step multiplies the violation by more than
        // `violation_growth_max` (a step that trades a little objective for many times the
        // violation leaves the filter with nowhere to go).
        let cap = theta_max.min((self.growth * theta).max(theta_min));
        if !f_t.is_finite() || theta_t > cap {
            return false;
        }
        let switching = slope < 0.0 && alpha * (-slope).powf(Self::S_F) > Self::DELTA * theta.powf(Self::S_THETA);
        let armijo = f_t <= f + Self::ETA_F * alpha * slope;
        let f_type = theta <= theta_min && switching;
        let decrease = if f_type {
            armijo
        } else {
            theta_t <= (1.0 - Self::GAMMA_THETA) * theta || f_t <= f - Self::GAMMA_F * theta
        };
        if !(decrease && self.acceptable(theta_t, f_t)) {
            return false;
        }
        if !f_type {
            self.add(theta, f);
        }
        true
    }
}

/// The trust shift after an accepted step, from the ratio of the merit's actual to its
/// predicted reduction at the full step (Nielsen's rule for Levenberg–Marquardt: ÷3 for a
/// model that predicted well, kept for a fair one, raised for a poor one), doubled when the
/// line search had to shorten the step, and halved after a second-order correction (the
/// ratio says nothing about the corrected step; kept, δ stalled every step on
/// `box_translate_rotate`, docs/nlp.md).
fn trust_ratio_update(trust: f64, used: f64, alpha: f64, corrected: bool, ratio: f64) -> f64 {
    if corrected {
        let next = trust / 2.0;
        return if next < 1e-10 { 0.0 } else { next };
    }
    if alpha < 1.0 || !ratio.is_finite() || ratio <= 0.0 {
        return used.max(1e-6) * 2.0;
    }
    let factor = (1.0 - (2.0 * ratio - 1.0).powi(3)).max(1.0 / 3.0);
    let next = trust * factor;
    if next < 1e-10 { 0.0 } else { next }
}

/// How many active sets one EQP solve may go through before Clarabel is asked instead.
const ACTIVE_SET_CHANGES: usize = 8;

/// The same at a cold start, where the first sets on a whole path's large first system seldom
/// hold and each costs a factorisation: 3 instead of 8 cost the whole paths +1 to +5 %
/// instructions instead of +3 to +14 % for a failed attempt, and the bench −3.0 to +1.4 %
/// (docs/nlp.md); with 1, Cnt&Cnt and Cnt&Cnt2Sw went to Clarabel more (+8 %).
const COLD_START_SETS: usize = 3;

/// Clarabel's QPs (the probe and the main QP) are solved to this fraction of the iterate's
/// KKT error, between `qp_tolerance` and [`LOOSEST_QP_TOLERANCE`]: an inexact Newton step's
/// forcing term (Dembo, Eisenstat & Steihaug). Far from the solution the QP's solution mostly
/// names the active set of the EQP that refines it; near it the QP is solved as tightly as
/// the settings ask.
const QP_FORCING: f64 = 1e-3;

/// The loosest tolerance a QP is solved to: 1e-6 against 1e-10 throughout, the same iterations
/// on every whole path and the bench, −1 to −5 % of the paths' instructions; 1e-5 a further
/// −1 %, but 1e-4 takes `changes_4` from 43 to 55 iterations (docs/nlp.md).
const LOOSEST_QP_TOLERANCE: f64 = 1e-6;

/// A Clarabel QP of `problem` with the settings' tolerance, iteration limit and refinement:
/// elastic or not, with the augmentation's pattern in P or not.
fn step_qp(problem: &Problem, sqp: &SqpSettings, elastic: bool, augmented: bool) -> Result<StepQp, String> {
    let entries = augmented.then_some(sqp.augmentation_row_entries);
    StepQp::new(problem, elastic, entries, sqp.qp_tolerance, sqp.qp_max_iterations, sqp.qp_iterative_refinement)
}

/// A second-order correction's trial point (its objective and constraints) and step.
struct Corrected {
    x: Vec<f64>,
    f: f64,
    c: Vec<f64>,
    d: Vec<f64>,
}

/// What the probe of the unshifted QP found.
enum Probe {
    /// No probe was made (P was convex without a shift), or it did not solve the QP.
    None,
    /// The QP is unbounded along its certificate.
    Unbounded(QpOutcome),
    /// Clarabel returned a solution of the QP as it stands.
    Solved(QpOutcome),
}

/// How the search for ρ and δ ended.
enum Shifted {
    /// P is positive definite with the ρ and δ found, and what the probe found if one ran
    /// (when it found the QP unbounded, the search stopped there).
    Convex(Probe),
    /// No ρ and δ within the limits: per-block convexification instead.
    GaveUp,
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
