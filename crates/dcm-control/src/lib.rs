//! dcm-control: what runs on the robot's side at control rate.
//!
//! [`Mpc`] is the hybrid model-predictive controller over a plan's segments: at every tick it
//! re-solves the segment in execution from the measured state — the contact schedule the
//! planner chose fixed, the phase durations, forces and contact angles free — warm-started from
//! its last solution shifted in time, with a fixed small number of SQP iterations on QPs kept
//! and updated in place (real-time iteration). Its [`Mpc::reference`] is what the hands track
//! until the next tick. Given a plan's runs of segments
//! (`dcm_core::transcription::solved_runs`), its window runs on across the planner's segment
//! boundaries instead of shrinking at the end of each. It reports a plan it finds lost (the
//! measured object too far off the plan's path, or its ticks failing in a row); asking the
//! planner for another is the application layer's part (dcm-server's `control::Replanner`).
//! See `docs/mpc.md`.
//!
//! [`PartnerEstimator`] estimates the partner's intention online — their stiffness, damping
//! and goal per degree of freedom, with what the data identify — from the measured object and
//! the hands' force sensors alone, and raises a change when the partner changes their mind
//! (docs/estimate.md).

pub mod estimate;
mod mpc;
#[cfg(test)]
mod tests;

pub use estimate::{EstimatorSettings, PartnerEstimate, PartnerEstimator, PartnerSample};
pub use mpc::{Mpc, MpcError, MpcSettings, MpcStats, StageSummary, TickReport, TickStatus};
