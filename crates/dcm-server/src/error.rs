//! The application layer's errors: typed, so that each front end names the field its user
//! typed (`--max-iterations` on the command line, `max_iterations` in Python, `plan.variant`
//! in a protocol request) without rewriting the message after the fact.

use std::fmt;

/// Who asked: the front end whose spelling an [`AppError`] uses for its field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrontEnd {
    /// The `dcm` binary (`--max-iterations`).
    Cli,
    /// The Python package (`max_iterations`).
    Python,
    /// A request of the planner protocol (`plan.variant`).
    Protocol,
}

/// An option of plan, solve, replan or execute, as each front end names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// The scenario's variant to use instead of its base task.
    Variant,
    /// The structure to solve for.
    Structure,
    /// The solver's iteration limit.
    MaxIterations,
    /// Knots per phase of the transcription.
    KnotsPerPhase,
    /// Seconds planning may take.
    Deadline,
    /// The NLP method.
    Method,
    /// The SQP's Hessian.
    Hessian,
    /// The partner's force noise in the simulation.
    PartnerNoise,
    /// The plan given to simulate or execute.
    Plan,
    /// The simulated object's mass against the model's.
    MassError,
    /// The simulated object's inertia against what its mass error makes it.
    InertiaError,
    /// The simulated friction against the model's.
    FrictionError,
    /// The simulated partner's gains against the model's.
    PartnerError,
    /// A push on the simulated object.
    Push,
    /// Noise on the simulated sensors.
    SensorNoise,
    /// Who drives the hands in execution (`open-loop` or `mpc`).
    Control,
    /// The MPC's control rate (Hz).
    ControlRate,
    /// The partner's intention estimator (`--estimate`, `estimate`).
    Estimate,
    /// The oracle that tells the robot the partner's switches (`--oracle`, `oracle`).
    Oracle,
    /// The MCAP file a simulation is recorded into.
    Record,
}

impl Field {
    /// The name in `front`'s spelling: `--max-iterations`, `max_iterations`, `plan.variant`.
    pub fn name(self, front: FrontEnd) -> &'static str {
        let (cli, python) = match self {
            Field::Variant => ("--variant", "variant"),
            Field::Structure => ("--structure", "structure"),
            Field::MaxIterations => ("--max-iterations", "max_iterations"),
            Field::KnotsPerPhase => ("--knots", "knots_per_phase"),
            Field::Deadline => ("--deadline", "deadline"),
            Field::Method => ("--method", "method"),
            Field::Hessian => ("--hessian", "hessian"),
            Field::PartnerNoise => ("--partner-noise", "partner_noise"),
            Field::Plan => ("--plan", "plan"),
            Field::MassError => ("--mass-error", "mass_error"),
            Field::InertiaError => ("--inertia-error", "inertia_error"),
            Field::FrictionError => ("--friction-error", "friction_error"),
            Field::PartnerError => ("--partner-error", "partner_error"),
            Field::Push => ("--push", "push"),
            Field::SensorNoise => ("--sensor-noise", "sensor_noise"),
            Field::Control => ("--control", "control"),
            Field::ControlRate => ("--control-rate", "control_rate"),
            Field::Estimate => ("--estimate", "estimate"),
            Field::Oracle => ("--oracle", "oracle"),
            Field::Record => ("--record", "record"),
        };
        match front {
            FrontEnd::Cli => cli,
            FrontEnd::Python => python,
            FrontEnd::Protocol => match self {
                Field::Variant => "plan.variant",
                Field::Deadline => "plan.deadline_s",
                _ => python,
            },
        }
    }
}

/// Why plan, solve, replan or execute could not run (a plan that was made but is infeasible is
/// no error: its report says so).
#[derive(Clone, Debug, PartialEq)]
pub enum AppError {
    /// An option with a value that is not valid: which, and what is wrong with it.
    Option {
        /// The option.
        field: Field,
        /// What is wrong, e.g. "must be at least 1, got 0".
        problem: String,
    },
    /// The scenario or its task is not valid, or cannot be planned as asked (the message names
    /// the scenario's field or the task).
    Task(String),
    /// The simulation could not run.
    Simulation(String),
}

impl AppError {
    /// An [`AppError::Option`].
    pub fn option(field: Field, problem: impl Into<String>) -> Self {
        AppError::Option { field, problem: problem.into() }
    }

    /// What is wrong, without the field (for a front end that names the field itself, as clap
    /// does).
    pub fn problem(&self) -> &str {
        match self {
            AppError::Option { problem, .. } => problem,
            AppError::Task(m) | AppError::Simulation(m) => m,
        }
    }

    /// The message in `front`'s spelling.
    pub fn message(&self, front: FrontEnd) -> String {
        match self {
            AppError::Option { field, problem } => format!("{}: {problem}", field.name(front)),
            AppError::Task(m) | AppError::Simulation(m) => m.clone(),
        }
    }
}

/// The command line's spelling.
impl fmt::Display for AppError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message(FrontEnd::Cli))
    }
}

impl std::error::Error for AppError {}

/// The command line's spelling, for callers that carry errors as text (the benches).
impl From<AppError> for String {
    fn from(e: AppError) -> Self {
        e.to_string()
    }
}

impl From<dcm_core::ScenarioError> for AppError {
    fn from(e: dcm_core::ScenarioError) -> Self {
        AppError::Task(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_option_is_named_as_each_front_end_spells_it() {
        let e = AppError::option(Field::MaxIterations, "must be at least 1, got 0");
        assert_eq!(e.to_string(), "--max-iterations: must be at least 1, got 0");
        assert_eq!(e.message(FrontEnd::Python), "max_iterations: must be at least 1, got 0");
        let v = AppError::option(Field::Variant, "no variant `x`");
        assert_eq!(v.message(FrontEnd::Protocol), "plan.variant: no variant `x`");
        assert_eq!(AppError::Task("box: too heavy".into()).message(FrontEnd::Python), "box: too heavy");
    }
}
