//! # dcm-server
//!
//! The `dcm` command-line tool. Today it checks scenario files (`dcm scenario check`); the
//! planner daemon (iceoryx2), its protocol and MCAP recording come with later issues and will
//! live here too (see `ARCHITECTURE.md`).

pub mod cli;
