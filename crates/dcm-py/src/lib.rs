//! # dcm-py
//!
//! The native part of the `dcm` Python package (`dcm._native`), built into a wheel with
//! maturin (`crates/dcm-py/pyproject.toml`); the package's pure-Python part is in `python/dcm`
//! (exceptions, task builders, plotting, the `dcm.sim` module) and its type stubs beside it.
//!
//! What it binds: scenarios and tasks ([`scenario`]), plans as numpy arrays ([`plan`]), the
//! bilevel planner and the fixed-structure solve ([`planner`]), the daemon's client
//! ([`client`]), dcm-sim ([`sim`]) and the partner's intention estimator ([`estimate`]). Planning, solving, simulating and waiting on the daemon
//! release the GIL. Errors are the package's exceptions (`dcm.InvalidArgument`,
//! `dcm.Infeasible`, …), carrying the status and message a daemon would send. See
//! `docs/python.md`.

use pyo3::prelude::*;

pub mod client;
mod convert;
pub mod errors;
pub mod estimate;
pub mod plan;
pub mod planner;
pub mod scenario;
pub mod sim;

/// The extension module `dcm._native`.
#[pymodule(name = "_native")]
mod native {
    #[pymodule_export]
    use super::client::{PyClient, PySegment, PySegmentStream};
    #[pymodule_export]
    use super::estimate::PyPartnerEstimator;
    #[pymodule_export]
    use super::plan::PyPlan;
    #[pymodule_export]
    use super::planner::{plan, solve};
    #[pymodule_export]
    use super::scenario::{PyScenario, PyTask};
    #[pymodule_export]
    use super::sim::{PySimTrace, sim_execute, sim_playback};

    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add("PROTOCOL_VERSION", dcm_server::daemon::PROTOCOL_VERSION)?;
        m.add("DEFAULT_SERVICE", dcm_server::daemon::DEFAULT_SERVICE)?;
        Ok(())
    }
}
