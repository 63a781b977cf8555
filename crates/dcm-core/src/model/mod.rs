//! Objects, agents, partners and tasks (SPEC §1), in SI units.
//!
//! A [`Task`] is what every planner in dcm takes. It is usually loaded from a scenario file
//! (see [`crate::scenario`]) but can be built in code; either way [`Task::validate`] is the one
//! place that decides whether it makes sense, and its errors name the offending field with the
//! same dotted path a scenario file uses.

mod agent;
mod object;
mod partner;
mod pose;
mod structure;
mod task;

pub use agent::{Agent, EndEffector, Side, Workspace};
pub use object::{Object, ReferenceObject};
pub use partner::{Partner, PartnerParams};
pub use pose::{Pose, State, Twist};
pub use structure::{Structure, StructureRow};
pub use task::{
    Carrying, ContactAngle, Corridor, FieldError, Goal, Gravity, ImpactObjective, ImpactTask, MAX_KNOTS_PER_PHASE,
    MAX_PHASES, STANDARD_GRAVITY, Task, TimeBounds,
};
