//! # dcm-core
//!
//! The models every other dcm crate builds on (SPEC §1): the object boundary as a closed
//! periodic cubic spline in polar form, shapes (circle, rectangle, polygon, boundary samples,
//! URDF collision geometry), objects, agents, partners and tasks, the friction cone in vertex
//! form, the planar partner-aware object dynamics, scenario files and the [`Plan`] type.
//!
//! Geometry, friction cone and dynamics are written once, generic over [`Scalar`], so that the
//! same code runs on `f64` and on the dual numbers of `num-dual` that give exact derivatives to
//! the trajectory optimisation.
//!
//! Conventions: SI units everywhere (m, s, kg, N, rad). The plane of motion is x (horizontal)
//! × z (vertical); the object pose is `[x, z, φ]`; gravity, when on, acts along −z.

pub mod dynamics;
pub mod friction;
pub mod geometry;
pub mod impact;
pub mod model;
pub mod plan;
pub mod rng;
pub mod scalar;
pub mod scenario;
pub mod transcription;

/// The NLP layer (the `dcm-nlp` crate), where the transcriptions' problems are solved.
pub use dcm_nlp as nlp;
pub use dcm_nlp::residual;
pub use dynamics::{AppliedForce, ObjectAcceleration, object_acceleration};
pub use friction::FrictionCone;
pub use geometry::{BoundaryPoint, PolarSpline, Shape, ShapeError, ShapeKind, Vec2};
pub use model::{
    Agent, Carrying, ContactAngle, Corridor, EndEffector, FieldError, Goal, Gravity, ImpactObjective, ImpactTask,
    Object, Partner, PartnerParams, Pose, ReferenceObject, Side, State, Structure, StructureRow, Task, TimeBounds,
    Twist, Workspace,
};
pub use plan::{Plan, PlanError, PlanSample};
pub use scalar::Scalar;
pub use scenario::{Scenario, ScenarioError, ScenarioErrorKind};
