//! Tests of the transcription: its blocks' derivatives, plans that pass the independent checker,
//! and the checker catching what is wrong.

use proptest::prelude::*;

use super::*;
use crate::model::{Gravity, ReferenceObject, StructureRow};
use crate::nlp::{Status, check_blocks};

pub(crate) fn partner(goal: Pose) -> PartnerParams {
    PartnerParams { goal, goal_velocity: Twist::default(), stiffness: [20.0, 20.0, 2.0], damping: [10.0, 10.0, 1.0] }
}

/// A segment of `primitive` with a supporting partner whose goal is the segment's goal.
pub(crate) fn spec_for(primitive: Primitive, object: ReferenceObject, goal: Pose) -> SegmentSpec {
    let object = object.object();
    let structure = primitive.structure();
    let sides: Vec<Side> = structure.rows.iter().map(|r| r.end_effector).collect();
    let r = object.shape.spline();
    let start_ee = |side: Side, contact_first: bool| {
        let beta = if side == Side::Left { std::f64::consts::PI } else { 0.0 };
        if contact_first {
            EndEffectorStart::Contact { beta }
        } else {
            EndEffectorStart::Free { beta, rho: r.radius(beta) + 0.05 }
        }
    };
    let end_effectors = structure.rows.iter().map(|row| start_ee(row.end_effector, row.in_contact[0])).collect();
    SegmentSpec {
        task: format!("test/{}", primitive.name()),
        object,
        gravity: Gravity::VerticalPlane.acceleration(),
        partner: Some(partner(goal)),
        workspace: Workspace { x: [-2.0, 2.0], z: [-2.0, 2.0] },
        free_margin: 0.01,
        max_force: 50.0,
        sides,
        structure,
        time: TimeBounds::default(),
        start: SegmentStart { state: State::default(), end_effectors },
        goal: Goal { pose: goal, velocity: Twist::default(), as_constraint: false },
        contact_targets: Vec::new(),
        contact_windows: Vec::new(),
    }
}

fn solve(primitive: &str, goal: Pose, iterations: usize) -> (SegmentSpec, SegmentSolution, usize) {
    let spec = spec_for(Primitive::parse(primitive).expect("primitive"), ReferenceObject::Box, goal);
    let segment = Segment::new(spec.clone(), TranscriptionOptions::default()).expect("segment");
    let settings = Settings::builder().max_iterations(iterations).build().expect("settings");
    let solution = segment.solve(&Seed::Rest, &settings).expect("solve");
    (spec, solution, segment.variables())
}

#[test]
fn bimanual_holds_converge_and_their_plans_pass_the_checker() {
    for primitive in ["Cnt&Cnt", "Cnt&Sw2Cnt"] {
        let (spec, solution, variables) = solve(primitive, Pose::default(), 400);
        let r = &solution.result;
        println!(
            "{primitive}: {variables} variables, {:?} in {} iterations, {:.1} ms",
            r.status,
            r.iteration_count(),
            r.solve_ms
        );
        assert_eq!(r.status, Status::Converged, "{primitive}: {}", r.message);
        let plan = solution.plan.as_ref().expect("a converged solve has a plan");
        let report = check_plan(plan, &spec);
        assert!(report.passes(1e-6), "{primitive}: {report:?}");
        // Round trip through JSON keeps the plan, and the checker's verdict.
        let back = Plan::from_json(&plan.to_json()).expect("JSON");
        assert!(check_plan(&back, &spec).passes(1e-6));
        // The end state chains into the next segment.
        let end = solution.end.as_ref().expect("end state");
        assert_eq!(end.end_effectors.len(), 2);
        assert!(matches!(end.end_effectors[1], EndEffectorStart::Contact { .. }));
    }
}

#[test]
fn a_solve_that_does_not_converge_gives_no_plan() {
    let (_, solution, _) = solve("Cnt&Cnt", Pose::new(0.2, 0.1, 0.4), 3);
    assert_eq!(solution.result.status, Status::MaxIterations);
    assert!(solution.plan.is_none() && solution.end.is_none());
}

#[test]
fn the_checker_catches_what_is_wrong_with_a_plan() {
    let (spec, solution, _) = solve("Cnt&Cnt", Pose::default(), 400);
    let plan = solution.plan.expect("plan");
    assert!(check_plan(&plan, &spec).passes(1e-6));
    // A force pulling on the object.
    let mut pulling = plan.clone();
    let k = pulling.knots.len() / 2;
    pulling.knots[k].end_effectors[0].force = Vec2::new(-5.0, 0.0);
    assert!(check_plan(&pulling, &spec).friction > 1.0);
    // A hand that slides along the surface during contact.
    let mut sliding = plan.clone();
    let knot = &mut sliding.knots[k];
    let q = spec.object.shape.spline().point(std::f64::consts::PI + 0.3);
    knot.end_effectors[0].position = Vec2::new(knot.pose.x, knot.pose.z) + q.rotated(knot.pose.phi);
    let report = check_plan(&sliding, &spec);
    assert!(report.sticking > 0.29 && report.dynamics > 1e-3, "{report:?}");
    // A pose that jumps.
    let mut jump = plan.clone();
    jump.knots[k].pose.x += 0.01;
    assert!(check_plan(&jump, &spec).dynamics > 1e-3);
    // A plan for another object.
    let mut other = plan.clone();
    other.object = ReferenceObject::Circle.object().fingerprint();
    assert!(check_plan(&other, &spec).refused.is_some());
    // Phase durations that do not match the knots.
    let mut durations = plan.clone();
    durations.phases[0].duration += 0.5;
    assert!(check_plan(&durations, &spec).time > 0.4);
    // A hand that does not start where the segment says.
    let mut elsewhere = plan.clone();
    elsewhere.knots[0].end_effectors[1].position.z += 0.02;
    assert!(check_plan(&elsewhere, &spec).start > 0.019);
    // Outside the workspace.
    let mut narrow = spec.clone();
    narrow.workspace = Workspace { x: [-0.1, 0.1], z: [-2.0, 2.0] };
    assert!(check_plan(&plan, &narrow).workspace > 0.05);
}

#[test]
fn primitives_have_the_expected_shapes() {
    // Variables: 9 per knot (pose, velocity, acceleration), 2 durations, and per arm 2 cone
    // coefficients per contact knot plus one angle per contact run, or 4 polar values per free
    // knot.
    let knots = 2 * 6 + 1;
    let object = 9 * knots + 2;
    let cases = [("Cnt2Cnt", object + 2 * knots + 1), ("Cnt&Cnt", object + 2 * (2 * knots + 1))];
    for (name, expected) in cases {
        let spec = spec_for(Primitive::parse(name).expect("primitive"), ReferenceObject::Circle, Pose::default());
        let segment = Segment::new(spec, TranscriptionOptions::default()).expect("segment");
        assert_eq!(segment.variables(), expected, "{name}");
        assert_eq!(segment.name(), name);
    }
    // Cnt2Sw: a contact run over knots 0..=6 and a free run over 6..=12.
    let spec = spec_for(Primitive::parse("Cnt2Sw").expect("primitive"), ReferenceObject::Circle, Pose::default());
    let segment = Segment::new(spec, TranscriptionOptions::default()).expect("segment");
    assert_eq!(segment.variables(), object + (2 * 7 + 1) + 4 * 7);
    assert!(segment.layout().contact_at(0, 6).is_some() && segment.layout().free_at(0, 6).is_some());
    assert!(segment.layout().contact_at(0, 7).is_none());
}

#[test]
fn a_structure_that_does_not_fit_the_start_is_refused() {
    let mut spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    spec.start.end_effectors[0] = EndEffectorStart::Free { beta: 3.0, rho: 0.5 };
    assert!(matches!(Segment::new(spec.clone(), TranscriptionOptions::default()), Err(TranscriptionError::Start(_))));
    spec.start.end_effectors.pop();
    assert!(matches!(Segment::new(spec, TranscriptionOptions::default()), Err(TranscriptionError::Start(_))));
}

#[test]
fn a_hand_released_at_the_start_leaves_from_its_contact_point() {
    // Sw2Cnt&Cnt from a contact start: the left hand lets go at t = 0, so its free run starts
    // at the contact point, fixed.
    let mut spec = spec_for(Primitive::parse("Sw2Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    spec.start.end_effectors[0] = EndEffectorStart::Contact { beta: std::f64::consts::PI };
    let segment = Segment::new(spec.clone(), TranscriptionOptions::default()).expect("segment");
    let q = segment.layout().free_at(0, 0).expect("free at the start");
    let (lo, hi) = segment.problem().variable_bounds();
    assert_eq!((lo[q[0]], hi[q[0]]), (std::f64::consts::PI, std::f64::consts::PI));
    let r = spec.object.shape.spline().radius(std::f64::consts::PI);
    assert_eq!((lo[q[1]], hi[q[1]]), (r, r));
}

#[test]
fn segments_refuse_one_knot_per_phase_and_bad_time_bounds() {
    let spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    let one = TranscriptionOptions { knots_per_phase: 1, ..Default::default() };
    assert!(matches!(Segment::new(spec.clone(), one), Err(TranscriptionError::Structure(_))));
    let mut bad = spec;
    bad.time.min_phase = 10.0;
    assert!(matches!(Segment::new(bad, TranscriptionOptions::default()), Err(TranscriptionError::Structure(_))));
}

/// The quintic seed: the object starts and ends at rest on the start and the goal, velocities
/// and accelerations are the derivatives of the poses' scaling, every value is inside its
/// bounds, a free hand is off the surface in mid-flight and lands on its target; and the
/// interior point converges from it.
#[test]
fn the_quintic_seed_is_the_outer_level_trajectory() {
    let goal = Pose::new(0.2, 0.1, 0.8);
    let mut spec = spec_for(Primitive::parse("Sw2Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    let target = 2.5;
    spec.contact_targets = vec![Some(target), None];
    let segment = Segment::new(spec.clone(), TranscriptionOptions::default()).expect("segment");
    let x = segment.seed(&Seed::Quintic).expect("seed");
    let l = segment.layout();
    let last = l.knots() - 1;
    let (lo, hi) = segment.problem().variable_bounds();
    assert!(x.iter().zip(lo).zip(hi).all(|((v, a), b)| v >= a && v <= b));
    for d in 0..3 {
        assert!((x[l.pose[last][d]] - goal.to_array()[d]).abs() < 1e-12);
        assert!(x[l.velocity[last][d]].abs() < 1e-12 && x[l.velocity[0][d]].abs() < 1e-12);
    }
    // Mid-segment the object moves towards the goal with positive speed along it.
    let mid = last / 2;
    assert!(x[l.velocity[mid][2]] > 0.0 && x[l.pose[mid][2]] > 0.0 && x[l.pose[mid][2]] < goal.phi);
    let Some(Run::Free { polar, .. }) = l.runs[0].first() else { panic!("the left hand starts free") };
    let q = polar[polar.len() / 2];
    let spline = spec.object.shape.spline();
    assert!(x[q[1]] > spline.radius(x[q[0]]), "mid-flight off the surface");
    let Some(Run::Contact { beta, .. }) = l.runs[0].last() else { panic!("the left hand lands") };
    assert!((x[*beta] - target).abs() < 1e-12);
    let solution = segment.solve(&Seed::Quintic, &Settings::default()).expect("solve");
    assert!(solution.plan.is_some(), "{:?}", solution.result.status);
}

/// A contact window bounds the landing's contact angle: with the target beyond it the hand
/// lands on the window's edge nearest the target, not on the target; a window that is no
/// interval, or one per end-effector missing, is refused with what is wrong.
#[test]
fn a_contact_window_bounds_the_landing() {
    let goal = Pose::new(0.0, 0.0, 0.3);
    let mut spec = spec_for(Primitive::parse("Sw2Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    let (target, window) = (2.5, [2.0, 2.3]);
    spec.contact_targets = vec![Some(target), None];
    spec.contact_windows = vec![Some(window), None];
    let segment = Segment::new(spec.clone(), TranscriptionOptions::default()).expect("segment");
    let solution = segment.solve(&Seed::Quintic, &Settings::default()).expect("solve");
    assert!(solution.plan.is_some(), "{:?}", solution.result.status);
    let Some(Run::Contact { beta, .. }) = segment.layout().runs[0].last() else { panic!("the left hand lands") };
    let landed = solution.result.x[*beta];
    assert!((window[0] - 1e-6..=window[1] + 1e-6).contains(&landed), "landed at {landed}");
    assert!(landed > window[1] - 0.05, "pulled towards the target {target}: {landed}");
    for (windows, what) in [(vec![Some([2.3, 2.0]), None], "not an interval"), (vec![None], "contact windows for")] {
        let mut bad = spec.clone();
        bad.contact_windows = windows;
        match Segment::new(bad, TranscriptionOptions::default()) {
            Err(TranscriptionError::Structure(m)) => assert!(m.contains(what), "{m}"),
            other => panic!("{:?}", other.map(|s| s.name())),
        }
    }
}

/// With a weak partner and the goal only in the cost, the object may drop into the partner's
/// springs between start and goal; the tracking cost keeps it near the straight path.
#[test]
fn object_tracking_keeps_the_object_on_its_way() {
    let goal = Pose::new(0.0, 0.0, 1.2);
    let mut spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    spec.partner = Some(PartnerParams {
        goal,
        goal_velocity: Twist::default(),
        stiffness: [30.0, 30.0, 0.0],
        damping: [10.0, 10.0, 0.0],
    });
    let sag = |tracking: f64| {
        let mut options = TranscriptionOptions::default();
        options.weights.object_tracking = tracking;
        let segment = Segment::new(spec.clone(), options).expect("segment");
        let solution = segment.solve(&Seed::Quintic, &Settings::default()).expect("solve");
        let plan = solution.plan.expect("converged");
        plan.knots.iter().map(|k| k.pose.x.hypot(k.pose.z)).fold(0.0, f64::max)
    };
    let (free, tracked) = (sag(0.0), sag(100.0));
    println!("largest distance from the straight path: {free:.3} m without tracking, {tracked:.3} m with");
    assert!(tracked < 0.5 * free && tracked < 0.05, "{free} vs {tracked}");
}

/// A weak partner who gives no rotational help (30 N/m, nothing on φ).
fn unsupporting_partner(goal: Pose) -> PartnerParams {
    PartnerParams { goal, goal_velocity: Twist::default(), stiffness: [30.0, 30.0, 0.0], damping: [10.0, 10.0, 0.0] }
}

/// The corridor holds at every knot: the object neither drops into the partner's springs nor
/// turns further than the margin beyond its start and goal orientations.
#[test]
fn the_corridor_keeps_the_object_on_its_way() {
    let goal = Pose::new(0.0, 0.0, 1.2);
    let mut spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    spec.partner = Some(unsupporting_partner(goal));
    let corridor = Corridor { half_width: 0.05, angle_margin: 10f64.to_radians() };
    let run = |corridor: Option<Corridor>| {
        let options = TranscriptionOptions { object_corridor: corridor, ..Default::default() };
        let segment = Segment::new(spec.clone(), options).expect("segment");
        let solution = segment.solve(&Seed::Quintic, &Settings::default()).expect("solve");
        solution.plan.expect("converged")
    };
    let distance = |plan: &Plan| plan.knots.iter().map(|k| k.pose.x.abs().max(k.pose.z.abs())).fold(0.0, f64::max);
    let (free, carried) = (run(None), run(Some(corridor)));
    println!(
        "largest distance from the way: {:.3} m without a corridor, {:.3} m with",
        distance(&free),
        distance(&carried)
    );
    assert!(distance(&free) > 0.1, "without a corridor the object sinks: {}", distance(&free));
    assert!(distance(&carried) <= 0.05 + 1e-6);
    for k in &carried.knots {
        assert!(k.pose.phi >= -corridor.angle_margin - 1e-6 && k.pose.phi <= 1.2 + corridor.angle_margin + 1e-6);
    }
    let bad =
        TranscriptionOptions { object_corridor: Some(Corridor { half_width: -1.0, ..corridor }), ..Default::default() };
    assert!(matches!(Segment::new(spec, bad), Err(TranscriptionError::Structure(m)) if m.contains("corridor")));
}

/// With the object to be carried within 5 cm, one hand on the side of the box cannot hold it
/// for half a second while the other lets go: the partner gives no torque and only 1.5 N at
/// 5 cm. Without the corridor the same release converges by letting the object drop.
#[test]
fn a_hand_on_the_side_cannot_carry_the_object_alone_in_a_corridor() {
    let mut spec = spec_for(Primitive::parse("Cnt2Sw&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    spec.partner = Some(unsupporting_partner(Pose::default()));
    spec.time.min_phase = 0.5;
    let solve = |corridor: Option<Corridor>| {
        let options = TranscriptionOptions { object_corridor: corridor, ..Default::default() };
        let segment = Segment::new(spec.clone(), options).expect("segment");
        segment.solve(&Seed::Quintic, &Settings::default()).expect("solve")
    };
    let free = solve(None);
    let plan = free.plan.as_ref().expect("converges without a corridor");
    let drop = plan.knots.iter().map(|k| -k.pose.z).fold(0.0, f64::max);
    println!("without a corridor the object drops {drop:.2} m");
    assert!(drop > 0.05);
    let carried = solve(Some(Corridor { half_width: 0.05, angle_margin: 30f64.to_radians() }));
    assert!(carried.plan.is_none(), "{:?}", carried.result.status);
    assert_eq!(carried.result.status, Status::Infeasible, "{}", carried.result.message);
}

/// With the carrying limits, a turn stays under the turning rate and the speed at every knot,
/// takes at least as long as the rate allows, and a flight lasts the least free phase; the
/// reference formulation turns faster.
#[test]
fn carrying_limits_bound_the_speed_and_the_flights() {
    let goal = Pose::new(0.0, 0.0, 1.2);
    let spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    let carrying = Carrying::default();
    let solve = |spec: &SegmentSpec, carrying: Option<Carrying>| {
        let options = TranscriptionOptions { carrying, ..Default::default() };
        let segment = Segment::new(spec.clone(), options).expect("segment");
        segment.solve(&Seed::Quintic, &Settings::default()).expect("solve").plan.expect("converged")
    };
    let fastest = |plan: &Plan| {
        plan.knots.iter().fold((0.0f64, 0.0f64), |(v, w), k| {
            (v.max(k.velocity.x.abs()).max(k.velocity.z.abs()), w.max(k.velocity.phi.abs()))
        })
    };
    let (reference, carried) = (solve(&spec, None), solve(&spec, Some(carrying)));
    let ((_, w_ref), (v, w)) = (fastest(&reference), fastest(&carried));
    println!("fastest turn: {:.0}°/s reference, {:.0}°/s carried", w_ref.to_degrees(), w.to_degrees());
    assert!(w_ref > carrying.max_turn_rate, "the reference turns faster than the limit: {w_ref}");
    assert!(w <= carrying.max_turn_rate + 1e-6 && v <= carrying.max_speed + 1e-6, "{v} m/s, {w} rad/s");
    let (a, b) = carried.span().expect("span");
    assert!(b - a >= 1.2 / carrying.max_turn_rate - 1e-6, "a turn of 1.2 rad in {} s", b - a);

    let release = spec_for(Primitive::parse("Cnt&Cnt2Sw").expect("primitive"), ReferenceObject::Box, Pose::default());
    let plan = solve(&release, Some(carrying));
    let flight = plan.phases.iter().find(|p| p.in_contact.contains(&false)).expect("a free phase");
    assert!(flight.duration >= carrying.min_free_phase - 1e-9, "a flight of {} s", flight.duration);
}

#[test]
fn bad_carrying_limits_are_refused() {
    let spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    for bad in [
        Carrying { max_speed: 0.0, ..Default::default() },
        Carrying { duration_weight: f64::NAN, ..Default::default() },
    ] {
        let options = TranscriptionOptions { carrying: Some(bad), ..Default::default() };
        assert!(
            matches!(Segment::new(spec.clone(), options), Err(TranscriptionError::Structure(m)) if m.contains("carrying"))
        );
    }
}

/// Every block of `segment` at random points around its seed: its Jacobian, and its weighted
/// Hessian over every pair of its local variables (declared or not), against central
/// differences. `Err` names the first block that disagrees.
///
/// The points keep off the seed's own values and off the bounds: a contact angle there sits on
/// a knot of the boundary spline (0, π/2, π), where the spline's third derivative, so the
/// normal's second, jumps, and a central difference across the knot reports half the jump
/// (4e-4 on the square) as an error of a Hessian that is right on either side.
fn check_every_block(segment: &Segment, shift: &[f64], weights: &[f64]) -> Result<usize, String> {
    let p = segment.problem();
    let seed = segment.seed(&Seed::Interpolated).map_err(|e| e.to_string())?;
    let (lo, hi) = p.variable_bounds();
    let off_the_knots = |j: usize| 1e-4 * (1.0 + (j as f64 * 0.618_033_988_749_895).fract());
    let inside = |j: usize| if hi[j] - lo[j] > 1e-2 { (lo[j] + 1e-3, hi[j] - 1e-3) } else { (lo[j], hi[j]) };
    let mut x: Vec<f64> = (0..seed.len())
        .map(|j| {
            let (a, b) = inside(j);
            (seed[j] + shift[j % shift.len()] + off_the_knots(j)).clamp(a, b)
        })
        .collect();
    // A shift can still put an angle (a contact's, or a free hand's polar one) on another knot
    // of the spline: about one run in 25 did (a Hessian error of 2e-3 on Cnt&Sw2Cnt's dynamics
    // on the box, the case kept in proptest-regressions), so every angle is moved 2e-4 rad
    // (two hundred difference steps) clear of the knots.
    let knots = segment.spec().object.shape.spline().knots();
    let angles = segment.layout().runs.iter().flatten().flat_map(|run| match run {
        Run::Contact { beta, .. } => vec![*beta],
        Run::Free { polar, .. } => polar.iter().map(|q| q[0]).collect(),
    });
    for j in angles.collect::<Vec<_>>() {
        x[j] = clear_of_knots(x[j], knots, 2e-4);
    }
    let w: Vec<f64> = (0..p.num_constraints()).map(|i| weights[i % weights.len()]).collect();
    let checks = check_blocks(p, &x, &w, 1e-6).map_err(|e| e.to_string())?;
    match checks.iter().find(|c| c.jacobian_error > 1e-5 || c.hessian_error > 1e-4) {
        Some(bad) => Err(format!("{}: {bad:?}", segment.spec().task)),
        None => Ok(checks.len()),
    }
}

/// `beta` moved to at least `margin` from every knot angle (modulo a turn), the way it is off
/// the nearest one.
fn clear_of_knots(beta: f64, knots: &[f64], margin: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let offset = |k: f64| {
        let d = (beta - k).rem_euclid(tau);
        if d > 0.5 * tau { d - tau } else { d }
    };
    match knots.iter().map(|&k| offset(k)).min_by(|a, b| a.abs().total_cmp(&b.abs())) {
        Some(d) if d.abs() < margin => beta + if d >= 0.0 { margin - d } else { -margin - d },
        _ => beta,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// The phase-based transcription's derivatives: every block of every primitive on every
    /// reference object, and of a whole path (four phases, both hands) with the corridor and
    /// the carrying limits on, so their blocks are checked too.
    #[test]
    fn every_block_of_the_transcription_matches_finite_differences(
        shift in proptest::collection::vec(-0.2f64..0.2, 13),
        weights in proptest::collection::vec(-2.0f64..2.0, 7),
    ) {
        let goal = Pose::new(0.3, -0.1, 0.6);
        let options = TranscriptionOptions { knots_per_phase: 3, ..Default::default() };
        for object in ReferenceObject::ALL {
            for primitive in Primitive::all() {
                let spec = spec_for(primitive, object, goal);
                let segment = Segment::new(spec, options.clone()).expect("segment");
                let checked = check_every_block(&segment, &shift, &weights);
                prop_assert!(checked.is_ok(), "{checked:?}");
            }
        }
        let mut path = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
        path.structure = Structure {
            rows: vec![
                StructureRow { end_effector: Side::Left, in_contact: vec![true, false, true, true] },
                StructureRow { end_effector: Side::Right, in_contact: vec![true, true, false, true] },
            ],
        };
        let corridor = Corridor { half_width: 0.05, angle_margin: 10f64.to_radians() };
        let options = TranscriptionOptions {
            object_corridor: Some(corridor),
            carrying: Some(Carrying::default()),
            ..options
        };
        let segment = Segment::new(path, options).expect("a whole path");
        let checked = check_every_block(&segment, &shift, &weights);
        prop_assert!(checked.as_ref().is_ok_and(|n| *n > 20), "{checked:?}");
    }
}

#[test]
fn a_segment_shifted_along_its_solution_starts_where_the_solution_is_then() {
    let spec =
        spec_for(Primitive::parse("Cnt&Sw2Cnt").expect("primitive"), ReferenceObject::Box, Pose::new(0.3, 0.0, 0.4));
    let segment = Segment::new(spec, TranscriptionOptions::default()).expect("segment");
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(400).build().expect("settings");
    let solution = segment.solve(&Seed::Rest, &settings).expect("solve");
    assert!(solution.result.status.is_success(), "{}", solution.result.message);
    let x = &solution.result.x;
    let plan = solution.plan.as_ref().expect("plan");
    let dt = 0.01;
    let (shifted, seed) = segment.shifted(x, dt).expect("shift");
    // The same NLP but for its values: a solver set up for one serves the other.
    assert!(segment.problem().same_structure(shifted.problem()));
    assert_eq!(seed.len(), x.len());
    // It starts where the plan is at dt, the first phase dt shorter, the goal as it was.
    let l = segment.layout();
    let at = plan.at(plan.span().expect("span").0 + dt).expect("sample");
    let start = shifted.spec().start.state;
    for (a, b) in start.pose.to_array().iter().zip(at.pose.to_array()) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", start.pose, at.pose);
    }
    for (a, b) in start.velocity.to_array().iter().zip(at.velocity.to_array()) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", start.velocity, at.velocity);
    }
    assert!((seed[l.durations[0]] - (x[l.durations[0]] - dt)).abs() < 1e-12);
    assert_eq!(seed[l.durations[1]], x[l.durations[1]]);
    assert_eq!(shifted.spec().goal, segment.spec().goal);
    // Later phases keep their knots' values.
    let n = l.intervals;
    assert_eq!(seed[l.pose[n + 1][0]], x[l.pose[n + 1][0]]);
    // Not by more than the first phase allows, nor by a time that is not one.
    let first = x[l.durations[0]];
    assert!(matches!(segment.shifted(x, first), Err(TranscriptionError::Start(_))));
    assert!(matches!(segment.shifted(x, -dt), Err(TranscriptionError::Start(_))));
    assert!(matches!(segment.shifted(x, f64::NAN), Err(TranscriptionError::Start(_))));
    assert!(matches!(segment.shifted(&x[1..], dt), Err(TranscriptionError::SeedSize { .. })));
}

/// The control case: the reference formulation's solutions chatter (knot accelerations
/// alternating in sign), so the same segment started 10 ms later is another problem; with the
/// smoothness cost the warm start from the shifted solution takes a few SQP iterations.
#[test]
fn object_smoothness_calms_the_accelerations_and_the_warm_start() {
    use crate::nlp::Solver;
    // A bench task (`dcm bench holm`, Cnt2Cnt's first): one hand under a disc, a soft
    // partner, the disc turned 175° and lowered 0.57 m.
    let goal = Pose::new(-0.015, -0.566, 3.05);
    let mut spec = spec_for(Primitive::parse("Cnt2Cnt").expect("primitive"), ReferenceObject::Circle, goal);
    spec.start.end_effectors = vec![EndEffectorStart::Contact { beta: 1.5 * std::f64::consts::PI }];
    spec.max_force = 20.0;
    spec.partner =
        Some(PartnerParams { goal, goal_velocity: Twist::default(), stiffness: [10.0, 10.0, 0.0], damping: [10.0; 3] });
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(400).build().expect("settings");
    let run = |smoothness: f64| {
        let mut options = TranscriptionOptions::default();
        options.weights.object_smoothness = smoothness;
        let segment = Segment::new(spec.clone(), options).expect("segment");
        let mut sqp = crate::nlp::Sqp::new(segment.problem(), settings.clone());
        let cold = sqp.solve_from(&segment.seed(&Seed::Rest).expect("seed"), None);
        assert!(cold.status.is_success(), "{}", cold.message);
        // The largest change of a knot's acceleration from the one before (rad/s² for φ).
        let l = segment.layout();
        let x = &cold.x;
        let jump = l
            .acceleration
            .windows(2)
            .flat_map(|w| (0..3).map(move |d| (x[w[1][d]] - x[w[0][d]]).abs()))
            .fold(0.0, f64::max);
        let (shifted, seed) = segment.shifted(&cold.x, 0.01).expect("shift");
        let warm = sqp.rebind(shifted.problem()).solve_from(&seed, Some(cold.multipliers()));
        (jump, warm.status.is_success(), warm.iteration_count(), warm.qp_builds)
    };
    let (reference, control) = (run(0.0), run(1e-3));
    println!("reference: {reference:?}");
    println!("smoothed: {control:?}");
    assert!(control.0 < 0.5 * reference.0, "{reference:?} vs {control:?}");
    assert!(control.1 && control.2 <= 3 && control.3 == 0, "{control:?}");
    assert!(reference.2 > control.2, "{reference:?} vs {control:?}");
}

#[test]
fn a_weight_that_is_not_one_is_refused_by_name() {
    let spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::default());
    for (name, bad) in [("object_smoothness", -1.0), ("force", f64::NAN)] {
        let mut options = TranscriptionOptions::default();
        match name {
            "object_smoothness" => options.weights.object_smoothness = bad,
            _ => options.weights.force = bad,
        }
        assert!(
            matches!(Segment::new(spec.clone(), options), Err(TranscriptionError::Structure(m)) if m.contains(&format!("weights.{name}"))),
            "{name}"
        );
    }
}

/// `box_translate_rotate` (or its `variant`) as `dcm solve` sets it up, its goal turned by
/// `turn` (rad) from the start.
fn box_segment(variant: Option<&str>, turn: Option<f64>) -> Segment {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
    let scenario = crate::Scenario::load(&path).expect("catalogue scenario");
    let mut task = match variant {
        Some(v) => scenario.variant(v).expect("variant").clone(),
        None => scenario.base().clone(),
    };
    if let Some(turn) = turn {
        task.goal.pose.phi = task.start.pose.phi + turn;
    }
    let structure = task.structure.clone().expect("structure");
    let spec = SegmentSpec::from_task(&task, &structure).expect("spec");
    let options = TranscriptionOptions {
        knots_per_phase: task.knots_per_phase,
        max_knot_interval: None,
        ..TranscriptionOptions::for_task(&task)
    };
    Segment::new(spec, options).expect("segment")
}

/// The landing angle of each hand's flights in the seed, less its take-off angle; asserts that
/// the landing contact is where the flight lands and that every knot is at the seed's height.
fn seeded_swings(segment: &Segment, x: &[f64]) -> Vec<f64> {
    let mut swings = Vec::new();
    for runs in &segment.layout().runs {
        for (g, run) in runs.iter().enumerate() {
            if let Run::Free { polar, .. } = run {
                let landing = x[polar[polar.len() - 1][0]];
                swings.push(landing - x[polar[0][0]]);
                if let Some(Run::Contact { beta, .. }) = runs.get(g + 1) {
                    assert_eq!(x[*beta], landing, "the landing contact where the flight lands");
                }
                // Every knot off the surface by the seed's height.
                for q in polar {
                    let height = x[q[1]] - segment.spline.radius(x[q[0]]);
                    assert!((height - 2.0 * segment.spec().free_margin).abs() < 1e-12, "height {height}");
                }
            }
        }
    }
    swings
}

/// A flight of two intervals clears the surface only by a swing of its landing angle; seeded
/// at none, no linearisation is feasible. The interpolated seed lands it where a hand still in
/// the world would, and the SQP converges from there (it ended `NumericalError` from the
/// unswung seed), to a plan the checker passes.
#[test]
fn a_flight_of_two_intervals_is_seeded_to_land_away_from_its_take_off() {
    for turn in [None, Some(0.0)] {
        let segment = box_segment(Some("knots_2"), turn);
        let x = segment.seed(&Seed::Interpolated).expect("seed");
        let l = segment.layout();
        let swings = seeded_swings(&segment, &x);
        assert_eq!(swings.len(), 2, "one flight per hand");
        for (runs, swing) in l.runs.iter().zip(&swings) {
            let Some(Run::Free { knots: (k0, k1), .. }) = runs.iter().find(|r| matches!(r, Run::Free { .. })) else {
                panic!("a flight")
            };
            let object_turn = x[l.pose[*k1][2]] - x[l.pose[*k0][2]];
            let expected = if object_turn.abs() >= MIN_SEED_SWING { -object_turn } else { MIN_SEED_SWING };
            assert!((swing - expected).abs() < 1e-12, "swing {swing}, expected {expected}");
        }
        let settings = Settings::builder().method(crate::nlp::Method::Sqp).build().expect("settings");
        let solution = segment.solve(&Seed::Interpolated, &settings).expect("solve");
        assert_eq!(solution.result.status, Status::Converged, "{}", solution.result.message);
        let plan = solution.plan.expect("plan");
        let report = check_plan(&plan, segment.spec());
        assert!(report.passes(1e-6), "{report:?}");
    }
}

/// Flights with knots to lift keep the seed they had: the hands at their start's angles.
#[test]
fn flights_with_knots_to_lift_keep_their_seed() {
    let segment = box_segment(None, None);
    let x = segment.seed(&Seed::Interpolated).expect("seed");
    assert!(segment.layout().intervals > 2);
    assert!(seeded_swings(&segment, &x).iter().all(|&s| s == 0.0));
}

/// A controller's tick: the segment restarted in place from a measured state is the segment
/// built from that state (the same bounds on every variable and row), and the SQP that solved
/// the segment as planned moves to it with its QPs and solves it warm.
#[test]
fn a_segment_restarts_in_place_as_if_built_from_the_measured_state() {
    use crate::nlp::Solver;
    let goal = Pose::new(0.1, 0.05, 0.4);
    let spec = spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, goal);
    let measured = State { pose: Pose::new(0.004, -0.003, 0.02), velocity: Twist::new(0.05, -0.02, 0.1) };
    let options = TranscriptionOptions::default();
    let planned = Segment::new(spec.clone(), options.clone()).expect("segment");
    let mut restarted = Segment::new(spec.clone(), options.clone()).expect("segment");
    let built =
        Segment::new(SegmentSpec { start: SegmentStart { state: measured, ..spec.start.clone() }, ..spec }, options)
            .expect("segment");
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).build().expect("settings");
    let mut sqp = crate::nlp::Sqp::new(planned.problem(), settings.clone());
    let cold = sqp.solve_from(&planned.seed(&Seed::Interpolated).expect("seed"), None);
    assert!(cold.status.is_success(), "{}", cold.message);
    restarted.restart(measured).expect("a finite state");
    assert_eq!(restarted.spec().start.state, measured);
    assert_eq!(restarted.problem().variable_bounds(), built.problem().variable_bounds());
    assert_eq!(restarted.problem().constraint_bounds(), built.problem().constraint_bounds());
    assert!(restarted.problem().same_structure(planned.problem()));
    let warm = sqp.rebind(restarted.problem()).solve_from(&cold.x, Some(cold.multipliers()));
    assert!(warm.status.is_success(), "{}", warm.message);
    assert_eq!(warm.qp_builds, 0, "the QPs moved with the solver");
    let l = restarted.layout();
    for d in 0..3 {
        assert_eq!(warm.x[l.pose[0][d]], measured.pose.to_array()[d]);
        assert_eq!(warm.x[l.velocity[0][d]], measured.velocity.to_array()[d]);
    }
    // The same optimum as the segment built there, solved afresh from the same point.
    let fresh = crate::nlp::Sqp::new(built.problem(), settings).solve_from(&cold.x, Some(cold.multipliers()));
    assert!(fresh.status.is_success(), "{}", fresh.message);
    assert!(
        (warm.objective - fresh.objective).abs() <= 1e-6 * (1.0 + fresh.objective.abs()),
        "{} against {}",
        warm.objective,
        fresh.objective
    );
    // A state that is not finite is refused, and changes nothing.
    let bad = State { pose: Pose::new(f64::NAN, 0.0, 0.0), velocity: Twist::default() };
    assert!(matches!(restarted.restart(bad), Err(TranscriptionError::Start(_))));
    assert_eq!(restarted.problem().variable_bounds(), built.problem().variable_bounds());
}

/// `Cnt&Sw2Cnt` solved: the left hand holds, the right one lands during the segment.
fn solved_landing() -> (Segment, Vec<f64>) {
    let spec =
        spec_for(Primitive::parse("Cnt&Sw2Cnt").expect("primitive"), ReferenceObject::Box, Pose::new(0.2, 0.05, 0.3));
    let segment = Segment::new(spec, TranscriptionOptions::default()).expect("segment");
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(400).build().expect("settings");
    let solution = segment.solve(&Seed::Rest, &settings).expect("solve");
    assert!(solution.result.status.is_success(), "{}", solution.result.message);
    (segment, solution.result.x)
}

/// A tick's whole start in place: the object, the holding hand's angle and the flying hand's
/// polar position move to the given start exactly as the segment built there has them, and a
/// start of the other kind, size or not finite is refused without changing anything.
#[test]
fn a_segment_restarts_its_end_effectors_in_place() {
    let (planned, _) = solved_landing();
    let spec = planned.spec().clone();
    let start = SegmentStart {
        state: State { pose: Pose::new(0.01, 0.0, 0.05), velocity: Twist::new(0.1, 0.0, 0.2) },
        end_effectors: vec![EndEffectorStart::Contact { beta: 3.0 }, EndEffectorStart::Free { beta: 0.2, rho: 0.3 }],
    };
    let mut restarted = Segment::new(spec.clone(), TranscriptionOptions::default()).expect("segment");
    restarted.restart_from(&start).expect("a start of the structure's kind");
    let built =
        Segment::new(SegmentSpec { start: start.clone(), ..spec }, TranscriptionOptions::default()).expect("segment");
    assert_eq!(restarted.problem().variable_bounds(), built.problem().variable_bounds());
    assert!(restarted.problem().same_structure(planned.problem()));
    assert_eq!(restarted.spec().start, start);
    let before = restarted.problem().variable_bounds().0.to_vec();
    for bad in [
        SegmentStart { end_effectors: vec![EndEffectorStart::Free { beta: 3.0, rho: 0.3 }; 2], ..start.clone() },
        SegmentStart { end_effectors: vec![EndEffectorStart::Contact { beta: 3.0 }], ..start.clone() },
        SegmentStart {
            end_effectors: vec![
                EndEffectorStart::Contact { beta: f64::NAN },
                EndEffectorStart::Free { beta: 0.2, rho: 0.3 },
            ],
            ..start.clone()
        },
    ] {
        assert!(matches!(restarted.restart_from(&bad), Err(TranscriptionError::Start(_))), "{bad:?}");
        assert_eq!(restarted.problem().variable_bounds().0, &before[..], "a refusal changes nothing");
    }
}

/// Time spent in the first phase comes off its duration bounds and the total's, the phase kept
/// at least a millisecond, and the structure stays; negative or crossed times are refused.
#[test]
fn elapsed_time_moves_the_first_phase_bounds_in_place() {
    let (mut segment, _) = solved_landing();
    let l = segment.layout().clone();
    let (lo, hi) = segment.problem().variable_bounds();
    let (lo0, hi0) = (lo[l.durations[0]], hi[l.durations[0]]);
    let other = (lo[l.durations[1]], hi[l.durations[1]]);
    let structure = segment.problem().structure_key();
    segment.set_elapsed(0.02, 0.02).expect("elapsed");
    let (lo, hi) = segment.problem().variable_bounds();
    assert!((lo[l.durations[0]] - (lo0 - 0.02).max(MIN_REMAINING_PHASE)).abs() < 1e-15);
    assert!((hi[l.durations[0]] - (hi0 - 0.02)).abs() < 1e-15);
    assert_eq!((lo[l.durations[1]], hi[l.durations[1]]), other, "later phases keep theirs");
    assert_eq!(segment.problem().structure_key(), structure);
    // Past its longest, the phase may still last a little.
    segment.set_elapsed(hi0 + 1.0, hi0 + 1.0).expect("elapsed");
    let (lo, hi) = segment.problem().variable_bounds();
    assert!(lo[l.durations[0]] >= MIN_REMAINING_PHASE && hi[l.durations[0]] > lo[l.durations[0]]);
    for (phase, total) in [(-0.1, 0.0), (0.2, 0.1), (f64::NAN, 1.0)] {
        assert!(matches!(segment.set_elapsed(phase, total), Err(TranscriptionError::Start(_))), "{phase} {total}");
    }
}

/// A window of a solved segment: phases from..to with the solution's values as its seed (knot
/// for knot), starting where the solution is at `from` and drawn to where it is at `to`; the
/// tail the same up to the segment's own goal. `map_seed` writes only what two windows share.
#[test]
fn a_window_of_a_solved_segment_is_seeded_by_it() {
    let (segment, x) = solved_landing();
    let l = segment.layout();
    let n = l.intervals;
    let (first, first_seed) = segment.window(&x, 0, 1).expect("the first phase alone");
    let seed = first_seed.clone();
    assert_eq!(first.layout().phases, 1);
    let end = segment.start_of_phase(&x, 1).expect("phase 1");
    assert_eq!(first.spec().goal.pose, end.state.pose);
    assert!(!first.spec().goal.as_constraint);
    for k in 0..=n {
        assert_eq!(seed[first.layout().pose[k][2]], x[l.pose[k][2]]);
    }
    let (tail, seed) = segment.tail(&x, 1).expect("the second phase on");
    assert_eq!(tail.spec().goal, segment.spec().goal);
    assert_eq!(tail.spec().start, end);
    for k in 0..=n {
        assert_eq!(seed[tail.layout().pose[k][0]], x[l.pose[k + n][0]]);
        assert_eq!(seed[tail.layout().velocity[k][1]], x[l.velocity[k + n][1]]);
    }
    assert_eq!(seed[tail.layout().durations[0]], x[l.durations[1]]);
    // The tail's seed satisfies its constraints as the solution did the segment's.
    let mut c = vec![0.0; tail.problem().num_constraints()];
    tail.problem().constraints(&seed, &mut c).expect("finite");
    let (lo, hi) = tail.problem().constraint_bounds();
    let worst = (0..c.len()).map(|i| (lo[i] - c[i]).max(c[i] - hi[i]).max(0.0)).fold(0.0, f64::max);
    assert!(worst < 1e-6, "the tail's seed violates its constraints by {worst}");
    // What the first window and the tail do not share stays as it was: they share the knot
    // where one ends and the other begins.
    let mut partial = vec![-7.0; tail.variables()];
    first.map_seed(&first_seed, 1, &tail, &mut partial).expect("map");
    let t = tail.layout();
    assert_eq!(partial[t.pose[0][2]], first_seed[first.layout().pose[n][2]]);
    assert_eq!(partial[t.pose[1][2]], -7.0);
    assert_eq!(partial[t.durations[0]], -7.0);
    for (from, to) in [(1, 1), (0, 3), (2, 3)] {
        assert!(matches!(segment.window(&x, from, to), Err(TranscriptionError::Structure(_))), "{from}..{to}");
    }
}

/// The plan-tracking costs' references move in place and the next solve is drawn to them; the
/// external wrench moves the dynamics. Without the weights (or option) they are refused.
#[test]
fn plan_references_and_the_external_wrench_move_in_place() {
    let spec =
        spec_for(Primitive::parse("Cnt&Cnt").expect("primitive"), ReferenceObject::Box, Pose::new(0.1, 0.0, 0.2));
    let mut options = TranscriptionOptions { external_wrench: true, ..Default::default() };
    options.weights.plan_tracking = 1e4;
    options.weights.plan_timing = 1e3;
    let segment = Segment::new(spec.clone(), options).expect("segment");
    let l = segment.layout().clone();
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(200).build().expect("settings");
    let aim = Pose::new(0.05, 0.02, 0.1);
    let states = vec![State { pose: aim, velocity: Twist::default() }; l.knots() - 1];
    segment.set_plan_reference(&states, &vec![0.5; l.phases]).expect("references");
    let solved = segment.solve(&Seed::Rest, &settings).expect("solve");
    assert!(solved.result.status.is_success(), "{}", solved.result.message);
    let x = &solved.result.x;
    let mid = l.knots() / 2;
    assert!((x[l.pose[mid][0]] - aim.x).abs() < 0.02, "{} against {}", x[l.pose[mid][0]], aim.x);
    // A steady push along x the dynamics now take: the hands' forces make up for it.
    segment.set_external_wrench([5.0, 0.0, 0.0]).expect("wrench");
    let pushed = segment.solve(&Seed::Vector(x.clone()), &settings).expect("solve");
    assert!(pushed.result.status.is_success(), "{}", pushed.result.message);
    let push_x: f64 = pushed.plan.as_ref().expect("plan").knots[mid].end_effectors.iter().map(|e| e.force.x).sum();
    let free_x: f64 = solved.plan.as_ref().expect("plan").knots[mid].end_effectors.iter().map(|e| e.force.x).sum();
    assert!((free_x - push_x - 5.0).abs() < 0.5, "hands' x force {push_x} against {free_x}");
    assert!(matches!(segment.set_external_wrench([f64::NAN, 0.0, 0.0]), Err(TranscriptionError::Start(_))));
    assert!(segment.set_plan_reference(&states[1..], &[0.5; 1]).is_err());
    let plain = Segment::new(spec, TranscriptionOptions::default()).expect("segment");
    assert!(matches!(plain.set_plan_reference(&states, &[]), Err(TranscriptionError::Structure(_))));
    assert!(matches!(plain.set_external_wrench([0.0; 3]), Err(TranscriptionError::Structure(_))));
}

/// A flight under way at the start: its first rates held at the seed's, and its clearance at
/// the first phase's knots no more than the seed has.
#[test]
fn a_flight_under_way_goes_on_as_seeded() {
    let (segment, x) = solved_landing();
    let (mut tail, seed) = segment.window(&x, 0, 1).expect("window");
    let l = tail.layout().clone();
    let Some(Run::Free { polar, .. }) = l.runs[1].iter().find(|r| r.knots().0 == 0) else { panic!("a flight") };
    let polar = polar.clone();
    // The seed's flight, a little lower at knot 1 than the margin.
    let mut low = seed.clone();
    low[polar[1][1]] = tail.spline.radius(low[polar[1][0]]) + 0.5 * tail.spec().free_margin;
    tail.continue_flights(&low).expect("flights");
    let (lo, hi) = tail.problem().variable_bounds();
    for j in [polar[0][2], polar[0][3]] {
        assert!(lo[j] <= low[j] && low[j] <= hi[j] && hi[j] - lo[j] < 1e-8, "rate held: [{}, {}]", lo[j], hi[j]);
    }
    let mut c = vec![0.0; tail.problem().num_constraints()];
    tail.problem().constraints(&low, &mut c).expect("finite");
    let (clo, _) = tail.problem().constraint_bounds();
    let row = tail.problem().block_names().0.iter().find(|(n, _)| *n == "right/clearance/1").map(|(_, r)| *r);
    let row = row.expect("a clearance row at knot 1");
    assert!(c[row] >= clo[row] - 1e-12, "the seed's own clearance is allowed: {} ≥ {}", c[row], clo[row]);
    assert!(clo[row] < tail.spec().free_margin);
}

/// The plan's knots, read back into the segment it was solved as, give the solution vector
/// again (the accelerations from the dynamics, the rates from the knots), within 1e-6.
#[test]
fn a_plan_gives_back_the_solution_of_its_segment() {
    let segment = box_segment(None, None);
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(300).build().expect("settings");
    let solution = segment.solve(&Seed::Interpolated, &settings).expect("solve");
    assert!(solution.result.status.is_success(), "{}", solution.result.message);
    let plan = solution.plan.expect("plan");
    let x = segment.seed_from_plan(&plan, 0.0).expect("seed");
    let worst = x.iter().zip(&solution.result.x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "the plan's values differ from the solution's by {worst}");
    assert!(segment.seed_from_plan(&plan, 0.5).is_err(), "a segment that runs past the plan");
    // A plan whose segment lies off its knots is refused, not indexed past.
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
    let task = crate::Scenario::load(&path).expect("catalogue scenario").base().clone();
    assert_eq!(solved_segments(&task, &plan).expect("segments").len(), 1);
    let mut off = plan.clone();
    off.segments[0].start = 10.0;
    off.segments[0].end = 11.0;
    assert!(matches!(solved_segments(&task, &off), Err(TranscriptionError::Start(_))));
}

/// A plan's segments that meet with nothing between them make one run: the segment they were
/// cut from, with its solution again; a fallback between two cuts the run there.
#[test]
fn runs_of_a_plans_segments_join_where_they_meet() {
    let segment = box_segment(None, None);
    let settings = Settings::builder().method(crate::nlp::Method::Sqp).max_iterations(300).build().expect("settings");
    let solution = segment.solve(&Seed::Interpolated, &settings).expect("solve");
    assert!(solution.result.status.is_success(), "{}", solution.result.message);
    let plan = solution.plan.expect("plan");
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/box_translate_rotate.toml");
    let task = crate::Scenario::load(&path).expect("catalogue scenario").base().clone();
    // The one segment recorded as three, cut at phase boundaries.
    let starts: Vec<f64> = plan.phases.iter().map(|p| p.start).collect();
    let (a, b) = (starts[1], starts[3]);
    let whole = plan.segments[0].clone();
    let mut cut = plan.clone();
    cut.segments = vec![
        crate::plan::Segment { end: a, ..whole.clone() },
        crate::plan::Segment { start: a, end: b, ..whole.clone() },
        crate::plan::Segment { start: b, ..whole.clone() },
    ];
    assert_eq!(solved_segments(&task, &cut).expect("segments").len(), 3);
    let runs = solved_runs(&task, &cut).expect("runs");
    assert_eq!(runs.len(), 1, "three segments that meet are one run");
    let worst = runs[0].x.iter().zip(&solution.result.x).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "the run's values differ from the segment's solution by {worst}");
    assert_eq!(runs[0].spec.structure, segment.spec().structure);
    // The middle one a fallback: two runs, either side of it.
    cut.segments[1].origin = crate::plan::SegmentOrigin::Fallback { reason: "test".into(), stats: None };
    let runs = solved_runs(&task, &cut).expect("runs");
    assert_eq!(runs.len(), 2);
    assert_eq!((runs[0].start, runs[1].start), (0.0, b));
    assert_eq!(runs[0].spec.structure.rows[0].in_contact.len(), 1);
    assert_eq!(runs[1].spec.structure.rows[0].in_contact.len(), starts.len() - 3);
}
