//! # dcm-server
//!
//! dcm's application layer and its service: what every user-facing front end calls (the `dcm`
//! binary in dcm-cli, the Python wheel in dcm-py, the benches in dcm-bench).
//!
//! - [`planning`]: the bilevel planner on a scenario's task (`dcm plan`), its replanning
//!   session and the one summary of a plan.
//! - [`solve`]: the hybrid TO for a fixed structure (`dcm solve`).
//! - [`sim`] and [`verify`]: a plan simulated in dcm-sim, by playback or executed and held to
//!   tolerances (`dcm sim`, `dcm plan --verify`).
//! - [`daemon`]: the planner daemon on iceoryx2 (`dcm serve`), its protocol and client;
//!   [`request`] is the client's side of `dcm request`.
//! - [`record`]: MCAP recording of requests, plans and simulations, and its inspection.
//!
//! It parses no arguments, draws no plots and runs no benchmarks: those live in dcm-cli and
//! dcm-bench, above it.

pub mod daemon;
pub mod planning;
pub mod record;
pub mod request;
pub mod sim;
pub mod solve;
pub mod verify;
