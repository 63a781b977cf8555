//! Solver settings, with a builder and defaults (in the manner of Clarabel's settings): what
//! both methods share ([`Settings`]: the method, tolerances, limits), and each method's own
//! ([`SqpSettings`], [`InteriorPointSettings`]).

/// How the SQP makes the Hessian of the Lagrangian positive semidefinite for its convex QP.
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

/// Which NLP method solves a problem ([`crate::solver_for`] dispatches on it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Method {
    /// [`crate::InteriorPoint`]: primal-dual interior point with a filter line search
    /// (IPOPT's method). The default: on the HOLM bench it solves every primitive, and it is
    /// still the faster from a cold start (docs/nlp.md).
    #[default]
    InteriorPoint,
    /// [`crate::Sqp`]: SQP over Clarabel with steps on the predicted active set and a filter
    /// line search; the one to warm-start (a shifted segment in a few iterations).
    Sqp,
}

impl Method {
    /// The name, as the command line spells it: `interior-point` or `sqp`.
    pub fn name(self) -> &'static str {
        match self {
            Method::InteriorPoint => "interior-point",
            Method::Sqp => "sqp",
        }
    }
}

/// Settings of a solve: what both methods read, and each method's own.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The method, where the caller dispatches on it.
    pub method: Method,
    /// Convergence: scaled KKT residuals (primal, dual, complementarity) at or below this.
    pub tolerance: f64,
    /// `Acceptable` when the residuals are at or below this at the iteration or time limit.
    pub acceptable_tolerance: f64,
    /// Largest number of iterations.
    pub max_iterations: usize,
    /// Wall-clock limit in seconds.
    pub max_time: f64,
    /// The SQP's own settings.
    pub sqp: SqpSettings,
    /// The interior point's own settings.
    pub interior_point: InteriorPointSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            method: Method::InteriorPoint,
            tolerance: 1e-8,
            acceptable_tolerance: 1e-6,
            max_iterations: 200,
            max_time: f64::INFINITY,
            sqp: SqpSettings::default(),
            interior_point: InteriorPointSettings::default(),
        }
    }
}

/// The SQP's own settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpSettings {
    /// Hessian convexification.
    pub convexification: Convexification,
    /// Floor on the curvature a convexified block keeps.
    pub min_curvature: f64,
    /// Armijo constant of the merit line search.
    pub armijo: f64,
    /// Smallest step length tried before the line search gives up.
    pub min_step: f64,
    /// Second-order corrections at most when the full step is rejected (IPOPT's `max_soc`;
    /// 0: none). Each is re-linearised at the last corrected point and solved on the step's
    /// own active set and shift, as IPOPT solves its corrections with the step's factorisation;
    /// they stop when the violation does not fall by 1 %. 3 against one correction through
    /// the active-set loop: 5–14 % fewer iterations on the HOLM bench (mean per primitive);
    /// 4 left one of its 450 tasks unsolved (docs/nlp.md).
    pub max_soc: usize,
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
    /// Whether the augmentation ρ that makes the QP convex acts also on the variables the
    /// last QP held at a bound (their multiplier beyond `tolerance`), not only on the
    /// equalities and fixed variables. The step is the same while they stay at their bound,
    /// and the Lagrangian's missing curvature there (forces at zero, bilinear in force and
    /// angle) no longer needs a shift δ of every variable (docs/nlp.md: measured).
    pub held_bound_augmentation: bool,
    /// The augmentation acts on the equality rows with at most this many Jacobian entries.
    /// Any subset of the equalities leaves the QP's solutions as they are; each row adds
    /// every pair of its entries to P's pattern, and with it to every Clarabel iteration and
    /// every factorisation of the search for ρ. 16 leaves out the transcription's integration
    /// rows of the object's motion (19 entries, through the phase's duration; on `changes_4`
    /// 23 % fewer instructions) and keeps its dynamics rows (12–15), which the bilevel
    /// planner's Clarabel steps need: at 12, one of its group v tasks fails (docs/nlp.md).
    pub augmentation_row_entries: usize,
    /// Whether steps come from the EQP on an active set where it is the QP's solution: on
    /// the active set Clarabel's QP identified (with the Hessian as it is plus the shift its
    /// system needs, instead of the convexified one), and on the last
    /// iteration's active set before any Clarabel solve (one factorisation instead of a
    /// Clarabel interior point). docs/nlp.md: measured.
    pub active_set_steps: bool,
    /// How the trust shift (a Levenberg–Marquardt δ that shortens steps) follows the steps.
    pub trust_update: TrustUpdate,
    /// How a step is accepted: the ℓ1 merit line search or the filter line search.
    pub globalisation: Globalisation,
    /// With the filter: no step may multiply the ℓ1 violation by more than this (as the
    /// interior point's `violation_growth_max`). 3 solves all 450 HOLM bench tasks; 4 leaves 7
    /// unsolved in fewer iterations, 2 solves them in up to three times as many (docs/nlp.md).
    pub violation_growth_max: f64,
}

/// How the SQP accepts a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Globalisation {
    /// Armijo backtracking on the ℓ1 merit f + ν·θ, ν raised to 1.5·max|λ| when needed.
    MeritLineSearch,
    /// Backtracking until the filter on (θ, f) accepts (Wächter & Biegler).
    Filter,
}

/// How the SQP's trust shift follows the line search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrustUpdate {
    /// ×2 when the line search shortened the step, ÷4 after a full step (×4 took the
    /// two-switch HOLM primitives 40–70 % more iterations).
    StepLength,
    /// From the ratio of actual to predicted merit reduction at the full step (Nielsen's
    /// rule), ×2 when the step was shortened, ÷2 after a second-order correction.
    Ratio,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            convexification: Convexification::Exact,
            min_curvature: 1e-8,
            armijo: 1e-4,
            min_step: 1e-10,
            max_soc: 3,
            initial_penalty: 1.0,
            max_penalty: 1e10,
            unbounded_objective: -1e20,
            qp_tolerance: 1e-10,
            qp_max_iterations: 200,
            qp_iterative_refinement: false,
            held_bound_augmentation: true,
            augmentation_row_entries: 16,
            active_set_steps: true,
            trust_update: TrustUpdate::StepLength,
            globalisation: Globalisation::Filter,
            violation_growth_max: 3.0,
        }
    }
}

/// The interior point's own settings. Where IPOPT has the option, the field bears its name and
/// its default (Wächter & Biegler 2006, Table 1, and IPOPT's options reference); the rest are
/// dcm's own and say so.
#[derive(Clone, Debug, PartialEq)]
pub struct InteriorPointSettings {
    /// `bound_push` (κ₁): a start is moved at least this far (relative to max(1, |bound|))
    /// inside each bound.
    pub bound_push: f64,
    /// `bound_frac` (κ₂): and at most this share of the interval between two bounds.
    pub bound_frac: f64,
    /// `warm_start_bound_push`: κ₁ and κ₂ of a warm start (given multipliers), which starts
    /// closer to where the last solve ended.
    pub warm_start_bound_push: f64,
    /// `warm_start_mult_bound_push`: the floor of a warm start's bound multipliers.
    pub warm_start_mult_bound_push: f64,
    /// `mu_init`: the first barrier parameter μ.
    pub mu_init: f64,
    /// `barrier_tol_factor` (κ_ε): μ is lowered once the barrier problem's error is below κ_ε·μ.
    pub barrier_tol_factor: f64,
    /// `mu_linear_decrease_factor` (κ_μ).
    pub mu_linear_decrease_factor: f64,
    /// `mu_superlinear_decrease_power` (θ_μ): μ ← max(μ_min, min(κ_μ μ, μ^θ_μ)).
    pub mu_superlinear_decrease_power: f64,
    /// `tau_min`: the fraction to the boundary is max(τ_min, 1 − μ).
    pub tau_min: f64,
    /// `kappa_sigma` (κ_Σ): bound multipliers kept within a factor κ_Σ of μ / slack.
    pub kappa_sigma: f64,
    /// `gamma_theta` (γ_θ): the filter's margin on the constraint violation.
    pub gamma_theta: f64,
    /// `gamma_phi` (γ_φ): the filter's margin on the barrier function.
    pub gamma_phi: f64,
    /// `delta` (δ): the switching condition's factor.
    pub delta: f64,
    /// `s_theta` (s_θ): the switching condition's exponent on the violation.
    pub s_theta: f64,
    /// `s_phi` (s_φ): the switching condition's exponent on the barrier's slope.
    pub s_phi: f64,
    /// `eta_phi` (η_φ): the Armijo constant.
    pub eta_phi: f64,
    /// `alpha_min_frac` (γ_α): the safety factor of the smallest step length.
    pub alpha_min_frac: f64,
    /// `max_soc`: second-order corrections per iteration.
    pub max_soc: usize,
    /// `kappa_soc` (κ_soc): corrections stop when the violation falls by less than this factor.
    pub kappa_soc: f64,
    /// `s_max`: the multiplier scale of the optimality error.
    pub s_max: f64,
    /// `nlp_scaling_max_gradient`: the objective and each row are scaled so their gradients at
    /// the start are at most this.
    pub nlp_scaling_max_gradient: f64,
    /// `constr_mult_init_max`: least-squares multipliers larger than this are not used (zero
    /// instead); after restoration, bound multipliers above it are reset to 1.
    pub constr_mult_init_max: f64,
    /// `acceptable_iter`: iterations in a row with residuals below `acceptable_tolerance` that
    /// end the solve as `Acceptable`.
    pub acceptable_iter: usize,
    /// `jacobian_regularization_value` (δ̄_c): the rows' regularisation is δ̄_c μ^κ_c.
    pub jacobian_regularization_value: f64,
    /// `jacobian_regularization_exponent` (κ_c).
    pub jacobian_regularization_exponent: f64,
    /// `first_hessian_perturbation` (δ̄_w⁰).
    pub first_hessian_perturbation: f64,
    /// `min_hessian_perturbation` (δ̄_w^min).
    pub min_hessian_perturbation: f64,
    /// `max_hessian_perturbation` (δ̄_w^max). dcm's default is 1e40, above IPOPT's 1e20, so a
    /// badly scaled start is shifted rather than given up.
    pub max_hessian_perturbation: f64,
    /// `perturb_inc_fact_first` (κ̄_w⁺): the first increase of δ_w in a solve.
    pub perturb_inc_fact_first: f64,
    /// `perturb_inc_fact` (κ_w⁺).
    pub perturb_inc_fact: f64,
    /// `perturb_dec_fact` (κ_w⁻).
    pub perturb_dec_fact: f64,
    /// dcm's own: the smallest augmentation ρ of the careful mode's Newton system
    /// [H + Σ + ρJᵀJ, Jᵀ; J, −δ_c I].
    pub augmentation_min: f64,
    /// dcm's own: the largest augmentation ρ before δ_w is raised instead.
    pub augmentation_max: f64,
    /// dcm's own: beyond IPOPT's absolute θ_max, no step may multiply the violation by more
    /// than this. On the transcription a short step that trades a little objective for a
    /// thousand times the violation (a free hand's angle crossing a corner of the spline)
    /// leaves the filter with nowhere to go.
    pub violation_growth_max: f64,
    /// dcm's own: iterations of the feasibility restoration before it gives up.
    pub restoration_max_iterations: usize,
    /// dcm's own: the restoration's proximity weight to where it started (the careful mode
    /// uses √μ instead).
    pub restoration_proximity: f64,
}

impl Default for InteriorPointSettings {
    fn default() -> Self {
        Self {
            bound_push: 1e-2,
            bound_frac: 1e-2,
            warm_start_bound_push: 1e-3,
            warm_start_mult_bound_push: 1e-3,
            mu_init: 0.1,
            barrier_tol_factor: 10.0,
            mu_linear_decrease_factor: 0.2,
            mu_superlinear_decrease_power: 1.5,
            tau_min: 0.99,
            kappa_sigma: 1e10,
            gamma_theta: 1e-5,
            gamma_phi: 1e-8,
            delta: 1.0,
            s_theta: 1.1,
            s_phi: 2.3,
            eta_phi: 1e-8,
            alpha_min_frac: 0.05,
            max_soc: 4,
            kappa_soc: 0.99,
            s_max: 100.0,
            nlp_scaling_max_gradient: 100.0,
            constr_mult_init_max: 1e3,
            acceptable_iter: 15,
            jacobian_regularization_value: 1e-8,
            jacobian_regularization_exponent: 0.25,
            first_hessian_perturbation: 1e-4,
            min_hessian_perturbation: 1e-20,
            max_hessian_perturbation: 1e40,
            perturb_inc_fact_first: 100.0,
            perturb_inc_fact: 8.0,
            perturb_dec_fact: 3.0,
            augmentation_min: 1e-4,
            augmentation_max: 1e4,
            violation_growth_max: 4.0,
            restoration_max_iterations: 50,
            restoration_proximity: 100.0,
        }
    }
}

/// A setting out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("setting `{name}`: {problem}")]
pub struct SettingsError {
    /// The setting, e.g. `tolerance` or `sqp.armijo`.
    pub name: &'static str,
    /// What is wrong.
    pub problem: String,
}

fn positive(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v > 0.0 && !v.is_nan() {
        Ok(())
    } else {
        Err(SettingsError { name, problem: format!("must be positive, got {v}") })
    }
}

fn within(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), SettingsError> {
    if v > lo && v < hi {
        Ok(())
    } else {
        Err(SettingsError { name, problem: format!("must be in ({lo}, {hi}), got {v}") })
    }
}

fn at_least(name: &'static str, v: f64, least: f64) -> Result<(), SettingsError> {
    if v >= least { Ok(()) } else { Err(SettingsError { name, problem: format!("must be at least {least}, got {v}") }) }
}

fn at_least_one(name: &'static str, v: usize) -> Result<(), SettingsError> {
    if v >= 1 { Ok(()) } else { Err(SettingsError { name, problem: "must be at least 1".into() }) }
}

impl SqpSettings {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("sqp.min_curvature", self.min_curvature)?;
        positive("sqp.min_step", self.min_step)?;
        positive("sqp.initial_penalty", self.initial_penalty)?;
        positive("sqp.max_penalty", self.max_penalty)?;
        positive("sqp.qp_tolerance", self.qp_tolerance)?;
        within("sqp.armijo", self.armijo, 0.0, 0.5)?;
        within("sqp.violation_growth_max", self.violation_growth_max, 1.0, f64::INFINITY)?;
        if self.unbounded_objective.is_nan() {
            return Err(SettingsError { name: "sqp.unbounded_objective", problem: "must be a number".into() });
        }
        if self.qp_max_iterations == 0 {
            return Err(SettingsError { name: "sqp.qp_max_iterations", problem: "must be at least 1".into() });
        }
        Ok(())
    }
}

impl InteriorPointSettings {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), SettingsError> {
        within("interior_point.bound_push", self.bound_push, 0.0, 1.0)?;
        within("interior_point.bound_frac", self.bound_frac, 0.0, 0.5)?;
        within("interior_point.warm_start_bound_push", self.warm_start_bound_push, 0.0, 1.0)?;
        positive("interior_point.warm_start_mult_bound_push", self.warm_start_mult_bound_push)?;
        positive("interior_point.mu_init", self.mu_init)?;
        positive("interior_point.barrier_tol_factor", self.barrier_tol_factor)?;
        within("interior_point.mu_linear_decrease_factor", self.mu_linear_decrease_factor, 0.0, 1.0)?;
        within("interior_point.mu_superlinear_decrease_power", self.mu_superlinear_decrease_power, 1.0, 2.0)?;
        within("interior_point.tau_min", self.tau_min, 0.0, 1.0)?;
        at_least("interior_point.kappa_sigma", self.kappa_sigma, 1.0)?;
        within("interior_point.gamma_theta", self.gamma_theta, 0.0, 1.0)?;
        within("interior_point.gamma_phi", self.gamma_phi, 0.0, 1.0)?;
        positive("interior_point.delta", self.delta)?;
        within("interior_point.s_theta", self.s_theta, 1.0, f64::INFINITY)?;
        at_least("interior_point.s_phi", self.s_phi, 1.0)?;
        within("interior_point.eta_phi", self.eta_phi, 0.0, 0.5)?;
        within("interior_point.alpha_min_frac", self.alpha_min_frac, 0.0, 1.0)?;
        positive("interior_point.kappa_soc", self.kappa_soc)?;
        at_least("interior_point.s_max", self.s_max, 1.0)?;
        positive("interior_point.nlp_scaling_max_gradient", self.nlp_scaling_max_gradient)?;
        positive("interior_point.constr_mult_init_max", self.constr_mult_init_max)?;
        at_least_one("interior_point.acceptable_iter", self.acceptable_iter)?;
        positive("interior_point.jacobian_regularization_value", self.jacobian_regularization_value)?;
        at_least("interior_point.jacobian_regularization_exponent", self.jacobian_regularization_exponent, 0.0)?;
        positive("interior_point.min_hessian_perturbation", self.min_hessian_perturbation)?;
        at_least(
            "interior_point.first_hessian_perturbation",
            self.first_hessian_perturbation,
            self.min_hessian_perturbation,
        )?;
        at_least(
            "interior_point.max_hessian_perturbation",
            self.max_hessian_perturbation,
            self.first_hessian_perturbation,
        )?;
        within("interior_point.perturb_inc_fact_first", self.perturb_inc_fact_first, 1.0, f64::INFINITY)?;
        within("interior_point.perturb_inc_fact", self.perturb_inc_fact, 1.0, f64::INFINITY)?;
        within("interior_point.perturb_dec_fact", self.perturb_dec_fact, 1.0, f64::INFINITY)?;
        positive("interior_point.augmentation_min", self.augmentation_min)?;
        at_least("interior_point.augmentation_max", self.augmentation_max, self.augmentation_min)?;
        within("interior_point.violation_growth_max", self.violation_growth_max, 1.0, f64::INFINITY)?;
        at_least_one("interior_point.restoration_max_iterations", self.restoration_max_iterations)?;
        positive("interior_point.restoration_proximity", self.restoration_proximity)?;
        Ok(())
    }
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
        sqp: SqpSettings,
        interior_point: InteriorPointSettings,
    }

    /// Checks the values and returns the settings.
    pub fn build(self) -> Result<Settings, SettingsError> {
        let s = self.settings;
        positive("tolerance", s.tolerance)?;
        positive("acceptable_tolerance", s.acceptable_tolerance)?;
        positive("max_time", s.max_time)?;
        if s.acceptable_tolerance < s.tolerance {
            return Err(SettingsError {
                name: "acceptable_tolerance",
                problem: "must not be below `tolerance`".into(),
            });
        }
        at_least_one("max_iterations", s.max_iterations)?;
        s.sqp.validate()?;
        s.interior_point.validate()?;
        Ok(s)
    }
}

impl Settings {
    /// A builder starting from the defaults.
    pub fn builder() -> SettingsBuilder {
        SettingsBuilder::default()
    }
}
