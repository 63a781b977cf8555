//! The package's exceptions, raised from Rust: classes defined in `dcm/_errors.py` (so that
//! they carry `status`, `message` and, where there is one, the `plan` so far), one per status
//! of the protocol, chosen from the protocol's enum (never from a status's text).

use dcm_server::daemon::pb::Status;
use dcm_server::{AppError, FrontEnd};
use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

/// The exception class of `dcm._errors` for a status (an unspecified one is `Internal`).
fn class_of(status: Status) -> &'static str {
    match status {
        Status::Ok | Status::Unspecified | Status::Internal => "Internal",
        Status::InvalidArgument => "InvalidArgument",
        Status::Infeasible => "Infeasible",
        Status::DeadlineExceeded => "DeadlineExceeded",
        Status::Cancelled => "Cancelled",
        Status::Unavailable => "Unavailable",
    }
}

/// The exception for `status` with `message`, and the plan so far when there is one.
pub fn error(py: Python<'_>, status: Status, message: impl Into<String>, plan: Option<crate::plan::PyPlan>) -> PyErr {
    let message = message.into();
    let raised = (|| -> PyResult<PyErr> {
        let class = py.import("dcm._errors")?.getattr(class_of(status))?;
        let plan = match plan {
            Some(p) => Py::new(py, p)?.into_any(),
            None => py.None(),
        };
        Ok(PyErr::from_value(class.call1((message.clone(), plan))?))
    })();
    raised.unwrap_or_else(|e| e)
}

/// The exception for a wire status (an unknown value is `Internal`).
pub fn error_of(py: Python<'_>, status: i32, message: impl Into<String>) -> PyErr {
    error(py, Status::try_from(status).unwrap_or(Status::Internal), message, None)
}

/// `INVALID_ARGUMENT` with `message` (which names the field).
pub fn invalid(py: Python<'_>, message: impl Into<String>) -> PyErr {
    error(py, Status::InvalidArgument, message, None)
}

/// `INVALID_ARGUMENT` for an error of the application layer, its field named as Python
/// spells it (`max_iterations`).
pub fn app_error(py: Python<'_>, e: &AppError) -> PyErr {
    invalid(py, e.message(FrontEnd::Python))
}

/// `INTERNAL` with `message`.
pub fn internal(py: Python<'_>, message: impl Into<String>) -> PyErr {
    error(py, Status::Internal, message, None)
}
