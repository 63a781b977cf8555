//! # dcm-server
//!
//! The `dcm` command-line tool. Today it checks scenario files (`dcm scenario check`) and runs
//! benchmarks (`dcm bench nlp`); the
//! planner daemon (iceoryx2), its protocol and MCAP recording come with later issues and will
//! live here too (see `ARCHITECTURE.md`).

pub mod bench;
pub mod cli;
pub mod plot;
pub mod solve;
