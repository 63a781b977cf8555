//! SQP settings, with a builder and defaults (in the manner of Clarabel's settings).

/// How the Hessian of the Lagrangian is made positive semidefinite for the convex QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Convexification {
    /// The exact Hessian of the Lagrangian. Clarabel needs a convex QP, so P is the exact
    /// Hessian plus ρ·J_Eᵀ J_E over the equality constraints and fixed variables — constant on
    /// the QP's feasible set, so the step is the exact-Hessian step (the duals are corrected by
    /// ρ·J_E d) — with ρ raised ×10 (from a tenth of the last iteration's) up to 1e6 and then a
    /// shift δ·I (from 1e-4, ×10) until a QDLDL factorisation shows P positive definite. An
    /// iteration where no δ up to 1e4 works falls back to `BlockEigenvalues`.
    Exact,
    /// Per block: eigenvalues of each block's local Hessian are replaced by their absolute
    /// value, floored at `min_curvature`. A block whose local Hessian is already positive
    /// definite (above the floor) is left exactly as it is.
    BlockEigenvalues,
    /// None: the caller guarantees a convex problem.
    None,
}

/// Which NLP method solves a problem where the caller dispatches on the settings (the
/// transcriptions' `Segment::solve`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Method {
    /// [`crate::InteriorPoint`]: primal-dual interior point with a filter line search
    /// (IPOPT's method). The default: on the HOLM bench it solves every primitive in about as
    /// many iterations as IPOPT, where the SQP stalls on the non-convexity of the dynamics.
    InteriorPoint,
    /// [`crate::Sqp`]: SQP with one Clarabel QP per iteration.
    Sqp,
}

/// Settings of the NLP solvers (the SQP's own are marked; the interior point uses the
/// tolerances and limits).
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The method, where the caller dispatches on it.
    pub method: Method,
    /// Convergence: scaled KKT residuals (primal, dual, complementarity) at or below this.
    pub tolerance: f64,
    /// `Acceptable` when the residuals are at or below this at the iteration or time limit.
    pub acceptable_tolerance: f64,
    /// Largest number of SQP iterations.
    pub max_iterations: usize,
    /// Wall-clock limit in seconds.
    pub max_time: f64,
    /// Hessian convexification.
    pub convexification: Convexification,
    /// Floor on the curvature a convexified block keeps.
    pub min_curvature: f64,
    /// Armijo constant of the merit line search.
    pub armijo: f64,
    /// Smallest step length tried before the line search gives up.
    pub min_step: f64,
    /// Whether to try a second-order correction when the full step is rejected.
    pub second_order_correction: bool,
    /// Initial ℓ1 penalty on constraint violation in the merit function.
    pub initial_penalty: f64,
    /// Largest penalty before the problem is declared locally infeasible.
    pub max_penalty: f64,
    /// Objective below which the problem is declared unbounded.
    pub unbounded_objective: f64,
    /// Clarabel's tolerances for each QP.
    pub qp_tolerance: f64,
    /// Clarabel's iteration limit for each QP.
    pub qp_max_iterations: u32,
    /// Clarabel's iterative refinement of its linear solves. Off by default: on the
    /// transcription it costs a third of the QP time without changing the SQP's iterations.
    pub qp_iterative_refinement: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            method: Method::InteriorPoint,
            tolerance: 1e-8,
            acceptable_tolerance: 1e-6,
            max_iterations: 200,
            max_time: f64::INFINITY,
            convexification: Convexification::Exact,
            min_curvature: 1e-8,
            armijo: 1e-4,
            min_step: 1e-10,
            second_order_correction: true,
            initial_penalty: 1.0,
            max_penalty: 1e10,
            unbounded_objective: -1e20,
            qp_tolerance: 1e-10,
            qp_max_iterations: 200,
            qp_iterative_refinement: false,
        }
    }
}

/// A setting out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("setting `{name}`: {problem}")]
pub struct SettingsError {
    /// The setting.
    pub name: &'static str,
    /// What is wrong.
    pub problem: String,
}

/// Builds [`Settings`] from the defaults.
#[derive(Clone, Debug, Default)]
pub struct SettingsBuilder {
    settings: Settings,
}

macro_rules! setters {
    ($($name:ident: $t:ty),* $(,)?) => {
        $(
            #[doc = concat!("Sets `", stringify!($name), "`.")]
            pub fn $name(mut self, value: $t) -> Self {
                self.settings.$name = value;
                self
            }
        )*
    };
}

impl SettingsBuilder {
    setters! {
        method: Method,
        tolerance: f64,
        acceptable_tolerance: f64,
        max_iterations: usize,
        max_time: f64,
        convexification: Convexification,
        min_curvature: f64,
        armijo: f64,
        min_step: f64,
        second_order_correction: bool,
        initial_penalty: f64,
        max_penalty: f64,
        unbounded_objective: f64,
        qp_tolerance: f64,
        qp_max_iterations: u32,
        qp_iterative_refinement: bool,
    }

    /// Checks the values and returns the settings.
    pub fn build(self) -> Result<Settings, SettingsError> {
        let s = self.settings;
        let positive = |name: &'static str, v: f64| {
            if v > 0.0 && !v.is_nan() {
                Ok(())
            } else {
                Err(SettingsError { name, problem: format!("must be positive, got {v}") })
            }
        };
        positive("tolerance", s.tolerance)?;
        positive("acceptable_tolerance", s.acceptable_tolerance)?;
        positive("max_time", s.max_time)?;
        positive("min_curvature", s.min_curvature)?;
        positive("min_step", s.min_step)?;
        positive("initial_penalty", s.initial_penalty)?;
        positive("max_penalty", s.max_penalty)?;
        positive("qp_tolerance", s.qp_tolerance)?;
        if !(s.armijo > 0.0 && s.armijo < 0.5) {
            return Err(SettingsError { name: "armijo", problem: format!("must be in (0, 0.5), got {}", s.armijo) });
        }
        if s.acceptable_tolerance < s.tolerance {
            return Err(SettingsError {
                name: "acceptable_tolerance",
                problem: "must not be below `tolerance`".into(),
            });
        }
        if s.max_iterations == 0 {
            return Err(SettingsError { name: "max_iterations", problem: "must be at least 1".into() });
        }
        Ok(s)
    }
}

impl Settings {
    /// A builder starting from the defaults.
    pub fn builder() -> SettingsBuilder {
        SettingsBuilder::default()
    }
}
