//! The 3D backend (rapier3d): the object extruded along y, the plane of motion x–z with z up,
//! out-of-plane motion locked (y translation, rotations about x and z). The planar angle φ,
//! counter-clockwise from x towards z, is a rotation about −y.

use dcm_core::{Object, Pose, Twist, Vec2};
use rapier3d_f64::prelude::*;

use crate::common::{
    BodyForce, HandCommand, HandState, ObjectWorld, SimError, SimPartner, WorldSetup, convex_outline, wrap_angle,
};

fn vector(x: f64, z: f64) -> Vector {
    Vector::new(x, 0.0, z)
}

fn planar(v: Vector) -> (f64, f64) {
    (v.x, v.z)
}

fn rotation(phi: f64) -> AngVector {
    Vector::new(0.0, -phi, 0.0)
}

fn angular(w: f64) -> AngVector {
    Vector::new(0.0, -w, 0.0)
}

fn angle_of(b: &RigidBody) -> f64 {
    // A rotation about −y by φ is the quaternion (0, −sin φ/2, 0, cos φ/2).
    let q = b.rotation();
    2.0 * (-q.y).atan2(q.w)
}

fn planar_angvel(b: &RigidBody) -> f64 {
    -b.angvel().y
}

fn object_mass(object: &Object, depth: f64) -> MassProperties {
    // About y (out of the plane): the task's inertia. About x and z the rotations are locked,
    // so those moments never act; they are those of the extrusion for a shape whose second
    // moments are equal in x and z (J/2 + m d²/12), positive as rapier needs.
    let side = 0.5 * object.inertia + object.mass * depth * depth / 12.0;
    MassProperties::new(Vector::ZERO, object.mass, Vector::new(side, object.inertia, side))
}

fn plane_locks(b: RigidBodyBuilder) -> RigidBodyBuilder {
    b.enabled_translations(true, false, true).enabled_rotations(false, true, false)
}

fn hand_locks(b: RigidBodyBuilder) -> RigidBodyBuilder {
    // The hand turns about y only (its wrist is driven to turn with the object, so a held
    // contact point does not roll over the ball). Its y translation is not locked: with the
    // y translation and the x and z rotations locked, rapier3d 0.36 applied no friction at
    // the hand's contacts (measured: a squeezed box fell freely), so `hold_in_plane` keeps it
    // in the plane with a stiff spring-damper instead.
    b.enabled_rotations(false, true, false)
}

fn hand_mass(mass: f64, inertia: f64) -> MassProperties {
    MassProperties::new(Vector::ZERO, mass, Vector::new(inertia, inertia, inertia))
}

fn hold_in_plane(hand: &RigidBody) -> Vector {
    let m = hand.mass();
    let (k, d) = (1e4 * m, 2.0 * 1e2 * m);
    Vector::new(0.0, -k * hand.translation().y - d * hand.linvel().y, 0.0)
}

fn object_collider(outline: &[Vec2], depth: f64) -> Option<ColliderBuilder> {
    let h = 0.5 * depth;
    let points: Vec<Vector> =
        outline.iter().flat_map(|p| [Vector::new(p.x, -h, p.z), Vector::new(p.x, h, p.z)]).collect();
    ColliderBuilder::convex_hull(&points)
}

include!("world.rs");
