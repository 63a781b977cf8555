//! `dcm bench ipc`: what the daemon costs beyond planning. A daemon runs in this process (its
//! own thread, its own iceoryx2 service) and a client sends it Health requests (the transport
//! alone) and Plan requests for a 12-segment task with the segments streamed; a Plan's overhead
//! is its round trip at the client (to the decoded reply) less the time the daemon's worker
//! spent on it, and, beside it, what turning the reply's plan message into a `dcm_core::Plan`
//! costs the client.

use std::time::Instant;

use serde::Serialize;

use dcm_server::daemon::protocol::pb;
use dcm_server::daemon::{Client, InProcess, ServeOptions};

/// Medians and tails of one kind of request.
#[derive(Clone, Debug, Serialize)]
pub struct Latency {
    /// Requests timed.
    pub requests: usize,
    /// Median (µs).
    pub median_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Fastest (µs).
    pub min_us: f64,
}

fn latency(us: Vec<f64>) -> Latency {
    let at = |q| super::percentile(us.clone(), q);
    Latency { requests: us.len(), median_us: at(0.5), p99_us: at(0.99), min_us: at(0.0) }
}

/// What `dcm bench ipc` reports.
#[derive(Clone, Debug, Serialize)]
pub struct IpcReport {
    /// Health round trips: the transport, encoding and the daemon's loop.
    pub health_round_trip: Latency,
    /// Plan round trips less the time the daemon's worker spent on them (reading the scenario,
    /// planning, building the reply): queueing and transport.
    pub plan_transport: Latency,
    /// Plan round trips less the planner's own time: everything the daemon adds.
    pub plan_overhead: Latency,
    /// Turning the reply's plan message into a `dcm_core::Plan` at the client (checked).
    pub plan_conversion: Latency,
    /// The daemon's planning time (median, ms).
    pub planning_median_ms: f64,
    /// Segments of the plan.
    pub segments: u32,
    /// Responses per Plan request (the segments streamed, then the plan).
    pub responses_per_plan: usize,
    /// Bytes of the final reply.
    pub reply_bytes: usize,
    /// The task.
    pub task: String,
    /// Target for the median transport overhead of a Plan (µs).
    pub target_median_us: f64,
}

/// The 12-segment task: `dyadic_box_rotate_180` turned to 250° with simultaneous regrasps
/// (measured: 12 segments, 6 contact changes).
fn twelve_segment_scenario() -> Result<String, String> {
    let path = "examples/scenarios/dyadic_box_rotate_180.toml";
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let goal = "[goal]\npose = { x = 0.0, z = 0.0, phi_deg = 180.0 }";
    if !text.contains(goal) {
        return Err(format!("{path}: its goal is not the one this bench turns to 250°"));
    }
    Ok(text.replacen(goal, "[goal]\npose = { x = 0.0, z = 0.0, phi_deg = 250.0 }", 1))
}

/// Runs the bench: `health` Health requests and `plans` Plan requests.
pub fn run(health: usize, plans: usize) -> Result<IpcReport, String> {
    if health == 0 || plans == 0 {
        return Err("--health and --plans: at least one request each".into());
    }
    let scenario = twelve_segment_scenario()?;
    let service = format!("dcm/bench/ipc-{}", std::process::id());
    let daemon = InProcess::start(ServeOptions { service: service.clone(), workers: 1, ..Default::default() })?;
    let result = (|| {
        let client = Client::connect(&service).map_err(|e| e.to_string())?;
        let mut health_us = Vec::with_capacity(health);
        for i in 0..health + 10 {
            let t = Instant::now();
            let r = client.health().map_err(|e| e.to_string())?;
            if r.status != pb::Status::Ok as i32 {
                return Err(format!("health: {}", r.message));
            }
            if i >= 10 {
                health_us.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        let request = pb::PlanRequest {
            scenario_toml: scenario.clone(),
            stream_segments: true,
            simultaneous_regrasp: true,
            source: "bench ipc".into(),
            ..Default::default()
        };
        let (mut overhead_us, mut transport_us, mut planning_ms) = (Vec::new(), Vec::new(), Vec::new());
        let mut conversion_us = Vec::new();
        let (mut segments, mut responses, mut reply_bytes) = (0, 0, 0);
        for i in 0..plans + 2 {
            let mut count = 0;
            let t = Instant::now();
            let r = client
                .call(pb::request::Kind::Plan(request.clone()), &mut |_| count += 1)
                .map_err(|e| e.to_string())?;
            let round_trip = t.elapsed().as_secs_f64() * 1e6;
            let Some(pb::response::Kind::Plan(p)) = &r.kind else {
                return Err(format!("plan: {}", r.message));
            };
            if r.status != pb::Status::Ok as i32 {
                return Err(format!("plan: {}", r.message));
            }
            let converted = Instant::now();
            p.plan.as_ref().ok_or("plan: the reply has no plan")?.to_plan("plan_reply.plan")?;
            let conversion = converted.elapsed().as_secs_f64() * 1e6;
            if i >= 2 {
                conversion_us.push(conversion);
                overhead_us.push(round_trip - p.planning_ms * 1e3);
                transport_us.push(round_trip - p.worker_ms * 1e3);
                planning_ms.push(p.planning_ms);
            }
            (segments, responses) = (p.segments, count);
            reply_bytes = prost::Message::encoded_len(&r);
        }
        Ok(IpcReport {
            health_round_trip: latency(health_us),
            plan_transport: latency(transport_us),
            plan_overhead: latency(overhead_us),
            plan_conversion: latency(conversion_us),
            planning_median_ms: super::percentile(planning_ms, 0.5),
            segments,
            responses_per_plan: responses,
            reply_bytes,
            task: "dyadic_box_rotate_180 to 250°, simultaneous regrasps".into(),
            target_median_us: 100.0,
        })
    })();
    daemon.stop()?;
    result
}

/// The report as a table.
pub fn table(r: &IpcReport) -> String {
    let row = |name: &str, l: &Latency| {
        format!("{name:<30} {:>6} {:>10.1} {:>10.1} {:>10.1}\n", l.requests, l.median_us, l.p99_us, l.min_us)
    };
    let mut out = format!(
        "Daemon overhead (iceoryx2, in-process daemon, 1 worker): {} ({} segments, {} responses per plan, reply {} bytes)\n",
        r.task, r.segments, r.responses_per_plan, r.reply_bytes
    );
    out += &format!("{:<30} {:>6} {:>10} {:>10} {:>10}\n", "", "n", "median µs", "p99 µs", "min µs");
    out += &row("Health round trip", &r.health_round_trip);
    out += &row("Plan round trip − worker time", &r.plan_transport);
    out += &row("Plan round trip − planning", &r.plan_overhead);
    out += &row("plan message → dcm_core::Plan", &r.plan_conversion);
    out += &format!(
        "planning itself: median {:.1} ms; target for a Plan's IPC overhead (round trip − worker time): median < {:.0} µs ({})\n",
        r.planning_median_ms,
        r.target_median_us,
        if r.plan_transport.median_us < r.target_median_us { "met" } else { "not met" }
    );
    out += "(round trip − worker time: queueing, encoding, shared memory, wake-ups, decoding the reply; round trip − planning also counts the daemon reading the scenario and summing up the plan)\n";
    out
}
