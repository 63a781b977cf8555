//! `dcm.sim.playback` and `dcm.sim.execute`: a plan simulated in dcm-sim (rapier), by
//! feed-forward playback of its forces or by execution with impedance-controlled hands and
//! real contacts, against the task's partner; the GIL is released while it runs.

use dcm_core::{Plan, Task};
use dcm_sim::{
    Backend, ContactSample, ExecuteSettings, PartnerNoise, PlaybackSettings, PlaybackTrace, Profile, SimPartner,
};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{app_error, invalid};
use crate::plan::PyPlan;
use crate::scenario::resolve;

/// A simulated run of a plan: the object's motion every 10 ms against the plan, how far it
/// strayed, and (execution) the contact forces measured.
#[pyclass(module = "dcm", name = "SimTrace", frozen)]
pub struct PySimTrace {
    mode: &'static str,
    motion: PlaybackTrace,
    planned: Vec<[f64; 3]>,
    contacts: Vec<ContactSample>,
    peak_contact_force: f64,
    contact_kept: Option<f64>,
    force_rmse: Option<f64>,
    collider_deviation: Option<f64>,
    hands: usize,
    /// Execution: `open-loop` or `mpc`.
    control: Option<&'static str>,
    /// Under the MPC: its summary as JSON text.
    mpc: Option<String>,
}

fn matrix<'py>(py: Python<'py>, rows: usize, values: Vec<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((rows, 3), values)
        .map_or_else(|_| PyArray2::zeros(py, [0, 3], false), |a| a.into_pyarray(py))
}

impl PySimTrace {
    fn per_hand<'py>(
        &self,
        py: Python<'py>,
        f: fn(&ContactSample) -> &Vec<dcm_core::Vec2>,
    ) -> Bound<'py, PyArray3<f64>> {
        let values: Vec<f64> = self.contacts.iter().flat_map(|c| f(c).iter().flat_map(|v| [v.x, v.z])).collect();
        Array3::from_shape_vec((self.contacts.len(), self.hands, 2), values)
            .map_or_else(|_| PyArray3::zeros(py, [0, self.hands, 2], false), |a| a.into_pyarray(py))
    }
}

#[pymethods]
impl PySimTrace {
    /// `playback` or `execute`.
    #[getter]
    fn mode(&self) -> &'static str {
        self.mode
    }

    /// Sample times (s), shape (M,).
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.motion.trajectory.iter().map(|(t, _)| *t).collect())
    }

    /// The simulated object's pose `[x, z, φ]` at each sample, shape (M, 3).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let values = self.motion.trajectory.iter().flat_map(|(_, p)| p.to_array()).collect();
        matrix(py, self.motion.trajectory.len(), values)
    }

    /// The plan's pose at the same instants, shape (M, 3).
    #[getter]
    fn planned_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.planned.len(), self.planned.iter().flatten().copied().collect())
    }

    /// RMSE against the plan's poses at its knots: `{"x": m, "z": m, "phi_deg": degrees}`.
    #[getter]
    fn rmse<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("x", self.motion.rmse.x)?;
        d.set_item("z", self.motion.rmse.z)?;
        d.set_item("phi_deg", self.motion.rmse.phi_deg)?;
        Ok(d)
    }

    /// Final position error (m) and angle error (degrees).
    #[getter]
    fn final_error(&self) -> (f64, f64) {
        self.motion.final_error
    }

    /// The same as a dict beside `rmse`, named as `dcm sim --json` names it:
    /// `{"position": m, "angle_deg": °}`.
    #[getter]
    fn final_pose_error<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("position", self.motion.final_error.0)?;
        d.set_item("angle_deg", self.motion.final_error.1)?;
        Ok(d)
    }

    /// Largest contact force (N): measured in execution, the plan's applied force in playback.
    #[getter]
    fn peak_contact_force(&self) -> f64 {
        self.peak_contact_force
    }

    /// Execution: the fraction of the planned contact time with a measured contact.
    #[getter]
    fn contact_kept(&self) -> Option<f64> {
        self.contact_kept
    }

    /// Execution: RMSE of the measured against the planned contact force (N).
    #[getter]
    fn force_rmse(&self) -> Option<f64> {
        self.force_rmse
    }

    /// Execution: how far (m) the planner's surface lies inside the collider the hands
    /// touched, at most (the collider is the convex hull of the planner's spline).
    #[getter]
    fn collider_deviation(&self) -> Option<f64> {
        self.collider_deviation
    }

    /// Execution: who drove the hands, `"open-loop"` or `"mpc"`; `None` for a playback.
    #[getter]
    fn control(&self) -> Option<&'static str> {
        self.control
    }

    /// Under the MPC: its settings, counts (`ticks`, `solved`, `iterated`, `failed`,
    /// `overruns`, `handovers`, `lost`), tick times (`tick_p50_ms`, `tick_p99_ms`, …) and the
    /// replans asked for when the plan was lost (`replans`), as `dcm sim --json` has them under
    /// `mpc`; `None` otherwise.
    #[getter]
    fn mpc<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.mpc.as_ref().map(|text| py.import("json")?.call_method1("loads", (text.as_str(),))).transpose()
    }

    /// Execution: times of the contact samples (s), shape (C,).
    #[getter]
    fn contact_time<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.contacts.iter().map(|c| c.t).collect())
    }

    /// Execution: measured contact force per hand `[fx, fz]` (N), shape (C, K, 2).
    #[getter]
    fn measured_forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.per_hand(py, |c| &c.measured)
    }

    /// Execution: the plan's force per hand at the same instants, shape (C, K, 2).
    #[getter]
    fn planned_forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.per_hand(py, |c| &c.planned)
    }

    /// Execution: the hands' centres `[x, z]` (m), shape (C, K, 2).
    #[getter]
    fn hand_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.per_hand(py, |c| &c.hands)
    }

    fn __repr__(&self) -> String {
        format!(
            "SimTrace({}, {} samples, RMSE x {:.4} m, z {:.4} m, φ {:.3}°)",
            self.mode,
            self.motion.trajectory.len(),
            self.motion.rmse.x,
            self.motion.rmse.z,
            self.motion.rmse.phi_deg
        )
    }
}

/// The plan and the task it is simulated against (the plan's own, or `task`).
fn plan_and_task(py: Python<'_>, plan: &PyPlan, task: Option<&Bound<'_, PyAny>>) -> PyResult<(Plan, Task)> {
    let task = match task {
        Some(t) => resolve(t, None)?.task,
        None => plan.task.clone().ok_or_else(|| {
            invalid(py, "task: this plan was not made here (it was read or received): give the task it was made for")
        })?,
    };
    Ok((plan.plan.clone(), task))
}

fn backend_of(py: Python<'_>, name: &str) -> PyResult<Backend> {
    match name {
        "2d" => Ok(Backend::TwoD),
        "3d" => Ok(Backend::ThreeD),
        other => Err(invalid(py, format!("backend: `2d` or `3d`, got `{other}`"))),
    }
}

fn planned_poses(plan: &Plan, motion: &PlaybackTrace) -> Vec<[f64; 3]> {
    let (start, end) = plan.span().unwrap_or((0.0, 0.0));
    motion
        .trajectory
        .iter()
        .map(|(t, _)| plan.at(t.clamp(start, end)).map_or([f64::NAN; 3], |s| s.pose.to_array()))
        .collect()
}

/// Plays a plan back in dcm-sim: its forces applied feed-forward at the planned contact
/// points, against the task's partner (`task`: the plan's own task if it was made here).
#[pyfunction]
#[pyo3(signature = (plan, task = None, *, backend = "2d", step = 0.001))]
pub fn sim_playback(
    py: Python<'_>,
    plan: &PyPlan,
    task: Option<&Bound<'_, PyAny>>,
    backend: &str,
    step: f64,
) -> PyResult<PySimTrace> {
    let (plan, task) = plan_and_task(py, plan, task)?;
    let settings = PlaybackSettings { step, backend: backend_of(py, backend)?, ..Default::default() };
    let peak = dcm_server::sim::plan_peak(&plan);
    let hands = plan.end_effectors.len();
    let motion = py
        .detach(|| {
            let partner = task.partner.clone().map(SimPartner::new);
            dcm_sim::playback(&plan, &task.object, task.gravity.acceleration(), partner, &settings)
        })
        .map_err(|e| invalid(py, e.to_string()))?;
    Ok(PySimTrace {
        mode: "playback",
        planned: planned_poses(&plan, &motion),
        motion,
        contacts: Vec::new(),
        peak_contact_force: peak,
        contact_kept: None,
        collider_deviation: None,
        force_rmse: None,
        hands,
        control: None,
        mpc: None,
    })
}

/// Executes a plan in dcm-sim: impedance-controlled hands (stiffness `stiffness` N/m unless
/// the plan sets one, critically damped for the hand) making real contacts, against the task's
/// partner, optionally noisy (`partner_noise=(force_std N, torque_std N·m)`, or the force's
/// alone as one number, as `dcm sim --partner-noise`; seeded, `seed` 1 as in the CLI); with
/// `object_impedance=False` the hands track the planned pose alone (no correction of the
/// object's measured error through the grasp). The simulated world may differ from the
/// task's model without the hands' controller being told, as `dcm sim` lets it:
/// `mass_error`, `inertia_error`, `friction_error`, `partner_error` (ratios less one: 0.3 is
/// 30 % more), `push=(N, t, duration)` (a horizontal push on the centre of mass, or a list of
/// them) and `sensor_noise=(force N, position m, angle degrees)` (seeded by `seed`). `step`
/// and `stiffness` left out: 1 ms and 2000 N/m, or for an impact task the settings of the
/// impact comparison (0.25 ms, its stiff gains where the plan sets none, 1.5 s simulated after
/// the plan). `control="mpc"` drives the hands by the hybrid MPC instead of tracking the plan
/// open loop: the plan's solved segments re-solved every tick (`control_rate` Hz) from the
/// measured state (docs/mpc.md); the trace's `mpc` says how its ticks went. `untimed=True`
/// runs its ticks without a time budget or deadline, so the outcome does not depend on the
/// machine (`dcm sim --untimed`). `estimate=True` (under `control="mpc"`) is the loop
/// without an oracle: the robot is told the task without its switches (the simulated partner
/// keeps them, hidden), estimates the partner's intention from its sensors and replans when the
/// partner departs from its model (`dcm sim --estimate`); the trace's `mpc["estimate"]` says
/// what it found, and `estimates` holds every sample's estimate.
#[pyfunction]
#[pyo3(signature = (plan, task = None, *, backend = "2d", step = None, stiffness = None, partner_noise = None, seed = 1, object_impedance = true, mass_error = 0.0, inertia_error = 0.0, friction_error = 0.0, partner_error = 0.0, push = None, sensor_noise = None, control = "open-loop", control_rate = 100.0, untimed = false, estimate = false))]
#[allow(clippy::too_many_arguments)]
pub fn sim_execute(
    py: Python<'_>,
    plan: &PyPlan,
    task: Option<&Bound<'_, PyAny>>,
    backend: &str,
    step: Option<f64>,
    stiffness: Option<f64>,
    partner_noise: Option<&Bound<'_, PyAny>>,
    seed: u64,
    object_impedance: bool,
    mass_error: f64,
    inertia_error: f64,
    friction_error: f64,
    partner_error: f64,
    push: Option<&Bound<'_, PyAny>>,
    sensor_noise: Option<(f64, f64, f64)>,
    control: &str,
    control_rate: f64,
    untimed: bool,
    estimate: bool,
) -> PyResult<PySimTrace> {
    let control = dcm_server::control::Control::parse(control).map_err(|e| app_error(py, &e))?;
    let mut mpc_settings = dcm_server::control::mpc_settings(control_rate).map_err(|e| app_error(py, &e))?;
    if untimed {
        mpc_settings = mpc_settings.untimed();
    }
    let pushes = match push {
        None => Vec::new(),
        Some(p) => p
            .extract::<(f64, f64, f64)>()
            .map(|one| vec![one])
            .or_else(|_| p.extract::<Vec<(f64, f64, f64)>>())
            .map_err(|_| invalid(py, "push: (N, t, duration), or a list of them"))?,
    };
    let disturbances = dcm_server::sim::disturbances_of(
        [mass_error, inertia_error, friction_error, partner_error],
        &pushes,
        sensor_noise,
        seed,
    );
    let (plan, task) = plan_and_task(py, plan, task)?;
    let partner_noise = partner_noise
        .map(|n| {
            n.extract::<(f64, f64)>()
                .or_else(|_| n.extract::<f64>().map(|f| (f, 0.0)))
                .map_err(|_| invalid(py, "partner_noise: the force's standard deviation (N), or (force N, torque N·m)"))
        })
        .transpose()?;
    if let Some(stiffness) = stiffness
        && !(stiffness.is_finite() && stiffness > 0.0)
    {
        return Err(invalid(py, format!("stiffness: must be positive (N/m), got {stiffness}")));
    }
    let mut partner = task.partner.clone().map(SimPartner::new);
    if let Some((force_std, torque_std)) = partner_noise {
        if !(force_std.is_finite() && force_std >= 0.0 && torque_std.is_finite() && torque_std >= 0.0) {
            return Err(invalid(
                py,
                format!("partner_noise: two standard deviations ≥ 0, got ({force_std}, {torque_std})"),
            ));
        }
        let p =
            partner.take().ok_or_else(|| invalid(py, format!("partner_noise: {} has no partner", task.full_name())))?;
        partner = Some(p.with_noise(PartnerNoise { force_std, torque_std, hold: 0.05, seed }));
    }
    let mut settings =
        ExecuteSettings { backend: backend_of(py, backend)?, ..dcm_server::sim::execution_settings_for(&task) };
    if let Some(step) = step {
        settings.step = step;
    }
    if let Some(stiffness) = stiffness {
        (settings.stiffness, settings.damping) = (Profile::Constant(stiffness), None);
    }
    if !object_impedance {
        settings.object_impedance = None;
    }
    // The loop without an oracle: the robot told the task without its switches, run on past them.
    if estimate && control != dcm_server::control::Control::Mpc {
        return Err(invalid(
            py,
            "estimate: the estimator runs in the MPC's closed loop, which replans on what it finds: add control=\"mpc\"",
        ));
    }
    let told = if estimate { task.without_switches() } else { task.clone() };
    if estimate {
        dcm_server::sim::watch_past_switches(&task, &plan, &mut settings);
    }
    let hands = plan.end_effectors.len();
    let (trace, mpc) = py
        .detach(|| match control {
            dcm_server::control::Control::OpenLoop => {
                dcm_server::sim::execute_plan(&plan, &task, partner, &settings, &disturbances).map(|t| (t, None))
            }
            dcm_server::control::Control::Mpc => dcm_server::control::execute_mpc(
                &plan,
                &told,
                partner,
                &settings,
                &disturbances,
                &dcm_server::control::MpcOptions {
                    estimate: estimate.then(dcm_server::control::EstimatorSettings::default),
                    ..dcm_server::control::MpcOptions::new(mpc_settings.clone())
                },
            )
            .map(|run| (run.trace, serde_json::to_string(&run.summary).ok())),
        })
        .map_err(|e| app_error(py, &e))?;
    Ok(PySimTrace {
        mode: "execute",
        planned: planned_poses(&plan, &trace.motion),
        motion: trace.motion,
        contacts: trace.contacts,
        peak_contact_force: trace.peak_contact_force,
        contact_kept: Some(trace.contact_kept),
        collider_deviation: Some(trace.collider_deviation),
        force_rmse: Some(trace.force_rmse),
        hands,
        control: Some(control.name()),
        mpc,
    })
}
