//! `dcm.Plan`: a hybrid plan, its per-knot values as numpy arrays (built in Rust, no Python
//! loops), its JSON and MCAP forms, and what the planner or the daemon said about it.

use std::path::PathBuf;

use dcm_core::plan::{EndEffectorKnot, Knot, SegmentOrigin};
use dcm_core::{Plan, Task};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::invalid;

/// A hybrid plan: N knots of the object's state and, per end-effector (K of them, in
/// `end_effectors` order), position, contact, force and impedance.
#[pyclass(module = "dcm", name = "Plan", frozen)]
#[derive(Clone)]
pub struct PyPlan {
    pub(crate) plan: Plan,
    /// The task it was made for, when it was made here (for simulation, outlines).
    pub(crate) task: Option<Task>,
    /// `OK`, or how the planning that made it ended.
    pub(crate) status: dcm_server::Outcome,
    /// What the planner or the daemon reported, as JSON.
    pub(crate) report: Option<String>,
    pub(crate) session_id: Option<u64>,
    /// The daemon's execution of it in dcm-sim, as JSON.
    pub(crate) execution: Option<String>,
}

impl PyPlan {
    /// A plan with nothing said about it.
    pub(crate) fn bare(plan: Plan, task: Option<Task>) -> Self {
        Self { plan, task, status: dcm_server::Outcome::Ok, report: None, session_id: None, execution: None }
    }

    fn per_knot<'py>(&self, py: Python<'py>, f: impl Fn(&Knot) -> [f64; 3]) -> Bound<'py, PyArray2<f64>> {
        let values: Vec<f64> = self.plan.knots.iter().flat_map(&f).collect();
        Array2::from_shape_vec((self.plan.knots.len(), 3), values)
            .map_or_else(|_| PyArray2::zeros(py, [0, 3], false), |a| a.into_pyarray(py))
    }

    fn per_hand<'py, T: numpy::Element + Copy>(
        &self,
        py: Python<'py>,
        f: impl Fn(&EndEffectorKnot) -> T,
    ) -> Bound<'py, PyArray2<T>> {
        let (n, k) = (self.plan.knots.len(), self.plan.end_effectors.len());
        let values: Vec<T> = self.plan.knots.iter().flat_map(|knot| knot.end_effectors.iter().map(&f)).collect();
        Array2::from_shape_vec((n, k), values)
            .map_or_else(|_| PyArray2::zeros(py, [0, k], false), |a| a.into_pyarray(py))
    }

    fn per_hand2<'py>(&self, py: Python<'py>, f: impl Fn(&EndEffectorKnot) -> [f64; 2]) -> Bound<'py, PyArray3<f64>> {
        let (n, k) = (self.plan.knots.len(), self.plan.end_effectors.len());
        let values: Vec<f64> = self.plan.knots.iter().flat_map(|knot| knot.end_effectors.iter().flat_map(&f)).collect();
        Array3::from_shape_vec((n, k, 2), values)
            .map_or_else(|_| PyArray3::zeros(py, [0, k, 2], false), |a| a.into_pyarray(py))
    }
}

fn json_value<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

#[pymethods]
impl PyPlan {
    /// Reads a plan from dcm's JSON plan format (checked).
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        let plan = Plan::from_json(text).map_err(|e| invalid(py, format!("plan: {e}")))?;
        Ok(Self::bare(plan, None))
    }

    /// The plan in dcm's JSON plan format (what `dcm plan --out` writes).
    fn to_json(&self) -> String {
        self.plan.to_json()
    }

    /// Writes the plan as an MCAP recording that Foxglove shows with no set-up: the object's
    /// frame and outline, the hands and contact forces at every knot, and the solver's
    /// statistics per segment. `task` gives the object's outline when the plan was not made
    /// here. The path written.
    #[pyo3(signature = (path, task = None))]
    fn to_mcap(&self, py: Python<'_>, path: PathBuf, task: Option<&Bound<'_, PyAny>>) -> PyResult<PathBuf> {
        let task = match task {
            Some(t) => Some(crate::scenario::resolve(t, None)?.task),
            None => self.task.clone(),
        };
        let outline = task.map(|t| t.object.shape.spline().sample(96)).unwrap_or_default();
        let plan = self.plan.clone();
        let written = py.detach(move || -> Result<PathBuf, String> {
            let mut recorder = dcm_server::record::Recorder::create_at(&path).map_err(|e| e.to_string())?;
            let now = dcm_server::record::now_ns();
            recorder.plan(&plan, now, &outline).map_err(|e| e.to_string())?;
            recorder.solver_statistics(0, &plan, now).map_err(|e| e.to_string())?;
            recorder.finish().map_err(|e| e.to_string())
        });
        written.map_err(|e| invalid(py, format!("path: {e}")))
    }

    /// Knot times (s), shape (N,).
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.plan.knots.iter().map(|k| k.t).collect())
    }

    /// The object's pose `[x, z, φ]` (m, m, rad) at each knot, shape (N, 3).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_knot(py, |k| k.pose.to_array())
    }

    /// The object's velocity `[ẋ, ż, φ̇]` at each knot, shape (N, 3).
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_knot(py, |k| k.velocity.to_array())
    }

    /// End-effector world positions `[x, z]` (m), shape (N, K, 2).
    #[getter]
    fn end_effector_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.per_hand2(py, |e| [e.position.x, e.position.z])
    }

    /// Forces applied to the object `[fx, fz]` (N, world frame), shape (N, K, 2); zero in free
    /// motion.
    #[getter]
    fn forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.per_hand2(py, |e| [e.force.x, e.force.z])
    }

    /// Contact states, shape (N, K), bool.
    #[getter]
    fn in_contact<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        self.per_hand(py, |e| e.in_contact)
    }

    /// Polar contact angles β (rad, object frame), shape (N, K); NaN in free motion.
    #[getter]
    fn contact_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_hand(py, |e| e.contact_angle.unwrap_or(f64::NAN))
    }

    /// Impedance stiffness (N/m), shape (N, K); NaN where the plan does not set it.
    #[getter]
    fn stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_hand(py, |e| e.stiffness.unwrap_or(f64::NAN))
    }

    /// Impedance damping (N·s/m), shape (N, K); NaN where the plan does not set it.
    #[getter]
    fn damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_hand(py, |e| e.damping.unwrap_or(f64::NAN))
    }

    /// The end-effectors (`"left"`, `"right"`), in the order of the K axis.
    #[getter]
    fn end_effectors(&self) -> Vec<String> {
        self.plan.end_effectors.iter().map(|s| s.name().to_string()).collect()
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> String {
        self.plan.task.clone()
    }

    /// Start and end time (s).
    #[getter]
    fn span(&self) -> (f64, f64) {
        self.plan.span().unwrap_or((0.0, 0.0))
    }

    /// End time less start time (s).
    #[getter]
    fn duration(&self) -> f64 {
        self.plan.span().map_or(0.0, |(a, b)| b - a)
    }

    /// Phases: `{"start", "duration", "in_contact"}` each.
    #[getter]
    fn phases<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for p in &self.plan.phases {
            let d = PyDict::new(py);
            d.set_item("start", p.start)?;
            d.set_item("duration", p.duration)?;
            d.set_item("in_contact", p.in_contact.clone())?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The structure: per end-effector, in contact per phase.
    #[getter]
    fn structure<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for r in &self.plan.structure.rows {
            d.set_item(r.end_effector.name(), r.in_contact.clone())?;
        }
        Ok(d)
    }

    /// The segments it was assembled from: `{"primitive", "start", "end", "fallback",
    /// "reason", "solver"}` each (`solver`: status, iterations, solve_ms, objective,
    /// constraint_violation, variables; `None` for a fallback whose solve did not run).
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for s in &self.plan.segments {
            let d = PyDict::new(py);
            d.set_item("primitive", s.primitive.name())?;
            d.set_item("start", s.start)?;
            d.set_item("end", s.end)?;
            let (fallback, reason, stats) = match &s.origin {
                SegmentOrigin::Solved { stats } => (false, None, Some(stats)),
                SegmentOrigin::Fallback { reason, stats } => (true, Some(reason.clone()), stats.as_ref()),
                SegmentOrigin::Hold => (false, None, None),
            };
            d.set_item("fallback", fallback)?;
            d.set_item("hold", matches!(s.origin, SegmentOrigin::Hold))?;
            d.set_item("reason", reason)?;
            let solver = match stats {
                Some(st) => {
                    let sd = PyDict::new(py);
                    sd.set_item("status", st.status.name())?;
                    sd.set_item("iterations", st.iterations)?;
                    sd.set_item("solve_ms", st.solve_ms)?;
                    sd.set_item("objective", st.objective)?;
                    sd.set_item("constraint_violation", st.constraint_violation)?;
                    sd.set_item("variables", st.variables)?;
                    Some(sd)
                }
                None => None,
            };
            d.set_item("solver", solver)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// `OK`, or the status the plan came with (a partial plan on an exception).
    #[getter]
    fn status(&self) -> &'static str {
        self.status.name()
    }

    /// What the planner (or the daemon) reported: segments, fallbacks, timings, whether the
    /// goal was reached, …; `None` for a plan read from JSON.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.report.as_deref().map(|r| json_value(py, r)).transpose()
    }

    /// The daemon's session (for `Client.replan` and `Client.cancel`), for a plan from a daemon.
    #[getter]
    fn session_id(&self) -> Option<u64> {
        self.session_id
    }

    /// The daemon's execution of the plan in dcm-sim, when it was asked (`simulate=True`).
    #[getter]
    fn execution<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.execution.as_deref().map(|r| json_value(py, r)).transpose()
    }

    /// The plan at time `t` (interpolated): `{"t", "pose", "velocity", "positions", "forces",
    /// "in_contact"}`.
    fn at<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyDict>> {
        let s = self.plan.at(t).map_err(|e| invalid(py, format!("t: {e}")))?;
        let d = PyDict::new(py);
        d.set_item("t", s.t)?;
        d.set_item("pose", s.pose.to_array())?;
        d.set_item("velocity", s.velocity.to_array())?;
        let positions: Vec<[f64; 2]> = s.positions.iter().map(|p| [p.x, p.z]).collect();
        // `end_effector_positions`, as the plan's own array is named; `positions` as before.
        d.set_item("end_effector_positions", positions.clone())?;
        d.set_item("positions", positions)?;
        d.set_item("forces", s.forces.iter().map(|f| [f.x, f.z]).collect::<Vec<_>>())?;
        d.set_item("in_contact", s.in_contact.clone())?;
        Ok(d)
    }

    /// The hybrid-plan figure (matplotlib, an optional dependency): object pose, contact
    /// forces and the contact schedule over time. Saved to `path` if given; the figure.
    #[pyo3(signature = (path = None))]
    fn plot<'py>(slf: &Bound<'py, Self>, path: Option<PathBuf>) -> PyResult<Bound<'py, PyAny>> {
        slf.py().import("dcm._plot")?.call_method1("plot_plan", (slf, path))
    }

    /// Knots.
    fn __len__(&self) -> usize {
        self.plan.knots.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Plan({:?}, {} knots over {:.2} s, {} segments, status {})",
            self.plan.task,
            self.plan.knots.len(),
            self.duration(),
            self.plan.segments.len(),
            self.status
        )
    }
}
