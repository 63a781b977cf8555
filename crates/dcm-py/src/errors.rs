//! The package's exceptions, raised from Rust: classes defined in `dcm/_errors.py` (so that
//! they carry `status`, `message` and, where there is one, the `plan` so far), one per status
//! of the protocol.

use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

/// The statuses of ARCHITECTURE.md, as exception classes of `dcm._errors`.
const CLASSES: [(&str, &str); 6] = [
    ("INVALID_ARGUMENT", "InvalidArgument"),
    ("INFEASIBLE", "Infeasible"),
    ("DEADLINE_EXCEEDED", "DeadlineExceeded"),
    ("CANCELLED", "Cancelled"),
    ("UNAVAILABLE", "Unavailable"),
    ("INTERNAL", "Internal"),
];

/// The exception for `status` (`INVALID_ARGUMENT`, …; an unknown one is `INTERNAL`) with
/// `message`, and the plan so far when there is one.
pub fn error(py: Python<'_>, status: &str, message: impl Into<String>, plan: Option<crate::plan::PyPlan>) -> PyErr {
    let message = message.into();
    let class = CLASSES.iter().find(|(s, _)| *s == status).map_or("Internal", |(_, c)| *c);
    let raised = (|| -> PyResult<PyErr> {
        let class = py.import("dcm._errors")?.getattr(class)?;
        let plan = match plan {
            Some(p) => Py::new(py, p)?.into_any(),
            None => py.None(),
        };
        Ok(PyErr::from_value(class.call1((message.clone(), plan))?))
    })();
    raised.unwrap_or_else(|e| e)
}

/// `INVALID_ARGUMENT` with `message` (which names the field).
pub fn invalid(py: Python<'_>, message: impl Into<String>) -> PyErr {
    error(py, "INVALID_ARGUMENT", message, None)
}
