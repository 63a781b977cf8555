//! `dcm demo`: the whole service in one run. A daemon starts in this process (recording to
//! MCAP), catalogue plans are requested from it with their segments shown as they stream in,
//! then a task whose partner changes their mind: planned, executed under the hybrid MPC in
//! dcm-sim against a simulated partner whose goal switches mid-run (hidden from the MPC's
//! model), replanned through the daemon at the switch, and the plan that results executed
//! under the MPC; then open loop beside the MPC, as modelled and with the object's mass,
//! friction or the partner's gains other than the model's (hidden from both controllers), the
//! figures side by side. The plan is drawn and its execution under the MPC (with the MPC's
//! predictions and ticks) recorded.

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
            // Measured: its plans, before and after the switch, execute to millimetres; the
            // catalogue's goal_change_150_to_m55 plans do not yet (docs/daemon.md).
            switching: PathBuf::from("examples/scenarios/unsupported_rotation_90.toml"),
            switch_at: 2.0,
            switch_to_deg: 45.0,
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
const BUILT_IN: [(&str, &str); 2] = [
    ("box_translate_rotate.toml", include_str!("../../../examples/scenarios/box_translate_rotate.toml")),
    ("unsupported_rotation_90.toml", include_str!("../../../examples/scenarios/unsupported_rotation_90.toml")),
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

        // The partner changes their mind: planned for the scenario's goal, then at `switch_at`
        // the partner's goal (and the task's) switches.
        let (text, source, dir) = scenario_text(&options.switching)?;
        let scenario = Scenario::from_toml(&text, Path::new(&source), &dir).map_err(|e| e.to_string())?;
        let mut task = scenario.base().clone();
        let (at, new_goal) =
            (options.switch_at, dcm_core::Pose { phi: options.switch_to_deg.to_radians(), ..task.goal.pose });
        let partner = task
            .partner
            .as_mut()
            .ok_or_else(|| format!("{}: has no partner to change their mind", options.switching.display()))?;
        let partner_after = dcm_core::PartnerParams { goal: new_goal, ..partner.initial };
        partner.switches.push((at, partner_after));
        say(format!("plan {}, φ = {:.0}°", options.switching.display(), task.goal.pose.phi.to_degrees()));
        let (first, first_plan) = ask(&client, pb::request::Kind::Plan(plan_request(&options.switching)?), say)?;
        // Executed under the hybrid MPC, whose model is the task the plan was made for: the
        // partner's switch is the simulated partner's, hidden from the robot.
        let execute = dcm_server::sim::execution_settings_for(&task);
        let mut mpc_settings = dcm_server::control::mpc_settings(100.0).map_err(|e| e.to_string())?;
        if options.untimed {
            mpc_settings = mpc_settings.untimed();
        }
        let partner = || task.partner.clone().map(SimPartner::new);
        let before = dcm_server::control::execute_mpc(
            &first_plan.up_to_segment_end_after(at),
            scenario.base(),
            partner(),
            &execute,
            &Default::default(),
            &dcm_server::control::MpcOptions {
                replan: false,
                ..dcm_server::control::MpcOptions::new(mpc_settings.clone())
            },
        )
        .map_err(|e| e.to_string())?
        .trace;
        let at_switch =
            before.motion.trajectory.iter().rev().find(|(t, _)| *t <= at).map(|(_, p)| *p).unwrap_or_default();
        say(format!(
            "execute under the hybrid MPC in dcm-sim, the partner's change of mind hidden from it: at t = {at:.1} s the partner switches to φ = {:.0}° (the object at φ = {:.1}°); replan through the daemon",
            new_goal.phi.to_degrees(),
            at_switch.phi.to_degrees()
        ));
        let replan = pb::request::Kind::Replan(pb::ReplanRequest {
            session_id: first.session_id,
            at,
            goal: Some(new_goal.into()),
            partner: Some(pb::PartnerParams {
                goal: Some(partner_after.goal.into()),
                goal_velocity: Some(pb::Pose {
                    x: partner_after.goal_velocity.x,
                    z: partner_after.goal_velocity.z,
                    phi: partner_after.goal_velocity.phi,
                }),
                stiffness: partner_after.stiffness.to_vec(),
                damping: partner_after.damping.to_vec(),
            }),
            stream_segments: true,
            ..Default::default()
        });
        let (_, plan) = ask(&client, replan, say)?;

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
