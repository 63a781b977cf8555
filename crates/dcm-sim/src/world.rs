// The simulated world of one object (and, for execution, the hands), written once for both
// backends: `d2` and `d3` include this file after defining the dimension's glue (`vector`,
// `planar`, `rotation`, `angle_of`, `angular`, `planar_angvel`, `object_mass`, `plane_locks`,
// `hand_locks`, `hold_in_plane`, `object_collider`), as rapier and parry compile one source for 2D and 3D.

/// One rigid object (and optional impedance-driven hands) in a rapier world, stepped at a
/// fixed rate.
pub struct World {
    world: PhysicsWorld,
    object: RigidBodyHandle,
    hands: Vec<RigidBodyHandle>,
    // Per hand: its angle unwrapped across steps and rapier's last.
    hand_angles: Vec<(f64, f64)>,
    partner: Option<SimPartner>,
    time: f64,
    // φ unwrapped across steps (rapier reports the angle modulo a turn).
    phi: f64,
    last_angle: f64,
}

impl World {
    /// The world of `setup`: the object at its start; with hands, colliders on the object and
    /// the hands with friction μ between them.
    pub fn new(setup: &WorldSetup) -> Result<Self, SimError> {
        setup.validate()?;
        let mut world = PhysicsWorld { gravity: vector(0.0, -setup.gravity), ..Default::default() };
        world.integration_parameters.dt = setup.step;
        // rapier's lengths are scaled for metre-sized games (5 mm of penetration allowed, 2 cm of
        // contact prediction); hands holding an object need a tenth of that, or the contact
        // chatters at the step rate and the measured force swings between 0 and twice its mean.
        world.integration_parameters.length_unit = 0.1;
        // Recycled contacts keep their lever arms frozen between full updates; under a hand
        // that turns with the object that made the contact force alternate between steps.
        world.integration_parameters.contact_recycling = false;
        let (p, v) = (setup.start.pose, setup.start.velocity);
        let body = plane_locks(RigidBodyBuilder::dynamic())
            .translation(vector(p.x, p.z))
            .rotation(rotation(p.phi))
            .linvel(vector(v.x, v.z))
            .angvel(angular(v.phi))
            .additional_mass_properties(object_mass(&setup.object, setup.depth))
            .can_sleep(false)
            .build();
        let object = world.bodies.insert(body);
        let mut hands = Vec::with_capacity(setup.hands.len());
        if !setup.hands.is_empty() {
            let outline = convex_outline(&setup.object)?.outline;
            let collider = object_collider(&outline, setup.depth)
                .ok_or_else(|| SimError::Setting { field: "object", problem: "no collider from its outline".into() })?
                .density(0.0)
                .friction(setup.object.friction)
                .friction_combine_rule(CoefficientCombineRule::Average)
                .restitution(0.0);
            world.insert_collider(collider, Some(object));
            for hand in &setup.hands {
                let body = hand_locks(RigidBodyBuilder::dynamic())
                    .translation(vector(hand.start.x, hand.start.z))
                    .gravity_scale(0.0)
                    .can_sleep(false)
                    .build();
                let collider = ColliderBuilder::ball(hand.radius)
                    .mass_properties(hand_mass(hand.mass, hand.inertia))
                    .friction(setup.object.friction)
                    .friction_combine_rule(CoefficientCombineRule::Average)
                    .restitution(0.0);
                let (handle, _) = world.insert(body, collider);
                hands.push(handle);
            }
        }
        let hand_angles = vec![(0.0, 0.0); hands.len()];
        Ok(Self {
            world,
            object,
            hands,
            hand_angles,
            partner: setup.partner.clone(),
            time: setup.start_time,
            phi: p.phi,
            last_angle: p.phi,
        })
    }

    fn object_body(&self) -> &RigidBody {
        &self.world.bodies[self.object]
    }
}

impl ObjectWorld for World {
    fn time(&self) -> f64 {
        self.time
    }

    fn pose(&self) -> Pose {
        let (x, z) = planar(self.object_body().translation());
        Pose::new(x, z, self.phi)
    }

    fn velocity(&self) -> Twist {
        let b = self.object_body();
        let (x, z) = planar(b.linvel());
        Twist::new(x, z, planar_angvel(b))
    }

    fn hand(&self, i: usize) -> HandState {
        let b = &self.world.bodies[self.hands[i]];
        let ((x, z), (vx, vz)) = (planar(b.translation()), planar(b.linvel()));
        HandState {
            position: Vec2::new(x, z),
            velocity: Vec2::new(vx, vz),
            angle: self.hand_angles[i].0,
            angular_velocity: planar_angvel(b),
        }
    }

    fn hand_count(&self) -> usize {
        self.hands.len()
    }

    fn step(&mut self, forces: &[BodyForce], hand_commands: &[HandCommand]) -> Vec<Vec2> {
        let pose = self.pose();
        let velocity = self.velocity();
        let dt = self.world.integration_parameters.dt;
        {
            let b = &mut self.world.bodies[self.object];
            b.reset_forces(true);
            b.reset_torques(true);
            let (s, c) = pose.phi.sin_cos();
            for f in forces {
                // The object-frame point and force, where the simulated body is now.
                let wx = pose.x + c * f.point.x - s * f.point.z;
                let wz = pose.z + s * f.point.x + c * f.point.z;
                let (fx, fz) = (c * f.force.x - s * f.force.z, s * f.force.x + c * f.force.z);
                b.add_force_at_point(vector(fx, fz), vector(wx, wz), true);
            }
            if let Some(partner) = &mut self.partner {
                let [fx, fz, tau] = partner.wrench(self.time, pose, velocity);
                b.add_force(vector(fx, fz), true);
                b.add_torque(angular(tau), true);
            }
        }
        let mut before = Vec::with_capacity(self.hands.len());
        for (i, &h) in self.hands.iter().enumerate() {
            let b = &mut self.world.bodies[h];
            b.reset_forces(true);
            b.reset_torques(true);
            let command = hand_commands.get(i).copied().unwrap_or_default();
            let f = command.force;
            let hold = hold_in_plane(b);
            b.add_force(vector(f.x, f.z) + hold, true);
            b.add_torque(angular(command.torque), true);
            before.push((planar(b.linvel()), f, b.mass()));
        }
        self.world.step();
        self.time += dt;
        let angle = angle_of(self.object_body());
        self.phi += wrap_angle(angle - self.last_angle);
        self.last_angle = angle;
        for (h, (unwrapped, last)) in self.hands.iter().zip(&mut self.hand_angles) {
            let angle = angle_of(&self.world.bodies[*h]);
            *unwrapped += wrap_angle(angle - *last);
            *last = angle;
        }
        // A hand feels only its commanded force and the contact impulses (no gravity), so the
        // contact impulse rapier's solver gave it is its momentum change less the command; the
        // object receives the opposite.
        self.hands
            .iter()
            .zip(before)
            .map(|(&h, ((vx0, vz0), f, m))| {
                let (vx, vz) = planar(self.world.bodies[h].linvel());
                Vec2::new(f.x - m * (vx - vx0) / dt, f.z - m * (vz - vz0) / dt)
            })
            .collect()
    }
}
