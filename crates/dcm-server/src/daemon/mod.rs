//! The planner daemon (`dcm serve`) and its client (`dcm request`), talking the protocol of
//! `proto/dcm/planner/v1/planner.proto` over an iceoryx2 request-response service (default
//! `dcm/planner`) in shared memory. Each request is one encoded [`pb::Request`] in a `[u8]`
//! slice; the daemon answers with a stream of encoded [`pb::Response`]s, the last one flagged
//! `last` (a plan's segments stream in as they are solved, then the plan).
//!
//! The daemon's main thread owns the iceoryx2 ports: it decodes requests, answers `Health` and
//! `Cancel` itself, and hands `Plan` and `Replan` to a pool of worker threads, so a long plan
//! blocks neither health checks nor other clients. See `docs/daemon.md`.

pub mod client;
pub mod protocol;
pub mod server;

pub use client::{Client, ClientError};
pub use protocol::{DEFAULT_SERVICE, PROTOCOL_VERSION, pb};
pub use server::{InProcess, ServeError, ServeOptions, ServeSummary, serve};
