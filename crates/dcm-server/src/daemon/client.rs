//! A client of the planner daemon: one iceoryx2 node and client port, requests sent as encoded
//! [`pb::Request`]s, each answered by a stream of [`pb::Response`]s ending with one flagged
//! `last`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::client::Client as ClientPort;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use prost::Message;

use super::protocol::{PROTOCOL_VERSION, pb};

/// Why a request got no answer.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No daemon serves the service.
    #[error("no daemon serves `{0}` (start one with `dcm serve`)")]
    NoDaemon(String),
    /// The daemon went away before the last response.
    #[error("the daemon went away before answering request {0}")]
    Disconnected(u64),
    /// No last response within the client's own timeout.
    #[error("no answer to request {0} within {1:.1} s")]
    Timeout(u64, f64),
    /// A response that does not decode.
    #[error("a response does not decode: {0}")]
    Decode(String),
    /// A response for another request.
    #[error("request {0} got a response for request {1}")]
    Mismatch(u64, u64),
    /// SIGINT or SIGTERM while waiting.
    #[error("interrupted")]
    Interrupted,
    /// iceoryx2 refused.
    #[error("iceoryx2: {0}")]
    Ipc(String),
}

/// How long a client keeps looking for responses without sleeping, after its request and after
/// each response.
const SPIN_AFTER_RESPONSE: Duration = Duration::from_millis(1);

/// A connection to a daemon's service.
pub struct Client {
    service: String,
    node: Node<ipc_threadsafe::Service>,
    port: ClientPort<ipc_threadsafe::Service, [u8], (), [u8], ()>,
    /// Wakes the daemon after a request is sent.
    request_sent: Notifier<ipc_threadsafe::Service>,
    /// Woken when the daemon has sent responses (to any client: each looks at its own).
    responses: Listener<ipc_threadsafe::Service>,
    next_id: AtomicU64,
    /// How long to wait for a request's last response.
    pub timeout: Duration,
}

impl Client {
    /// Opens the service `service` (it must exist: a daemon, or one that was there, made it);
    /// SIGINT and SIGTERM end a wait with [`ClientError::Interrupted`].
    pub fn connect(service: &str) -> Result<Self, ClientError> {
        Self::connect_with(service, SignalHandlingMode::HandleTerminationRequests)
    }

    /// [`Client::connect`], with `signals` saying whether iceoryx2 takes SIGINT and SIGTERM
    /// (`Disabled` in a host that handles them itself, as Python does).
    pub fn connect_with(service: &str, signals: SignalHandlingMode) -> Result<Self, ClientError> {
        set_log_level(LogLevel::Error);
        let ipc = |what: &'static str| move |e: &dyn std::fmt::Debug| ClientError::Ipc(format!("{what}: {e:?}"));
        let node = NodeBuilder::new()
            .signal_handling_mode(signals)
            .name(&"dcm-client".try_into().map_err(|e| ipc("node name")(&e))?)
            .create::<ipc_threadsafe::Service>()
            .map_err(|e| ipc("node")(&e))?;
        let name: ServiceName =
            service.try_into().map_err(|e| ClientError::Ipc(format!("`{service}` is not a service name: {e:?}")))?;
        let opened = node.service_builder(&name).request_response::<[u8], [u8]>().open();
        let service_port = opened.map_err(|_| ClientError::NoDaemon(service.to_string()))?;
        let port = service_port
            .client_builder()
            .initial_max_slice_len(16 * 1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ipc("client port")(&e))?;
        let events = |name: String| -> Result<_, ClientError> {
            let name: ServiceName =
                name.as_str().try_into().map_err(|e| ClientError::Ipc(format!("`{name}`: {e:?}")))?;
            node.service_builder(&name).event().open().map_err(|_| ClientError::NoDaemon(service.to_string()))
        };
        let request_sent = events(super::daemon_events(service))?
            .notifier_builder()
            .create()
            .map_err(|e| ipc("notifier (more clients than the daemon admits?)")(&e))?;
        let responses = events(super::client_events(service))?
            .listener_builder()
            .create()
            .map_err(|e| ipc("listener (more clients than the daemon admits?)")(&e))?;
        // Request ids unique across this process's clients.
        let seed = u64::from(std::process::id()) << 32;
        let client = Self {
            service: service.to_string(),
            node,
            port,
            request_sent,
            responses,
            next_id: AtomicU64::new(seed + 1),
            timeout: Duration::from_secs(600),
        };
        client.handshake()?;
        Ok(client)
    }

    /// A Health round trip before the first real request. The first response to a new client
    /// can be lost when it takes over the slot of a client that was killed (measured: about one
    /// time in ten right after a kill; iceoryx2 0.10): the request arrives, its response does
    /// not, and the stream ends. Health is harmless to repeat, so it absorbs that here.
    fn handshake(&self) -> Result<(), ClientError> {
        let mut tries = 0;
        loop {
            tries += 1;
            match self.health() {
                Ok(_) => return Ok(()),
                Err(ClientError::Disconnected(_)) if tries < 5 => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Sends `kind` and calls `on_response` with every response of its stream: the last one.
    pub fn call(
        &self,
        kind: pb::request::Kind,
        on_response: &mut dyn FnMut(&pb::Response),
    ) -> Result<pb::Response, ClientError> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let request = pb::Request { version: PROTOCOL_VERSION, request_id: id, kind: Some(kind) };
        let last = self.call_raw(id, &request.encode_to_vec(), on_response)?;
        if last.request_id != id {
            return Err(ClientError::Mismatch(id, last.request_id));
        }
        Ok(last)
    }

    /// Sends `bytes` as they are (for tests and fuzzing: anything, well-formed or not) and waits
    /// for the stream's last response; `id` is only for messages.
    pub fn call_raw(
        &self,
        id: u64,
        bytes: &[u8],
        on_response: &mut dyn FnMut(&pb::Response),
    ) -> Result<pb::Response, ClientError> {
        let slot = self.port.loan_slice_uninit(bytes.len()).map_err(|e| ClientError::Ipc(format!("loan: {e:?}")))?;
        let pending = slot.write_from_slice(bytes).send().map_err(|e| ClientError::Ipc(format!("send: {e:?}")))?;
        let _ = self.request_sent.notify();
        let started = Instant::now();
        let mut last_heard = Instant::now();
        loop {
            match pending.receive() {
                Ok(Some(r)) => {
                    last_heard = Instant::now();
                    let response = pb::Response::decode(r.payload()).map_err(|e| ClientError::Decode(e.to_string()))?;
                    // A response for another request (iceoryx2 may hand this client the stream
                    // of a killed client's request whose slot it took over) is not ours; 0 is
                    // the daemon's id for a request it could not read.
                    if response.request_id != id && response.request_id != 0 {
                        continue;
                    }
                    on_response(&response);
                    if response.last {
                        return Ok(response);
                    }
                    continue;
                }
                Ok(None) => {}
                Err(e) => return Err(ClientError::Ipc(format!("receive: {e:?}"))),
            }
            if !pending.is_connected() {
                // The daemon may have sent its last responses just before letting go.
                if pending.has_response() {
                    continue;
                }
                return Err(if pending.number_of_server_connections() == 0 {
                    ClientError::NoDaemon(self.service.clone())
                } else {
                    ClientError::Disconnected(id)
                });
            }
            if started.elapsed() > self.timeout {
                return Err(ClientError::Timeout(id, self.timeout.as_secs_f64()));
            }
            // For a moment after the request and after each response, look again at once (a
            // fast answer, or the reply that follows a plan's last segment, is seen without a
            // wake-up, which costs tens of µs); then sleep until the daemon says it sent
            // responses (the timeout only bounds how late a daemon that went away, or SIGINT,
            // is noticed).
            if last_heard.elapsed() < SPIN_AFTER_RESPONSE {
                std::thread::yield_now();
                continue;
            }
            let _ = self.responses.timed_wait(|_| {}, Duration::from_millis(10));
            match self.node.wait(Duration::ZERO) {
                Ok(()) | Err(NodeWaitFailure::Interrupt) => {}
                Err(NodeWaitFailure::TerminationRequest) => return Err(ClientError::Interrupted),
            }
        }
    }

    /// `Health`.
    pub fn health(&self) -> Result<pb::Response, ClientError> {
        self.call(pb::request::Kind::Health(pb::HealthRequest {}), &mut |_| {})
    }
}
