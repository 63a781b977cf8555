//! What a solve returns, whichever method made it: how it ended ([`Status`]), the last iterate
//! with its multipliers and KKT residuals ([`SolveResult`]), and per iteration the statistics
//! both methods share with each method's own beside them ([`IterationStats`]).

use std::time::Instant;

use crate::problem::Problem;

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
    /// A block returned NaN or infinity, the start was unusable, or the linear algebra failed.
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

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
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

/// What one iteration did: what both methods report, and the method's own part.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationStats {
    /// Iteration number, from 0.
    pub iteration: usize,
    /// Objective at the start of the iteration.
    pub objective: f64,
    /// ℓ∞ constraint violation at the start of the iteration.
    pub constraint_violation: f64,
    /// KKT residuals at the start of the iteration.
    pub kkt: KktResiduals,
    /// Accepted step length α (0 when no step was taken).
    pub step_length: f64,
    /// Whether the accepted step came from a second-order correction.
    pub second_order_correction: bool,
    /// δ added to the Hessian's diagonal for the step.
    pub regularization: f64,
    /// ρ of the augmentation ρ·JᵀJ for the step (over the equalities for the SQP).
    pub augmentation: f64,
    /// Wall time computing the step (ms): the QP solves of the SQP (Clarabel's set-up or update
    /// included), the factorisations of the interior point's Newton system.
    pub step_ms: f64,
    /// Wall time evaluating gradients, Jacobian and Hessian (ms).
    pub derivatives_ms: f64,
    /// Wall time evaluating values in the line search, and restoration (ms).
    pub line_search_ms: f64,
    /// The method's own figures.
    pub method: MethodIteration,
}

/// What only one method reports about an iteration.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum MethodIteration {
    /// An SQP iteration.
    Sqp(SqpIteration),
    /// An interior-point iteration.
    InteriorPoint(InteriorPointIteration),
}

/// An SQP iteration's own figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SqpIteration {
    /// Merit penalty ν.
    pub penalty: f64,
    /// Whether the QP was the elastic one.
    pub elastic: bool,
    /// Clarabel iterations, summed over the iteration's QPs.
    pub qp_iterations: u32,
    /// Whether the step used the per-block convexified Hessian.
    pub convexified: bool,
    /// Wall time making the QP convex: factorisations while searching ρ and δ (ms).
    pub convexification_ms: f64,
    /// Where the step came from: Clarabel's QP, or the EQP on an active set.
    pub step_source: StepSource,
    /// Whether the step was a restoration step (the filter accepted none; the elastic QP cut
    /// the violation instead).
    pub restoration: bool,
}

/// Where an SQP iteration's step came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepSource {
    /// Clarabel's solution of the (convexified) QP.
    #[default]
    Qp,
    /// The EQP with the Hessian as it is, on the active set Clarabel's solution identified.
    ActiveSet,
    /// The EQP on the last iteration's active set, with no Clarabel solve.
    PredictedActiveSet,
}

/// An interior-point iteration's own figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InteriorPointIteration {
    /// The barrier parameter μ of the step.
    pub barrier: f64,
    /// Factorisations of the Newton system until its inertia was right.
    pub factorisations: u32,
    /// Whether the iteration went through feasibility restoration.
    pub restoration: bool,
}

impl IterationStats {
    /// An iteration of either method at its start: nothing measured yet.
    pub(crate) fn start(
        iteration: usize,
        objective: f64,
        constraint_violation: f64,
        kkt: KktResiduals,
        method: MethodIteration,
    ) -> Self {
        Self {
            iteration,
            objective,
            constraint_violation,
            kkt,
            step_length: 0.0,
            second_order_correction: false,
            regularization: 0.0,
            augmentation: 0.0,
            step_ms: 0.0,
            derivatives_ms: 0.0,
            line_search_ms: 0.0,
            method,
        }
    }

    /// The SQP's own figures, if this is an SQP iteration.
    pub fn sqp(&self) -> Option<&SqpIteration> {
        match &self.method {
            MethodIteration::Sqp(s) => Some(s),
            MethodIteration::InteriorPoint(_) => None,
        }
    }

    /// The interior point's own figures, if this is an interior-point iteration.
    pub fn interior_point(&self) -> Option<&InteriorPointIteration> {
        match &self.method {
            MethodIteration::InteriorPoint(s) => Some(s),
            MethodIteration::Sqp(_) => None,
        }
    }

    /// The SQP's figures, mutable (the SQP fills them in as it goes).
    pub(crate) fn sqp_mut(&mut self) -> &mut SqpIteration {
        match &mut self.method {
            MethodIteration::Sqp(s) => s,
            MethodIteration::InteriorPoint(_) => unreachable!("an SQP iteration's statistics"),
        }
    }

    /// The interior point's figures, mutable.
    pub(crate) fn interior_point_mut(&mut self) -> &mut InteriorPointIteration {
        match &mut self.method {
            MethodIteration::InteriorPoint(s) => s,
            MethodIteration::Sqp(_) => unreachable!("an interior-point iteration's statistics"),
        }
    }
}

/// Multipliers to warm-start a solve with, in the convention of [`SolveResult`]: one per
/// constraint row, one per variable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Multipliers<'a> {
    /// Constraint multipliers λ (∇f + Jᵀλ + ζ = 0; λ > 0 at an active upper bound).
    pub constraints: &'a [f64],
    /// Bound multipliers ζ (ζ > 0 at an active upper bound, < 0 at a lower one).
    pub bounds: &'a [f64],
}

impl Multipliers<'_> {
    /// Whether they fit a problem of `n` variables and `m` rows, all finite.
    pub(crate) fn fit(&self, n: usize, m: usize) -> bool {
        self.constraints.len() == m
            && self.bounds.len() == n
            && self.constraints.iter().chain(self.bounds).all(|v| v.is_finite())
    }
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
    /// How many Clarabel solvers the SQP built during this solve (the rest were updated in
    /// place); 0 for the interior point, whose factorisation is built with the solver.
    pub qp_builds: usize,
}

pub(crate) fn elapsed_ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl SolveResult {
    /// The refusal of a start either method refuses: `x0` of the wrong length or not finite,
    /// or multipliers that do not fit the problem. `None` for a start it can take.
    pub(crate) fn refused_start(
        problem: &Problem,
        x0: &[f64],
        multipliers: Option<Multipliers<'_>>,
        start: Instant,
    ) -> Option<Self> {
        let (n, m) = (problem.num_variables(), problem.num_constraints());
        if x0.len() != n || x0.iter().any(|v| !v.is_finite()) {
            let message = format!("the start point needs {n} finite values");
            return Some(Self::failed(problem, Status::NumericalError, message, vec![0.0; n], start));
        }
        match multipliers {
            Some(given) if !given.fit(n, m) => {
                let message = format!("warm-start multipliers need {m} + {n} finite values");
                Some(Self::failed(problem, Status::NumericalError, message, x0.to_vec(), start))
            }
            _ => None,
        }
    }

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

    /// Number of iterations.
    pub fn iteration_count(&self) -> usize {
        self.iterations.len()
    }

    /// The multipliers, to warm-start another solve with.
    pub fn multipliers(&self) -> Multipliers<'_> {
        Multipliers { constraints: &self.constraint_multipliers, bounds: &self.bound_multipliers }
    }

    /// Total time computing steps (ms): QP solves, or factorisations of the Newton system.
    pub fn step_ms(&self) -> f64 {
        self.iterations.iter().map(|i| i.step_ms).sum()
    }

    /// Total time evaluating derivatives (ms).
    pub fn derivatives_ms(&self) -> f64 {
        self.iterations.iter().map(|i| i.derivatives_ms).sum()
    }

    /// Total time the SQP spent making its QPs convex (ms; 0 for the interior point).
    pub fn convexification_ms(&self) -> f64 {
        self.iterations.iter().filter_map(|i| i.sqp()).map(|s| s.convexification_ms).sum()
    }
}
