//! `dcm request`: a client of the daemon. Sends a scenario's text as a Plan request (or a
//! Health request), shows the segments as they stream in, then the reply's summary.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::daemon::protocol::{pb, status_name};
use crate::daemon::{Client, ClientError};

/// What to ask.
#[derive(Clone, Debug, Default)]
pub struct RequestOptions {
    /// The service.
    pub service: String,
    /// A variant of the scenario.
    pub variant: Option<String>,
    /// Deadline (s, 0: none).
    pub deadline_s: f64,
    /// Both hands may change grip in one transition.
    pub simultaneous_regrasp: bool,
    /// Have the daemon execute the plan in dcm-sim.
    pub simulate: bool,
}

/// One streamed segment: its report, as the planner made it, and when it came.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentLine {
    /// The segment's report (the same fields as in `dcm plan`'s report).
    #[serde(flatten)]
    pub report: dcm_search::SegmentReport,
    /// Received after (ms, at the client, from sending the request).
    pub received_ms: f64,
}

/// What `dcm request` prints.
#[derive(Clone, Debug, Serialize)]
pub struct RequestSummary {
    /// The reply's status (`OK`, `INVALID_ARGUMENT`, `INFEASIBLE`, …).
    pub status: String,
    /// The reply's message.
    pub message: String,
    /// The request's id.
    pub request_id: u64,
    /// The session (for replanning), when planned.
    pub session_id: Option<u64>,
    /// Segments as they streamed in.
    pub segments: Vec<SegmentLine>,
    /// Contact changes.
    pub contact_changes: u32,
    /// Fallback segments.
    pub fallbacks: u32,
    /// Motion horizon (s).
    pub horizon: f64,
    /// Planning time in the daemon (ms).
    pub planning_ms: f64,
    /// From sending the request to the last response (ms).
    pub round_trip_ms: f64,
    /// Whether the plan reaches the goal.
    pub reached_goal: bool,
    /// The daemon's health, for a Health request.
    pub health: Option<pb::HealthReply>,
    /// The daemon's report of the plan (the schema of `dcm plan --json`), when planned.
    pub report: Option<crate::PlanReport>,
    /// The plan executed in dcm-sim by the daemon, when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub execution: Option<pb::Execution>,
    /// The plan.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<dcm_core::Plan>,
}

fn summary_of(reply: &pb::Response, segments: Vec<SegmentLine>, round_trip_ms: f64) -> Result<RequestSummary, String> {
    let mut s = RequestSummary {
        status: status_name(reply.status).to_string(),
        message: reply.message.clone(),
        request_id: reply.request_id,
        session_id: None,
        segments,
        contact_changes: 0,
        fallbacks: 0,
        horizon: 0.0,
        planning_ms: 0.0,
        round_trip_ms,
        reached_goal: false,
        health: None,
        report: None,
        execution: None,
        plan: None,
    };
    match &reply.kind {
        Some(pb::response::Kind::Plan(p)) => {
            s.session_id = Some(p.session_id);
            s.contact_changes = p.contact_changes;
            s.fallbacks = p.fallbacks;
            s.horizon = p.horizon_s;
            s.planning_ms = p.planning_ms;
            s.reached_goal = p.reached_goal;
            s.execution = p.execution.clone();
            let mut report = p.to_report("plan_reply")?;
            s.plan = report.plan.take();
            s.report = Some(report);
        }
        Some(pb::response::Kind::Health(h)) => s.health = Some(h.clone()),
        _ => {}
    }
    Ok(s)
}

/// Asks the daemon for a plan of the scenario at `path`; `on_segment` sees each segment line as
/// it streams in.
pub fn plan(
    path: &Path,
    options: &RequestOptions,
    on_segment: &mut dyn FnMut(&SegmentLine),
) -> Result<RequestSummary, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let base_dir = path
        .parent()
        .map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p })
        .and_then(|p| std::fs::canonicalize(p).ok())
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let client = Client::connect(&options.service).map_err(|e| e.to_string())?;
    let request = pb::PlanRequest {
        scenario_toml: text,
        variant: options.variant.clone().unwrap_or_default(),
        deadline_s: options.deadline_s,
        stream_segments: true,
        simultaneous_regrasp: options.simultaneous_regrasp,
        source: path.display().to_string(),
        base_dir,
        simulate: options.simulate,
    };
    let started = Instant::now();
    let mut segments = Vec::new();
    let mut refused = None;
    let reply = client
        .call(pb::request::Kind::Plan(request), &mut |r| {
            if let Some(pb::response::Kind::Segment(s)) = &r.kind {
                let received_ms = started.elapsed().as_secs_f64() * 1e3;
                match s.to_report("segment") {
                    Ok(report) => {
                        let line = SegmentLine { report, received_ms };
                        on_segment(&line);
                        segments.push(line);
                    }
                    Err(e) => {
                        refused.get_or_insert(e);
                    }
                }
            }
        })
        .map_err(|e: ClientError| e.to_string())?;
    if let Some(e) = refused {
        return Err(format!("the daemon's segment does not read: {e}"));
    }
    summary_of(&reply, segments, started.elapsed().as_secs_f64() * 1e3)
}

/// Asks the daemon how it is.
pub fn health(service: &str) -> Result<RequestSummary, String> {
    let client = Client::connect(service).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let reply = client.health().map_err(|e| e.to_string())?;
    summary_of(&reply, Vec::new(), started.elapsed().as_secs_f64() * 1e3)
}

/// A segment line as it streams in.
pub fn segment_line(s: &SegmentLine) -> String {
    format!(
        "segment {:>2} {:<14} {:<34} {:<12} {:>4} it {:>8.1} ms  received at {:>8.1} ms",
        s.report.index,
        s.report.primitive.name(),
        s.report.transition,
        s.report.status.name(),
        s.report.iterations,
        s.report.solve_ms,
        s.received_ms
    )
}

/// The summary for people.
pub fn describe(s: &RequestSummary) -> String {
    if let Some(h) = &s.health {
        return format!(
            "{}: {} (dcm {}, protocol {}); {} workers ({} busy, {} queued), {} requests served, {} sessions, up {:.1} s; round trip {:.3} ms",
            s.status,
            s.message,
            h.software_version,
            h.protocol_version,
            h.workers,
            h.busy_workers,
            h.queued,
            h.requests_served,
            h.sessions,
            h.uptime_s,
            s.round_trip_ms
        ) + "\n";
    }
    let mut text = s.message.clone();
    if let Some(session) = s.session_id {
        text.push_str(&format!(
            "\nsession {session}: {} segments, {} contact changes, {} fallbacks, horizon {:.2} s; planned in {:.1} ms, round trip {:.1} ms",
            s.segments.len(),
            s.contact_changes,
            s.fallbacks,
            s.horizon,
            s.planning_ms,
            s.round_trip_ms
        ));
    } else if s.status != "OK" {
        text = format!("{}: {}", s.status, s.message);
    }
    match &s.execution {
        Some(e) if !e.error.is_empty() => text.push_str(&format!("\nnot executed: {}", e.error)),
        Some(e) => text.push_str(&(format!(
            "\nexecuted in dcm-sim ({:.0} ms): RMSE x {:.1} mm, z {:.1} mm, φ {:.2}°; final error {:.1} mm, {:.2}°; contact kept {:.0} %; peak contact force {:.1} N (planned {:.1} N)",
            e.sim_ms,
            e.rmse_x * 1e3,
            e.rmse_z * 1e3,
            e.rmse_phi_deg,
            e.final_position_error * 1e3,
            e.final_angle_error_deg,
            e.contact_kept * 100.0,
            e.peak_contact_force,
            e.planned_peak_contact_force
        ) + &if e.verified {
            "\nverified: within the tolerances".to_string()
        } else {
            format!("\nnot verified: {}", e.verification_reason)
        })),
        None => {}
    }
    text + "\n"
}
