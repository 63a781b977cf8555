//! # dcm-search
//!
//! The outer level of the bilevel planner (SPEC §4–5): the discrete state space of object
//! orientation × contact slots, A* over it, the bilevel loop that hands transitions to the
//! HOLM primitives of `dcm-core`, and replanning sessions.
//!
//! Not implemented yet: this crate is a workspace member so that the dependency arrows of
//! `ARCHITECTURE.md` hold from the start; its work is tracked in the issue
//! "dcm-search: A*, bilevel planner, alternative structures, online replanning".
