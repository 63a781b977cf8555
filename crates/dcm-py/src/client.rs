//! `dcm.Client`: the planner daemon's client (Plan, Replan, Cancel, Health over iceoryx2), and
//! a plan's segments as an iterator while they stream in.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use dcm_server::daemon::protocol::pb;
use dcm_server::daemon::{Client, ClientError};
use pyo3::prelude::*;

use crate::errors::{error, error_of, internal, invalid};
use crate::plan::PyPlan;
use crate::scenario::{PyTask, resolve};

/// A connection to a planner daemon (`dcm serve`) on the iceoryx2 service `service`.
#[pyclass(module = "dcm", name = "Client", frozen)]
pub struct PyClient {
    client: Arc<Client>,
    service: String,
}

/// The exception for a request that got no answer: no daemon, or it went away, is
/// UNAVAILABLE; no answer in time is DEADLINE_EXCEEDED; a response that makes no sense is
/// INTERNAL.
fn unavailable(py: Python<'_>, e: &ClientError) -> PyErr {
    let status = match e {
        ClientError::Timeout(..) => pb::Status::DeadlineExceeded,
        ClientError::Decode(_) | ClientError::Mismatch(..) => pb::Status::Internal,
        ClientError::NoDaemon(_) | ClientError::Disconnected(_) | ClientError::Interrupted | ClientError::Ipc(_) => {
            pb::Status::Unavailable
        }
    };
    error(py, status, e.to_string(), None)
}

/// Sends `request` and waits for its last response on a thread of its own, looking at
/// Python's signals every 50 ms meanwhile (so Ctrl-C interrupts the wait; the request itself
/// is left to the daemon).
fn call(py: Python<'_>, client: &Arc<Client>, request: pb::request::Kind) -> PyResult<pb::Response> {
    let (tx, rx) = mpsc::channel();
    let client = client.clone();
    std::thread::spawn(move || {
        let _ = tx.send(client.call(request, &mut |_| {}));
    });
    let mut rx = rx;
    loop {
        let (back, next) = py.detach(move || {
            let next = rx.recv_timeout(Duration::from_millis(50));
            (rx, next)
        });
        rx = back;
        match next {
            Ok(reply) => return reply.map_err(|e| unavailable(py, &e)),
            Err(mpsc::RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(internal(py, "the request's thread ended without an answer"));
            }
        }
    }
}

/// A deadline in seconds (`None`: none) as the protocol's `deadline_s` (0: none).
fn deadline_s(py: Python<'_>, deadline: Option<f64>) -> PyResult<f64> {
    Ok(crate::planner::deadline_seconds(py, deadline)?.unwrap_or(0.0))
}

/// A plan the daemon sent that does not read is the daemon's fault (or a version mismatch).
fn received_plan(py: Python<'_>, message: &pb::Plan, field: &str) -> PyResult<dcm_core::Plan> {
    message.to_plan(field).map_err(|e| internal(py, format!("the daemon's plan does not read: {e}")))
}

/// A plan request for `task` (its scenario's text, its variant).
fn plan_request(
    task: &PyTask,
    deadline: f64,
    simultaneous_regrasp: bool,
    simulate: bool,
    stream: bool,
) -> pb::PlanRequest {
    pb::PlanRequest {
        scenario_toml: task.text.clone(),
        variant: task.variant.clone().unwrap_or_default(),
        deadline_s: deadline,
        stream_segments: stream,
        simultaneous_regrasp,
        source: task.task.name.clone(),
        base_dir: std::fs::canonicalize(&task.base_dir).unwrap_or_else(|_| task.base_dir.clone()).display().to_string(),
        simulate,
    }
}

/// The plan of a final reply (its `report` the daemon's [`dcm_server::PlanReport`], the same
/// schema as a plan made in process), or the exception for its status.
fn reply_plan(py: Python<'_>, reply: &pb::Response, task: Option<dcm_core::Task>) -> PyResult<PyPlan> {
    let status = pb::Status::try_from(reply.status).unwrap_or(pb::Status::Internal);
    let plan = match &reply.kind {
        Some(pb::response::Kind::Plan(p)) => {
            let mut report = p
                .to_report("plan_reply")
                .map_err(|e| internal(py, format!("the daemon's reply does not read: {e}")))?;
            report.plan.take().map(|plan| PyPlan {
                plan,
                task,
                status: report.status,
                report: serde_json::to_string(&report).ok(),
                session_id: Some(p.session_id),
                execution: p.execution.as_ref().map(execution_json),
            })
        }
        _ => None,
    };
    if status == pb::Status::Ok {
        return plan.ok_or_else(|| internal(py, format!("the reply has no plan: {}", reply.message)));
    }
    Err(error(py, status, reply.message.clone(), plan))
}

fn pose_of(py: Python<'_>, value: &Bound<'_, PyAny>, field: &str) -> PyResult<pb::Pose> {
    let (x, z, phi) = if let Ok(t) = value.extract::<(f64, f64, f64)>() {
        t
    } else if let Ok(d) = value.cast::<pyo3::types::PyDict>() {
        let get = |name: &str| -> PyResult<f64> {
            d.get_item(name)?
                .ok_or_else(|| invalid(py, format!("{field}.{name}: missing")))?
                .extract()
                .map_err(|_| invalid(py, format!("{field}.{name}: must be a number")))
        };
        if let Some(key) = d
            .keys()
            .iter()
            .find_map(|k| k.extract::<String>().ok().filter(|k| !["x", "z", "phi"].contains(&k.as_str())))
        {
            return Err(invalid(py, format!("{field}.{key}: not a field of a pose (x, z, phi)")));
        }
        (get("x")?, get("z")?, get("phi")?)
    } else {
        let get = |name: &str| -> PyResult<f64> {
            value.getattr(name).and_then(|v| v.extract()).map_err(|_| {
                invalid(py, format!("{field}: a pose, (x, z, φ) or an object with x, z and phi, got {value}"))
            })
        };
        (get("x")?, get("z")?, get("phi")?)
    };
    for (name, v) in [("x", x), ("z", z), ("phi", phi)] {
        if !v.is_finite() {
            return Err(invalid(py, format!("{field}.{name}: must be finite, got {v}")));
        }
    }
    Ok(pb::Pose { x, z, phi })
}

#[pymethods]
impl PyClient {
    /// Connects to the daemon serving `service` (raises `dcm.Unavailable` when none does).
    /// `timeout` (s) bounds how long a request waits for its last response.
    #[new]
    #[pyo3(signature = (service = "dcm/planner", timeout = 600.0))]
    fn new(py: Python<'_>, service: &str, timeout: f64) -> PyResult<Self> {
        if !(timeout.is_finite() && timeout > 0.0 && timeout <= 1e6) {
            return Err(invalid(py, format!("timeout: must be a number of seconds in (0, 1e6], got {timeout}")));
        }
        let name = service.to_string();
        // Python handles SIGINT itself: iceoryx2 must not take it over.
        let connected = py.detach(|| Client::connect_with(&name, dcm_server::daemon::SignalHandlingMode::Disabled));
        let mut client = connected.map_err(|e| unavailable(py, &e))?;
        client.timeout = Duration::from_secs_f64(timeout);
        Ok(Self { client: Arc::new(client), service: service.to_string() })
    }

    /// The service name.
    #[getter]
    fn service(&self) -> String {
        self.service.clone()
    }

    /// The daemon's health: versions, workers (busy, queued), requests served, sessions,
    /// uptime.
    fn health<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let reply = call(py, &self.client, pb::request::Kind::Health(pb::HealthRequest {}))?;
        match &reply.kind {
            Some(pb::response::Kind::Health(h)) => {
                let text = serde_json::to_string(h).map_err(|e| internal(py, e.to_string()))?;
                py.import("json")?.call_method1("loads", (text,))
            }
            _ => Err(error_of(py, reply.status, reply.message.clone())),
        }
    }

    /// Plans `task` (a Task, a Scenario or a scenario file) in the daemon: the plan, with its
    /// `session_id` for `replan` and `cancel`; with `simulate`, the daemon also executes it in
    /// dcm-sim (`plan.execution`). Raises the exception of the reply's status.
    #[pyo3(signature = (task, *, variant = None, deadline = None, simultaneous_regrasp = false, simulate = false))]
    fn plan(
        &self,
        py: Python<'_>,
        task: &Bound<'_, PyAny>,
        variant: Option<&str>,
        deadline: Option<f64>,
        simultaneous_regrasp: bool,
        simulate: bool,
    ) -> PyResult<PyPlan> {
        let task = resolve(task, variant)?;
        let deadline = deadline_s(py, deadline)?;
        let request = pb::request::Kind::Plan(plan_request(&task, deadline, simultaneous_regrasp, simulate, false));
        let reply = call(py, &self.client, request)?;
        reply_plan(py, &reply, Some(task.task))
    }

    /// Plans `task` in the daemon with its segments streamed: an iterator of `Segment`s as
    /// they are solved; after it, `.reply` is the plan (or the iteration raises the reply's
    /// exception).
    #[pyo3(signature = (task, *, variant = None, deadline = None, simultaneous_regrasp = false, simulate = false))]
    fn segments(
        &self,
        py: Python<'_>,
        task: &Bound<'_, PyAny>,
        variant: Option<&str>,
        deadline: Option<f64>,
        simultaneous_regrasp: bool,
        simulate: bool,
    ) -> PyResult<PySegmentStream> {
        let task = resolve(task, variant)?;
        let deadline = deadline_s(py, deadline)?;
        let request = pb::request::Kind::Plan(plan_request(&task, deadline, simultaneous_regrasp, simulate, true));
        Ok(PySegmentStream::start(self.client.clone(), request, Some(task.task)))
    }

    /// Replans the daemon's session `session_id` from time `at` (s) for a new `goal` (a pose,
    /// `(x, z, φ)`) and optionally new partner parameters (`{"goal", "goal_velocity",
    /// "stiffness", "damping"}`): the session's whole new plan.
    #[pyo3(signature = (session_id, at, goal, *, partner = None, deadline = None, simulate = false))]
    #[allow(clippy::too_many_arguments)] // Python's keyword arguments
    fn replan(
        &self,
        py: Python<'_>,
        session_id: u64,
        at: f64,
        goal: &Bound<'_, PyAny>,
        partner: Option<&Bound<'_, PyAny>>,
        deadline: Option<f64>,
        simulate: bool,
    ) -> PyResult<PyPlan> {
        let goal = pose_of(py, goal, "goal")?;
        let deadline = deadline_s(py, deadline)?;
        // A dict, or a `dcm.Partner` (its table).
        let partner = partner
            .map(|p| if p.hasattr("to_scenario")? { p.call_method0("to_scenario") } else { Ok(p.clone()) })
            .transpose()?;
        let partner = partner
            .as_ref()
            .map(|p| -> PyResult<pb::PartnerParams> {
                let p = p.cast::<pyo3::types::PyDict>().map_err(|_| {
                    invalid(py, "partner: a dict of goal, goal_velocity, stiffness and damping, or a dcm.Partner")
                })?;
                for key in p.keys() {
                    let key: String = key.extract().unwrap_or_default();
                    if !["goal", "goal_velocity", "stiffness", "damping"].contains(&key.as_str()) {
                        return Err(invalid(
                            py,
                            format!("partner.{key}: not a partner parameter (goal, goal_velocity, stiffness, damping)"),
                        ));
                    }
                }
                let pose = |key: &str| -> PyResult<Option<pb::Pose>> {
                    p.get_item(key)?.map(|v| pose_of(py, &v, &format!("partner.{key}"))).transpose()
                };
                let gains = |key: &str| -> PyResult<Vec<f64>> {
                    p.get_item(key)?.map_or(Ok(Vec::new()), |v| {
                        v.extract().map_err(|_| invalid(py, format!("partner.{key}: three numbers (x, z, φ)")))
                    })
                };
                Ok(pb::PartnerParams {
                    goal: pose("goal")?,
                    goal_velocity: pose("goal_velocity")?,
                    stiffness: gains("stiffness")?,
                    damping: gains("damping")?,
                })
            })
            .transpose()?;
        let request = pb::request::Kind::Replan(pb::ReplanRequest {
            session_id,
            at,
            goal: Some(goal),
            partner,
            deadline_s: deadline,
            stream_segments: false,
            simulate,
            // From the plan's state (a measured start is the protocol's `ReplanRequest.start`).
            start: None,
        });
        let reply = call(py, &self.client, request)?;
        reply_plan(py, &reply, None)
    }

    /// Cancels the work in flight for `session_id`: whether there was any.
    fn cancel(&self, py: Python<'_>, session_id: u64) -> PyResult<bool> {
        let reply = call(py, &self.client, pb::request::Kind::Cancel(pb::CancelRequest { session_id }))?;
        match &reply.kind {
            Some(pb::response::Kind::Cancel(c)) if reply.status == pb::Status::Ok as i32 => Ok(c.cancelled_work),
            _ => Err(error_of(py, reply.status, reply.message.clone())),
        }
    }

    fn __repr__(&self) -> String {
        format!("Client({:?})", self.service)
    }
}

/// One segment of a plan, as the daemon streamed it: the fields of an entry of
/// `plan.report["segments"]` (and of the dict `dcm.plan`'s `on_segment` gets), and its plan.
#[pyclass(module = "dcm", name = "Segment", frozen, get_all)]
pub struct PySegment {
    /// Index in the plan.
    pub index: usize,
    /// What was solved, e.g. the HOLM primitive `Cnt&Sw2Cnt`.
    pub primitive: String,
    /// The outer level's transition it serves, in words.
    pub transition: String,
    /// The solver's status (`Converged`, …), `fallback` or `hold`.
    pub status: String,
    /// Solver iterations.
    pub iterations: usize,
    /// Solve time (ms).
    pub solve_ms: f64,
    /// When it was ready, from the start of planning (ms).
    pub ready_ms: f64,
    /// Its motion's duration (s).
    pub duration: f64,
    /// Whether the interpolated outer trajectory stands in for it.
    pub fallback: bool,
    /// Whether it ends exactly on its goal pose.
    pub exact_goal: bool,
    /// The segment's own plan.
    pub plan: Option<Py<PyPlan>>,
}

#[pymethods]
impl PySegment {
    /// `status`, by the name protocol version 2 gave it.
    #[getter]
    fn solver_status(&self) -> String {
        self.status.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Segment({}, {:?}, {}, {:.1} ms{})",
            self.index,
            self.primitive,
            self.status,
            self.solve_ms,
            if self.fallback { ", fallback" } else { "" }
        )
    }
}

/// The responses of a streamed plan request, as they arrive.
#[pyclass(module = "dcm", name = "SegmentStream", frozen)]
pub struct PySegmentStream {
    /// Taken out while a response is awaited (with the GIL released), put back after.
    responses: Mutex<Option<mpsc::Receiver<Result<pb::Response, ClientError>>>>,
    task: Option<dcm_core::Task>,
    reply: Mutex<Option<Py<PyPlan>>>,
}

impl PySegmentStream {
    fn start(client: Arc<Client>, request: pb::request::Kind, task: Option<dcm_core::Task>) -> Self {
        let (tx, rx) = mpsc::channel();
        // The request runs on its own thread (the client is thread-safe); its responses come
        // through the channel as the daemon sends them.
        std::thread::spawn(move || {
            let streamed = tx.clone();
            let last = client.call(request, &mut |r| {
                if !r.last {
                    let _ = streamed.send(Ok(r.clone()));
                }
            });
            let _ = tx.send(last);
        });
        Self { responses: Mutex::new(Some(rx)), task, reply: Mutex::new(None) }
    }
}

#[pymethods]
impl PySegmentStream {
    fn __iter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<PySegment>> {
        let Some(rx) = self.responses.lock().ok().and_then(|mut r| r.take()) else { return Ok(None) };
        let (rx, next) = py.detach(move || {
            let next = rx.recv();
            (rx, next)
        });
        if let Ok(mut slot) = self.responses.lock() {
            *slot = Some(rx);
        }
        let Ok(next) = next else { return Ok(None) };
        let response = next.map_err(|e| unavailable(py, &e))?;
        if let Some(pb::response::Kind::Segment(s)) = &response.kind
            && !response.last
        {
            let plan = s
                .plan
                .as_ref()
                .map(|m| received_plan(py, m, "segment.plan"))
                .transpose()?
                .map(|p| Py::new(py, PyPlan::bare(p, self.task.clone())))
                .transpose()?;
            let r =
                s.to_report("segment").map_err(|e| internal(py, format!("the daemon's segment does not read: {e}")))?;
            return Ok(Some(PySegment {
                index: r.index,
                primitive: r.primitive.name(),
                transition: r.transition,
                status: r.status.name().to_string(),
                iterations: r.iterations,
                solve_ms: r.solve_ms,
                ready_ms: r.ready_ms,
                duration: r.duration,
                fallback: r.fallback,
                exact_goal: r.exact_goal,
                plan,
            }));
        }
        let plan = Py::new(py, reply_plan(py, &response, self.task.clone())?)?;
        if let Ok(mut reply) = self.reply.lock() {
            *reply = Some(plan);
        }
        Ok(None)
    }

    /// The final plan, once the segments have all come.
    #[getter]
    fn reply(&self, py: Python<'_>) -> Option<Py<PyPlan>> {
        self.reply.lock().ok().and_then(|r| r.as_ref().map(|p| p.clone_ref(py)))
    }
}

/// The daemon's execution as JSON: the protocol's flat fields, and beside them `rmse` and
/// `final_pose_error` in the shape `dcm sim --json` and `dcm.sim.execute` give them; `error`
/// is `None` unless the simulation could not run (as in `dcm request --json`).
fn execution_json(e: &pb::Execution) -> String {
    let mut value = serde_json::to_value(e).unwrap_or_default();
    if let Some(map) = value.as_object_mut() {
        map.insert("rmse".into(), serde_json::json!({ "x": e.rmse_x, "z": e.rmse_z, "phi_deg": e.rmse_phi_deg }));
        map.insert(
            "final_pose_error".into(),
            serde_json::json!({ "position": e.final_position_error, "angle_deg": e.final_angle_error_deg }),
        );
    }
    value.to_string()
}
