//! # dcm-server
//!
//! dcm's application layer and its service: what every user-facing front end calls (the `dcm`
//! binary in dcm-cli, the Python wheel in dcm-py, the benches in dcm-bench).
//!
//! - [`planning`]: the bilevel planner on a task (`dcm plan`, `dcm.plan`, the daemon), its
//!   replanning session, and [`report`]: the one [`PlanReport`] of a plan, whoever made it.
//! - [`error`]: [`AppError`], typed so that each front end names an option its own way
//!   (`--max-iterations`, `max_iterations`, `plan.variant`).
//! - [`solve`]: the hybrid TO for a fixed structure (`dcm solve`).
//! - [`sim`] and [`verify`]: a plan simulated in dcm-sim, by playback or executed and held to
//!   tolerances (`dcm sim`, `dcm plan --verify`).
//! - [`daemon`]: the planner daemon on iceoryx2 (`dcm serve`), its protocol and client;
//!   [`request`] is the client's side of `dcm request`.
//! - [`record`]: MCAP recording of requests, plans and simulations, and its inspection.
//!
//! It parses no arguments, draws no plots and runs no benchmarks: those live in dcm-cli and
//! dcm-bench, above it.

pub mod control;
pub mod daemon;
pub mod error;
pub mod planning;
pub mod record;
pub mod report;
pub mod request;
pub mod sim;
pub mod solve;
pub mod verify;

pub use error::{AppError, Field, FrontEnd};
pub use report::{MadeBy, Outcome, PlanReport};
