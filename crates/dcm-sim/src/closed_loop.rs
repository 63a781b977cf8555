//! The step-wise closed loop: the robot's controller called every step with what its sensors
//! read, returning its hands' commands, in a world whose object, partner and sensors may differ
//! from what the controller believes (model errors and disturbances it is not told of).

use dcm_core::rng::SplitMix64;
use dcm_core::{Object, Plan, State, Vec2};

use crate::common::{BodyForce, HandCommand, HandSetup, HandState, SimError, SimPartner, WorldSetup, gaussian};
use crate::execute::{ContactSample, ExecuteSettings, ExecutionTrace, Touch, hand_target};
use crate::playback::{Recorder, admit};

/// What the robot's controller reads at the start of a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensors {
    /// Time (s).
    pub t: f64,
    /// The object's pose and velocity as measured (with the sensors' noise on the pose; the
    /// velocity as a tracker's filter gives it, without noise).
    pub object: State,
    /// The robot's own hands (proprioception, exact).
    pub hands: Vec<HandState>,
    /// Per hand, the contact force it exerted on the object over the last step (world frame,
    /// N), as its force sensor reads it (with noise); zero before the first step.
    pub contact_forces: Vec<Vec2>,
}

/// The robot's side of a closed loop.
pub trait HandController {
    /// The hands' commands for the step from `sensors.t` (one per hand, world frame).
    fn command(&mut self, sensors: &Sensors) -> Result<Vec<HandCommand>, SimError>;

    /// When what the controller executes ends (s), if it is no longer the plan it was given: a
    /// controller that replanned. The loop then runs on to it, and the settling after it (at
    /// most [`MAX_EXTENSION`] past the plan's end).
    fn end(&self) -> Option<f64> {
        None
    }
}

/// How far a controller's [`HandController::end`] may take a closed loop past its plan's end (s).
pub const MAX_EXTENSION: f64 = 600.0;

/// A push on the object at its centre of mass, in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Push {
    /// The force (N, world frame).
    pub force: Vec2,
    /// When it starts (s, the plan's time).
    pub start: f64,
    /// How long it lasts (s).
    pub duration: f64,
}

/// Noise on what the robot's sensors read: Gaussian, independent per step and component,
/// from a seeded generator.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SensorNoise {
    /// On each component of each hand's contact force (N).
    pub force_std: f64,
    /// On the object's measured x and z (m).
    pub position_std: f64,
    /// On the object's measured orientation (rad).
    pub angle_std: f64,
    /// Seed.
    pub seed: u64,
}

/// How the simulated world differs from the controller's model, and what else happens to it.
/// The default: nothing (the world is the model).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Disturbances {
    /// The simulated object's mass over the model's, less one (0.3: 30 % heavier); the inertia
    /// scales with it (the same shape, denser).
    pub mass_error: f64,
    /// The simulated inertia over what `mass_error` makes it, less one.
    pub inertia_error: f64,
    /// The simulated friction coefficient over the model's, less one (−0.2: 20 % more slippery).
    pub friction_error: f64,
    /// The simulated partner's stiffness and damping over the model's, less one.
    pub partner_error: f64,
    /// Pushes on the object.
    pub pushes: Vec<Push>,
    /// Noise on the sensors' readings.
    pub sensor_noise: Option<SensorNoise>,
}

impl Disturbances {
    /// Whether the world is the model: no error, push or noise.
    pub fn is_none(&self) -> bool {
        *self == Disturbances::default()
    }

    /// Refuses a disturbance that is not one, by name.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field, problem: String| Err(SimError::Setting { field, problem });
        for (field, value) in [
            ("disturbances.mass_error", self.mass_error),
            ("disturbances.inertia_error", self.inertia_error),
            ("disturbances.friction_error", self.friction_error),
            ("disturbances.partner_error", self.partner_error),
        ] {
            if !(value.is_finite() && value > -1.0) {
                return bad(field, format!("must be a finite ratio above −1 (−1 would be none at all), got {value}"));
            }
        }
        for push in &self.pushes {
            if !(push.force.is_finite() && push.start.is_finite()) {
                return bad("disturbances.pushes", format!("force and start must be finite, got {push:?}"));
            }
            if !(push.duration > 0.0 && push.duration.is_finite()) {
                return bad(
                    "disturbances.pushes.duration",
                    format!("must be a positive time (s), got {}", push.duration),
                );
            }
        }
        if let Some(n) = self.sensor_noise {
            for (field, value) in [
                ("disturbances.sensor_noise.force_std", n.force_std),
                ("disturbances.sensor_noise.position_std", n.position_std),
                ("disturbances.sensor_noise.angle_std", n.angle_std),
            ] {
                if !(value.is_finite() && value >= 0.0) {
                    return bad(field, format!("must be a standard deviation ≥ 0, got {value}"));
                }
            }
        }
        Ok(())
    }

    /// The object as simulated, for the model `object`.
    pub fn object(&self, object: &Object) -> Object {
        let mass = 1.0 + self.mass_error;
        Object {
            mass: object.mass * mass,
            inertia: object.inertia * mass * (1.0 + self.inertia_error),
            friction: object.friction * (1.0 + self.friction_error),
            ..object.clone()
        }
    }

    /// The partner as simulated, for the model `partner`.
    pub fn partner(&self, mut partner: SimPartner) -> SimPartner {
        let scale = 1.0 + self.partner_error;
        let params =
            std::iter::once(&mut partner.partner.initial).chain(partner.partner.switches.iter_mut().map(|(_, p)| p));
        for p in params {
            p.stiffness.iter_mut().chain(p.damping.iter_mut()).for_each(|g| *g *= scale);
        }
        partner
    }

    /// The pushes acting at `t`, as forces on the object at `phi`.
    fn forces_at(&self, t: f64, phi: f64) -> Vec<BodyForce> {
        self.pushes
            .iter()
            .filter(|p| p.start <= t && t < p.start + p.duration)
            .map(|p| BodyForce { point: Vec2::default(), force: p.force.rotated(-phi) })
            .collect()
    }
}

/// The sensors' noise, drawn in a fixed order so that a seed gives one run.
struct Noise {
    spec: SensorNoise,
    rng: SplitMix64,
}

impl Noise {
    fn read(&mut self, sensors: &mut Sensors) {
        let n = self.spec;
        let pose = &mut sensors.object.pose;
        pose.x += n.position_std * gaussian(&mut self.rng);
        pose.z += n.position_std * gaussian(&mut self.rng);
        pose.phi += n.angle_std * gaussian(&mut self.rng);
        for f in &mut sensors.contact_forces {
            *f = *f + Vec2::new(n.force_std * gaussian(&mut self.rng), n.force_std * gaussian(&mut self.rng));
        }
    }
}

/// Executes `plan` in closed loop: every step `controller` reads the [`Sensors`] and commands
/// the hands, in a world made from `object` (the controller's model, which the plan is for) and
/// `partner` as `disturbances` change them, with its pushes and sensor noise. The hands start
/// where the plan has them, the object where the plan starts it; `settings` give the step, the
/// backend, the hands, the recording and the figures' thresholds. The trace is the truth's,
/// against the plan.
pub fn run_closed_loop(
    plan: &Plan,
    object: &Object,
    gravity: f64,
    partner: Option<SimPartner>,
    settings: &ExecuteSettings,
    controller: &mut dyn HandController,
    disturbances: &Disturbances,
) -> Result<ExecutionTrace, SimError> {
    let (t0, t_end) = admit(plan, object)?;
    settings.validate()?;
    disturbances.validate()?;
    let at = |t: f64| plan.at(t.clamp(t0, t_end)).map_err(|e| SimError::Plan(e.to_string()));
    let first = at(t0)?;
    let k = plan.end_effectors.len();
    let setup = WorldSetup {
        object: disturbances.object(object),
        gravity,
        start: State { pose: first.pose, velocity: first.velocity },
        start_time: t0,
        step: settings.step,
        partner: partner.map(|p| disturbances.partner(p)),
        hands: (0..k)
            .map(|i| HandSetup {
                start: hand_target(object, &first, i, settings.hand_radius, settings.free_clearance),
                radius: settings.hand_radius,
                mass: settings.hand_mass,
                inertia: settings.hand_inertia,
            })
            .collect(),
        depth: settings.depth,
    };
    let collider_deviation = crate::convex_outline(object)?.deviation;
    let mut world = settings.backend.world(&setup)?;
    let mut noise = disturbances.sensor_noise.map(|spec| Noise { spec, rng: SplitMix64::new(spec.seed) });
    let dt = settings.step;
    let steps = ((t_end - t0) / dt).round() as usize;
    let settle_steps = (settings.settle / dt).round() as usize;
    let mut touch = Touch::new(k);
    let mut last_forces = vec![Vec2::default(); k];
    let mut recorder = Recorder::new(plan, settings.record_every);
    let mut contacts = Vec::new();
    let mut next_record = t0;
    let (mut peak, mut planned_steps, mut kept_steps, mut force_sq) = (0.0f64, 0usize, 0usize, 0.0f64);
    let mut peak_at = (t0, 0);
    // The last `window` steps' forces per hand, and their sum.
    let window = ((settings.force_window / dt).round() as usize).max(1);
    let mut recent: Vec<std::collections::VecDeque<Vec2>> =
        vec![std::collections::VecDeque::with_capacity(window + 1); k];
    let mut recent_sum = vec![Vec2::default(); k];
    let mut peak_step = 0.0f64;
    let mut last_step = steps + settle_steps;
    let most_steps = last_step + (MAX_EXTENSION / dt).round() as usize;
    for step in 0.. {
        let t = t0 + step as f64 * dt;
        // The knots are all observed by the plan's end; the trajectory goes on through the
        // settling.
        recorder.observe(t, dt, world.pose());
        if step >= last_step {
            break;
        }
        let mut sensors = Sensors {
            t,
            object: State { pose: world.pose(), velocity: world.velocity() },
            hands: (0..k).map(|i| world.hand(i)).collect(),
            contact_forces: last_forces.clone(),
        };
        if let Some(noise) = &mut noise {
            noise.read(&mut sensors);
        }
        let commands = controller.command(&sensors)?;
        if let Some(end) = controller.end()
            && end.is_finite()
        {
            let until = (((end - t0) / dt).round().max(0.0) as usize).saturating_add(settle_steps);
            last_step = last_step.max(until.min(most_steps));
        }
        if commands.len() != k {
            return Err(SimError::Setting {
                field: "controller",
                problem: format!("commanded {} hands, the plan has {k}", commands.len()),
            });
        }
        let measured = world.step(&disturbances.forces_at(t, world.pose().phi), &commands);
        let now = at(t)?;
        touch.observe(t + dt, dt, &measured, settings.contact_threshold);
        for (i, &f) in measured.iter().enumerate() {
            peak_step = peak_step.max(f.norm());
            recent[i].push_back(f);
            recent_sum[i] = recent_sum[i] + f;
            if recent[i].len() > window
                && let Some(old) = recent[i].pop_front()
            {
                recent_sum[i] = recent_sum[i] - old;
            }
            let mean = recent_sum[i].scale(1.0 / recent[i].len() as f64).norm();
            if mean > peak {
                (peak, peak_at) = (mean, (t + dt, i));
            }
            // Contact is expected where the plan pushes (not at make and break knots, where
            // its force is zero by design).
            if step < steps && now.in_contact[i] && now.forces[i].norm() > settings.contact_threshold {
                planned_steps += 1;
                if f.norm() > settings.contact_threshold {
                    kept_steps += 1;
                }
                let e = f - now.forces[i];
                force_sq += e.dot(e);
            }
        }
        if t + 0.5 * dt >= next_record {
            contacts.push(ContactSample {
                t,
                measured: measured.clone(),
                planned: now.forces.clone(),
                hands: (0..k).map(|i| world.hand(i).position).collect(),
                object: world.pose(),
            });
            next_record += settings.record_every;
        }
        last_forces = measured;
    }
    touch.final_state = State { pose: world.pose(), velocity: world.velocity() };
    let motion = recorder.finish(world.pose());
    let contact_kept = if planned_steps == 0 { 1.0 } else { kept_steps as f64 / planned_steps as f64 };
    let force_rmse = if planned_steps == 0 { 0.0 } else { (force_sq / planned_steps as f64).sqrt() };
    Ok(ExecutionTrace {
        motion,
        contacts,
        peak_contact_force: peak,
        peak_step_force: peak_step,
        peak_at,
        contact_kept,
        force_rmse,
        touch,
        collider_deviation,
    })
}

#[cfg(test)]
mod tests {
    use dcm_core::model::PartnerParams;
    use dcm_core::transcription::SegmentSpec;
    use dcm_core::{Pose, Twist};

    use super::*;
    use crate::PlanTracker;
    use crate::tests::solved;

    /// The bimanual turn: both hands hold the 1 kg box, 0.36 × 0.64 m, μ = 0.5, and turn it 30°
    /// while lifting it 0.1 m diagonally in 0.4 s, against gravity.
    fn bimanual_turn() -> (Plan, SegmentSpec) {
        solved("tests/scenarios/solvable/bimanual_turn.toml")
    }

    /// `plan` tracked in closed loop under `disturbances`, the tracker on the model's object.
    fn tracked(plan: &Plan, spec: &SegmentSpec, disturbances: &Disturbances) -> Result<ExecutionTrace, SimError> {
        let settings = ExecuteSettings::default();
        let mut tracker = PlanTracker::new(plan, &spec.object, &settings)?;
        run_closed_loop(plan, &spec.object, spec.gravity, None, &settings, &mut tracker, disturbances)
    }

    /// The tracker holds the plan's forces for the model's 1 kg: the world's object 30 %
    /// heavier sags below the plan and is held with more force, 30 % lighter rises above it
    /// (measured: final z 94.2 and 100.1 mm against 97.7 mm; peak 31.4 N against 26.8 N).
    #[test]
    fn a_heavier_object_sags_and_a_lighter_one_rises_under_the_same_plan() {
        let (plan, spec) = bimanual_turn();
        let run = |mass_error| tracked(&plan, &spec, &Disturbances { mass_error, ..Default::default() }).expect("runs");
        let (nominal, heavier, lighter) = (run(0.0), run(0.3), run(-0.3));
        let z = |t: &ExecutionTrace| t.touch.final_state.pose.z;
        assert!(z(&heavier) < z(&nominal) - 2e-3, "{} against {}", z(&heavier), z(&nominal));
        assert!(z(&lighter) > z(&nominal) + 1e-3, "{} against {}", z(&lighter), z(&nominal));
        assert!(heavier.peak_contact_force > nominal.peak_contact_force + 2.0, "{}", heavier.peak_contact_force);
        assert!(nominal.motion.rmse.z < 1e-3 && heavier.motion.rmse.z > 2.0 * nominal.motion.rmse.z);
    }

    /// At a fifth of the friction the plan counts on, the forces planned inside the model's
    /// cone slip, and the box falls out of the hands (measured: final z −0.33 m; RMSE z 0.21 m
    /// against 0.2 mm); 20 % less friction is still inside the plan's 20 % reserve.
    #[test]
    fn a_slippery_object_falls_out_of_the_hands() {
        let (plan, spec) = bimanual_turn();
        let run = |friction_error| {
            tracked(&plan, &spec, &Disturbances { friction_error, ..Default::default() }).expect("runs")
        };
        let (slightly, slippery) = (run(-0.2), run(-0.8));
        assert!(slightly.motion.rmse.z < 1e-3, "{:?}", slightly.motion.rmse);
        assert!(slippery.touch.final_state.pose.z < spec.start.state.pose.z - 0.1, "{:?}", slippery.touch.final_state);
        assert!(slippery.motion.rmse.z > 0.05, "{:?}", slippery.motion.rmse);
    }

    /// A 20 N push along +x for 0.1 s moves the box that way and one along −x the other
    /// (measured: 14 mm off the plan's end along +x); a push after the plan's end changes
    /// nothing at all.
    #[test]
    fn a_push_moves_the_object_its_way_and_only_while_it_lasts() {
        let (plan, spec) = bimanual_turn();
        let pushed = |force: Vec2, start: f64| {
            let disturbances =
                Disturbances { pushes: vec![Push { force, start, duration: 0.1 }], ..Default::default() };
            tracked(&plan, &spec, &disturbances).expect("runs")
        };
        let nominal = tracked(&plan, &spec, &Disturbances::default()).expect("runs");
        let x = |t: &ExecutionTrace| t.touch.final_state.pose.x;
        let (right, left) = (pushed(Vec2::new(20.0, 0.0), 0.1), pushed(Vec2::new(-20.0, 0.0), 0.1));
        assert!(x(&right) > x(&nominal) + 5e-3, "{} against {}", x(&right), x(&nominal));
        assert!(x(&left) < x(&nominal) - 5e-3, "{} against {}", x(&left), x(&nominal));
        assert_eq!(pushed(Vec2::new(20.0, 0.0), 10.0), nominal);
    }

    /// Noise is drawn from its seed: the same seed gives the same run, another seed another;
    /// at zero deviations the draws change nothing; and the truth's figures stay near the
    /// noiseless ones (measured at 2 N, 1 mm, 0.2°: RMSE x 0.30 mm against 0.06 mm).
    #[test]
    fn sensor_noise_is_seeded_and_enters_by_its_scale() {
        let (plan, spec) = bimanual_turn();
        let noisy = |force_std, position_std, angle_std, seed| {
            let noise = SensorNoise { force_std, position_std, angle_std, seed };
            tracked(&plan, &spec, &Disturbances { sensor_noise: Some(noise), ..Default::default() }).expect("runs")
        };
        let nominal = tracked(&plan, &spec, &Disturbances::default()).expect("runs");
        let angle = 0.2f64.to_radians();
        let (a, b, c) = (noisy(2.0, 1e-3, angle, 1), noisy(2.0, 1e-3, angle, 1), noisy(2.0, 1e-3, angle, 2));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, nominal);
        assert_eq!(noisy(0.0, 0.0, 0.0, 1), nominal);
        assert!(a.motion.rmse.x < 2e-3 && a.motion.rmse.z < 2e-3 && a.motion.rmse.phi_deg < 0.5, "{:?}", a.motion.rmse);
    }

    #[test]
    fn disturbances_that_are_not_are_refused_by_name() {
        let (plan, spec) = bimanual_turn();
        let push = |duration| Push { force: Vec2::new(1.0, 0.0), start: 0.0, duration };
        let noise = SensorNoise { force_std: f64::NAN, position_std: 0.0, angle_std: 0.0, seed: 0 };
        for (disturbances, field) in [
            (Disturbances { mass_error: -1.0, ..Default::default() }, "disturbances.mass_error"),
            (Disturbances { inertia_error: f64::INFINITY, ..Default::default() }, "disturbances.inertia_error"),
            (Disturbances { friction_error: -1.5, ..Default::default() }, "disturbances.friction_error"),
            (Disturbances { partner_error: f64::NAN, ..Default::default() }, "disturbances.partner_error"),
            (Disturbances { pushes: vec![push(0.0)], ..Default::default() }, "disturbances.pushes.duration"),
            (Disturbances { sensor_noise: Some(noise), ..Default::default() }, "disturbances.sensor_noise.force_std"),
        ] {
            match tracked(&plan, &spec, &disturbances) {
                Err(SimError::Setting { field: named, .. }) => assert_eq!(named, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    /// A controller that commands the wrong number of hands is refused, not indexed past.
    #[test]
    fn a_controller_commands_every_hand() {
        struct OneHand;
        impl HandController for OneHand {
            fn command(&mut self, _: &Sensors) -> Result<Vec<HandCommand>, SimError> {
                Ok(vec![HandCommand::default()])
            }
        }
        let (plan, spec) = bimanual_turn();
        let settings = ExecuteSettings::default();
        let refused =
            run_closed_loop(&plan, &spec.object, spec.gravity, None, &settings, &mut OneHand, &Disturbances::default());
        assert!(matches!(refused, Err(SimError::Setting { field: "controller", .. })), "{refused:?}");
    }

    /// A reference set again every 10 ms (a controller's ticks) to the plan itself tracks as
    /// the plan does: the feed-forward's differences taken on one side of each setting do not
    /// disturb the hands (measured: the same RMSE within 0.1 mm and 0.05°); a reference that
    /// does not hold the time it is set at is refused.
    #[test]
    fn a_reference_set_tick_after_tick_tracks_as_the_plan() {
        struct Ticking<'a> {
            tracker: PlanTracker<'a>,
            plan: &'a Plan,
            steps: usize,
        }
        impl HandController for Ticking<'_> {
            fn command(&mut self, sensors: &Sensors) -> Result<Vec<HandCommand>, SimError> {
                if self.steps.is_multiple_of(10) {
                    self.tracker.set_reference(self.plan.clone(), sensors.t)?;
                }
                self.steps += 1;
                self.tracker.command(sensors)
            }
        }
        let (plan, spec) = bimanual_turn();
        let settings = ExecuteSettings::default();
        let once = tracked(&plan, &spec, &Disturbances::default()).expect("runs");
        let tracker = PlanTracker::new(&plan, &spec.object, &settings).expect("tracker");
        let mut ticking = Ticking { tracker, plan: &plan, steps: 0 };
        let again =
            run_closed_loop(&plan, &spec.object, spec.gravity, None, &settings, &mut ticking, &Disturbances::default())
                .expect("runs");
        let (a, b) = (once.motion.rmse, again.motion.rmse);
        assert!(
            (a.x - b.x).abs() < 1e-4 && (a.z - b.z).abs() < 1e-4 && (a.phi_deg - b.phi_deg).abs() < 0.05,
            "{a:?} against {b:?}"
        );
        let mut tracker = PlanTracker::new(&plan, &spec.object, &settings).expect("tracker");
        assert!(matches!(tracker.set_reference(plan.clone(), 99.0), Err(SimError::Plan(_))));
    }

    /// The partner's error scales its stiffness and damping, before and after its switches;
    /// its goals stay.
    #[test]
    fn the_partner_error_scales_its_gains_throughout() {
        let params = |k: f64| PartnerParams {
            goal: Pose { x: 1.0, z: 0.0, phi: 0.5 },
            goal_velocity: Twist::default(),
            stiffness: [k, 2.0 * k, 3.0 * k],
            damping: [k, k, k],
        };
        let partner =
            SimPartner::new(dcm_core::model::Partner { initial: params(10.0), switches: vec![(1.0, params(20.0))] });
        let scaled = Disturbances { partner_error: -0.5, ..Default::default() }.partner(partner);
        assert_eq!(scaled.partner.initial, params(5.0));
        assert_eq!(scaled.partner.switches, vec![(1.0, params(10.0))]);
    }
}
