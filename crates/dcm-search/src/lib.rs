//! # dcm-search
//!
//! The outer level of the bilevel planner (SPEC §4–5).
//!
//! - [`StateSpace`]: the discrete state space of one task — object orientation on a grid (30°
//!   by default) × a contact slot per hand (16 by default) — with the feasibility rules
//!   (1)–(5) of SPEC §4 (the quasi-static checks in [`quasistatic`]) and the transition rules
//!   (i)–(ii); movement-length edge costs and the angular-distance heuristic.
//! - [`astar()`]: A* over any [`SearchProblem`], with the graph size and expansions it took.
//! - [`Planner`]: the bilevel loop — the discrete path cut into HOLM segments solved in order,
//!   re-search on deviation, alternative structures on failure, a marked fallback otherwise,
//!   `Infeasible` with the reason when nothing reaches the goal; segments handed out as they
//!   are solved. Two hands land on the face of their slot, off the rounded corners; a landing
//!   the partner turned where the search cannot go on is aimed again at a slot that carries the
//!   object there. A lone pusher on a table (one arm, no partner holding the goal) pushes and
//!   brakes instead: one segment pushes, lets the object glide while the hand flies round, and
//!   lands in front to stop it on the goal.
//! - [`Session`]: replanning from the state at a segment boundary when the goal or the
//!   partner changes; [`plan_with_switches`] replays a scenario's switches.
//!
//! See `docs/search.md`.

pub mod astar;
pub mod bilevel;
pub mod quasistatic;
pub mod session;
pub mod space;
#[cfg(test)]
mod tests;

pub use astar::{SearchLimits, SearchOutcome, SearchProblem, SearchResult, astar};
pub use bilevel::{
    PlanOutcome, PlanStatus, Planner, PlannerError, PlannerSettings, SegmentReport, SegmentStatus, Stop,
};
pub use session::{Replan, Session, holding_forces_at_end, plan_reaches, plan_with_switches};
pub use space::{DiscreteState, GridSettings, SpaceError, StateSpace, Transition};
