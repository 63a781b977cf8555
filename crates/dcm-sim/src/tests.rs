//! Physics sanity against closed forms in both backends, determinism, and the playback of a
//! solved plan.

use dcm_core::model::{PartnerParams, ReferenceObject};
use dcm_core::nlp::Settings;
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions};
use dcm_core::{Object, Pose, Scenario, State, Twist, Vec2};

use super::*;
use crate::HandSetup;

const STEP: f64 = 1e-3;

fn unit_box() -> Object {
    ReferenceObject::Box.object()
}

fn world(
    backend: Backend,
    object: &Object,
    gravity: f64,
    pose: Pose,
    velocity: Twist,
    partner: Option<PartnerParams>,
) -> Box<dyn ObjectWorld> {
    let setup = WorldSetup {
        object: object.clone(),
        gravity,
        start: State { pose, velocity },
        start_time: 0.0,
        step: STEP,
        partner: partner.map(SimPartner::stationary),
        hands: Vec::new(),
        depth: 0.2,
    };
    backend.world(&setup).expect("world")
}

fn run(sim: &mut dyn ObjectWorld, seconds: f64, forces: &[BodyForce]) {
    for _ in 0..(seconds / STEP).round() as usize {
        sim.step(forces, &[]);
    }
}

#[test]
fn free_fall_matches_the_closed_form() {
    let object = unit_box();
    for backend in Backend::ALL {
        let mut sim = world(backend, &object, 9.81, Pose::default(), Twist::new(0.5, 1.0, 0.0), None);
        run(sim.as_mut(), 1.0, &[]);
        let p = sim.pose();
        // x = v_x t, z = v_z t − g t²/2 (semi-implicit Euler errs by about g·Δt·t/2 = 5 mm).
        assert!((p.x - 0.5).abs() < 1e-9, "{backend:?} {p:?}");
        assert!((p.z - (1.0 - 0.5 * 9.81)).abs() < 1e-2, "{backend:?} {p:?}");
        assert!(p.phi.abs() < 1e-12, "{backend:?} {p:?}");
    }
}

#[test]
fn a_constant_force_at_the_centre_accelerates_without_turning() {
    let object = unit_box();
    for backend in Backend::ALL {
        let mut sim = world(backend, &object, 0.0, Pose::default(), Twist::default(), None);
        let push = BodyForce { point: Vec2::new(0.0, 0.0), force: Vec2::new(2.0, -1.0) };
        run(sim.as_mut(), 2.0, &[push]);
        let p = sim.pose();
        // x = F t² / 2m with m = 1 kg.
        assert!((p.x - 4.0).abs() < 1e-2 && (p.z + 2.0).abs() < 1e-2 && p.phi.abs() < 1e-9, "{backend:?} {p:?}");
    }
}

#[test]
fn a_force_couple_turns_without_moving() {
    let object = unit_box();
    for backend in Backend::ALL {
        let mut sim = world(backend, &object, 0.0, Pose::default(), Twist::default(), None);
        // Two opposite 1 N forces 0.2 m either side of the centre: τ = 0.4 N·m.
        let couple = [
            BodyForce { point: Vec2::new(0.2, 0.0), force: Vec2::new(0.0, 1.0) },
            BodyForce { point: Vec2::new(-0.2, 0.0), force: Vec2::new(0.0, -1.0) },
        ];
        // Points and forces are in the object frame: the couple turns with the body.
        let seconds = 0.5;
        run(sim.as_mut(), seconds, &couple);
        let p = sim.pose();
        let expected = 0.4 / object.inertia * seconds * seconds / 2.0;
        assert!((p.phi - expected).abs() < 1e-2 * expected, "{backend:?}: {} vs {expected}", p.phi);
        assert!(p.x.abs() < 1e-9 && p.z.abs() < 1e-9, "{backend:?} {p:?}");
        // Beyond a half turn the angle keeps counting (rapier's is modulo a turn).
        run(sim.as_mut(), 2.0, &couple);
        let t = seconds + 2.0;
        let expected = 0.4 / object.inertia * t * t / 2.0;
        assert!(expected > 2.0 * std::f64::consts::TAU, "{expected}");
        assert!((sim.pose().phi - expected).abs() < 1e-2 * expected, "{backend:?}: {} vs {expected}", sim.pose().phi);
    }
}

#[test]
fn the_partner_alone_is_a_damped_oscillator() {
    let object = unit_box();
    let (k, d, goal) = (20.0, 2.0, 0.3);
    let partner = PartnerParams {
        goal: Pose::new(goal, 0.0, 0.0),
        goal_velocity: Twist::default(),
        stiffness: [k, 0.0, 0.0],
        damping: [d, 0.0, 0.0],
    };
    for backend in Backend::ALL {
        let mut sim = world(backend, &object, 0.0, Pose::default(), Twist::default(), Some(partner));
        let seconds = 1.5;
        run(sim.as_mut(), seconds, &[]);
        // m ẍ = k (g − x) − d ẋ from rest at 0: x = g − e^{−ζωt} g (cos ω_d t + ζω/ω_d sin ω_d t).
        let omega = (k / object.mass).sqrt();
        let zeta = d / (2.0 * (k * object.mass).sqrt());
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let t = seconds;
        let x = goal - (-zeta * omega * t).exp() * goal * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin());
        let p = sim.pose();
        assert!((p.x - x).abs() < 2e-3, "{backend:?}: {} vs {x}", p.x);
    }
}

#[test]
fn the_same_input_gives_a_bitwise_identical_trajectory() {
    let object = unit_box();
    let trace = |backend| {
        let mut sim = world(backend, &object, 9.81, Pose::new(0.1, 0.2, 0.3), Twist::new(0.0, 0.5, 1.0), None);
        let f = [BodyForce { point: Vec2::new(0.1, -0.3), force: Vec2::new(3.0, 9.0) }];
        (0..500)
            .map(|_| {
                sim.step(&f, &[]);
                let p = sim.pose();
                [p.x.to_bits(), p.z.to_bits(), p.phi.to_bits()]
            })
            .collect::<Vec<_>>()
    };
    for backend in Backend::ALL {
        assert_eq!(trace(backend), trace(backend), "{backend:?}");
    }
}

/// The accuracy task of SPEC §2 (box_translate_rotate, 4 knots per phase), solved and played
/// back open loop: the RMSE per DoF over the plan's knots is at or below the reference's
/// (x 0.027 m, z 0.013 m, φ 0.92°).
#[test]
fn playback_of_box_translate_rotate_is_within_the_reference_accuracy() {
    let (plan, spec) = solved("examples/scenarios/box_translate_rotate.toml");
    for backend in Backend::ALL {
        let settings = PlaybackSettings { backend, ..Default::default() };
        let partner = spec.partner.map(SimPartner::stationary);
        let trace = playback(&plan, &spec.object, spec.gravity, partner, &settings).expect("playback");
        println!(
            "{backend:?}: RMSE x {:.4} m, z {:.4} m, φ {:.3}°; final error {:.4} m, {:.3}°",
            trace.rmse.x, trace.rmse.z, trace.rmse.phi_deg, trace.final_error.0, trace.final_error.1
        );
        assert_eq!(trace.poses.len(), plan.knots.len());
        assert!(
            trace.rmse.x <= 0.027 && trace.rmse.z <= 0.013 && trace.rmse.phi_deg <= 0.92,
            "{backend:?} {:?}",
            trace.rmse
        );
    }
    // A plan for another object is refused.
    let other = ReferenceObject::Circle.object();
    let refused = playback(&plan, &other, 9.81, None, &PlaybackSettings::default());
    assert!(matches!(refused, Err(SimError::OtherObject { .. })), "{refused:?}");
}

/// The solved plan of a scenario (a path from the repository's root), and its spec.
pub(crate) fn solved(scenario: &str) -> (dcm_core::Plan, SegmentSpec) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(scenario);
    let scenario = Scenario::load(&path).expect("scenario");
    let task = scenario.base();
    let spec = SegmentSpec::from_task(task, task.structure.as_ref().expect("structure")).expect("spec");
    let options = TranscriptionOptions { knots_per_phase: task.knots_per_phase, ..Default::default() };
    let segment = Segment::new(spec.clone(), options).expect("segment");
    let solution = segment.solve(&Seed::Interpolated, &Settings::default()).expect("solve");
    (solution.plan.expect("converged"), spec)
}

/// Executes `scenario`'s plan with contacts in both backends and returns, per backend, the
/// trace and the plan's largest contact force.
fn executed(scenario: &str) -> Vec<(Backend, ExecutionTrace, f64)> {
    let (plan, spec) = solved(scenario);
    let planned_peak =
        plan.knots.iter().flat_map(|k| k.end_effectors.iter().map(|e| e.force.norm())).fold(0.0, f64::max);
    Backend::ALL
        .into_iter()
        .map(|backend| {
            let settings = ExecuteSettings { backend, ..Default::default() };
            let partner = spec.partner.map(SimPartner::stationary);
            let trace = execute(&plan, &spec.object, spec.gravity, partner, &settings).expect("execute");
            let m = &trace.motion;
            println!(
                "{scenario} {backend:?}: RMSE x {:.4} m, z {:.4} m, φ {:.3}°; peak {:.2} N (planned {planned_peak:.2}); kept {:.3}; force RMSE {:.3} N",
                m.rmse.x, m.rmse.z, m.rmse.phi_deg, trace.peak_contact_force, trace.contact_kept, trace.force_rmse
            );
            assert!(!trace.contacts.is_empty());
            (backend, trace, planned_peak)
        })
        .collect()
}

/// Both hands hold the box throughout and turn it 30°: with the plan's 20 % friction reserve
/// and the wrists turning the hands with the object, the contacts stick, the object follows
/// the plan to a fraction of a millimetre and the measured contact forces (from rapier's
/// impulses) follow the planned ones (measured: RMSE x 0.1 mm, z 0.1 mm, φ 0.02°; force RMSE
/// 0.2 N on forces up to 27 N).
#[test]
fn execution_of_a_bimanual_turn_follows_the_plan_and_its_forces() {
    for (backend, trace, planned_peak) in executed("tests/scenarios/solvable/bimanual_turn.toml") {
        let r = trace.motion.rmse;
        assert!(r.x < 1e-3 && r.z < 1e-3 && r.phi_deg < 0.2, "{backend:?}: {r:?}");
        assert!(trace.contact_kept > 0.99, "{backend:?}: {}", trace.contact_kept);
        assert!(trace.force_rmse < 2.5, "{backend:?}: {}", trace.force_rmse);
        assert!(trace.peak_contact_force < 1.2 * planned_peak, "{backend:?}: {}", trace.peak_contact_force);
    }
}

/// box_translate_rotate with a regrasp per arm: the free hands leave and land at rest relative
/// to the surface (the plan's soft switches, the executor's landing at 5 cm/s), so no impact:
/// the measured peak stays within the bench's bound, 1.5 × planned + 10 N (measured: 36.8 N
/// against 29.4 N; RMSE x 1.0 mm, z 0.6 mm, φ 0.23°; contact kept 97.7 % of the time the plan
/// pushes; force RMSE 4.8 N). The forces depart from the plan's by design: the object's own
/// impedance corrects with them (without it: RMSE x 3.7 mm, z 1.2 mm, φ 1.4°, kept 95.3 %,
/// force RMSE 4.3 N, peak 34.8 N).
#[test]
fn execution_of_box_translate_rotate_regrasps_without_impacts() {
    for (backend, trace, planned_peak) in executed("examples/scenarios/box_translate_rotate.toml") {
        let r = trace.motion.rmse;
        assert!(r.x < 0.005 && r.z < 0.005 && r.phi_deg < 1.0, "{backend:?}: {r:?}");
        assert!(trace.contact_kept > 0.95, "{backend:?}: {}", trace.contact_kept);
        assert!(trace.force_rmse < 8.0, "{backend:?}: {}", trace.force_rmse);
        assert!(trace.peak_contact_force < 1.5 * planned_peak + 10.0, "{backend:?}: {}", trace.peak_contact_force);
    }
}

/// A pull the plan does not know of (a horizontal spring of 100 N/m towards 5 cm beside the
/// start: 5 N at first, −5 N at the goal 10 cm on, within what the correction may ask) while both hands hold the box through a
/// turn: the object's own impedance takes it back towards its plan through the hands; without
/// it, the hands' springs towards the planned pose alone leave it further off.
#[test]
fn the_objects_impedance_takes_it_back_against_an_unplanned_push() {
    let (plan, spec) = solved("tests/scenarios/solvable/bimanual_turn.toml");
    let start = spec.start.state.pose;
    let pull = PartnerParams {
        goal: Pose { x: start.x + 0.05, ..start },
        goal_velocity: Twist::default(),
        stiffness: [100.0, 0.0, 0.0],
        damping: [0.0; 3],
    };
    let run = |object_impedance| {
        let settings = ExecuteSettings { object_impedance, ..Default::default() };
        let partner = SimPartner::stationary(pull);
        execute(&plan, &spec.object, spec.gravity, Some(partner), &settings).expect("execute")
    };
    let (with, without) = (run(Some(ObjectImpedance::default())), run(None));
    println!("RMSE with the object's impedance {:?}, without {:?}", with.motion.rmse, without.motion.rmse);
    // Measured: RMSE x 5.9 mm, z 0.8 mm, φ 0.011° with it; 8.1 mm, 2.7 mm, 0.11° without (in
    // 0.4 s, the pull across the hands' compliant normals).
    let (a, b) = (with.motion.rmse, without.motion.rmse);
    assert!(a.x.hypot(a.z) < 0.8 * b.x.hypot(b.z) && a.phi_deg < 0.25 * b.phi_deg, "{a:?} against {b:?}");
    assert!(with.contact_kept > 0.99, "{}", with.contact_kept);
}

/// Two hands squeezing the box from both sides with 20 N each hold its weight (9.81 N) by
/// friction (μ = 0.5: up to 20 N); the measured contact forces are the squeeze and, shared
/// between the hands, the weight.
#[test]
fn friction_between_squeezing_hands_holds_the_box() {
    let object = unit_box();
    let half = 0.18;
    for backend in Backend::ALL {
        let radius = 0.02;
        let setup = WorldSetup {
            object: object.clone(),
            gravity: 9.81,
            start: State::default(),
            start_time: 0.0,
            step: STEP,
            partner: None,
            hands: vec![
                HandSetup { start: Vec2::new(-half - radius, 0.0), radius, mass: 0.5, inertia: 1e-3 },
                HandSetup { start: Vec2::new(half + radius, 0.0), radius, mass: 0.5, inertia: 1e-3 },
            ],
            depth: 0.2,
        };
        let mut sim = backend.world(&setup).expect("world");
        let mut measured = Vec::new();
        for _ in 0..1000 {
            // Squeeze, and hold each hand's height with a stiff spring-damper.
            let commands: Vec<HandCommand> = (0..2)
                .map(|i| {
                    let hand = sim.hand(i);
                    let (p, v) = (hand.position, hand.velocity);
                    let squeeze = if i == 0 { 20.0 } else { -20.0 };
                    // The wrist holds the hand's orientation.
                    let torque = -10.0 * hand.angle - 0.2 * hand.angular_velocity;
                    HandCommand { force: Vec2::new(squeeze, -5000.0 * p.z - 100.0 * v.z), torque }
                })
                .collect();
            measured = sim.step(&[], &commands);
        }
        let p = sim.pose();
        println!("{backend:?}: pose {p:?}, measured {measured:?}");
        assert!(p.z.abs() < 0.01 && p.phi.abs() < 0.01, "{backend:?}: the box slipped: {p:?}");
        let total = measured[0] + measured[1];
        assert!((measured[0].x - 20.0).abs() < 0.5 && (measured[1].x + 20.0).abs() < 0.5, "{backend:?}: {measured:?}");
        assert!((total.z - 9.81).abs() < 0.3, "{backend:?}: {measured:?}");
    }
}

/// A plan for another object, an empty plan and a NaN in a plan are refused, each naming the
/// problem; so are settings out of range.
#[test]
fn bad_plans_and_settings_are_refused() {
    let (plan, spec) = solved("examples/scenarios/box_translate_rotate.toml");
    let other = ReferenceObject::Circle.object();
    let settings = PlaybackSettings::default();
    let refused = playback(&plan, &other, 9.81, None, &settings);
    assert!(matches!(refused, Err(SimError::OtherObject { .. })), "{refused:?}");
    let refused = execute(&plan, &other, 9.81, None, &ExecuteSettings::default());
    assert!(matches!(refused, Err(SimError::OtherObject { .. })), "{refused:?}");

    let mut empty = plan.clone();
    empty.knots.clear();
    let refused = playback(&empty, &spec.object, 9.81, None, &settings).expect_err("refused");
    assert!(refused.to_string().contains("empty"), "{refused}");

    let mut nan = plan.clone();
    nan.knots[3].end_effectors[1].force.z = f64::NAN;
    let refused = execute(&nan, &spec.object, 9.81, None, &ExecuteSettings::default()).expect_err("refused");
    assert!(refused.to_string().contains("knots[3].end_effectors[1].force.z"), "{refused}");

    let refused =
        playback(&plan, &spec.object, 9.81, None, &PlaybackSettings { step: 0.0, ..settings }).expect_err("refused");
    assert!(matches!(refused, SimError::Setting { field: "step", .. }), "{refused}");
    let bad_gain = ExecuteSettings { stiffness: Profile::Schedule(vec![(0.0, 1.0), (0.0, 2.0)]), ..Default::default() };
    let refused = execute(&plan, &spec.object, 9.81, None, &bad_gain).expect_err("refused");
    assert!(matches!(refused, SimError::Setting { field: "stiffness", .. }), "{refused}");
    let bad_following = ExecuteSettings {
        object_impedance: Some(ObjectImpedance { following: 1.5, ..Default::default() }),
        ..Default::default()
    };
    let refused = execute(&plan, &spec.object, 9.81, None, &bad_following).expect_err("refused");
    assert!(matches!(&refused, SimError::Setting { field: "object_impedance.following", .. }), "{refused}");
    let bad_bound = ExecuteSettings { max_force: Some(-1.0), ..Default::default() };
    let refused = execute(&plan, &spec.object, 9.81, None, &bad_bound).expect_err("refused");
    assert!(matches!(&refused, SimError::Setting { field: "max_force", .. }), "{refused}");
    let bad_settle = ExecuteSettings { settle: -1.0, ..Default::default() };
    let refused = execute(&plan, &spec.object, 9.81, None, &bad_settle).expect_err("refused");
    assert!(matches!(refused, SimError::Setting { field: "settle", .. }), "{refused}");
    let noisy = SimPartner::stationary(spec.partner.unwrap_or(PartnerParams {
        goal: Pose::default(),
        goal_velocity: Twist::default(),
        stiffness: [1.0; 3],
        damping: [1.0; 3],
    }))
    .with_noise(PartnerNoise { force_std: -1.0, torque_std: 0.0, hold: 0.05, seed: 1 });
    let refused = playback(&plan, &spec.object, 9.81, Some(noisy), &settings).expect_err("refused");
    assert!(matches!(refused, SimError::Setting { field: "partner.noise", .. }), "{refused}");
}

/// The simulated partner: its switch takes effect at its time, and its noise is reproducible
/// from the seed and has the stated spread.
#[test]
fn the_simulated_partner_switches_and_its_noise_is_seeded() {
    let still = PartnerParams {
        goal: Pose::default(),
        goal_velocity: Twist::default(),
        stiffness: [10.0; 3],
        damping: [0.0; 3],
    };
    let moved = PartnerParams { goal: Pose::new(1.0, 0.0, 0.0), ..still };
    let mut partner = SimPartner::new(dcm_core::Partner { initial: still, switches: vec![(0.5, moved)] });
    assert_eq!(partner.wrench(0.49, Pose::default(), Twist::default()), [0.0; 3]);
    assert_eq!(partner.wrench(0.5, Pose::default(), Twist::default()), [10.0, 0.0, 0.0]);
    let noise = PartnerNoise { force_std: 2.0, torque_std: 0.5, hold: 0.01, seed: 7 };
    let samples = |seed| {
        let mut p = SimPartner::stationary(still).with_noise(PartnerNoise { seed, ..noise });
        (0..4000).map(|i| p.wrench(i as f64 * 0.01, Pose::default(), Twist::default())).collect::<Vec<_>>()
    };
    assert_eq!(samples(7), samples(7));
    assert_ne!(samples(7), samples(8));
    let s = samples(7);
    let std = |d: usize| (s.iter().map(|w| w[d] * w[d]).sum::<f64>() / s.len() as f64).sqrt();
    assert!((std(0) - 2.0).abs() < 0.1 && (std(2) - 0.5).abs() < 0.03, "{} {}", std(0), std(2));
}

/// Execution against a non-stationary, noisy partner with a scheduled stiffness K(t): the
/// same seed gives a bitwise-identical run, another seed another run, and a partner pulling
/// towards another goal from mid-motion drags the object off the plan.
#[test]
fn execution_with_a_switching_noisy_partner_is_reproducible() {
    let (plan, spec) = solved("tests/scenarios/solvable/bimanual_turn.toml");
    let still = PartnerParams {
        goal: Pose::new(0.1, 0.1, 30f64.to_radians()),
        goal_velocity: Twist::default(),
        stiffness: [0.0; 3],
        damping: [0.0; 3],
    };
    let pulling = PartnerParams { goal: Pose::new(0.5, 0.1, 0.0), stiffness: [40.0, 40.0, 4.0], ..still };
    let partner =
        |seed| {
            SimPartner::new(dcm_core::Partner { initial: still, switches: vec![(0.2, pulling)] })
                .with_noise(PartnerNoise { force_std: 1.0, torque_std: 0.05, hold: 0.05, seed })
        };
    let settings = ExecuteSettings {
        stiffness: Profile::Schedule(vec![(0.0, 1000.0), (0.2, 3000.0), (0.4, 2000.0)]),
        ..Default::default()
    };
    let run = |p: Option<SimPartner>| execute(&plan, &spec.object, spec.gravity, p, &settings).expect("execute");
    let bits = |t: &ExecutionTrace| -> Vec<u64> {
        t.contacts.iter().flat_map(|c| c.measured.iter().flat_map(|f| [f.x.to_bits(), f.z.to_bits()])).collect()
    };
    let (a, b, c) = (run(Some(partner(3))), run(Some(partner(3))), run(Some(partner(4))));
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
    let alone = run(None);
    println!("final error alone {:?}, with the switching partner {:?}", alone.motion.final_error, a.motion.final_error);
    assert!(a.motion.final_error.0 > 5.0 * alone.motion.final_error.0.max(1e-4), "{:?}", a.motion.final_error);
}

/// Pure compliance against the closed form: a mass M at v₀ into a critically damped
/// spring-damper (K = α²M, D = 2αM) held still pushes it in by at most v₀/(αe), loses contact at
/// t = 2/α when the damper would have to pull, and leaves at e⁻²·v₀ (the hand's 0.5 kg adds its
/// own small collision).
#[test]
fn a_hand_held_still_under_compliance_bounces_the_object_back_as_the_closed_form_says() {
    let (mass, v0, alpha) = (20.0, 0.65, 20.0);
    let object = Object::new(dcm_core::Shape::rectangle(0.4, 0.4, None).expect("shape"), mass, 0.5, None);
    let settings = ExecuteSettings { step: 2.5e-4, contact_threshold: 0.5, ..ExecuteSettings::default() };
    for backend in Backend::ALL {
        let settings = ExecuteSettings { backend, ..settings.clone() };
        let compliance = Compliance {
            position: Vec2::new(0.78, 0.0),
            stiffness: alpha * alpha * mass,
            damping: 2.0 * alpha * mass,
            duration: 1.5,
        };
        let start = State { pose: Pose { x: 1.2, z: 0.0, phi: 0.0 }, velocity: Twist { x: -v0, z: 0.0, phi: 0.0 } };
        let run = comply(&object, 0.0, start, &compliance, &settings).expect("runs");
        let rebound = run.touch.final_state.velocity.x;
        assert!(
            (rebound - v0 * (-2.0f64).exp()).abs() < 0.2 * v0 * (-2.0f64).exp(),
            "{}: rebound {rebound}",
            backend.name()
        );
        let touch = run.touch.duration[0];
        assert!((touch - 2.0 / alpha).abs() < 0.02, "{}: contact for {touch} s", backend.name());
        assert!(!run.touch.at_end[0]);
        // The face (at 1.0 m) reaches the hand's surface (at 0.8 m) 0.2 m / 0.65 m/s after the start.
        let first = run.touch.first[0].expect("touched");
        assert!((first - 0.2 / v0).abs() < 0.01, "{}: first touch at {first}", backend.name());
        assert!(
            run.peak_contact_force > 2.0 * mass * v0 * alpha * 0.9,
            "{}: {}",
            backend.name(),
            run.peak_contact_force
        );
        let deepest = run.contacts.iter().map(|c| c.hands[0].x).fold(f64::INFINITY, f64::min);
        assert!((0.78 - deepest - v0 / (alpha * std::f64::consts::E)).abs() < 0.005, "{}: {deepest}", backend.name());
    }
    let bad = |c: Compliance| match comply(&object, 0.0, State::default(), &c, &settings) {
        Err(SimError::Setting { field, .. }) => field,
        other => panic!("expected a setting error, got {other:?}"),
    };
    let ok = Compliance { position: Vec2::new(0.78, 0.0), stiffness: 1.0, damping: 1.0, duration: 1.0 };
    assert_eq!(bad(Compliance { stiffness: -1.0, ..ok }), "stiffness");
    assert_eq!(bad(Compliance { damping: f64::NAN, ..ok }), "damping");
    assert_eq!(bad(Compliance { duration: 0.0, ..ok }), "duration");
    assert_eq!(bad(Compliance { position: Vec2::new(f64::INFINITY, 0.0), ..ok }), "position");
}

/// A free hand flying past a corner of the box is kept clear of the corner over a stretch either
/// side of it, not only along its own ray: the surface's radius peaks at the corner, and a target
/// that followed it would bend sharply there; the target's radius stays within a third of that
/// peak's drop over ±0.02 rad. On a face away from corners the clearance is the plain one, to
/// two millimetres (a flat face's radius grows off its middle).
#[test]
fn a_free_hand_is_kept_clear_of_a_corner_beside_its_ray() {
    let object = unit_box();
    let spline = object.shape.spline();
    let steps = 7200;
    let corner = (0..steps)
        .map(|k| std::f64::consts::TAU * k as f64 / steps as f64)
        .max_by(|a, b| spline.radius(*a).total_cmp(&spline.radius(*b)))
        .expect("angles");
    let clearance = 0.01;
    let target = |beta: f64| {
        let sample = dcm_core::plan::PlanSample {
            t: 0.0,
            pose: Pose::default(),
            velocity: Twist::default(),
            positions: vec![Vec2::default()],
            object_frame_positions: vec![Vec2::polar(beta).scale(spline.radius(beta))],
            forces: vec![Vec2::default()],
            in_contact: vec![false],
        };
        crate::execute::hand_target(&object, &sample, 0, 0.0, clearance).norm()
    };
    let stretch: Vec<f64> = (-20..=20).map(|k| corner + 0.001 * k as f64).collect();
    let spread = |f: &dyn Fn(f64) -> f64| {
        let values: Vec<f64> = stretch.iter().map(|&b| f(b)).collect();
        values.iter().copied().fold(f64::NEG_INFINITY, f64::max) - values.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let (surface, held) = (spread(&|b| spline.radius(b)), spread(&target));
    assert!(held < surface / 3.0, "target radius spread {held:.4} m against the surface's {surface:.4} m");
    assert!(stretch.iter().all(|&b| target(b) >= spline.radius(b) + clearance - 1e-12));
    let face = 0.0; // the middle of the right-hand face
    let extra = target(face) - spline.radius(face) - clearance;
    assert!((0.0..2e-3).contains(&extra), "{extra}");
}

/// A hand touching a box's face is over the point straight under its centre, not the point on
/// its polar ray (which on a flat face is off by the hand's radius times the slope): the place
/// a held contact keeps (`ContactsMade`) is that point.
#[test]
fn the_place_a_contact_is_made_is_under_the_hands_centre() {
    let object = ReferenceObject::Box.object();
    let spline = object.shape.spline();
    // The box is 0.36 m wide: its left face at x = −0.18; a 2 cm hand touching it at z = 0.25.
    let centre = Vec2::new(-0.2, 0.25);
    let beta = crate::execute::angle_under(spline, centre, std::f64::consts::PI).expect("converges");
    let point = spline.boundary(beta).point;
    assert!((point - Vec2::new(-0.18, 0.25)).norm() < 2e-3, "{point:?}");
    let on_the_ray = spline.boundary(centre.z.atan2(centre.x)).point;
    assert!((on_the_ray - Vec2::new(-0.18, 0.25)).norm() > 5e-3, "{on_the_ray:?}");
}

/// Every convex shape the planner takes can be executed: rectangles of any proportion, with
/// and without fillets, and rounded polygons, whose sampled splines wiggle near their corners
/// by up to some twenty micrometres (before, a wiggle of any depth refused them as not convex);
/// the collider is their hull, and how far the spline lies inside it is measured. A concave
/// outline is refused with that distance.
#[test]
fn every_convex_shape_gets_a_collider_within_a_tenth_of_a_millimetre() {
    use dcm_core::Shape;
    let mut worst = 0.0f64;
    let mut shapes = Vec::new();
    for (w, h) in [(0.36, 0.64), (0.5, 0.5), (0.2, 0.8), (0.1, 0.9), (0.3, 1.2), (0.4, 0.6), (0.25, 0.75), (1.0, 0.05)]
    {
        for corner in [None, Some(0.01), Some(0.02)] {
            shapes.push((
                format!("rectangle {w} × {h}, corner {corner:?}"),
                Shape::rectangle(w, h, corner).expect("shape"),
            ));
        }
    }
    for sides in [3, 5, 6, 8] {
        let vertices: Vec<Vec2> =
            (0..sides).map(|i| Vec2::polar(0.3 + i as f64 * std::f64::consts::TAU / sides as f64).scale(0.3)).collect();
        for corner in [None, Some(0.02)] {
            shapes.push((format!("{sides}-gon, corner {corner:?}"), Shape::polygon(&vertices, corner).expect("shape")));
        }
    }
    for (name, shape) in shapes {
        let object = Object::new(shape, 1.0, 0.5, None);
        let collider = convex_outline(&object).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(collider.outline.len() >= 3, "{name}");
        worst = worst.max(collider.deviation);
        // The world builds with it, and a hand can be put beside it.
        let setup = WorldSetup {
            object,
            gravity: 0.0,
            start: State::default(),
            start_time: 0.0,
            step: STEP,
            partner: None,
            hands: vec![HandSetup { start: Vec2::new(2.0, 0.0), radius: 0.02, mass: 0.5, inertia: 2e-3 }],
            depth: 0.2,
        };
        assert!(Backend::TwoD.world(&setup).is_ok(), "{name}");
    }
    // Measured: 2.1e-5 m at most (a 0.5 m square with 1 cm fillets), half the bound.
    println!("largest deviation of a spline from its collider: {worst:.2e} m");
    assert!(worst < 0.5 * MAX_COLLIDER_DEVIATION, "{worst}");
    // A four-pointed star: star-shaped, so the planner takes it, but concave.
    let star: Vec<Vec2> = (0..8)
        .map(|i| Vec2::polar(i as f64 * std::f64::consts::TAU / 8.0).scale(if i % 2 == 0 { 0.4 } else { 0.15 }))
        .collect();
    let object = Object::new(dcm_core::Shape::polygon(&star, None).expect("a star-shaped polygon"), 1.0, 0.5, None);
    match convex_outline(&object) {
        Err(SimError::Setting { field: "object", problem }) => {
            assert!(problem.contains("convex") && problem.contains("mm inside its convex hull"), "{problem}")
        }
        other => panic!("{other:?}"),
    }
}
