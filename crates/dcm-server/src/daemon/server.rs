//! `dcm serve`: the planner daemon. The main thread receives the requests and answers `Health`
//! and `Cancel` at once; `Plan` and `Replan` go to a pool of worker threads through a queue,
//! each job with its request's stream, on which the worker sends the segments and the reply
//! itself (one thread fewer on the way out). The main thread keeps the requests in flight, to
//! cancel, preempt, and notice departed clients.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use dcm_core::model::PartnerParams;
use dcm_core::transcription::SegmentStart;
use dcm_core::{Plan, Scenario, Task};
use dcm_search::{GridSettings, PlannerSettings, SegmentReport, Session, Stop};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
use prost::Message;

use super::protocol::{PROTOCOL_VERSION, decode_request, pb, response};
use crate::error::FrontEnd;
use crate::planning::{PlanOptions, PlanReport, plan_with};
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
/// How long the daemon's loop and an idle worker stay awake (spinning) after activity, so
/// that a client's next request, or the next job, is picked up without a wake-up.
const SPIN_AFTER_ACTIVITY: Duration = Duration::from_millis(1);
/// How long a stopping daemon waits for clients to read their last answers.
const SHUTDOWN_LINGER: Duration = Duration::from_secs(1);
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

// Thread-safe ports: a request's stream moves to the worker that answers it.
type Active = ActiveRequest<ipc_threadsafe::Service, [u8], (), [u8], ()>;
/// A request's stream, shared by the main thread (which watches it) and a worker (which answers).
type Stream = Arc<Mutex<Active>>;

/// Work for a worker.
enum Work {
    Plan {
        request: pb::PlanRequest,
    },
    Replan {
        session: Arc<Mutex<Session>>,
        at: f64,
        goal: dcm_core::Pose,
        partner: Option<PartnerParams>,
        /// Where to replan from (the object as measured), else the plan's state.
        start: Option<SegmentStart>,
        stream: bool,
        simulate: bool,
    },
}

struct Job {
    key: u64,
    stream: Stream,
    request_id: u64,
    session: u64,
    stop: Stop,
    work: Work,
}

/// A request being answered.
struct InFlight {
    stream: Stream,
    request_id: u64,
    session: u64,
    cancel: Arc<AtomicBool>,
}

/// What the main thread and the workers share. Any of them takes requests from the server
/// port: the main thread, and a worker that has just finished a job (for a moment, instead of
/// sleeping), so that a client's next request is taken up by the thread that will plan it.
struct Shared {
    options: ServeOptions,
    started: Instant,
    server: Server,
    sessions: Mutex<Sessions>,
    in_flight: Mutex<HashMap<u64, InFlight>>,
    /// The queue of jobs for the workers (`None` once the daemon shuts down).
    jobs: Mutex<Option<mpsc::Sender<Job>>>,
    next_key: AtomicU64,
    next_session: AtomicU64,
    requests: AtomicU64,
    busy: AtomicUsize,
    queued: AtomicUsize,
    /// A worker is looking for requests and jobs without sleeping (at most one at a time: on
    /// few cores, more spinning threads slow everyone).
    spinning: AtomicBool,
    /// Set when the daemon is shutting down (a cancelled reply then says so).
    shutting_down: AtomicBool,
    /// Requests answered while shutting down, kept until their clients have read the answer
    /// (a response still unread when the daemon's ports go is lost with them).
    answered: Mutex<Vec<Stream>>,
    recorder: Mutex<Option<Recorder>>,
    /// Wakes the clients after responses are sent.
    responses_sent: Notifier,
}

type Notifier = iceoryx2::port::notifier::Notifier<ipc_threadsafe::Service>;
type Server = iceoryx2::port::server::Server<ipc_threadsafe::Service, [u8], (), [u8], ()>;

impl Shared {
    /// Writes `response` onto a request's stream (recording it first, so a killed daemon's
    /// file holds every response a client saw) and wakes the clients; whether it went out.
    /// The response is encoded straight into the loaned shared-memory sample (zeroed first:
    /// the crate has no `unsafe` to take the loan uninitialised), and recorded from there: no
    /// intermediate buffer.
    fn send(&self, active: &Active, response: &pb::Response) -> bool {
        let len = response.encoded_len();
        let sent = match active.loan_slice_uninit(len) {
            Ok(slot) => {
                let mut sample = slot.write_from_fn(|_| 0u8);
                let mut target: &mut [u8] = sample.payload_mut();
                let encoded = response.encode(&mut target).is_ok();
                self.record(sample.payload(), response.last);
                encoded && sample.send().is_ok()
            }
            Err(_) => {
                // Nothing to send it with; the recording still holds what the client missed.
                self.record(&response.encode_to_vec(), response.last);
                false
            }
        };
        let _ = self.responses_sent.notify();
        sent
    }

    fn record(&self, bytes: &[u8], last: bool) {
        if let Some(r) = locked(&self.recorder).as_mut()
            && let Err(e) = r.response(bytes, last)
        {
            eprintln!("dcm serve: recording: {e}");
        }
    }

    /// Takes every request waiting on the server port and answers or queues it; how many.
    fn take_requests(&self) -> usize {
        let mut taken = 0;
        loop {
            match self.server.receive() {
                Ok(Some(active)) => {
                    taken += 1;
                    self.handle(active);
                }
                Ok(None) => return taken,
                Err(e) => {
                    eprintln!("dcm serve: receive failed: {e:?}");
                    return taken;
                }
            }
        }
    }

    /// One request: `Health` and `Cancel` answered at once, `Plan` and `Replan` queued for the
    /// workers, anything malformed refused.
    fn handle(&self, active: Active) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        if let Some(r) = locked(&self.recorder).as_mut()
            && let Err(e) = r.request(active.payload())
        {
            eprintln!("dcm serve: recording: {e}");
        }
        let request = match decode_request(active.payload()) {
            Ok(r) => r,
            Err(refusal) => {
                self.send(&active, &refusal);
                return;
            }
        };
        let id = request.request_id;
        let refuse = |status: pb::Status, message: String| response(id, status, message, true);
        // 0 is the wire's "no deadline"; anything else is checked as every front end checks it.
        let deadline = |d: f64, field: &str| -> Result<Option<Instant>, String> {
            if d == 0.0 {
                return Ok(None);
            }
            let d = PlanOptions::check_deadline(d).map_err(|e| format!("{field}: {} (or 0: none)", e.problem()))?;
            Ok(Some(Instant::now() + Duration::from_secs_f64(d)))
        };
        match request.kind {
            Some(pb::request::Kind::Health(_)) => {
                let mut r = response(id, pb::Status::Ok, "serving", true);
                r.kind = Some(pb::response::Kind::Health(pb::HealthReply {
                    software_version: env!("CARGO_PKG_VERSION").into(),
                    protocol_version: PROTOCOL_VERSION,
                    workers: self.options.workers as u32,
                    busy_workers: self.busy.load(Ordering::Relaxed) as u32,
                    queued: self.queued.load(Ordering::Relaxed) as u32,
                    requests_served: self.requests.load(Ordering::Relaxed),
                    sessions: locked(&self.sessions).by_id.len() as u32,
                    uptime_s: self.started.elapsed().as_secs_f64(),
                }));
                self.send(&active, &r);
            }
            Some(pb::request::Kind::Cancel(c)) => {
                let known = locked(&self.sessions).by_id.contains_key(&c.session_id);
                let cancelled = self.cancel_session(c.session_id);
                if !known && !cancelled {
                    let message = format!("cancel.session_id: no session {}", c.session_id);
                    self.send(&active, &refuse(pb::Status::InvalidArgument, message));
                    return;
                }
                let message = if cancelled { "work cancelled" } else { "nothing in flight" };
                let mut r = response(id, pb::Status::Ok, message, true);
                r.kind = Some(pb::response::Kind::Cancel(pb::CancelReply {
                    session_id: c.session_id,
                    cancelled_work: cancelled,
                }));
                self.send(&active, &r);
            }
            Some(pb::request::Kind::Plan(p)) => match deadline(p.deadline_s, "plan.deadline_s") {
                Ok(d) => self.enqueue(active, id, None, d, Work::Plan { request: p }),
                Err(m) => {
                    self.send(&active, &refuse(pb::Status::InvalidArgument, m));
                }
            },
            Some(pb::request::Kind::Replan(r)) => {
                let checked = check_replan(self, &r).and_then(|(session, goal, partner, start)| {
                    let deadline =
                        deadline(r.deadline_s, "replan.deadline_s").map_err(|m| (pb::Status::InvalidArgument, m))?;
                    Ok((session, goal, partner, start, deadline))
                });
                match checked {
                    Ok((session, goal, partner, start, d)) => {
                        let work = Work::Replan {
                            session,
                            at: r.at,
                            goal,
                            partner,
                            start,
                            stream: r.stream_segments,
                            simulate: r.simulate,
                        };
                        self.enqueue(active, id, Some(r.session_id), d, work);
                    }
                    Err((status, m)) => {
                        self.send(&active, &refuse(status, m));
                    }
                }
            }
            None => unreachable!("decode_request refuses an empty request"),
        }
    }

    /// Cancels the work in flight for `session`; whether there was any.
    fn cancel_session(&self, session: u64) -> bool {
        let in_flight = locked(&self.in_flight);
        let mut cancelled = false;
        for f in in_flight.values().filter(|f| f.session == session) {
            f.cancel.store(true, Ordering::Relaxed);
            cancelled = true;
        }
        cancelled
    }

    /// Queues a Plan (a new session) or a Replan (of `replanned`, preempting its work in
    /// flight), unless the queue is full or the daemon shuts down.
    fn enqueue(&self, active: Active, id: u64, replanned: Option<u64>, deadline: Option<Instant>, work: Work) {
        if self.queued.load(Ordering::Relaxed) >= self.options.max_queue {
            let message = format!("the queue is full ({} jobs waiting)", self.options.max_queue);
            self.send(&active, &response(id, pb::Status::Unavailable, message, true));
            return;
        }
        let session = match replanned {
            Some(session) => {
                self.cancel_session(session);
                session
            }
            None => self.next_session.fetch_add(1, Ordering::Relaxed),
        };
        let cancel = Arc::new(AtomicBool::new(false));
        let key = self.next_key.fetch_add(1, Ordering::Relaxed);
        let stop = Stop { cancelled: Some(cancel.clone()), deadline };
        let stream = Arc::new(Mutex::new(active));
        let job = Job { key, stream: stream.clone(), request_id: id, session, stop, work };
        let (jobs, mut in_flight) = (locked(&self.jobs), locked(&self.in_flight));
        let Some(jobs) = jobs.as_ref() else {
            let last = response(id, pb::Status::Unavailable, "the daemon is shutting down", true);
            self.send(&locked(&stream), &last);
            return;
        };
        in_flight.insert(key, InFlight { stream, request_id: id, session, cancel });
        self.queued.fetch_add(1, Ordering::Relaxed);
        let _ = jobs.send(job);
    }

    /// Records a replied plan of `session`: its motion as Foxglove scenes, its segments'
    /// solver statistics.
    fn record_plan(&self, session: u64, scene: &Scene) {
        if let Some(r) = locked(&self.recorder).as_mut() {
            let now = crate::record::now_ns();
            let written = r
                .plan(&scene.plan, now, &scene.outline)
                .and_then(|()| r.solver_statistics(session, &scene.plan, now))
                .and_then(|()| scene.simulation.as_ref().map_or(Ok(()), |t| r.simulation(t, now, &scene.outline)));
            if let Err(e) = written {
                eprintln!("dcm serve: recording: {e}");
            }
        }
    }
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

/// A lock, also after a panic elsewhere while it was held (a bug, which must not also stop the
/// daemon serving everyone else).
fn locked<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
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
        .create::<ipc_threadsafe::Service>()
        .map_err(|e| ipc("node")(&e))?;
    // A daemon (or client) that was killed left its resources behind: remove them, so that the
    // service can be created again under the same name.
    let cleaned = node.try_cleanup_dead_nodes();
    let name: ServiceName =
        options.service.as_str().try_into().map_err(|e| {
            ServeError::Options(format!("--service: `{}` is not a service name ({e:?})", options.service))
        })?;
    // The wake-ups (created before the request-response service, so a client that finds the
    // service finds them too).
    let events = |name: String| -> Result<ServiceName, ServeError> {
        name.as_str().try_into().map_err(|e| ServeError::Options(format!("--service: `{name}`: {e:?}")))
    };
    let daemon_events = node
        .service_builder(&events(super::daemon_events(&options.service))?)
        .event()
        .max_notifiers(MAX_CLIENTS)
        .max_listeners(1)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| ipc("daemon event service")(&e))?;
    let woken = daemon_events.listener_builder().create().map_err(|e| ipc("daemon listener")(&e))?;
    let client_events = node
        .service_builder(&events(super::client_events(&options.service))?)
        .event()
        .max_notifiers(1)
        .max_listeners(MAX_CLIENTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| ipc("client event service")(&e))?;
    let responses_sent = client_events.notifier_builder().create().map_err(|e| ipc("client notifier")(&e))?;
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

    let recorder = options.record.as_deref().map(Recorder::create).transpose()?;
    let mut summary = ServeSummary {
        cleaned_dead_nodes: cleaned.cleanups,
        recording: recorder.as_ref().map(|r| r.path().to_path_buf()),
        ..Default::default()
    };
    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let shared = Arc::new(Shared {
        options: options.clone(),
        started,
        server,
        sessions: Mutex::default(),
        in_flight: Mutex::default(),
        jobs: Mutex::new(Some(job_tx)),
        next_key: AtomicU64::new(0),
        next_session: AtomicU64::new(1),
        requests: AtomicU64::new(0),
        busy: AtomicUsize::new(0),
        queued: AtomicUsize::new(0),
        spinning: AtomicBool::new(false),
        shutting_down: AtomicBool::new(false),
        answered: Mutex::default(),
        recorder: Mutex::new(recorder),
        responses_sent,
    });
    let job_rx = Arc::new(Mutex::new(job_rx));
    let workers: Vec<_> = (0..options.workers)
        .map(|i| {
            let (rx, shared) = (job_rx.clone(), shared.clone());
            std::thread::Builder::new()
                .name(format!("dcm-worker-{i}"))
                .spawn(move || worker(&rx, &shared))
                .map_err(|e| ServeError::Ipc(format!("worker thread: {e}")))
        })
        .collect::<Result<_, _>>()?;

    on_ready(&summary);
    let mut last_cleanup = Instant::now();
    let mut last_activity = Instant::now();
    let mut last_signal_check = Instant::now();
    loop {
        // Waking a sleeping thread costs tens of µs here (measured: 20–45 µs on the 2-core
        // machine), so the loop spins (yielding) for a moment after a request, when the next
        // is likely, unless a worker does. Otherwise it sleeps until a client wakes it, or
        // 10 ms pass (the stop flag, departed clients and dead nodes are looked at between
        // wake-ups too).
        if last_activity.elapsed() < SPIN_AFTER_ACTIVITY && !shared.spinning.load(Ordering::Relaxed) {
            std::thread::yield_now();
            if last_signal_check.elapsed() > Duration::from_millis(1) {
                last_signal_check = Instant::now();
                if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::ZERO) {
                    break;
                }
            }
        } else {
            let _ = woken.timed_wait(|_| {}, Duration::from_millis(10));
            match node.wait(Duration::ZERO) {
                Ok(()) | Err(NodeWaitFailure::Interrupt) => {}
                Err(NodeWaitFailure::TerminationRequest) => break,
            }
        }
        if stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        if shared.take_requests() > 0 {
            last_activity = Instant::now();
        }
        // Clients that went away: cancel their work, forget their requests. A killed client
        // never says so; removing dead nodes' resources (a few times a second) is what lets
        // its requests show as disconnected.
        if last_cleanup.elapsed() > Duration::from_millis(200) {
            last_cleanup = Instant::now();
            let _ = node.try_cleanup_dead_nodes();
        }
        // The streams are looked at outside the map's lock: a worker holds its stream while it
        // sends (and records) a response.
        let watched: Vec<(u64, Stream, Arc<AtomicBool>)> =
            locked(&shared.in_flight).iter().map(|(k, f)| (*k, f.stream.clone(), f.cancel.clone())).collect();
        let gone: Vec<u64> = watched
            .into_iter()
            .filter(|(_, stream, _)| !locked(stream).is_connected())
            .map(|(key, _, cancel)| {
                cancel.store(true, Ordering::Relaxed);
                key
            })
            .collect();
        if !gone.is_empty() {
            let mut in_flight = locked(&shared.in_flight);
            for key in gone {
                in_flight.remove(&key);
            }
        }
    }

    // Shutting down: close the queue (a request queued from now on is answered UNAVAILABLE),
    // then cancel the work, let the workers finish (they answer their jobs, also the queued
    // ones, cancelled), answer the requests still waiting on the port, and what is left.
    shared.shutting_down.store(true, Ordering::Relaxed);
    locked(&shared.jobs).take();
    for f in locked(&shared.in_flight).values() {
        f.cancel.store(true, Ordering::Relaxed);
    }
    for w in workers {
        let _ = w.join();
    }
    shared.take_requests();
    let left: Vec<InFlight> = locked(&shared.in_flight).drain().map(|(_, f)| f).collect();
    for f in left {
        let last = response(f.request_id, pb::Status::Unavailable, "the daemon is shutting down", true);
        shared.send(&locked(&f.stream), &last);
        locked(&shared.answered).push(f.stream);
    }
    // Give the clients of the last answers a moment to read them (measured: without this, a
    // client could find the daemon gone with its CANCELLED reply unread).
    let answered = std::mem::take(&mut *locked(&shared.answered));
    let lingering = Instant::now();
    while answered.iter().any(|s| locked(s).is_connected()) && lingering.elapsed() < SHUTDOWN_LINGER {
        std::thread::sleep(Duration::from_millis(2));
    }
    summary.requests = shared.requests.load(Ordering::Relaxed);
    let recorder = locked(&shared.recorder).take();
    if let Some(r) = recorder {
        r.finish()?;
    }
    summary.uptime_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// A replan's session, its new goal and its partner's new parameters.
type ReplanTarget = (Arc<Mutex<Session>>, dcm_core::Pose, Option<PartnerParams>, Option<SegmentStart>);

/// What a replan asks for, or why not.
fn check_replan(shared: &Shared, r: &pb::ReplanRequest) -> Result<ReplanTarget, (pb::Status, String)> {
    let invalid = |m: String| (pb::Status::InvalidArgument, m);
    let session = locked(&shared.sessions)
        .get(r.session_id)
        .ok_or_else(|| invalid(format!("replan.session_id: no session {}", r.session_id)))?;
    if !r.at.is_finite() || r.at < 0.0 {
        return Err(invalid(format!("replan.at: must be a time ≥ 0 s, got {}", r.at)));
    }
    let goal = r.goal.as_ref().ok_or_else(|| invalid("replan.goal: missing".into()))?;
    let goal = goal.to_pose("replan.goal").map_err(invalid)?;
    let partner = r.partner.as_ref().map(|p| partner_params(p, "replan.partner")).transpose().map_err(invalid)?;
    // The session is not locked here (a worker may be planning it): the angles' count is
    // checked against its end-effectors by the worker.
    let start = r.start.as_ref().map(replan_start).transpose().map_err(invalid)?;
    Ok((session, goal, partner, start))
}

/// A replan's measured start, checked: a finite pose and velocity, finite contact angles.
fn replan_start(s: &pb::ReplanStart) -> Result<SegmentStart, String> {
    let pose = s.pose.as_ref().ok_or("replan.start.pose: missing")?.to_pose("replan.start.pose")?;
    let v = s.velocity.as_ref().map_or(Ok(dcm_core::Pose::default()), |v| v.to_pose("replan.start.velocity"))?;
    if let Some(bad) = s.contact_angles.iter().find(|a| !a.is_finite()) {
        return Err(format!("replan.start.contact_angles: must be finite, got {bad}"));
    }
    Ok(SegmentStart {
        state: dcm_core::State { pose, velocity: dcm_core::Twist { x: v.x, z: v.z, phi: v.phi } },
        end_effectors: s
            .contact_angles
            .iter()
            .map(|&beta| dcm_core::transcription::EndEffectorStart::Contact { beta })
            .collect(),
    })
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
fn worker(jobs: &Mutex<mpsc::Receiver<Job>>, shared: &Shared) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut finished = None::<Instant>;
    loop {
        // Just after a job, while a core is free and no other worker does it, take requests
        // and look for the next job without sleeping (a wake-up costs tens of µs); then sleep
        // until a job comes.
        let mut job = None;
        if finished.is_some_and(|at| at.elapsed() < SPIN_AFTER_ACTIVITY)
            && shared.busy.load(Ordering::Relaxed) + 1 < cores
            && !shared.spinning.swap(true, Ordering::Relaxed)
        {
            while finished.is_some_and(|at| at.elapsed() < SPIN_AFTER_ACTIVITY) {
                // A panic taking a request (a bug) must not end this worker.
                let taken = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| shared.take_requests()));
                if taken.unwrap_or(0) > 0 {
                    finished = Some(Instant::now());
                }
                // Another worker waiting on the queue gets the next job: stop looking then.
                match jobs.try_lock().map(|rx| rx.try_recv()) {
                    Ok(Ok(j)) => {
                        job = Some(j);
                        break;
                    }
                    Ok(Err(mpsc::TryRecvError::Empty)) => std::thread::yield_now(),
                    _ => break,
                }
            }
            shared.spinning.store(false, Ordering::Relaxed);
        }
        let job = match job {
            Some(job) => job,
            None => match locked(jobs).recv() {
                Ok(job) => job,
                Err(_) => return,
            },
        };
        shared.queued.fetch_sub(1, Ordering::Relaxed);
        shared.busy.fetch_add(1, Ordering::Relaxed);
        let (key, id, session_id, stream) = (job.key, job.request_id, job.session, job.stream.clone());
        let started = Instant::now();
        let (mut reply, scene) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(job, shared)))
            .unwrap_or_else(|_| {
                (response(id, pb::Status::Internal, format!("planning session {session_id} panicked"), true), None)
            });
        if let Some(pb::response::Kind::Plan(p)) = &mut reply.kind {
            p.worker_ms = started.elapsed().as_secs_f64() * 1e3;
        }
        if reply.status == pb::Status::Cancelled as i32 && shared.shutting_down.load(Ordering::Relaxed) {
            reply.message = "the daemon is shutting down".into();
        }
        shared.busy.fetch_sub(1, Ordering::Relaxed);
        // The plan is recorded before its reply, whose recording finishes the chunk: a daemon
        // killed after replying has both in its file.
        if let Some(scene) = &scene {
            let recorded =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| shared.record_plan(session_id, scene)));
            if recorded.is_err() {
                eprintln!("dcm serve: recording the plan of session {session_id} panicked");
            }
        }
        shared.send(&locked(&stream), &reply);
        locked(&shared.in_flight).remove(&key);
        if shared.shutting_down.load(Ordering::Relaxed) {
            locked(&shared.answered).push(stream);
        }
        finished = Some(Instant::now());
    }
}

/// What a final reply leaves for the recording: the plan, its object's outline, and its
/// execution in dcm-sim if one was asked for.
struct Scene {
    plan: Plan,
    outline: Vec<dcm_core::Vec2>,
    simulation: Option<dcm_sim::ExecutionTrace>,
}

/// The final reply of a planned (or replanned) session, with the plan executed in dcm-sim
/// first when `simulate` asks for it.
fn finish(id: u64, session_id: u64, task: &Task, report: PlanReport, simulate: bool) -> (pb::Response, Option<Scene>) {
    let mut reply = response(id, report.status.response_status(), report.headline(), true);
    reply.kind = Some(pb::response::Kind::Plan(pb::PlanReply::of_report(session_id, &report)));
    let Some(plan) = report.plan else { return (reply, None) };
    let mut simulation = None;
    if simulate {
        let executed = crate::verify::verify_trace(task, &plan, &crate::verify::Tolerances::default());
        let execution = match &executed {
            Ok((v, t)) => pb::Execution {
                rmse_x: t.motion.rmse.x,
                rmse_z: t.motion.rmse.z,
                rmse_phi_deg: t.motion.rmse.phi_deg,
                final_position_error: t.motion.final_error.0,
                final_angle_error_deg: t.motion.final_error.1,
                peak_contact_force: t.peak_contact_force,
                planned_peak_contact_force: v.planned_peak_force,
                contact_kept: t.contact_kept,
                force_rmse: t.force_rmse,
                sim_ms: v.sim_ms,
                samples: t.motion.trajectory.len() as u32,
                error: String::new(),
                verified: v.verified,
                verification_reason: v.reason.clone().unwrap_or_default(),
                goal_position_error: v.final_position_error_m,
                goal_angle_error_deg: v.final_angle_error_deg,
            },
            Err(e) => pb::Execution { error: e.clone(), ..Default::default() },
        };
        if let Some(pb::response::Kind::Plan(p)) = &mut reply.kind {
            p.execution = Some(execution);
        }
        simulation = executed.ok().map(|(_, trace)| trace);
    }
    (reply, Some(Scene { plan, outline: task.object.shape.spline().sample(96), simulation }))
}

/// Runs a job, streaming its segments; the final response (and the plan, for the recording).
fn run(job: Job, shared: &Shared) -> (pb::Response, Option<Scene>) {
    let Job { stream, request_id: id, session: session_id, stop, work, .. } = job;
    let segment = |report: &SegmentReport, plan: &Plan| {
        let mut r = response(id, pb::Status::Ok, "", false);
        let segment = pb::Segment { session_id, plan: Some(pb::Plan::from(plan)), ..pb::Segment::from(report) };
        r.kind = Some(pb::response::Kind::Segment(segment));
        shared.send(&locked(&stream), &r);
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
            match plan_with(&task, settings, &mut on_segment) {
                Err(e) => (response(id, pb::Status::InvalidArgument, e.message(FrontEnd::Protocol), true), None),
                Ok(planned) => {
                    let (reply, scene) = finish(id, session_id, &task, planned.report, request.simulate);
                    locked(&shared.sessions).insert(session_id, planned.session);
                    (reply, scene)
                }
            }
        }
        Work::Replan { session, at, goal, partner, start, stream, simulate } => {
            let Ok(mut session) = session.lock() else {
                return (response(id, pb::Status::Internal, format!("session {session_id} is poisoned"), true), None);
            };
            let hands = session.task().agent.end_effectors.len();
            if let Some(s) = start.as_ref().filter(|s| s.end_effectors.len() != hands) {
                let message = format!(
                    "replan.start.contact_angles: needs one per end-effector ({hands}), got {}",
                    s.end_effectors.len()
                );
                return (response(id, pb::Status::InvalidArgument, message, true), None);
            }
            session.set_stop(stop);
            let mut on_segment = |r: &SegmentReport, p: &Plan| {
                if stream {
                    segment(r, p)
                }
            };
            match crate::planning::replan(&mut session, at, goal, partner, start.as_ref(), &mut on_segment) {
                Err(e) => (response(id, pb::Status::InvalidArgument, e.message(FrontEnd::Protocol), true), None),
                Ok(report) => finish(id, session_id, session.task(), report, simulate),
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
    let task = pick_task(&scenario, variant).map_err(|e| e.message(FrontEnd::Protocol))?.clone();
    Ok((task, GridSettings { simultaneous_regrasp: request.simultaneous_regrasp, ..Default::default() }))
}
