//! `dcm.Scenario` (a scenario file: a base task and its variants) and `dcm.Task` (one task,
//! loaded or built in code). A task built in code becomes scenario text, read by the same
//! reader as a file, so it is checked the same way and its errors name the same fields.

use std::path::{Path, PathBuf};

use dcm_core::{Scenario, Task};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::to_toml;
use crate::errors::invalid;

/// A scenario: a base task and its variants (`dcm.Scenario.load(path)`).
#[pyclass(module = "dcm", name = "Scenario", frozen)]
pub struct PyScenario {
    pub(crate) scenario: Scenario,
    /// The scenario's text (what a daemon is sent).
    pub(crate) text: String,
    /// Where its relative paths (URDF files) are resolved.
    pub(crate) base_dir: PathBuf,
}

/// Reads scenario text; `source` names it in errors.
pub(crate) fn read(py: Python<'_>, text: String, source: &Path, base_dir: PathBuf) -> PyResult<PyScenario> {
    let scenario = Scenario::from_toml(&text, source, &base_dir).map_err(|e| invalid(py, e.to_string()))?;
    Ok(PyScenario { scenario, text, base_dir })
}

impl PyScenario {
    /// The base task (`None`) or a variant, as a `Task`.
    pub(crate) fn pick(&self, py: Python<'_>, variant: Option<&str>) -> PyResult<PyTask> {
        let task =
            dcm_server::solve::pick_task(&self.scenario, variant).map_err(|e| crate::errors::app_error(py, &e))?;
        Ok(PyTask {
            task: task.clone(),
            text: self.text.clone(),
            base_dir: self.base_dir.clone(),
            variant: variant.map(str::to_string),
        })
    }
}

#[pymethods]
impl PyScenario {
    /// Reads and checks a scenario file (TOML, docs/scenarios.md).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let text =
            std::fs::read_to_string(&path).map_err(|e| invalid(py, format!("{}: cannot read: {e}", path.display())))?;
        let base_dir = path.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        read(py, text, &path, base_dir)
    }

    /// Reads scenario text; `source` names it in errors, `base_dir` resolves relative paths.
    #[staticmethod]
    #[pyo3(signature = (text, source = "<string>", base_dir = None))]
    fn from_toml(py: Python<'_>, text: String, source: &str, base_dir: Option<PathBuf>) -> PyResult<Self> {
        read(py, text, Path::new(source), base_dir.unwrap_or_else(|| PathBuf::from(".")))
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.scenario.name.clone()
    }

    /// Its one-line description.
    #[getter]
    fn description(&self) -> String {
        self.scenario.description.clone()
    }

    /// Where it was read from.
    #[getter]
    fn source(&self) -> PathBuf {
        self.scenario.source.clone()
    }

    /// The names of its variants, in file order.
    #[getter]
    fn variants(&self) -> Vec<String> {
        self.scenario.tasks().iter().filter_map(|t| t.variant.clone()).collect()
    }

    /// The base task, or the variant `variant`.
    #[pyo3(signature = (variant = None))]
    fn task(&self, py: Python<'_>, variant: Option<&str>) -> PyResult<PyTask> {
        self.pick(py, variant)
    }

    /// Every task: the base task, then the variants.
    fn tasks(&self, py: Python<'_>) -> PyResult<Vec<PyTask>> {
        std::iter::once(None)
            .chain(self.scenario.tasks().iter().filter_map(|t| t.variant.as_deref()).map(Some))
            .map(|v| self.pick(py, v))
            .collect()
    }

    /// The scenario's text.
    fn to_toml(&self) -> String {
        self.text.clone()
    }

    fn __repr__(&self) -> String {
        format!("Scenario({:?}, {} variants)", self.scenario.name, self.scenario.tasks().len().saturating_sub(1))
    }
}

/// One task: what the planner is asked (`dcm.Task(...)`, or `scenario.task()`).
#[pyclass(module = "dcm", name = "Task", frozen)]
#[derive(Clone)]
pub struct PyTask {
    pub(crate) task: Task,
    /// The text of the scenario it comes from (what a daemon is sent) and its variant.
    pub(crate) text: String,
    pub(crate) base_dir: PathBuf,
    pub(crate) variant: Option<String>,
}

/// `start` or `goal` as a table: a pose given as three numbers `(x, z, φ)` (m, m, rad; a
/// tuple, a list or a numpy array) becomes `{x, z, phi}`, anything else goes as it is.
fn pose_like(value: &Bound<'_, PyAny>, field: &str) -> PyResult<toml::Value> {
    let is_sequence = value.is_instance_of::<pyo3::types::PyTuple>()
        || value.is_instance_of::<pyo3::types::PyList>()
        || value.hasattr("tolist")?;
    if is_sequence && let Ok([x, z, phi]) = value.extract::<[f64; 3]>() {
        let mut t = toml::Table::new();
        t.insert("x".into(), toml::Value::Float(x));
        t.insert("z".into(), toml::Value::Float(z));
        t.insert("phi".into(), toml::Value::Float(phi));
        return Ok(toml::Value::Table(t));
    }
    to_toml(value, field)
}

/// A pose-like table (`x`, `z`, `phi`…) given where a table holding a `pose` is wanted.
fn wrap_pose(value: toml::Value) -> toml::Value {
    match value {
        toml::Value::Table(t) if t.contains_key("x") && !t.contains_key("pose") => {
            let mut outer = toml::Table::new();
            outer.insert("pose".into(), toml::Value::Table(t));
            toml::Value::Table(outer)
        }
        other => other,
    }
}

/// A structure row given as `"CFC"` or as booleans, in the file's form (1 contact, 0 free).
fn structure_row(value: toml::Value, field: &str) -> Result<toml::Value, String> {
    let flag = |contact: bool| toml::Value::Integer(i64::from(contact));
    match value {
        toml::Value::String(s) => s
            .chars()
            .map(|c| match c {
                'C' | 'c' | '1' => Ok(flag(true)),
                'F' | 'f' | '0' => Ok(flag(false)),
                other => Err(format!("{field}: `{other}` is neither C (contact) nor F (free)")),
            })
            .collect::<Result<Vec<_>, _>>()
            .map(toml::Value::Array),
        toml::Value::Array(items) => Ok(toml::Value::Array(
            items.into_iter().map(|v| if let toml::Value::Boolean(b) = v { flag(b) } else { v }).collect(),
        )),
        other => Ok(other),
    }
}

#[pymethods]
impl PyTask {
    /// A task built in code. Each part is a dict in the scenario file's form
    /// (docs/scenarios.md) or one of dcm's builders (`dcm.Object.rectangle(...)`,
    /// `dcm.Agent(...)`, `dcm.Pose(...)`, …); `goal` and `start` may be a pose, or three numbers
    /// `(x, z, φ)` (m, m, rad: a tuple, a list or a numpy array). The task is
    /// checked as a scenario file is, and an error names the field.
    #[new]
    #[pyo3(signature = (
        *, name, object, agent, start, goal, workspace = None, partner = None, time = None,
        structure = None, gravity = true, knots_per_phase = None, corridor = None,
        description = None, switches = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        name: String,
        object: &Bound<'_, PyAny>,
        agent: &Bound<'_, PyAny>,
        start: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        workspace: Option<&Bound<'_, PyAny>>,
        partner: Option<&Bound<'_, PyAny>>,
        time: Option<&Bound<'_, PyAny>>,
        structure: Option<&Bound<'_, PyDict>>,
        gravity: bool,
        knots_per_phase: Option<i64>,
        corridor: Option<&Bound<'_, PyAny>>,
        description: Option<String>,
        switches: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mut table = toml::Table::new();
        table.insert("name".into(), toml::Value::String(name.clone()));
        if let Some(d) = description {
            table.insert("description".into(), toml::Value::String(d));
        }
        table.insert("gravity".into(), toml::Value::Boolean(gravity));
        if let Some(k) = knots_per_phase {
            table.insert("knots_per_phase".into(), toml::Value::Integer(k));
        }
        table.insert("object".into(), to_toml(object, "object")?);
        let mut agent = to_toml(agent, "agent")?;
        if let Some(w) = workspace {
            let toml::Value::Table(a) = &mut agent else {
                return Err(invalid(py, "agent: must be a table (dict or dcm.Agent) to add a workspace to"));
            };
            a.insert("workspace".into(), to_toml(w, "workspace")?);
        }
        table.insert("agent".into(), agent);
        table.insert("start".into(), wrap_pose(pose_like(start, "start")?));
        table.insert("goal".into(), wrap_pose(pose_like(goal, "goal")?));
        for (key, part) in [("partner", partner), ("time", time), ("corridor", corridor), ("switches", switches)] {
            if let Some(p) = part {
                table.insert(key.into(), to_toml(p, key)?);
            }
        }
        if let Some(s) = structure {
            let mut rows = toml::Table::new();
            for (k, v) in s.iter() {
                let side: String =
                    k.extract().map_err(|_| invalid(py, "structure: keys must be end-effector names"))?;
                let field = format!("structure.{side}");
                let row = structure_row(to_toml(&v, &field)?, &field).map_err(|e| invalid(py, e))?;
                rows.insert(side, row);
            }
            table.insert("structure".into(), toml::Value::Table(rows));
        }
        let text =
            toml::to_string(&table).map_err(|e| invalid(py, format!("the task cannot be written as TOML: {e}")))?;
        let source = format!("<dcm.Task {name}>");
        // The TOML is generated here: a line and column in it would point nowhere the caller
        // can see, so the error names the task and the field alone.
        let scenario = Scenario::from_toml(&text, Path::new(&source), Path::new(".")).map_err(|mut e| {
            (e.line, e.column) = (None, None);
            invalid(py, e.to_string())
        })?;
        PyScenario { scenario, text, base_dir: PathBuf::from(".") }.pick(py, None)
    }

    /// The task's name (`scenario` or `scenario/variant`).
    #[getter]
    fn name(&self) -> String {
        self.task.full_name()
    }

    /// The variant of its scenario, if it is one.
    #[getter]
    fn variant(&self) -> Option<String> {
        self.variant.clone()
    }

    /// The end-effectors, in the order of every per-end-effector array of its plans.
    #[getter]
    fn end_effectors(&self) -> Vec<String> {
        self.task.agent.sides().iter().map(|s| s.name().to_string()).collect()
    }

    /// The object's mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.task.object.mass
    }

    /// The start pose `(x, z, φ)` (m, m, rad).
    #[getter]
    fn start(&self) -> (f64, f64, f64) {
        let p = self.task.start.pose;
        (p.x, p.z, p.phi)
    }

    /// The goal pose `(x, z, φ)`.
    #[getter]
    fn goal(&self) -> (f64, f64, f64) {
        let p = self.task.goal.pose;
        (p.x, p.z, p.phi)
    }

    /// Whether a partner (the human) holds the other side.
    #[getter]
    fn has_partner(&self) -> bool {
        self.task.partner.is_some()
    }

    /// The task's fixed structure, if it has one: per end-effector, in contact per phase.
    #[getter]
    fn structure(&self) -> Option<Vec<(String, Vec<bool>)>> {
        self.task
            .structure
            .as_ref()
            .map(|s| s.rows.iter().map(|r| (r.end_effector.name().to_string(), r.in_contact.clone())).collect())
    }

    /// The task as a robot is told it: without its switches (the scenario's `[[switches]]`),
    /// a partner's change of mind being for the robot to find out (plan it, then
    /// `dcm.sim.execute(plan, task, control="mpc", estimate=True)`).
    fn without_switches(&self, py: Python<'_>) -> PyResult<PyTask> {
        let text = dcm_core::scenario::text_without_switches(&self.text)
            .map_err(|e| invalid(py, format!("the task's scenario text: {e}")))?;
        Ok(PyTask { task: self.task.without_switches(), text, ..self.clone() })
    }

    /// The times of the task's switches (s): when the partner, the goal or both change.
    #[getter]
    fn switch_times(&self) -> Vec<f64> {
        let mut times: Vec<f64> = self.task.partner.iter().flat_map(|p| p.switches.iter().map(|(t, _)| *t)).collect();
        times.extend(self.task.goal_switches.iter().map(|(t, _)| *t));
        times.sort_by(f64::total_cmp);
        times.dedup();
        times
    }

    /// The text of the scenario the task comes from.
    fn to_toml(&self) -> String {
        self.text.clone()
    }

    fn __repr__(&self) -> String {
        let g = self.task.goal.pose;
        format!(
            "Task({:?}, goal=({:.3}, {:.3}, {:.1}°), end_effectors={:?})",
            self.task.full_name(),
            g.x,
            g.z,
            g.phi.to_degrees(),
            self.end_effectors()
        )
    }
}

/// What a planner is given: a `Task`, a `Scenario` (its base task or `variant`), or the path of
/// a scenario file.
pub fn resolve(task: &Bound<'_, PyAny>, variant: Option<&str>) -> PyResult<PyTask> {
    let py = task.py();
    if let Ok(t) = task.cast::<PyTask>() {
        if variant.is_some() {
            return Err(invalid(py, "variant: only for a Scenario or a scenario file, not a Task"));
        }
        return Ok(t.get().clone());
    }
    if let Ok(s) = task.cast::<PyScenario>() {
        return s.get().pick(py, variant);
    }
    if let Ok(path) = task.extract::<PathBuf>() {
        return PyScenario::load(py, path)?.pick(py, variant);
    }
    Err(invalid(py, format!("task: a dcm.Task, a dcm.Scenario or a scenario file's path, got a {}", task.get_type())))
}
