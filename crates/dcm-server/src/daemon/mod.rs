//! The planner daemon (`dcm serve`) and its client (`dcm request`), talking the protocol of
//! `proto/dcm/planner/v1/planner.proto` over an iceoryx2 request-response service (default
//! `dcm/planner`) in shared memory. Each request is one encoded [`pb::Request`] in a `[u8]`
//! slice; the daemon answers with a stream of encoded [`pb::Response`]s, the last one flagged
//! `last` (a plan's segments stream in as they are solved, then the plan).
//!
//! The daemon's main thread owns the iceoryx2 ports: it decodes requests, answers `Health` and
//! `Cancel` itself, and hands `Plan` and `Replan` to a pool of worker threads, so a long plan
//! blocks neither health checks nor other clients. See `docs/daemon.md`.
//!
//! Nobody polls: two iceoryx2 event services next to the request-response one wake the side
//! that has something to read. A client notifies [`daemon_events`] after sending a request (so
//! do the daemon's workers when a segment or reply is ready), and the daemon notifies
//! [`client_events`] after sending responses; each side sleeps in its listener until then.

pub mod client;
pub mod protocol;
pub mod server;
pub mod vocabulary;

pub use client::{Client, ClientError};
/// Whether iceoryx2 takes SIGINT and SIGTERM in a client ([`Client::connect_with`]).
pub use iceoryx2::prelude::SignalHandlingMode;
pub use protocol::{DEFAULT_SERVICE, PROTOCOL_VERSION, pb};
pub use server::{InProcess, ServeError, ServeOptions, ServeSummary, serve};

/// The event service that wakes the daemon of `service` (requests sent, work done).
pub fn daemon_events(service: &str) -> String {
    format!("{service}/events/daemon")
}

/// The event service that wakes the clients of `service` (responses sent).
pub fn client_events(service: &str) -> String {
    format!("{service}/events/clients")
}
