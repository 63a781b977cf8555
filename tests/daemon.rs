//! The planner daemon end to end: a real `dcm serve` process on its own iceoryx2 service,
//! clients in this process and `dcm request` processes. Plan, Replan, Cancel and Health round
//! trips; bad requests answered with the right status while the daemon keeps serving; deadlines;
//! clean shutdown on SIGTERM and a restart after SIGKILL on the same service name.

mod common;

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::{dcm, repo_root};
use dcm_server::daemon::pb::{self, Status};
use dcm_server::daemon::{Client, PROTOCOL_VERSION};
use prost::Message;

/// A daemon process on a service of its own, stopped (SIGKILL) when dropped.
struct Daemon {
    child: Child,
    service: String,
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

impl Daemon {
    fn start(workers: u32) -> Self {
        let service = format!("dcm/test/{}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        Self::start_on(&service, workers)
    }

    fn start_on(service: &str, workers: u32) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_dcm"))
            .args(["serve", "--service", service, "--workers", &workers.to_string()])
            .current_dir(repo_root())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start dcm serve");
        let daemon = Self { child, service: service.to_string() };
        daemon.wait_until_serving();
        daemon
    }

    fn wait_until_serving(&self) {
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(20) {
            if let Ok(client) = Client::connect(&self.service)
                && client.health().is_ok_and(|r| r.status == Status::Ok as i32)
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("the daemon on {} did not come up", self.service);
    }

    fn client(&self) -> Client {
        Client::connect(&self.service).expect("connect")
    }

    fn signal(&self, signal: &str) {
        let status = Command::new("kill").args([signal, &self.child.id().to_string()]).status().expect("kill");
        assert!(status.success());
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn scenario(name: &str) -> String {
    std::fs::read_to_string(repo_root().join("examples/scenarios").join(name)).expect("scenario")
}

fn plan_request(text: String, variant: &str) -> pb::request::Kind {
    pb::request::Kind::Plan(pb::PlanRequest {
        scenario_toml: text,
        variant: variant.into(),
        stream_segments: true,
        source: "test".into(),
        ..Default::default()
    })
}

fn health_is_ok(client: &Client) {
    let h = client.health().expect("health");
    assert_eq!(h.status, Status::Ok as i32, "{}", h.message);
}

#[test]
fn plan_replan_cancel_and_health_round_trip() {
    let daemon = Daemon::start(2);
    let client = daemon.client();
    let h = client.health().expect("health");
    let Some(pb::response::Kind::Health(health)) = h.kind else { panic!("a health reply: {h:?}") };
    assert_eq!((health.protocol_version, health.workers), (PROTOCOL_VERSION, 2));

    // Plan: the segments stream in, then the plan, which reaches the goal.
    let mut streamed = Vec::new();
    let reply = client
        .call(plan_request(scenario("box_translate_rotate.toml"), ""), &mut |r| {
            if let Some(pb::response::Kind::Segment(s)) = &r.kind {
                streamed.push(s.index);
            }
        })
        .expect("plan");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
    let Some(pb::response::Kind::Plan(plan)) = reply.kind else { panic!("a plan reply") };
    assert!(plan.reached_goal && plan.segments >= 3, "{plan:?}");
    assert_eq!(streamed, (0..plan.segments).collect::<Vec<_>>(), "every segment streamed, in order");
    let parsed = dcm_core::Plan::from_json(&plan.plan_json).expect("the plan parses");
    assert_eq!(parsed.segments.len(), plan.segments as usize);

    // Replan the session towards another orientation from t = 0.5 s.
    let replan = pb::request::Kind::Replan(pb::ReplanRequest {
        session_id: plan.session_id,
        at: 0.5,
        goal: Some(pb::Pose { x: 0.353553, z: 0.353553, phi: 0.0 }),
        ..Default::default()
    });
    let reply = client.call(replan, &mut |_| {}).expect("replan");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
    let Some(pb::response::Kind::Plan(replanned)) = reply.kind else { panic!("a plan reply") };
    assert!(replanned.reached_goal, "{replanned:?}");
    assert!(replanned.goal.is_some_and(|g| g.phi.abs() < 1e-9));

    // Cancel: a long plan (13 segments) cancelled from a second client once its first segment
    // is in; its reply is CANCELLED and keeps what was planned.
    let (tx, rx) = std::sync::mpsc::channel::<u64>();
    let service = daemon.service.clone();
    let planner = std::thread::spawn(move || {
        let client = Client::connect(&service).expect("connect");
        let mut told = false;
        client
            .call(plan_request(scenario("dyadic_box_rotate_180.toml"), "rotate_330"), &mut |r| {
                if let (false, Some(pb::response::Kind::Segment(s))) = (told, &r.kind) {
                    told = true;
                    let _ = tx.send(s.session_id);
                }
            })
            .expect("plan")
    });
    let session = rx.recv_timeout(Duration::from_secs(30)).expect("a first segment");
    let reply =
        client.call(pb::request::Kind::Cancel(pb::CancelRequest { session_id: session }), &mut |_| {}).expect("cancel");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
    let cancelled = planner.join().expect("planner thread");
    assert_eq!(cancelled.status, Status::Cancelled as i32, "{}", cancelled.message);
    let Some(pb::response::Kind::Plan(partial)) = cancelled.kind else { panic!("a plan reply") };
    assert!(!partial.reached_goal && partial.segments < 13, "{partial:?}");

    // An unknown session.
    let reply =
        client.call(pb::request::Kind::Cancel(pb::CancelRequest { session_id: 999_999 }), &mut |_| {}).expect("cancel");
    assert_eq!(reply.status, Status::InvalidArgument as i32);
    assert!(reply.message.contains("cancel.session_id"), "{}", reply.message);
    health_is_ok(&client);
}

#[test]
fn bad_requests_get_their_status_and_the_daemon_keeps_serving() {
    let daemon = Daemon::start(1);
    let client = daemon.client();
    // Not a request at all.
    let reply = client.call_raw(1, &[0xde, 0xad, 0xbe, 0xef, 0xff], &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::InvalidArgument as i32);
    assert!(reply.message.contains("cannot decode"), "{}", reply.message);
    health_is_ok(&client);
    // Another protocol version.
    let request =
        pb::Request { version: 99, request_id: 5, kind: Some(pb::request::Kind::Health(pb::HealthRequest {})) };
    let reply = client.call_raw(5, &request.encode_to_vec(), &mut |_| {}).expect("answer");
    assert_eq!((reply.status, reply.request_id, reply.version), (Status::InvalidArgument as i32, 5, PROTOCOL_VERSION));
    assert!(reply.message.contains("version 99"), "{}", reply.message);
    // NaN in the task.
    let nan = scenario("box_translate_rotate.toml").replace("mass = 1.0", "mass = nan");
    let reply = client.call(plan_request(nan, ""), &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::InvalidArgument as i32);
    assert!(reply.message.contains("object.mass"), "{}", reply.message);
    // A scenario that does not parse, and a variant it does not have.
    let reply = client.call(plan_request("name = ".into(), ""), &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::InvalidArgument as i32, "{}", reply.message);
    let reply =
        client.call(plan_request(scenario("box_translate_rotate.toml"), "no_such"), &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::InvalidArgument as i32);
    assert!(reply.message.contains("no variant `no_such`"), "{}", reply.message);
    // A goal no structure reaches.
    let weak = scenario("box_translate_rotate.toml").replace("max_force = 50.0", "max_force = 1.0");
    let reply = client.call(plan_request(weak, ""), &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::Infeasible as i32);
    assert!(reply.message.contains("no structure of the motion reaches"), "{}", reply.message);
    // Bad replans: an unknown session, NaN in the goal, a negative deadline.
    let replan = |session_id, goal: pb::Pose, deadline_s| {
        pb::request::Kind::Replan(pb::ReplanRequest {
            session_id,
            at: 0.0,
            goal: Some(goal),
            deadline_s,
            ..Default::default()
        })
    };
    let reply = client.call(replan(424_242, pb::Pose::default(), 0.0), &mut |_| {}).expect("answer");
    assert!(
        reply.status == Status::InvalidArgument as i32 && reply.message.contains("no session"),
        "{}",
        reply.message
    );
    let ok = client.call(plan_request(scenario("box_translate_rotate.toml"), ""), &mut |_| {}).expect("plan");
    let Some(pb::response::Kind::Plan(plan)) = ok.kind else { panic!("a plan reply") };
    let reply = client
        .call(replan(plan.session_id, pb::Pose { x: f64::NAN, z: 0.0, phi: 0.0 }, 0.0), &mut |_| {})
        .expect("answer");
    assert!(
        reply.status == Status::InvalidArgument as i32 && reply.message.contains("replan.goal.x"),
        "{}",
        reply.message
    );
    let reply = client.call(replan(plan.session_id, pb::Pose::default(), -1.0), &mut |_| {}).expect("answer");
    assert!(
        reply.status == Status::InvalidArgument as i32 && reply.message.contains("deadline_s"),
        "{}",
        reply.message
    );
    health_is_ok(&client);
}

#[test]
fn a_deadline_is_honoured() {
    let daemon = Daemon::start(1);
    let client = daemon.client();
    let request = pb::request::Kind::Plan(pb::PlanRequest {
        scenario_toml: scenario("dyadic_box_rotate_180.toml"),
        variant: "rotate_330".into(),
        deadline_s: 0.05,
        ..Default::default()
    });
    let started = Instant::now();
    let reply = client.call(request, &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::DeadlineExceeded as i32, "{}", reply.message);
    // It stops at the first segment boundary after the deadline, well before the whole plan.
    assert!(started.elapsed() < Duration::from_secs(5));
    health_is_ok(&client);
}

#[test]
fn dcm_request_prints_the_plan_and_fails_on_a_bad_status() {
    let daemon = Daemon::start(1);
    let out = dcm(&["request", "examples/scenarios/box_translate_rotate.toml", "--service", &daemon.service]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.lines().filter(|l| l.starts_with("segment")).count() >= 3, "{text}");
    assert!(text.contains("box_translate_rotate: OK") && text.contains("session"), "{text}");
    let out = dcm(&["request", "--health", "--service", &daemon.service, "--json"]);
    let health: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(health["status"], "OK");
    let out = dcm(&["request", "tests/scenarios/malformed/nan_mass.toml", "--service", &daemon.service, "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let reply: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(reply["status"], "INVALID_ARGUMENT", "{reply}");
    // No daemon on a service: a clear error, not a hang.
    let out = dcm(&["request", "--health", "--service", "dcm/test/nobody-serves-this"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no daemon serves"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn sigterm_stops_cleanly_and_a_sigkilled_daemon_is_replaced_on_the_same_name() {
    let mut daemon = Daemon::start(1);
    let service = daemon.service.clone();
    health_is_ok(&daemon.client());
    daemon.signal("-TERM");
    let status = daemon.child.wait().expect("wait");
    assert!(status.success(), "{status:?}");
    let mut stderr = String::new();
    std::io::Read::read_to_string(daemon.child.stderr.as_mut().expect("stderr"), &mut stderr).expect("stderr");
    assert!(stderr.contains("stopped after"), "{stderr}");
    drop(daemon);

    let daemon = Daemon::start_on(&service, 1);
    health_is_ok(&daemon.client());
    daemon.signal("-KILL");
    drop(daemon);
    // What the killed daemon left is cleaned by the next one, which serves the same name.
    let daemon = Daemon::start_on(&service, 1);
    let client = daemon.client();
    let reply = client.call(plan_request(scenario("box_translate_rotate.toml"), ""), &mut |_| {}).expect("plan");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
}
