//! The partner's intention estimator (dcm-control's `PartnerEstimator`) as a Python class:
//! fed what a robot measures, it says what the partner is estimated to want and when they
//! changed their mind (docs/estimate.md).

use dcm_core::{Pose, State, Twist};
use dcm_server::control::{EstimatorSettings, PartnerEstimator, PartnerSample};
use pyo3::prelude::*;

use crate::errors::invalid;
use crate::planner::json_value;
use crate::scenario::PyTask;

/// `dcm.PartnerEstimator(task, settings=None)`: the estimator for a partner holding `task`'s
/// object (the robot's model of it: mass, inertia, gravity). `settings` is a dict of
/// `EstimatorSettings` fields (the rest default; an unknown one raises `dcm.InvalidArgument`).
/// Feed it a sample per control period with `update`; read the estimate with `estimate()`.
#[pyclass(module = "dcm", name = "PartnerEstimator")]
pub struct PyPartnerEstimator {
    estimator: PartnerEstimator,
}

#[pymethods]
impl PyPartnerEstimator {
    #[new]
    #[pyo3(signature = (task, settings = None))]
    fn new(py: Python<'_>, task: &PyTask, settings: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let settings = match settings {
            None => EstimatorSettings::default(),
            Some(dict) => {
                let text: String = py.import("json")?.call_method1("dumps", (dict,))?.extract()?;
                serde_json::from_str(&text).map_err(|e| invalid(py, format!("settings: {e}")))?
            }
        };
        let estimator = PartnerEstimator::new(&task.task.object, task.task.gravity.acceleration(), settings)
            .map_err(|e| invalid(py, e.to_string()))?;
        Ok(Self { estimator })
    }

    /// Takes one sample: time `t` (s), the object's measured `pose` `(x, z, φ)` and `velocity`,
    /// and the hands' mean wrench on it since the last sample `(fx, fz, τ)` (world frame, about
    /// its centre; N, N·m); `contact_switching` when a hand makes or breaks contact around it.
    /// Returns `{"outcome": {"status": "used" | "anchored" | "rejected", …}, "changes": [...]}`
    /// (a rejection with its `kind` and `reason`):
    /// a sample that is not sound (NaN, out of time order, after a gap, implausible, a spike)
    /// is rejected with its reason and changes nothing.
    #[pyo3(signature = (t, pose, velocity, hands_wrench, contact_switching = false))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        pose: (f64, f64, f64),
        velocity: (f64, f64, f64),
        hands_wrench: (f64, f64, f64),
        contact_switching: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let sample = PartnerSample {
            t,
            object: State {
                pose: Pose::new(pose.0, pose.1, pose.2),
                velocity: Twist::new(velocity.0, velocity.1, velocity.2),
            },
            hands_wrench: [hands_wrench.0, hands_wrench.1, hands_wrench.2],
            contact_switching,
        };
        let (outcome, changes) = self.estimator.update(&sample);
        json_value(py, &serde_json::json!({ "outcome": outcome, "changes": changes }))
    }

    /// The estimate now: `{"t", "pose", "dofs": [x, z, φ]}`, each DoF with `stiffness`,
    /// `damping`, `goal` (or `None`), their deviations, `rest_wrench`, `role` (`leader`,
    /// `follower`, `undetermined`), what is identified and why not (`unidentified`).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, &self.estimator.estimate())
    }

    /// The counts: samples, used, and the rejected by kind.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, self.estimator.stats())
    }

    /// Every change raised so far (`t`, `dof`, `cause`, the estimate `before` it).
    #[getter]
    fn changes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, &self.estimator.changes())
    }

    /// The first samples rejected, with their reasons.
    #[getter]
    fn rejections<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, &self.estimator.rejections())
    }

    /// The settings, as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_value(py, self.estimator.settings())
    }
}
