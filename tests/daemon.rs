//! The planner daemon end to end: a real `dcm serve` process on its own iceoryx2 service,
//! clients in this process and `dcm request` processes. Plan, Replan, Cancel and Health round
//! trips; bad requests answered with the right status while the daemon keeps serving; deadlines;
//! clean shutdown on SIGTERM and a restart after SIGKILL on the same service name.

mod common;

use std::path::{Path, PathBuf};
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

fn unique_service() -> String {
    format!("dcm/test/{}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

impl Daemon {
    fn start(workers: u32) -> Self {
        Self::start_on(&unique_service(), workers)
    }

    fn start_on(service: &str, workers: u32) -> Self {
        Self::start_recording(service, workers, None)
    }

    fn start_recording(service: &str, workers: u32, record: Option<&Path>) -> Self {
        let mut args =
            vec!["serve".to_string(), "--service".into(), service.into(), "--workers".into(), workers.to_string()];
        if let Some(dir) = record {
            args.extend(["--record".to_string(), dir.display().to_string()]);
        }
        let child = Command::new(env!("CARGO_BIN_EXE_dcm"))
            .args(&args)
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
    let parsed = plan.plan.as_ref().expect("a plan").to_plan("plan").expect("the plan is valid");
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

    // From a measured start: the object 3 cm off the plan at 0.2 s (both hands holding it, in
    // the first rotation), the hands where they hold it; the new leg starts there and then,
    // and reaches the goal.
    let at_then = parsed.at(0.2).expect("the plan at 0.2 s");
    assert!(at_then.in_contact.iter().all(|c| *c));
    let angles: Vec<f64> = at_then.object_frame_positions.iter().map(|q| q.z.atan2(q.x)).collect();
    let measured = pb::ReplanStart {
        pose: Some(pb::Pose { x: at_then.pose.x + 0.03, z: at_then.pose.z, phi: at_then.pose.phi }),
        velocity: Some(pb::Pose::default()),
        contact_angles: angles.clone(),
    };
    let from_measured = |start: pb::ReplanStart| {
        pb::request::Kind::Replan(pb::ReplanRequest {
            session_id: plan.session_id,
            at: 0.2,
            goal: Some(pb::Pose { x: 0.353553, z: 0.353553, phi: 0.0 }),
            start: Some(start),
            ..Default::default()
        })
    };
    let reply = client.call(from_measured(measured.clone()), &mut |_| {}).expect("replan from a measured start");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
    let Some(pb::response::Kind::Plan(replanned)) = reply.kind else { panic!("a plan reply") };
    let replanned_plan = replanned.plan.as_ref().expect("a plan").to_plan("plan").expect("valid");
    let leg_start = replanned_plan.knots.iter().find(|k| k.t >= 0.2 - 1e-9).expect("a knot from 0.2 s");
    assert!((leg_start.t - 0.2).abs() < 1e-9 && (leg_start.pose.x - (at_then.pose.x + 0.03)).abs() < 1e-6);
    assert!(replanned.reached_goal, "{replanned:?}");
    let reply = client
        .call(from_measured(pb::ReplanStart { contact_angles: angles[..1].to_vec(), ..measured }), &mut |_| {})
        .expect("replan");
    assert_eq!(reply.status, Status::InvalidArgument as i32);
    assert!(reply.message.contains("replan.start.contact_angles"), "{}", reply.message);

    // Cancel: a long plan (20 segments, the goal switched half-way) cancelled from a second
    // client once its first segment is in; its reply is CANCELLED and keeps what was planned.
    let (tx, rx) = std::sync::mpsc::channel::<u64>();
    let service = daemon.service.clone();
    let planner = std::thread::spawn(move || {
        let client = Client::connect(&service).expect("connect");
        let mut told = false;
        client
            .call(plan_request(scenario("goal_change_150_to_m55.toml"), ""), &mut |r| {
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
    assert!(!partial.reached_goal && partial.segments < 20, "{partial:?}");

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
    // The field as the protocol names it (the CLI says `--variant`, Python `variant`).
    assert!(
        reply.message.starts_with("plan.variant: box_translate_rotate has no variant `no_such`"),
        "{}",
        reply.message
    );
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
    // The daemon executes the plan in dcm-sim when asked; this one is followed to millimetres
    // (tests/plan_cli.rs measures the same plan executed by `dcm sim`).
    let out = dcm(&[
        "request",
        "examples/scenarios/unsupported_rotation_90.toml",
        "--service",
        &daemon.service,
        "--simulate",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reply: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let execution = &reply["execution"];
    assert!(execution["error"].is_null(), "{execution}");
    let number = |name: &str| execution[name].as_f64().unwrap_or(f64::NAN);
    assert!(number("rmse_x") < 0.005 && number("rmse_z") < 0.005 && number("rmse_phi_deg") < 2.0, "{execution}");
    assert!(number("contact_kept") > 0.8 && number("peak_contact_force") > 1.0, "{execution}");
    assert!(number("samples") > 100.0, "{execution}");
    // The verdict follows the tolerances of `dcm plan --verify`, and a no says why.
    let within = number("goal_position_error") <= 0.02
        && number("goal_angle_error_deg") <= 2.0
        && number("contact_kept") >= 0.95
        && number("peak_contact_force") <= 1.5 * number("planned_peak_contact_force") + 10.0;
    assert_eq!(execution["verified"].as_bool(), Some(within), "{execution}");
    assert_eq!(execution["verification_reason"].as_str().is_some_and(str::is_empty), within, "{execution}");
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
    // A long plan in flight when SIGTERM comes: its reply says the daemon is shutting down.
    let (first_segment, segment_seen) = std::sync::mpsc::channel();
    let planning = {
        let service = service.clone();
        std::thread::spawn(move || {
            let client = Client::connect(&service).expect("connect");
            let long = scenario("dyadic_box_rotate_180.toml");
            client
                .call(plan_request(long, ""), &mut |r| {
                    if matches!(r.kind, Some(pb::response::Kind::Segment(_))) {
                        let _ = first_segment.send(());
                    }
                })
                .expect("a last response")
        })
    };
    segment_seen.recv_timeout(std::time::Duration::from_secs(120)).expect("the plan's first segment");
    daemon.signal("-TERM");
    let reply = planning.join().expect("the planning client");
    assert!(
        reply.status == Status::Cancelled as i32 && reply.message == "the daemon is shutting down",
        "{} {}",
        reply.status,
        reply.message
    );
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

/// Resident memory of a process (kB), from /proc.
fn resident_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS")
}

#[test]
fn concurrent_clients_get_their_own_replies_and_a_killed_client_changes_nothing() {
    let daemon = Daemon::start(2);
    // 8 clients × 50 requests, Plans (each client its own goal) between Health requests: every
    // reply is for its own request and plans the goal its client asked for.
    let base = scenario("box_translate_rotate.toml");
    assert!(base.contains("phi_deg = 90.0 }"));
    let clients: Vec<_> = (0..8)
        .map(|k| {
            let (service, base) = (daemon.service.clone(), base.clone());
            std::thread::spawn(move || {
                let client = Client::connect(&service).expect("connect");
                let goal_deg = 60.0 + 5.0 * k as f64;
                let text = base.replace("phi_deg = 90.0 }", &format!("phi_deg = {goal_deg:.1} }}"));
                let mut plans = 0;
                for i in 0..50u32 {
                    if i.is_multiple_of(5) {
                        let reply = client.call(plan_request(text.clone(), ""), &mut |_| {}).expect("plan");
                        assert_eq!(reply.status, Status::Ok as i32, "client {k}: {}", reply.message);
                        let Some(pb::response::Kind::Plan(p)) = reply.kind else { panic!("client {k}: a plan reply") };
                        let goal = p.goal.expect("goal");
                        assert!((goal.phi.to_degrees() - goal_deg).abs() < 1e-9, "client {k} got another's plan");
                        plans += 1;
                    } else {
                        health_is_ok(&client);
                    }
                }
                plans
            })
        })
        .collect();
    let plans: usize = clients.into_iter().map(|c| c.join().expect("client thread")).sum();
    assert_eq!(plans, 80);

    // A client killed in the middle of a long plan.
    let mut victim = Command::new(env!("CARGO_BIN_EXE_dcm"))
        .args([
            "request",
            "examples/scenarios/dyadic_box_rotate_180.toml",
            "--variant",
            "rotate_330",
            "--service",
            &daemon.service,
        ])
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("client");
    std::thread::sleep(Duration::from_millis(300));
    victim.kill().expect("kill the client");
    let _ = victim.wait();
    let client = daemon.client();
    health_is_ok(&client);
    let reply = client.call(plan_request(base, ""), &mut |_| {}).expect("plan");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
}

#[test]
fn a_thousand_requests_leave_the_daemons_memory_flat() {
    let daemon = Daemon::start(1);
    let client = daemon.client();
    let text = scenario("box_translate_rotate.toml");
    // Every tenth request plans and keeps a session; the daemon holds at most 64, so the
    // warm-up (70 plans) fills them before the thousand measured requests.
    let request = |i: usize| {
        if i.is_multiple_of(10) {
            let reply = client.call(plan_request(text.clone(), ""), &mut |_| {}).expect("plan");
            assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
        } else {
            health_is_ok(&client);
        }
    };
    for i in 0..700 {
        request(i);
    }
    let before = resident_kb(daemon.child.id());
    for i in 700..1700 {
        request(i);
    }
    let after = resident_kb(daemon.child.id());
    println!("daemon resident memory: {before} kB after 700 requests, {after} kB after 1 000 more");
    assert!((after as f64) < 1.1 * before as f64, "{before} kB → {after} kB");
}

/// A Python with the reference MCAP reader (`tests/python/requirements.txt`), in a virtual
/// environment under `target/` made on first use.
fn python_with_mcap() -> PathBuf {
    let root = repo_root();
    let venv = root.join("target/test-venv");
    let python = venv.join("bin/python");
    let requirements = root.join("tests/python/requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).expect("requirements");
    let stamp = venv.join(".requirements-installed");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) && python.is_file() {
        return python;
    }
    let run = |cmd: &mut Command| {
        let out = cmd.output().expect("run");
        assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    run(Command::new("python3").args(["-m", "venv"]).arg(&venv));
    run(Command::new(&python).args(["-m", "pip", "install", "--quiet", "-r"]).arg(&requirements));
    std::fs::write(&stamp, wanted).expect("stamp");
    python
}

/// The reference reader's account of a recording.
fn read_back(file: &Path) -> serde_json::Value {
    let out = Command::new(python_with_mcap())
        .arg(repo_root().join("tests/python/read_mcap.py"))
        .arg(file)
        .output()
        .expect("python");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn the_recording_in(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("recording folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

/// What a client saw: requests sent, responses received, knots of the plans replied.
#[derive(Default)]
struct Seen {
    requests: u64,
    responses: u64,
    knots: u64,
    /// Segments of the plans replied whose solver ran.
    solved_segments: u64,
    /// Samples of the plans the daemon executed in dcm-sim.
    simulated_samples: u64,
}

impl Seen {
    fn call(&mut self, client: &Client, kind: pb::request::Kind) -> pb::Response {
        self.requests += 1;
        let mut n = 0;
        let last = client.call(kind, &mut |_| n += 1).expect("answer");
        self.responses += n;
        if let Some(pb::response::Kind::Plan(p)) = &last.kind
            && let Some(plan) = &p.plan
        {
            if let Some(e) = &p.execution {
                assert!(e.error.is_empty(), "{}", e.error);
                self.simulated_samples += u64::from(e.samples);
            }
            let plan = plan.to_plan("plan").expect("plan");
            self.knots += plan.knots.len() as u64;
            self.solved_segments += plan
                .segments
                .iter()
                .filter(|s| !matches!(s.origin, dcm_core::plan::SegmentOrigin::Fallback { stats: None, .. }))
                .count() as u64;
        }
        last
    }

    /// A last Health request: the daemon's count of requests served tells the ones this test
    /// did not send through `call` (the connection handshakes and the start-up check, Health
    /// requests with one response each).
    fn settle(&mut self, client: &Client) {
        let last = self.call(client, pb::request::Kind::Health(pb::HealthRequest {}));
        let Some(pb::response::Kind::Health(h)) = last.kind else { panic!("a health reply") };
        let others = h.requests_served - self.requests;
        self.requests += others;
        self.responses += others;
    }

    fn check(&self, file: &Path, read: &serde_json::Value) {
        let count = |topic: &str| read["counts"][topic].as_u64().unwrap_or(0);
        assert_eq!(count("/dcm/requests"), self.requests, "{}: {read}", file.display());
        assert_eq!(count("/dcm/responses"), self.responses, "{read}");
        assert_eq!(count("/dcm/object"), self.knots, "{read}");
        assert_eq!(count("/dcm/scene"), self.knots, "{read}");
        assert_eq!(read["schemas"]["/dcm/object"], "foxglove.FrameTransform");
        assert_eq!(read["schemas"]["/dcm/scene"], "foxglove.SceneUpdate");
        assert_eq!(read["schemas"]["/dcm/responses"], "dcm.planner.v1.Response");
        assert!(self.solved_segments > 0);
        assert_eq!(count("/dcm/solver"), self.solved_segments, "{read}");
        assert_eq!(read["schemas"]["/dcm/solver"], "dcm.planner.v1.SolverStatistics");
        assert_eq!(count("/dcm/sim/object"), self.simulated_samples, "{read}");
        assert_eq!(count("/dcm/sim/scene"), self.simulated_samples, "{read}");
    }
}

#[test]
fn recordings_read_back_with_an_independent_reader_also_after_sigkill() {
    let base = std::env::temp_dir().join(format!("dcm-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);

    // A daemon stopped with SIGTERM: its recording is complete.
    let dir = base.join("term");
    let mut daemon = Daemon::start_recording(&unique_service(), 1, Some(&dir));
    let client = daemon.client();
    let mut seen = Seen::default();
    let plan = seen.call(&client, plan_request(scenario("box_translate_rotate.toml"), ""));
    let Some(pb::response::Kind::Plan(p)) = plan.kind else { panic!("a plan reply") };
    seen.call(&client, pb::request::Kind::Health(pb::HealthRequest {}));
    let simulated = pb::request::Kind::Plan(pb::PlanRequest {
        scenario_toml: scenario("unsupported_rotation_90.toml"),
        simulate: true,
        source: "test".into(),
        ..Default::default()
    });
    seen.call(&client, simulated);
    seen.call(&client, plan_request("name = ".into(), ""));
    let goal = Some(pb::Pose { x: 0.0, z: 0.0, phi: 0.5 });
    seen.call(
        &client,
        pb::request::Kind::Replan(pb::ReplanRequest { session_id: p.session_id, at: 0.3, goal, ..Default::default() }),
    );
    seen.settle(&client);
    drop(client);
    daemon.signal("-TERM");
    assert!(daemon.child.wait().expect("wait").success());
    let file = the_recording_in(&dir);
    let read = read_back(&file);
    assert_eq!(read["complete"], true, "{read}");
    seen.check(&file, &read);
    let total: u64 = read["counts"].as_object().expect("counts").values().map(|v| v.as_u64().unwrap_or(0)).sum();
    assert_eq!(read["message_count"].as_u64(), Some(total));
    // dcm inspect agrees.
    let out = dcm(&["inspect", file.to_str().expect("path"), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let inspected: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!((inspected["messages"].as_u64(), inspected["complete"].as_bool()), (Some(total), Some(true)));
    drop(daemon);

    // A daemon killed with SIGKILL: its recording has no summary, but every reply it sent (and
    // everything before it) is in a finished chunk.
    let dir = base.join("kill");
    let daemon = Daemon::start_recording(&unique_service(), 1, Some(&dir));
    let client = daemon.client();
    let mut seen = Seen::default();
    seen.call(&client, plan_request(scenario("box_translate_rotate.toml"), ""));
    seen.settle(&client);
    daemon.signal("-KILL");
    drop(client);
    drop(daemon);
    let file = the_recording_in(&dir);
    let read = read_back(&file);
    assert_eq!(read["complete"], false, "{read}");
    seen.check(&file, &read);
    let out = dcm(&["inspect", file.to_str().expect("path")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("no summary"), "{}", String::from_utf8_lossy(&out.stdout));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn dcm_demo_runs_the_whole_service_and_says_where_its_files_are() {
    let out_dir = std::env::temp_dir().join(format!("dcm-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let out = dcm(&["demo", "--out", out_dir.to_str().expect("path"), "--untimed"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.lines().filter(|l| l.trim_start().starts_with("segment")).count() >= 8, "{text}");
    assert!(text.contains("replan through the daemon"), "{text}");
    // The partner's change of mind (−55° at 6 s) is detected from the robot's sensors, not told,
    // and replanned for through the daemon.
    let detected: f64 = text
        .split("the estimator detected a change in phi at t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("a detected change in φ");
    assert!((6.0..=6.3).contains(&detected), "{text}");
    assert!(text.contains("estimated, not told") && text.contains("the daemon replanned session"), "{text}");
    assert!(text.contains("estimated in phi: K "), "{text}");
    // The replanned plan, executed with a partner who changed their mind, reaches the new goal.
    let end: f64 = text
        .split("ends at φ = ")
        .nth(1)
        .and_then(|r| r.split('°').next())
        .and_then(|v| v.trim().parse().ok())
        .expect("the executed end");
    // The new leg is planned for the goal as estimated when the robot replanned (measured:
    // −59.7° ± 8.2° 0.7 s after the switch, the plan ending at −60.3°).
    assert!((end + 55.0).abs() < 10.0, "{text}");
    for name in ["simulation.mcap", "replanned_plan.png", "replanned_plan.json"] {
        assert!(out_dir.join(name).is_file(), "{name}: {text}");
        assert!(text.contains(name), "{text}");
    }
    // Executed again open loop and under the MPC, as modelled and in three worlds the model
    // gets wrong: the MPC's figures beside open loop's, and the MPC's ticks recorded.
    // Measured: with the partner's gains 50 % off, open loop ends 0.5 cm off, the MPC 0.2 cm.
    let rows = |who: &str| text.lines().filter(|l| l.contains(&format!("{who}:")) && l.contains(" ends ")).count();
    assert_eq!((rows("open loop"), rows("MPC")), (4, 4), "{text}");
    let mpc_ends: Vec<f64> = text
        .lines()
        .filter(|l| l.contains("MPC:       ends"))
        .filter_map(|l| l.split("cm, ").nth(1)?.split('°').next()?.trim().parse().ok())
        .collect();
    assert!(mpc_ends.len() == 4 && mpc_ends.iter().all(|deg| *deg < 5.0), "{text}");
    let out = dcm(&["inspect", out_dir.join("simulation.mcap").to_str().expect("path"), "--json"]);
    let inspected: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let topics: Vec<&str> =
        inspected["channels"].as_array().expect("channels").iter().filter_map(|c| c["topic"].as_str()).collect();
    for topic in ["/dcm/object", "/dcm/sim/object", "/dcm/mpc/prediction", "/dcm/mpc/ticks"] {
        assert!(topics.contains(&topic), "{topic}: {inspected}");
    }
    let recording = std::fs::read_dir(&out_dir)
        .expect("out")
        .map(|e| e.expect("entry").path())
        .find(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("dcm-")))
        .expect("the daemon's recording");
    let out = dcm(&["inspect", recording.to_str().expect("path"), "--json"]);
    let inspected: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(inspected["complete"], true);
    let responses = inspected["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .find(|c| c["topic"] == "/dcm/responses")
        .expect("responses");
    assert!(responses["messages"].as_u64().unwrap_or(0) >= 12, "{inspected}");
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn impact_aware_plans_are_served_and_simulated() {
    let daemon = Daemon::start(1);
    let client = daemon.client();
    let request = pb::request::Kind::Plan(pb::PlanRequest {
        scenario_toml: scenario("halt_moving_object.toml"),
        variant: "short_workspace".into(),
        simulate: true,
        source: "test".into(),
        ..Default::default()
    });
    let reply = client.call(request, &mut |_| {}).expect("answer");
    assert_eq!(reply.status, Status::Ok as i32, "{}", reply.message);
    let Some(pb::response::Kind::Plan(plan)) = reply.kind else { panic!("not a plan reply") };
    let wire = plan.plan.expect("plan");
    let plan_core = wire.to_plan("plan").expect("a valid plan");
    assert_eq!(plan_core.segments[0].primitive.name(), "impact_aware");
    // The stiffness profile travels with it: soft while absorbing, stiff while holding.
    let stiffness: Vec<f64> = plan_core.knots.iter().filter_map(|k| k.end_effectors[0].stiffness).collect();
    assert!(stiffness.first().expect("contact knots") < &1000.0 && stiffness.last().expect("contact knots") > &7000.0);
    let execution = plan.execution.expect("execution");
    assert!(execution.error.is_empty(), "{}", execution.error);
    // In dcm-sim the peak is the planned one, far below the hundreds of newtons of an impact.
    assert!(execution.peak_contact_force < 2.0 * execution.planned_peak_contact_force);
    assert!(execution.peak_contact_force < 40.0, "{}", execution.peak_contact_force);
    health_is_ok(&client);
}

/// `dcm inspect` of a file that is not MCAP refuses it (exit 1, the reason), rather than
/// reporting an empty recording.
#[test]
fn inspect_refuses_a_file_that_is_not_mcap() {
    let out = dcm(&["inspect", "examples/scenarios/box_translate_rotate.toml"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not an MCAP file"), "{stderr}");
}
