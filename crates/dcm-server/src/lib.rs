//! # dcm-server
//!
//! The `dcm` command-line tool: the bilevel planner (`dcm plan`), the hybrid TO for a fixed
//! structure (`dcm solve`), simulation of plans (`dcm sim`), scenario checks (`dcm scenario
//! check`) and benchmarks (`dcm bench nlp|holm|scaling|accuracy|bilevel`). The planner daemon
//! (iceoryx2), its protocol and MCAP recording come with later issues and will live here too
//! (see `ARCHITECTURE.md`).

pub mod bench;
pub mod cli;
pub mod planning;
pub mod plot;
pub mod sim;
pub mod solve;
