//! The object as a rapier2d rigid body: mass and inertia from the task's object, gravity along
//! −z, forces applied at points of the body, the partner's spring-damper wrench evaluated on
//! the simulated state. No colliders: playback has no contacts.

use dcm_core::model::PartnerParams;
use dcm_core::{Object, Pose, Twist, Vec2};
use rapier2d_f64::prelude::*;

/// A force on the object: where it acts and its components, both in the object frame (from
/// the centre of mass), so that the force turns with the object as a hand's contact force does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyForce {
    /// Point of application in the object frame (m).
    pub point: Vec2,
    /// Force in the object frame (N).
    pub force: Vec2,
}

/// One rigid object in a rapier2d world, stepped at a fixed rate.
pub struct ObjectSim2d {
    world: PhysicsWorld,
    body: RigidBodyHandle,
    partner: Option<PartnerParams>,
    time: f64,
}

impl ObjectSim2d {
    /// The object at `pose` with velocity `velocity`, gravity `gravity` (m/s², along −z), a
    /// step of `step` seconds and, optionally, the partner's spring-damper.
    pub fn new(
        object: &Object,
        gravity: f64,
        pose: Pose,
        velocity: Twist,
        step: f64,
        partner: Option<PartnerParams>,
    ) -> Self {
        let mut world = PhysicsWorld { gravity: Vector::new(0.0, -gravity), ..Default::default() };
        world.integration_parameters.dt = step;
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(pose.x, pose.z))
            .rotation(pose.phi)
            .linvel(Vector::new(velocity.x, velocity.z))
            .angvel(velocity.phi)
            .additional_mass_properties(MassProperties::new(Vector::ZERO, object.mass, object.inertia))
            .can_sleep(false)
            .build();
        let body = world.bodies.insert(body);
        Self { world, body, partner, time: 0.0 }
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The object's pose.
    pub fn pose(&self) -> Pose {
        let b = &self.world.bodies[self.body];
        let t = b.translation();
        Pose::new(t.x, t.y, b.rotation().angle())
    }

    /// The object's velocity.
    pub fn velocity(&self) -> Twist {
        let b = &self.world.bodies[self.body];
        let v = b.linvel();
        Twist::new(v.x, v.y, b.angvel())
    }

    /// One step with `forces` held constant over it (and the partner's wrench at the state at
    /// the start of the step).
    pub fn step(&mut self, forces: &[BodyForce]) {
        let pose = self.pose();
        let velocity = self.velocity();
        let b = &mut self.world.bodies[self.body];
        b.reset_forces(true);
        b.reset_torques(true);
        let (s, c) = pose.phi.sin_cos();
        for f in forces {
            // The object-frame point, where the simulated body is now.
            let wx = pose.x + c * f.point.x - s * f.point.z;
            let wz = pose.z + s * f.point.x + c * f.point.z;
            let (fx, fz) = (c * f.force.x - s * f.force.z, s * f.force.x + c * f.force.z);
            b.add_force_at_point(Vector::new(fx, fz), Vector::new(wx, wz), true);
        }
        if let Some(partner) = &self.partner {
            let [fx, fz, tau] = partner.wrench(pose.to_array(), velocity.to_array());
            b.add_force(Vector::new(fx, fz), true);
            b.add_torque(tau, true);
        }
        self.world.step();
        self.time += self.world.integration_parameters.dt;
    }
}
