//! # dcm-sim
//!
//! Physics for plan validation and closed-loop runs (SPEC §1–2): rapier2d/rapier3d worlds,
//! feed-forward plan playback, impedance-controlled end-effectors and simulated partners.
//!
//! Not implemented yet: this crate is a workspace member so that the dependency arrows of
//! `ARCHITECTURE.md` hold from the start; its work is tracked in the issue
//! "dcm-sim: rapier 2D/3D simulation for plan validation and closed-loop runs".
