//! `dcm demo`: the whole service in one run. A daemon starts in this process (recording to
//! MCAP), catalogue plans are requested from it with their segments shown as they stream in,
//! then a task whose partner changes their mind, and the robot is not told: planned through
//! the daemon without the switch, executed under the hybrid MPC with the partner's intention
//! estimator in dcm-sim against a simulated partner who switches their goal mid-run (their
//! gains and the friction other than the model's, sensor noise on), the change detected from
//! the sensors and replanned for through the daemon's Replan with what was estimated; then the
//! replanned plan open loop beside the MPC, as modelled and with the object's mass, friction
//! or the partner's gains other than the model's (hidden from both controllers), the figures
//! side by side. The plan is drawn and its execution under the MPC (with the MPC's predictions
//! and ticks) recorded.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dcm_core::{Plan, Scenario};
use dcm_sim::SimPartner;

use dcm_server::daemon::protocol::{pb, status_name};
use dcm_server::daemon::{Client, InProcess, ServeOptions};
use dcm_server::record::{Recorder, now_ns};

/// Where the demo reads and writes.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Folder for the recording, the plot and the simulation's recording.
    pub out: PathBuf,
    /// Scenarios planned first, for their streamed segments.
    pub catalogue: Vec<PathBuf>,
    /// The task whose partner changes their mind.
    pub switching: PathBuf,
    /// When the partner's goal switches (s).
    pub switch_at: f64,
    /// The orientation it switches to (degrees).
    pub switch_to_deg: f64,
    /// The MPC's ticks without a time budget or deadline (`MpcSettings::untimed`).
    pub untimed: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            out: PathBuf::from("dcm-demo"),
            catalogue: ["box_translate_rotate", "unsupported_rotation_90"]
                .iter()
                .map(|s| PathBuf::from(format!("examples/scenarios/{s}.toml")))
                .collect(),
            // Its partner turns the box (2 N·m/rad): their change of mind shows in their
            // torque (unsupported_rotation_90's partner gives no rotational help, and could
            // change their mind unseen).
            switching: PathBuf::from("examples/scenarios/goal_change_150_to_m55.toml"),
            switch_at: 6.0,
            switch_to_deg: -55.0,
            untimed: false,
        }
    }
}

/// What the demo wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoSummary {
    /// The daemon's recording (requests, responses, plans as Foxglove scenes).
    pub recording: Option<PathBuf>,
    /// The executed motion as an MCAP recording.
    pub simulation: PathBuf,
    /// The final plan's figure.
    pub plot: PathBuf,
    /// The final plan.
    pub plan: PathBuf,
}

/// The demo's scenarios, built into the binary so that `dcm demo` runs from any folder.
const BUILT_IN: [(&str, &str); 3] = [
    ("box_translate_rotate.toml", include_str!("../../../examples/scenarios/box_translate_rotate.toml")),
    ("unsupported_rotation_90.toml", include_str!("../../../examples/scenarios/unsupported_rotation_90.toml")),
    ("goal_change_150_to_m55.toml", include_str!("../../../examples/scenarios/goal_change_150_to_m55.toml")),
];

/// A scenario's text, its source name and the folder its relative paths start from: the file
/// when it exists, else the built-in copy of a demo scenario of that file name.
fn scenario_text(path: &Path) -> Result<(String, String, PathBuf), String> {
    if path.exists() {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let dir = path.parent().and_then(|p| std::fs::canonicalize(p).ok()).unwrap_or_default();
        return Ok((text, path.display().to_string(), dir));
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    match BUILT_IN.iter().find(|(file, _)| *file == name) {
        Some((_, text)) => Ok((text.to_string(), format!("{} (built in)", path.display()), PathBuf::new())),
        None => Err(format!("{}: no such file", path.display())),
    }
}

fn plan_request(path: &Path) -> Result<pb::PlanRequest, String> {
    let (text, source, dir) = scenario_text(path)?;
    Ok(pb::PlanRequest {
        scenario_toml: text,
        stream_segments: true,
        source,
        base_dir: dir.display().to_string(),
        ..Default::default()
    })
}

/// The estimator's degrees of freedom, by name.
fn dcm_control_dofs() -> [&'static str; 3] {
    dcm_server::control::ESTIMATED_DOFS
}

/// The robot's side asks the daemon for the new plan (`Replan` on its session, from the object
/// as measured) when its estimator finds the partner departed; a lost plan is replanned in
/// process.
struct DaemonReplanner<'c> {
    client: &'c Client,
    session: u64,
    /// A lost plan is replanned in process from the measured object, to the goal as the robot
    /// now believes it.
    lost: dcm_server::control::PlannerReplanner,
    /// What the daemon answered, for the demo to print.
    asked: &'c std::cell::RefCell<Vec<String>>,
}

impl dcm_server::control::Replanner for DaemonReplanner<'_> {
    fn replan(&mut self, request: &dcm_server::control::ReplanRequest) -> Result<Option<Plan>, dcm_server::AppError> {
        let dcm_server::control::ReplanCause::Partner { partner, goal, .. } = &request.cause else {
            return self.lost.replan(request);
        };
        // The in-process planner keeps the partner and goal the robot now believes in.
        self.lost.believe(request.at, *partner, *goal);
        let kind = pb::request::Kind::Replan(pb::ReplanRequest {
            session_id: self.session,
            at: request.at,
            goal: Some((*goal).into()),
            partner: Some(pb::PartnerParams {
                goal: Some(partner.goal.into()),
                goal_velocity: Some(pb::Pose {
                    x: partner.goal_velocity.x,
                    z: partner.goal_velocity.z,
                    phi: partner.goal_velocity.phi,
                }),
                stiffness: partner.stiffness.to_vec(),
                damping: partner.damping.to_vec(),
            }),
            // From the object as measured, not where the plan has it.
            start: Some(pb::ReplanStart {
                pose: Some(request.start.state.pose.into()),
                velocity: Some(pb::Pose {
                    x: request.start.state.velocity.x,
                    z: request.start.state.velocity.z,
                    phi: request.start.state.velocity.phi,
                }),
                contact_angles: request
                    .start
                    .end_effectors
                    .iter()
                    .map(|e| match e {
                        dcm_core::transcription::EndEffectorStart::Contact { beta }
                        | dcm_core::transcription::EndEffectorStart::Free { beta, .. } => *beta,
                    })
                    .collect(),
            }),
            ..Default::default()
        });
        let reply = self.client.call(kind, &mut |_| {}).map_err(|e| dcm_server::AppError::Task(e.to_string()))?;
        let Some(pb::response::Kind::Plan(p)) = reply.kind else {
            self.asked.borrow_mut().push(format!("the daemon: {}: {}", status_name(reply.status), reply.message));
            return Ok(None);
        };
        self.asked.borrow_mut().push(format!(
            "the daemon replanned session {} at t = {:.2} s: {} segments, planned in {:.1} ms",
            self.session, request.at, p.segments, p.planning_ms
        ));
        if reply.status != pb::Status::Ok as i32 {
            return Ok(None);
        }
        let plan = p.plan.as_ref().ok_or_else(|| dcm_server::AppError::Task("the reply has no plan".into()))?;
        let plan = plan.to_plan("plan_reply.plan").map_err(dcm_server::AppError::Task)?;
        // The session's plan runs from the task's start: the robot takes it from the request's
        // time on (the new leg, from the measured object).
        let from = plan.knots.iter().position(|k| k.t >= request.at - 1e-9).unwrap_or(0);
        Ok(Some(plan.from_knot(from, 0.0)))
    }
}

/// Sends `kind`, printing each streamed segment; the final reply and its plan.
fn ask(client: &Client, kind: pb::request::Kind, say: &mut dyn FnMut(String)) -> Result<(pb::PlanReply, Plan), String> {
    let started = Instant::now();
    let reply = client
        .call(kind, &mut |r| {
            if let Some(pb::response::Kind::Segment(s)) = &r.kind {
                say(match s.to_report("segment") {
                    Ok(s) => format!(
                        "  segment {:>2} {:<14} {:<36} {:<10} received at {:>7.1} ms",
                        s.index,
                        s.primitive.name(),
                        s.transition,
                        s.status.name(),
                        started.elapsed().as_secs_f64() * 1e3
                    ),
                    Err(e) => format!("  segment {:>2} does not read: {e}", s.index),
                });
            }
        })
        .map_err(|e| e.to_string())?;
    let Some(pb::response::Kind::Plan(p)) = reply.kind else {
        return Err(format!("{}: {}", status_name(reply.status), reply.message));
    };
    say(format!(
        "  {}: {} segments, {} contact changes, horizon {:.1} s, planned in {:.1} ms, round trip {:.1} ms",
        reply.message,
        p.segments,
        p.contact_changes,
        p.horizon_s,
        p.planning_ms,
        started.elapsed().as_secs_f64() * 1e3
    ));
    if reply.status != pb::Status::Ok as i32 {
        return Err(reply.message);
    }
    let plan = p.plan.as_ref().ok_or("the reply has no plan")?.to_plan("plan_reply.plan")?;
    Ok((p, plan))
}

/// Runs the demo, saying what happens line by line.
pub fn run(options: &DemoOptions, say: &mut dyn FnMut(String)) -> Result<DemoSummary, String> {
    std::fs::create_dir_all(&options.out).map_err(|e| format!("{}: {e}", options.out.display()))?;
    let service = format!("dcm/demo-{}", std::process::id());
    let daemon = InProcess::start(ServeOptions {
        service: service.clone(),
        workers: 2,
        record: Some(options.out.clone()),
        ..Default::default()
    })?;
    let result = (|| -> Result<(PathBuf, PathBuf, PathBuf), String> {
        let client = Client::connect(&service).map_err(|e| e.to_string())?;
        let health = client.health().map_err(|e| e.to_string())?;
        if let Some(pb::response::Kind::Health(h)) = &health.kind {
            say(format!(
                "daemon `{service}` up: dcm {}, protocol {}, {} workers",
                h.software_version, h.protocol_version, h.workers
            ));
        }
        for path in &options.catalogue {
            say(format!("plan {}", path.display()));
            ask(&client, pb::request::Kind::Plan(plan_request(path)?), say)?;
        }

        // The partner changes their mind, and the robot is not told. It is given the task
        // without its switches and plans it through the daemon; the simulated partner switches
        // at `switch_at`, the friction is 20 % below the model's and the sensors are noisy (no
        // exact model; with the partner's gains off too, the first plan's fast regrasps were
        // lost before the switch). The robot's side is the MPC with the
        // partner's intention estimator on its sensors; on a detected departure it replans
        // through the daemon's Replan, with the goal and partner it estimated.
        let (text, source, dir) = scenario_text(&options.switching)?;
        let text = dcm_core::scenario::text_without_switches(&text)?;
        let scenario = Scenario::from_toml(&text, Path::new(&source), &dir).map_err(|e| e.to_string())?;
        let told = scenario.base().clone();
        let mut task = told.clone();
        let (at, new_goal) =
            (options.switch_at, dcm_core::Pose { phi: options.switch_to_deg.to_radians(), ..task.goal.pose });
        let partner = task
            .partner
            .as_mut()
            .ok_or_else(|| format!("{}: has no partner to change their mind", options.switching.display()))?;
        let partner_after = dcm_core::PartnerParams { goal: new_goal, ..partner.initial };
        partner.switches.push((at, partner_after));
        task.switch_goal(at, new_goal);
        say(format!(
            "plan {}, φ = {:.0}° (the robot told nothing of what follows)",
            options.switching.display(),
            told.goal.pose.phi.to_degrees()
        ));
        let request = pb::PlanRequest {
            scenario_toml: text.clone(),
            stream_segments: true,
            source,
            base_dir: dir.display().to_string(),
            ..Default::default()
        };
        let (first, first_plan) = ask(&client, pb::request::Kind::Plan(request), say)?;
        let mut execute = dcm_server::sim::execution_settings_for(&told);
        dcm_server::sim::watch_past_switches(&task, &first_plan, &mut execute);
        let mut mpc_settings = dcm_server::control::mpc_settings(100.0).map_err(|e| e.to_string())?;
        if options.untimed {
            mpc_settings = mpc_settings.untimed();
        }
        let partner = || task.partner.clone().map(SimPartner::new);
        let hidden = dcm_server::sim::disturbances_of([0.0, 0.0, -0.2, 0.0], &[], Some((2.0, 1e-3, 0.2)), 1);
        say(format!(
            "execute under the hybrid MPC with the partner's intention estimator, in dcm-sim; hidden from the robot: at t = {at:.1} s the partner switches to φ = {:.0}°; the friction is 20 % below the model's; the sensors read with noise (2 N, 1 mm, 0.2°)",
            new_goal.phi.to_degrees()
        ));
        let asked = std::cell::RefCell::new(Vec::new());
        let replanner = DaemonReplanner {
            client: &client,
            session: first.session_id,
            lost: dcm_server::control::PlannerReplanner::new(&told),
            asked: &asked,
        };
        let options_mpc = dcm_server::control::MpcOptions {
            estimate: Some(dcm_server::control::EstimatorSettings::default()),
            ..dcm_server::control::MpcOptions::new(mpc_settings.clone())
        };
        let run = dcm_server::control::execute_mpc_with(
            &first_plan,
            &told,
            partner(),
            &execute,
            &hidden,
            &options_mpc,
            Some(Box::new(replanner)),
        )
        .map_err(|e| e.to_string())?;
        let estimate = run.summary.estimate.as_ref().ok_or("the estimator did not run")?;
        for c in &estimate.changes {
            say(format!(
                "  the estimator detected a change in {} at t = {:.2} s ({:?}), {:.2} s after the switch",
                c.dof,
                c.t,
                c.cause,
                c.t - at
            ));
        }
        for r in &run.summary.replans {
            match &r.cause {
                dcm_server::control::ReplanCause::Partner { reasons, goal, .. } => say(format!(
                    "  replan through the daemon at t = {:.2} s for φ = {:.1}°: {} (estimated, not told): {} after {:.0} ms",
                    r.t,
                    goal.phi.to_degrees(),
                    reasons.join("; "),
                    r.outcome,
                    r.planning_ms
                )),
                dcm_server::control::ReplanCause::Lost { .. } => say(format!(
                    "  the plan was lost at t = {:.2} s, replanned in process from the measured object: {} after {:.0} ms",
                    r.t, r.outcome, r.planning_ms
                )),
            }
        }
        for line in asked.borrow().iter() {
            say(format!("  {line}"));
        }
        let truth = task.partner.as_ref().map(|p| p.params_at(f64::INFINITY)).copied().unwrap_or(partner_after);
        for (d, (name, e)) in dcm_control_dofs().iter().zip(&estimate.last.dofs).enumerate() {
            let (k, g) = (truth.stiffness[d] * (1.0 + hidden.partner_error), truth.goal.to_array()[d]);
            let show = |v: f64| if d == 2 { format!("{:.1}°", v.to_degrees()) } else { format!("{v:.3} m") };
            say(format!(
                "  estimated in {name:<3}: K {:.1} ± {:.1} (simulated {k:.1}), goal {} (simulated {}), {:?}",
                e.stiffness,
                e.stiffness_std,
                e.goal.map_or("none".into(), show),
                show(g),
                e.role
            ));
        }
        let end = run.trace.touch.final_state.pose;
        say(format!(
            "  the object ends at φ = {:.1}°, ({:.3}, {:.3}) m: {:.1} cm and {:.1}° from the partner's new goal",
            end.phi.to_degrees(),
            end.x,
            end.z,
            100.0 * (end.x - new_goal.x).hypot(end.z - new_goal.z),
            (end.phi - new_goal.phi).abs().to_degrees()
        ));
        let plan = run.replanned.clone().ok_or("the partner's change of mind was not replanned for")?;
        let execute = dcm_server::sim::execution_settings_for(&task);

        // The replanned plan, open loop and under the MPC, in the world as modelled and in
        // worlds the model gets wrong (hidden from both controllers; the plan is not changed).
        let mut runs = Vec::new();
        for (name, errors) in [
            ("as modelled", [0.0; 4]),
            ("mass +30 %", [0.3, 0.0, 0.0, 0.0]),
            ("friction −20 %", [0.0, 0.0, -0.2, 0.0]),
            ("partner gains +50 %", [0.0, 0.0, 0.0, 0.5]),
        ] {
            let hidden = dcm_server::sim::disturbances_of(errors, &[], None, 1);
            let open =
                dcm_server::sim::execute_plan(&plan, &task, partner(), &execute, &hidden).map_err(|e| e.to_string())?;
            let run = dcm_server::control::execute_mpc(
                &plan,
                &task,
                partner(),
                &execute,
                &hidden,
                &dcm_server::control::MpcOptions {
                    predictions_every: Some(1),
                    ..dcm_server::control::MpcOptions::new(mpc_settings.clone())
                },
            )
            .map_err(|e| e.to_string())?;
            runs.push((name, open, run));
        }
        let trace = &runs[0].2.trace;
        let end = trace.touch.final_state.pose;
        say(format!(
            "executed the replanned plan ({:.1} s) under the hybrid MPC at 100 Hz, with impedance hands and real contacts: RMSE x {:.1} mm, z {:.1} mm, φ {:.2}°; contact kept {:.0} %; peak contact force {:.1} N; ends at φ = {:.1}° (goal {:.0}°)",
            plan.span().map_or(0.0, |(a, b)| b - a),
            trace.motion.rmse.x * 1e3,
            trace.motion.rmse.z * 1e3,
            trace.motion.rmse.phi_deg,
            trace.contact_kept * 100.0,
            trace.peak_contact_force,
            end.phi.to_degrees(),
            new_goal.phi.to_degrees()
        ));
        say("the same plan open loop and under the MPC, with the world as modelled and as it is not (hidden from the controllers; the plan unchanged):".into());
        let figures = |t: &dcm_sim::ExecutionTrace| {
            format!(
                "ends {:.1} cm, {:.1}° off; RMSE φ {:.2}°; contact kept {:.0} %",
                t.motion.final_error.0 * 1e2,
                t.motion.final_error.1.abs(),
                t.motion.rmse.phi_deg,
                t.contact_kept * 100.0
            )
        };
        for (name, open, run) in &runs {
            say(format!("  {name:<20} open loop: {}", figures(open)));
            say(format!(
                "  {:<20} MPC:       {}; {} ticks, p50 {:.2} ms, p99 {:.2} ms, {} overran",
                "",
                figures(&run.trace),
                run.summary.stats.ticks,
                run.summary.tick_p50_ms,
                run.summary.tick_p99_ms,
                run.summary.stats.overruns
            ));
            for r in &run.summary.replans {
                say(format!(
                    "  {:<20} the plan was lost at {:.2} s: {} after {:.0} ms",
                    "", r.t, r.outcome, r.planning_ms
                ));
            }
        }
        let recorded = runs.first().map(|(_, _, run)| run);

        let plot = options.out.join("replanned_plan.png");
        crate::plot::hybrid_plan(&plan, &task.object, &plot)?;
        let plan_path = options.out.join("replanned_plan.json");
        std::fs::write(&plan_path, plan.to_json()).map_err(|e| format!("{}: {e}", plan_path.display()))?;
        let sim_path = options.out.join("simulation.mcap");
        let mut recorder = Recorder::create_at(&sim_path).map_err(|e| e.to_string())?;
        let (start, outline) = (now_ns(), task.object.shape.spline().sample(96));
        // The plan, and its execution under the MPC as modelled: the motion, the predictions
        // and the ticks (as `dcm sim --control mpc --record` writes them).
        recorder.plan(&plan, start, &outline).map_err(|e| e.to_string())?;
        if let Some(run) = recorded {
            let t0 = plan.span().map_or(0.0, |(s, _)| s);
            recorder.simulation(&run.trace, start, &outline).map_err(|e| e.to_string())?;
            recorder.mpc(&run.predictions, &run.ticks, start, t0, &outline).map_err(|e| e.to_string())?;
        }
        recorder.finish().map_err(|e| e.to_string())?;
        Ok((sim_path, plot, plan_path))
    })();
    let served = daemon.stop()?;
    let (simulation, plot, plan) = result?;
    Ok(DemoSummary { recording: served.recording, simulation, plot, plan })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Outside the repository the demo's scenarios come from the binary, and they parse.
    #[test]
    fn the_demo_scenarios_are_built_in() {
        let options = DemoOptions::default();
        let elsewhere = |p: &Path| PathBuf::from("/nonexistent").join(p);
        for path in options.catalogue.iter().chain([&options.switching]) {
            let (text, source, dir) = scenario_text(&elsewhere(path)).expect("built in");
            assert!(source.ends_with("(built in)"), "{source}");
            Scenario::from_toml(&text, Path::new(&source), &dir).expect("a valid scenario");
        }
        assert!(scenario_text(Path::new("/nonexistent/other.toml")).is_err());
    }
}
