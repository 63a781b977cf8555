//! `dcm serve`: the planner daemon. The main thread owns the iceoryx2 server port and the
//! requests in flight; `Plan` and `Replan` go to a pool of worker threads through a queue, and
//! their segments and replies come back through a channel to be sent on the request's stream.
//! `Health` and `Cancel` are answered by the main thread at once.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dcm_core::model::PartnerParams;
use dcm_core::{Plan, Scenario, Task};
use dcm_search::{GridSettings, PlanStatus, PlannerSettings, SegmentReport, Session, Stop};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
use prost::Message;

use super::protocol::{PROTOCOL_VERSION, decode_request, pb, response};
use crate::planning::{PlanSummary, plan_task, summarise};
use crate::record::Recorder;
use crate::solve::pick_task;

// The service's sizes. iceoryx2 sizes each client connection for all of them at once, and
// tearing a connection down (a client leaving) stalls the server's `receive` for a time that
// grows with that size: measured here, 1.7 s at 64 clients × 8 requests × 64 responses, 3–10 ms
// at these (docs/daemon.md).
/// Most clients the service admits at once.
pub(crate) const MAX_CLIENTS: usize = 16;
/// Most iceoryx2 nodes (processes) on the service.
pub(crate) const MAX_NODES: usize = 64;
/// Requests a client may have in flight at once.
pub(crate) const MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 2;
/// Responses a client's buffer holds per request (a plan's segments stream in while the client
/// reads them; a client that does not read loses its own, never blocks the daemon).
pub(crate) const RESPONSE_BUFFER: usize = 32;
/// Sessions kept for replanning; the least recently used is dropped beyond this.
const MAX_SESSIONS: usize = 64;

/// How the daemon runs.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// The iceoryx2 service name.
    pub service: String,
    /// Worker threads that plan.
    pub workers: usize,
    /// Jobs that may wait for a worker; more are refused with UNAVAILABLE.
    pub max_queue: usize,
    /// Record every request, response and plan into an MCAP file in this folder.
    pub record: Option<PathBuf>,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self { service: super::DEFAULT_SERVICE.into(), workers: 2, max_queue: 64, record: None }
    }
}

/// What a daemon did, when it stops.
#[derive(Clone, Debug, Default)]
pub struct ServeSummary {
    /// Requests answered.
    pub requests: u64,
    /// Dead nodes (of crashed processes) whose resources were removed at start.
    pub cleaned_dead_nodes: u64,
    /// How long it served (s).
    pub uptime_s: f64,
    /// The recording, if any.
    pub recording: Option<PathBuf>,
}

/// Why the daemon could not serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A bad option.
    #[error("{0}")]
    Options(String),
    /// iceoryx2 refused (the service, a port).
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// The recording.
    #[error("--record: {0}")]
    Record(#[from] crate::record::RecordError),
}

type Active = ActiveRequest<ipc::Service, [u8], (), [u8], ()>;

/// Work for a worker.
enum Work {
    Plan { request: pb::PlanRequest },
    Replan { session: Arc<Mutex<Session>>, at: f64, goal: dcm_core::Pose, partner: Option<PartnerParams>, stream: bool },
}

struct Job {
    key: u64,
    request_id: u64,
    session: u64,
    stop: Stop,
    work: Work,
}

/// A response for the request `key` (with the plan and the object's outline, for the
/// recording, when it is a plan's final reply).
struct Outgoing {
    key: u64,
    response: pb::Response,
    scene: Option<(Plan, Vec<dcm_core::Vec2>)>,
}

/// A request being answered.
struct InFlight {
    active: Active,
    request_id: u64,
    session: Option<u64>,
    cancel: Arc<AtomicBool>,
}

/// What the main thread and the workers share.
#[derive(Default)]
struct Shared {
    sessions: Mutex<Sessions>,
    busy: AtomicUsize,
    queued: AtomicUsize,
}

/// Planned sessions, least recently used first.
#[derive(Default)]
struct Sessions {
    by_id: HashMap<u64, Arc<Mutex<Session>>>,
    order: VecDeque<u64>,
}

impl Sessions {
    fn insert(&mut self, id: u64, session: Session) {
        self.by_id.insert(id, Arc::new(Mutex::new(session)));
        self.touch(id);
        while self.order.len() > MAX_SESSIONS {
            if let Some(old) = self.order.pop_front() {
                self.by_id.remove(&old);
            }
        }
    }

    fn get(&mut self, id: u64) -> Option<Arc<Mutex<Session>>> {
        let s = self.by_id.get(&id).cloned()?;
        self.touch(id);
        Some(s)
    }

    fn touch(&mut self, id: u64) {
        self.order.retain(|&o| o != id);
        self.order.push_back(id);
    }
}

fn ipc(what: &str) -> impl Fn(&dyn std::fmt::Debug) -> ServeError + '_ {
    move |e| ServeError::Ipc(format!("{what}: {e:?}"))
}

/// A daemon serving in a thread of this process (for `dcm demo` and `dcm bench ipc`).
pub struct InProcess {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<ServeSummary, ServeError>>,
}

impl InProcess {
    /// Starts a daemon with `options` and waits until it serves.
    pub fn start(options: ServeOptions) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                serve(&options, Some(stop), &mut |_| {
                    let _ = ready_tx.send(());
                })
            })
        };
        if ready_rx.recv().is_err() {
            // The daemon ended before it served: its error says why.
            return Err(match thread.join() {
                Ok(Err(e)) => e.to_string(),
                _ => "the daemon did not start".into(),
            });
        }
        Ok(Self { stop, thread })
    }

    /// Stops it (as SIGTERM would) and waits for it: what it did.
    pub fn stop(self) -> Result<ServeSummary, String> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().map_err(|_| "the daemon thread panicked".to_string())?.map_err(|e| e.to_string())
    }
}

/// Serves plans on `options.service` until SIGINT or SIGTERM (or `stop` is set); `on_ready` is
/// called once the service is up (with the number of dead nodes cleaned).
pub fn serve(
    options: &ServeOptions,
    stop: Option<Arc<AtomicBool>>,
    on_ready: &mut dyn FnMut(&ServeSummary),
) -> Result<ServeSummary, ServeError> {
    if options.workers == 0 || options.workers > 256 {
        return Err(ServeError::Options(format!("--workers: must be between 1 and 256, got {}", options.workers)));
    }
    set_log_level(LogLevel::Error);
    let started = Instant::now();
    let node = NodeBuilder::new()
        .name(&"dcm-serve".try_into().map_err(|e| ipc("node name")(&e))?)
        .create::<ipc::Service>()
        .map_err(|e| ipc("node")(&e))?;
    // A daemon (or client) that was killed left its resources behind: remove them, so that the
    // service can be created again under the same name.
    let cleaned = node.try_cleanup_dead_nodes();
    let name: ServiceName =
        options.service.as_str().try_into().map_err(|e| {
            ServeError::Options(format!("--service: `{}` is not a service name ({e:?})", options.service))
        })?;
    let service = node
        .service_builder(&name)
        .request_response::<[u8], [u8]>()
        .max_clients(MAX_CLIENTS)
        .max_nodes(MAX_NODES)
        .max_servers(1)
        .max_active_requests_per_client(MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_response_buffer_size(RESPONSE_BUFFER)
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false)
        .open_or_create()
        .map_err(|e| ipc(&format!("service {}", options.service))(&e))?;
    let server = service
        .server_builder()
        .initial_max_slice_len(4 * 1024)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        // A client that stops reading loses its own responses; it never blocks the daemon.
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| ipc(&format!("server port on {} (is another daemon serving it?)", options.service))(&e))?;

    let shared = Arc::new(Shared::default());
    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let job_rx = Arc::new(Mutex::new(job_rx));
    let (out_tx, out_rx) = mpsc::channel::<Outgoing>();
    let workers: Vec<_> = (0..options.workers)
        .map(|i| {
            let (rx, tx, shared) = (job_rx.clone(), out_tx.clone(), shared.clone());
            std::thread::Builder::new()
                .name(format!("dcm-worker-{i}"))
                .spawn(move || worker(&rx, &tx, &shared))
                .map_err(|e| ServeError::Ipc(format!("worker thread: {e}")))
        })
        .collect::<Result<_, _>>()?;
    drop(out_tx);

    let mut summary = ServeSummary { cleaned_dead_nodes: cleaned.cleanups, ..Default::default() };
    on_ready(&summary);
    let mut in_flight: HashMap<u64, InFlight> = HashMap::new();
    let mut next_key = 0u64;
    let mut next_session = 1u64;
    let mut last_activity = Instant::now();
    let mut last_cleanup = Instant::now();
    let mut recorder = options.record.as_deref().map(Recorder::create).transpose()?;
    summary.recording = recorder.as_ref().map(|r| r.path().to_path_buf());
    loop {
        // Hot after activity (yield, answer within microseconds), idle after 50 ms (1 ms naps).
        let nap =
            if last_activity.elapsed() < Duration::from_millis(50) { Duration::ZERO } else { Duration::from_millis(1) };
        if nap.is_zero() {
            std::thread::yield_now();
        }
        match node.wait(nap) {
            Ok(()) | Err(NodeWaitFailure::Interrupt) => {}
            Err(NodeWaitFailure::TerminationRequest) => break,
        }
        if stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        // New requests.
        loop {
            let active = match server.receive() {
                Ok(Some(active)) => active,
                Ok(None) => break,
                Err(e) => {
                    eprintln!("dcm serve: receive failed: {e:?}");
                    break;
                }
            };
            last_activity = Instant::now();
            summary.requests += 1;
            if let Some(r) = recorder.as_mut()
                && let Err(e) = r.request(active.payload())
            {
                eprintln!("dcm serve: recording: {e}");
            }
            let request = match decode_request(active.payload()) {
                Ok(r) => r,
                Err(refusal) => {
                    send(&active, &refusal, &mut recorder);
                    continue;
                }
            };
            let id = request.request_id;
            let refuse = |status: pb::Status, message: String| response(id, status, message, true);
            let deadline = |d: f64, field: &str| -> Result<Option<Instant>, String> {
                if !(0.0..=1e6).contains(&d) {
                    return Err(format!("{field}: must be a number of seconds in [0, 1e6] (0: none), got {d}"));
                }
                Ok((d > 0.0).then(|| Instant::now() + Duration::from_secs_f64(d)))
            };
            // A Plan (a new session) or a Replan (of the given session) for the workers.
            let mut job: Option<(Active, Option<u64>, Option<Instant>, Work)> = None;
            match request.kind {
                Some(pb::request::Kind::Health(_)) => {
                    let mut r = response(id, pb::Status::Ok, "serving", true);
                    r.kind = Some(pb::response::Kind::Health(pb::HealthReply {
                        software_version: env!("CARGO_PKG_VERSION").into(),
                        protocol_version: PROTOCOL_VERSION,
                        workers: options.workers as u32,
                        busy_workers: shared.busy.load(Ordering::Relaxed) as u32,
                        queued: shared.queued.load(Ordering::Relaxed) as u32,
                        requests_served: summary.requests,
                        sessions: shared.sessions.lock().map_or(0, |s| s.by_id.len() as u32),
                        uptime_s: started.elapsed().as_secs_f64(),
                    }));
                    send(&active, &r, &mut recorder);
                }
                Some(pb::request::Kind::Cancel(c)) => {
                    let known = shared.sessions.lock().is_ok_and(|s| s.by_id.contains_key(&c.session_id));
                    let mut cancelled = false;
                    for f in in_flight.values().filter(|f| f.session == Some(c.session_id)) {
                        f.cancel.store(true, Ordering::Relaxed);
                        cancelled = true;
                    }
                    if !known && !cancelled {
                        let message = format!("cancel.session_id: no session {}", c.session_id);
                        send(&active, &refuse(pb::Status::InvalidArgument, message), &mut recorder);
                        continue;
                    }
                    let mut r = response(
                        id,
                        pb::Status::Ok,
                        if cancelled { "work cancelled" } else { "nothing in flight" },
                        true,
                    );
                    r.kind = Some(pb::response::Kind::Cancel(pb::CancelReply {
                        session_id: c.session_id,
                        cancelled_work: cancelled,
                    }));
                    send(&active, &r, &mut recorder);
                }
                Some(pb::request::Kind::Plan(p)) => match deadline(p.deadline_s, "plan.deadline_s") {
                    Ok(d) => job = Some((active, None, d, Work::Plan { request: p })),
                    Err(m) => {
                        send(&active, &refuse(pb::Status::InvalidArgument, m), &mut recorder);
                    }
                },
                Some(pb::request::Kind::Replan(r)) => {
                    let checked = check_replan(&shared, &r).and_then(|(session, goal, partner)| {
                        let deadline = deadline(r.deadline_s, "replan.deadline_s")
                            .map_err(|m| (pb::Status::InvalidArgument, m))?;
                        Ok((session, goal, partner, deadline))
                    });
                    match checked {
                        Ok((session, goal, partner, d)) => {
                            let work = Work::Replan { session, at: r.at, goal, partner, stream: r.stream_segments };
                            job = Some((active, Some(r.session_id), d, work));
                        }
                        Err((status, m)) => {
                            send(&active, &refuse(status, m), &mut recorder);
                        }
                    }
                }
                None => unreachable!("decode_request refuses an empty request"),
            }
            // Plan and Replan go to the workers, unless the queue is full.
            if let Some((active, replanned, deadline, work)) = job {
                if shared.queued.load(Ordering::Relaxed) >= options.max_queue {
                    let message = format!("the queue is full ({} jobs waiting)", options.max_queue);
                    send(&active, &response(id, pb::Status::Unavailable, message, true), &mut recorder);
                    continue;
                }
                let session = match replanned {
                    Some(session) => {
                        // A replan preempts the work in flight for its session.
                        for f in in_flight.values().filter(|f| f.session == Some(session)) {
                            f.cancel.store(true, Ordering::Relaxed);
                        }
                        session
                    }
                    None => {
                        next_session += 1;
                        next_session - 1
                    }
                };
                let cancel = Arc::new(AtomicBool::new(false));
                let key = next_key;
                next_key += 1;
                let stop = Stop { cancelled: Some(cancel.clone()), deadline };
                shared.queued.fetch_add(1, Ordering::Relaxed);
                let _ = job_tx.send(Job { key, request_id: id, session, stop, work });
                in_flight.insert(key, InFlight { active, request_id: id, session: Some(session), cancel });
            }
        }
        // Segments and replies from the workers.
        while let Ok(out) = out_rx.try_recv() {
            last_activity = Instant::now();
            deliver(out, &mut in_flight, &mut recorder);
        }
        // Clients that went away: cancel their work, forget their requests. A killed client
        // never says so; removing dead nodes' resources (a few times a second) is what lets
        // its requests show as disconnected.
        if last_cleanup.elapsed() > Duration::from_millis(200) {
            last_cleanup = Instant::now();
            let _ = node.try_cleanup_dead_nodes();
        }
        in_flight.retain(|_, f| {
            let connected = f.active.is_connected();
            if !connected {
                f.cancel.store(true, Ordering::Relaxed);
            }
            connected
        });
    }

    // Shutting down: stop the work, let the workers finish, answer what is left.
    for f in in_flight.values() {
        f.cancel.store(true, Ordering::Relaxed);
    }
    drop(job_tx);
    for w in workers {
        let _ = w.join();
    }
    while let Ok(mut out) = out_rx.try_recv() {
        if out.response.last && out.response.status == pb::Status::Cancelled as i32 {
            out.response.message = "the daemon is shutting down".into();
        }
        deliver(out, &mut in_flight, &mut recorder);
    }
    for (_, f) in in_flight.drain() {
        let last = response(f.request_id, pb::Status::Unavailable, "the daemon is shutting down", true);
        send(&f.active, &last, &mut recorder);
    }
    if let Some(r) = recorder {
        r.finish()?;
    }
    summary.uptime_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// Writes `response` onto a request's stream, recording it first (so a killed daemon's file
/// holds every response a client saw); whether it went out.
fn send(active: &Active, response: &pb::Response, recorder: &mut Option<Recorder>) -> bool {
    let bytes = response.encode_to_vec();
    if let Some(r) = recorder.as_mut()
        && let Err(e) = r.response(&bytes, response.last)
    {
        eprintln!("dcm serve: recording: {e}");
    }
    match active.loan_slice_uninit(bytes.len()) {
        Ok(slot) => slot.write_from_slice(&bytes).send().is_ok(),
        Err(_) => false,
    }
}

/// Sends a worker's response on its request's stream (if the request is still there), records
/// the plan of a final reply, and forgets the request after its last response.
fn deliver(out: Outgoing, in_flight: &mut HashMap<u64, InFlight>, recorder: &mut Option<Recorder>) {
    let Some(f) = in_flight.get(&out.key) else { return };
    send(&f.active, &out.response, recorder);
    if let (Some((plan, outline)), Some(r)) = (&out.scene, recorder.as_mut())
        && let Err(e) = r.plan(plan, crate::record::now_ns(), outline)
    {
        eprintln!("dcm serve: recording: {e}");
    }
    if out.response.last {
        in_flight.remove(&out.key);
    }
}

/// A replan's session, its new goal and its partner's new parameters.
type ReplanTarget = (Arc<Mutex<Session>>, dcm_core::Pose, Option<PartnerParams>);

/// What a replan asks for, or why not.
fn check_replan(shared: &Shared, r: &pb::ReplanRequest) -> Result<ReplanTarget, (pb::Status, String)> {
    let invalid = |m: String| (pb::Status::InvalidArgument, m);
    let session = shared
        .sessions
        .lock()
        .ok()
        .and_then(|mut s| s.get(r.session_id))
        .ok_or_else(|| invalid(format!("replan.session_id: no session {}", r.session_id)))?;
    if !r.at.is_finite() || r.at < 0.0 {
        return Err(invalid(format!("replan.at: must be a time ≥ 0 s, got {}", r.at)));
    }
    let goal = r.goal.as_ref().ok_or_else(|| invalid("replan.goal: missing".into()))?;
    let goal = goal.to_pose("replan.goal").map_err(invalid)?;
    let partner = r.partner.as_ref().map(|p| partner_params(p, "replan.partner")).transpose().map_err(invalid)?;
    Ok((session, goal, partner))
}

fn partner_params(p: &pb::PartnerParams, field: &str) -> Result<PartnerParams, String> {
    let gains = |v: &[f64], name: &str| -> Result<[f64; 3], String> {
        let g: [f64; 3] =
            v.try_into().map_err(|_| format!("{field}.{name}: needs 3 values (x, z, φ), got {}", v.len()))?;
        if let Some(bad) = g.iter().find(|g| !g.is_finite() || **g < 0.0) {
            return Err(format!("{field}.{name}: must be finite and ≥ 0, got {bad}"));
        }
        Ok(g)
    };
    let goal = p.goal.as_ref().ok_or_else(|| format!("{field}.goal: missing"))?.to_pose(&format!("{field}.goal"))?;
    let v = p
        .goal_velocity
        .as_ref()
        .map_or(Ok(dcm_core::Pose::default()), |v| v.to_pose(&format!("{field}.goal_velocity")))?;
    Ok(PartnerParams {
        goal,
        goal_velocity: dcm_core::Twist { x: v.x, z: v.z, phi: v.phi },
        stiffness: gains(&p.stiffness, "stiffness")?,
        damping: gains(&p.damping, "damping")?,
    })
}

/// A worker: takes jobs until the queue closes.
fn worker(jobs: &Mutex<mpsc::Receiver<Job>>, out: &mpsc::Sender<Outgoing>, shared: &Shared) {
    loop {
        let job = match jobs.lock() {
            Ok(rx) => match rx.recv() {
                Ok(job) => job,
                Err(_) => return,
            },
            Err(_) => return,
        };
        shared.queued.fetch_sub(1, Ordering::Relaxed);
        shared.busy.fetch_add(1, Ordering::Relaxed);
        let (key, id, session_id) = (job.key, job.request_id, job.session);
        let started = Instant::now();
        let (mut reply, scene) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(job, out, shared)))
            .unwrap_or_else(|_| {
                (response(id, pb::Status::Internal, format!("planning session {session_id} panicked"), true), None)
            });
        if let Some(pb::response::Kind::Plan(p)) = &mut reply.kind {
            p.worker_ms = started.elapsed().as_secs_f64() * 1e3;
        }
        shared.busy.fetch_sub(1, Ordering::Relaxed);
        let _ = out.send(Outgoing { key, response: reply, scene });
    }
}

/// A plan and its object's outline, for the recording.
type Scene = Option<(Plan, Vec<dcm_core::Vec2>)>;

/// Runs a job, streaming its segments; the final response (and the plan, for the recording).
fn run(job: Job, out: &mpsc::Sender<Outgoing>, shared: &Shared) -> (pb::Response, Scene) {
    let Job { key, request_id: id, session: session_id, stop, work } = job;
    let segment = |report: &SegmentReport, plan: &Plan| {
        let mut r = response(id, pb::Status::Ok, "", false);
        r.kind = Some(pb::response::Kind::Segment(pb::Segment {
            session_id,
            index: report.index as u32,
            primitive: report.primitive.clone(),
            transition: report.transition.clone(),
            solver_status: report.status.clone(),
            iterations: report.iterations as u32,
            solve_ms: report.solve_ms,
            ready_ms: report.ready_ms,
            duration_s: report.duration,
            fallback: report.fallback,
            plan_json: serde_json::to_string(plan).unwrap_or_default(),
        }));
        let _ = out.send(Outgoing { key, response: r, scene: None });
    };
    match work {
        Work::Plan { request } => {
            let (task, grid) = match task_of(&request) {
                Ok(t) => t,
                Err(m) => return (response(id, pb::Status::InvalidArgument, m, true), None),
            };
            let settings = PlannerSettings { grid, stop, ..PlannerSettings::for_task(&task) };
            let stream = request.stream_segments;
            let mut on_segment = |r: &SegmentReport, p: &Plan| {
                if stream {
                    segment(r, p)
                }
            };
            match plan_task(&task, settings, &mut on_segment) {
                Err(m) => (response(id, pb::Status::InvalidArgument, m, true), None),
                Ok((session, first)) => {
                    let summary = summarise(&task, &session, &first);
                    let reply = plan_reply(id, session_id, session.status(), &summary);
                    let scene = summary.plan.map(|p| (p, task.object.shape.spline().sample(96)));
                    if let Ok(mut s) = shared.sessions.lock() {
                        s.insert(session_id, session);
                    }
                    (reply, scene)
                }
            }
        }
        Work::Replan { session, at, goal, partner, stream } => {
            let Ok(mut session) = session.lock() else {
                return (response(id, pb::Status::Internal, format!("session {session_id} is poisoned"), true), None);
            };
            session.set_stop(stop);
            let mut on_segment = |r: &SegmentReport, p: &Plan| {
                if stream {
                    segment(r, p)
                }
            };
            match session.replan(at, goal, partner, &mut on_segment) {
                Err(e) => (response(id, pb::Status::InvalidArgument, format!("replan: {e}"), true), None),
                Ok(replan) => {
                    let first = replan.outcome.clone();
                    let task = session.task().clone();
                    let mut summary = summarise(&task, &session, &first);
                    summary.first_segment_ms = first.first_segment_ms;
                    summary.total_ms = first.total_ms;
                    let reply = plan_reply(id, session_id, session.status(), &summary);
                    (reply, summary.plan.map(|p| (p, task.object.shape.spline().sample(96))))
                }
            }
        }
    }
}

/// The task a plan request names, and its grid settings.
fn task_of(request: &pb::PlanRequest) -> Result<(Task, GridSettings), String> {
    let source = if request.source.is_empty() { "request" } else { request.source.as_str() };
    let base_dir = if request.base_dir.is_empty() { PathBuf::from(".") } else { PathBuf::from(&request.base_dir) };
    let scenario =
        Scenario::from_toml(&request.scenario_toml, Path::new(source), &base_dir).map_err(|e| e.to_string())?;
    let variant = (!request.variant.is_empty()).then_some(request.variant.as_str());
    let task = pick_task(&scenario, variant).map_err(|e| e.replacen("--variant", "plan.variant", 1))?.clone();
    Ok((task, GridSettings { simultaneous_regrasp: request.simultaneous_regrasp, ..Default::default() }))
}

/// The final reply for a planned (or replanned) session.
fn plan_reply(id: u64, session_id: u64, planned: &PlanStatus, s: &PlanSummary) -> pb::Response {
    let status = match planned {
        PlanStatus::Ok => pb::Status::Ok,
        PlanStatus::Cancelled => pb::Status::Cancelled,
        PlanStatus::DeadlineExceeded => pb::Status::DeadlineExceeded,
        // No structure reaches the goal, or the plan ends away from it.
        PlanStatus::Infeasible(_) | PlanStatus::Incomplete(_) => pb::Status::Infeasible,
    };
    let message = match &s.reason {
        Some(why) => format!("{}: {}: {why}", s.task, s.status),
        None => format!("{}: {}", s.task, s.status),
    };
    let pose = |p: Option<[f64; 3]>| p.map(|[x, z, phi]| pb::Pose { x, z, phi });
    let mut r = response(id, status, message, true);
    r.kind = Some(pb::response::Kind::Plan(pb::PlanReply {
        session_id,
        task: s.task.clone(),
        plan_json: s.plan.as_ref().and_then(|p| serde_json::to_string(p).ok()).unwrap_or_default(),
        segments: s.segments.len() as u32,
        contact_changes: s.contact_changes as u32,
        fallbacks: s.fallbacks as u32,
        rescues: s.rescues as u32,
        searches: s.searches as u32,
        graph_size: s.graph_size as u64,
        horizon_s: s.horizon,
        first_segment_ms: s.first_segment_ms,
        planning_ms: s.total_ms,
        final_pose: pose(s.final_pose),
        goal: pose(Some(s.goal)),
        reached_goal: s.reached_goal,
        worker_ms: 0.0,
    }));
    r
}
