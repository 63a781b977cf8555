//! The 2D backend (rapier2d): the plane of motion is rapier's plane, z along its y axis.

use dcm_core::{Object, Pose, Twist, Vec2};
use rapier2d_f64::prelude::*;

use crate::common::{
    BodyForce, HandCommand, HandState, ObjectWorld, SimError, SimPartner, WorldSetup, convex_outline, wrap_angle,
};

fn vector(x: f64, z: f64) -> Vector {
    Vector::new(x, z)
}

fn planar(v: Vector) -> (f64, f64) {
    (v.x, v.y)
}

fn rotation(phi: f64) -> AngVector {
    phi
}

fn angular(w: f64) -> AngVector {
    w
}

fn angle_of(b: &RigidBody) -> f64 {
    b.rotation().angle()
}

fn planar_angvel(b: &RigidBody) -> f64 {
    b.angvel()
}

fn object_mass(object: &Object, _depth: f64) -> MassProperties {
    MassProperties::new(Vector::ZERO, object.mass, object.inertia)
}

fn plane_locks(b: RigidBodyBuilder) -> RigidBodyBuilder {
    b
}

fn hand_locks(b: RigidBodyBuilder) -> RigidBodyBuilder {
    // The hand turns (its wrist is driven to turn with the object, so a held contact point
    // does not roll over the ball).
    b
}

fn hand_mass(mass: f64, inertia: f64) -> MassProperties {
    MassProperties::new(Vector::ZERO, mass, inertia)
}

fn hold_in_plane(_hand: &RigidBody) -> Vector {
    Vector::ZERO
}

fn object_collider(outline: &[Vec2], _depth: f64) -> Option<ColliderBuilder> {
    let points: Vec<Vector> = outline.iter().map(|p| Vector::new(p.x, p.z)).collect();
    ColliderBuilder::convex_hull(&points)
}

include!("world.rs");
