//! # dcm-server
//!
//! The `dcm` command-line tool: the bilevel planner (`dcm plan`), the hybrid TO for a fixed
//! structure (`dcm solve`), simulation of plans (`dcm sim`), scenario checks (`dcm scenario
//! check`), benchmarks (`dcm bench nlp|holm|scaling|accuracy|bilevel|execution|…`), verified
//! plans (a plan executed in dcm-sim and held to tolerances: [`verify`], `dcm plan --verify`),
//! and the planner daemon on iceoryx2 (`dcm serve`) with its client (`dcm request`): see
//! [`daemon`].

pub mod bench;
pub mod cli;
pub mod daemon;
pub mod demo;
pub mod planning;
pub mod plot;
pub mod record;
pub mod request;
pub mod sim;
pub mod solve;
pub mod verify;
