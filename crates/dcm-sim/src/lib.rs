//! # dcm-sim
//!
//! Physics for plan validation and closed-loop runs (SPEC §1–2), on rapier, in 2D (rapier2d)
//! and 3D (rapier3d: the object extruded, out-of-plane motion locked) from one source
//! (`world.rs`, included by [`d2`] and [`d3`]).
//!
//! - [`playback`]: the plan's forces applied feed-forward at the planned contact points; the
//!   simulated trajectory and the RMSE per degree of freedom against the plan.
//! - [`execute`]: hands as rapier bodies tracking the planned end-effector motion through an
//!   impedance controller (constant or scheduled K(t), D(t), or the plan's own), real
//!   contacts with friction μ, contact forces measured from the solver's impulses; the
//!   object's own impedance ([`ObjectImpedance`]) corrects its measured error through the hands
//!   that hold it, each inside its friction cone (a QP per step, on Clarabel).
//! - [`run_closed_loop`]: the step-wise closed loop — a [`HandController`] called every step
//!   with the [`Sensors`] (the object's measured pose and velocity, its own hands, its contact
//!   forces), returning the hands' commands, in a world that [`Disturbances`] make differ from
//!   the controller's model (mass, inertia, friction and partner errors, pushes, sensor noise)
//!   without telling it. [`execute`] is the [`PlanTracker`] in it, undisturbed.
//! - [`comply`]: pure compliance control, a hand held still under a constant impedance that
//!   the object runs into (the baseline of the impact comparison, SPEC §6).
//! - [`SimPartner`]: SPEC §1's spring-damper partner with switches of goal or gains and
//!   optional noise.
//!
//! Every entry point refuses a broken plan, a plan for another object and settings out of
//! range with a [`SimError`] naming the field.

mod closed_loop;
mod common;
mod comply;
pub mod d2;
pub mod d3;
mod execute;
mod grip;
mod playback;
#[cfg(test)]
mod tests;

pub use closed_loop::{Disturbances, HandController, Push, SensorNoise, Sensors, run_closed_loop};
pub use common::{
    Backend, BodyForce, ColliderOutline, HandCommand, HandSetup, HandState, MAX_COLLIDER_DEVIATION, ObjectWorld,
    PartnerNoise, SimError, SimPartner, WorldSetup, convex_outline, wrap_angle,
};
pub use comply::{Compliance, ComplianceTrace, comply};
pub use execute::{
    ContactSample, ExecuteSettings, ExecutionTrace, ObjectImpedance, PlanTracker, Profile, Touch, execute,
};
pub use playback::{PlaybackSettings, PlaybackTrace, Rmse, playback};
