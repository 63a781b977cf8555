//! Physics sanity against closed forms in both backends, determinism, and the playback of a
//! solved plan.

use dcm_core::model::{PartnerParams, ReferenceObject};
use dcm_core::nlp::Settings;
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions};
use dcm_core::{Object, Pose, Scenario, State, Twist, Vec2};

use super::*;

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
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
    let scenario = Scenario::load(&path).expect("scenario");
    let task = scenario.base();
    let spec = SegmentSpec::from_task(task, task.structure.as_ref().expect("structure")).expect("spec");
    let options = TranscriptionOptions { knots_per_phase: task.knots_per_phase, ..Default::default() };
    let segment = Segment::new(spec.clone(), options).expect("segment");
    let solution = segment.solve(&Seed::Interpolated, &Settings::default()).expect("solve");
    let plan = solution.plan.expect("converged");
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
