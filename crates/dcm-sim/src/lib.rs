//! # dcm-sim
//!
//! Physics for plan validation and closed-loop runs (SPEC §1–2), on rapier.
//!
//! Here so far: the object as a rapier2d rigid body ([`ObjectSim2d`]: mass and inertia from
//! the task, gravity, forces at body points, the partner's spring-damper) and feed-forward
//! plan playback ([`playback_2d`]) with RMSE per degree of freedom. To come (issue "dcm-sim:
//! rapier 2D/3D simulation"): the 3D backend, execution with impedance-controlled hands and
//! real contacts, the simulated partner with noise and switches, `dcm sim`.

mod object2d;
mod playback;
#[cfg(test)]
mod tests;

pub use object2d::{BodyForce, ObjectSim2d};
pub use playback::{PlaybackSettings, PlaybackTrace, Rmse, SimError, playback_2d};
