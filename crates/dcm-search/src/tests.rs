//! The state space on catalogue tasks: the rules, the heuristic's admissibility and
//! consistency, and A* paths.

use dcm_core::plan::SegmentKind;
use dcm_core::{Plan, Scenario, Task};
use proptest::prelude::*;

use super::*;
use crate::bilevel::{FACE_CURVATURE, face_around};
use dcm_core::State;
use dcm_core::transcription::{EndEffectorStart, SegmentStart};

fn task(name: &str) -> Task {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios").join(name);
    Scenario::load(&path).expect("scenario").base().clone()
}

fn start_of(space: &StateSpace, task: &Task) -> DiscreteState {
    let beta = |side| task.start_contacts.iter().find(|c| c.side == side).expect("contact").beta;
    space.state_of(task.start.pose.phi, &[beta(dcm_core::Side::Left), beta(dcm_core::Side::Right)])
}

/// A zero-heuristic copy of a space: Dijkstra, for the optimal cost.
struct Uninformed<'a>(&'a StateSpace);

impl SearchProblem for Uninformed<'_> {
    type Node = DiscreteState;
    type Edge = Transition;
    fn successors(&self, n: &DiscreteState, out: &mut Vec<(DiscreteState, Transition, f64)>) {
        self.0.successors(n, out)
    }
    fn is_goal(&self, n: &DiscreteState) -> bool {
        self.0.is_goal(n)
    }
    fn heuristic(&self, _: &DiscreteState) -> f64 {
        0.0
    }
}

#[test]
fn the_rules_of_a_state() {
    let task = task("box_translate_rotate.toml");
    let space = StateSpace::new(&task, GridSettings::default()).expect("space");
    let start = start_of(&space, &task);
    assert_eq!((start.phi, start.left, start.right), (0, 8, 0));
    // Hands at the sides, upright: feasible. Swapped (left right of right): rule (1).
    assert!(space.is_feasible(&start));
    assert!(!space.is_feasible(&DiscreteState { left: 0, right: 8, ..start }));
    // The same slot twice, or two neighbouring slots closer than 0.1 m: rule (2).
    assert!(!space.is_feasible(&DiscreteState { left: 0, right: 0, ..start }));
    // Both hands on the top face only push down: rule (4).
    assert!(!space.is_feasible(&DiscreteState { left: 5, right: 3, ..start }));
    // Rule (5): a hand under the centre holds alone (no pivot torque), one at the side of
    // the box (0.18 m × 9.81 N = 1.8 N·m) does under the default (the weight at 3/4 of the
    // box's 0.367 m radius: 2.7 N·m), and not under 1 N·m.
    assert!(space.holds_alone(0, 12));
    assert!(space.holds_alone(0, 0));
    let strict =
        StateSpace::new(&task, GridSettings { max_pivot_torque: Some(1.0), ..Default::default() }).expect("space");
    assert!(!strict.holds_alone(0, 0));
    // Rotating by 90° turns the side slots to the top and bottom.
    assert!(space.holds_alone(3, 0));
}

#[test]
fn bad_settings_and_tasks_are_refused_with_the_field() {
    let task = task("box_translate_rotate.toml");
    for (settings, field) in [
        (GridSettings { orientation_step_deg: 7.0, ..Default::default() }, "orientation_step_deg"),
        (GridSettings { slots: 2, ..Default::default() }, "slots"),
        (GridSettings { max_pivot_torque: Some(f64::NAN), ..Default::default() }, "grid"),
    ] {
        let e = StateSpace::new(&task, settings).expect_err("refused");
        assert!(e.to_string().starts_with(field), "{e}");
    }
    // Two hands in the wrong order, or the same hand twice, are not an agent the search knows.
    let mut swapped = task.clone();
    swapped.agent.end_effectors.reverse();
    let e = StateSpace::new(&swapped, GridSettings::default()).expect_err("refused");
    assert!(e.to_string().starts_with("agent.end_effectors") && e.to_string().contains("[Right, Left]"), "{e}");
}

/// One arm (SPEC §8's pushes): the state is the orientation and the hand's slot; on a table
/// (no weight) the hand may leave the object and come back on any other slot, the shorter way
/// round; under gravity with no partner to carry the weight it may not, and holds alone only
/// where rule (5) lets it.
#[test]
fn a_one_hand_space_changes_grip_only_where_the_object_needs_no_hand() {
    let task = task("push_box_single_arm.toml");
    let space = StateSpace::new(&task, GridSettings::default()).expect("space");
    assert_eq!(space.sides(), [dcm_core::Side::Left]);
    let start = space.state_of(0.0, &[std::f64::consts::PI]);
    assert_eq!((start.phi, start.left, start.right), (0, 8, 0));
    assert!(space.is_feasible(&start) && (0..16).all(|s| space.is_feasible(&DiscreteState { left: s, ..start })));
    assert!(!space.is_feasible(&DiscreteState { right: 3, ..start }), "no right hand to be on a slot");
    let mut out = Vec::new();
    space.successors(&start, &mut out);
    let regrasps: Vec<_> = out.iter().filter(|(_, e, _)| matches!(e, Transition::Regrasp { .. })).collect();
    assert_eq!(regrasps.len(), 15, "every other slot");
    let (_, _, opposite) = regrasps.iter().find(|(n, _, _)| n.left == 0).expect("to the far side");
    let (_, _, next) = regrasps.iter().find(|(n, _, _)| n.left == 9).expect("to the neighbour");
    let half_perimeter = 0.36 + 0.64;
    assert!((opposite - half_perimeter).abs() < 0.02 && *next < 0.2, "{opposite} {next}");
    assert_eq!(out.iter().filter(|(_, e, _)| matches!(e, Transition::Rotate { .. })).count(), 2);

    let mut heavy = task.clone();
    heavy.gravity = dcm_core::Gravity::VerticalPlane;
    let space = StateSpace::new(&heavy, GridSettings::default()).expect("space");
    let mut out = Vec::new();
    space.successors(&start, &mut out);
    assert!(out.iter().all(|(_, e, _)| matches!(e, Transition::Rotate { .. })), "{out:?}");
    let under = DiscreteState { left: 12, ..start };
    assert!(space.is_feasible(&under) && !space.is_feasible(&DiscreteState { left: 4, ..start }));
}

/// The one-arm pushes (SPEC §8) planned by the bilevel planner: a lone pusher on a table cannot
/// stop the object from behind, so its plan pushes, lets the object glide while the hand flies
/// round, and lands where it brakes the object on the goal (`Cnt2Sw2Cnt`, with a second landing
/// where one push cannot also turn it; regrasps as `Cnt2Sw` then `Sw2Cnt`). On dyadic_push_2m the
/// partner's spring along x does the x of the way and the hand the z; on push_box_single_arm the
/// hand turns the box −90° as it pushes. Each plan is the one end-effector's, ends exactly on the
/// goal at rest, lands at least once, and keeps the box within the lone pusher's turn margin.
#[test]
fn a_one_arm_push_is_planned_to_its_goal_and_brakes_there() {
    for name in ["dyadic_push_2m.toml", "push_box_single_arm.toml"] {
        let task = task(name);
        let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
        let outcome = planner.plan(&mut |_, _| {});
        let names: Vec<String> = outcome.segments.iter().map(|s| s.primitive.name()).collect();
        println!("{name}: {:?} {names:?}", outcome.status);
        assert_eq!(outcome.status, PlanStatus::Ok, "{name}");
        let phases = ["Cnt2Cnt", "Cnt2Sw", "Sw2Cnt", "Cnt2Sw2Cnt", "Cnt2Sw2Cnt2Sw2Cnt"];
        assert!(names.iter().all(|n| phases.contains(&n.as_str())), "{name}: {names:?}");
        let brake = outcome.segments.last().map(|s| s.primitive);
        assert!(matches!(brake, Some(SegmentKind::Brake { .. })), "{name}: ends with a brake: {names:?}");
        assert!(outcome.segments.last().is_some_and(|s| s.exact_goal && !s.fallback), "{name}");
        assert!(outcome.contact_changes >= 1, "{name}");
        let plan = outcome.plan.expect("plan");
        assert_eq!(plan.end_effectors, [dcm_core::Side::Left]);
        assert!(plan.knots.iter().all(|k| k.end_effectors.len() == 1));
        let (end, goal) = (plan.knots.last().expect("knots"), task.goal.pose);
        assert!((end.pose.x - goal.x).hypot(end.pose.z - goal.z) < 1e-3, "{name}: {:?}", end.pose);
        assert!((end.pose.phi - goal.phi).abs() < 1e-3, "{name}: {:?}", end.pose);
        assert!(end.velocity.x.hypot(end.velocity.z) < 1e-3 && end.velocity.phi.abs() < 1e-3, "{name}: at rest");
        let margin = 45f64.to_radians();
        let (lo, hi) = (task.start.pose.phi.min(goal.phi) - margin, task.start.pose.phi.max(goal.phi) + margin);
        assert!(plan.knots.iter().all(|k| (lo..=hi).contains(&k.pose.phi)), "{name}: turned beyond the margin");
        assert!(plan.span().is_some_and(|(_, t)| t <= task.time.max_total), "{name}");
    }
}

proptest! {
    /// h(goal) = 0 and h(u) ≤ c(u, v) + h(v) on every edge from random states: consistent,
    /// hence admissible.
    #[test]
    fn the_heuristic_is_consistent(phi in -24i32..24, left in 0u16..16, right in 0u16..16, goal in -12i32..12) {
        let task = task("box_translate_rotate.toml");
        let mut space = StateSpace::new(&task, GridSettings { simultaneous_regrasp: true, ..Default::default() }).expect("space");
        space.set_goal(goal as f64 * space.step());
        let s = DiscreteState { phi, left, right };
        let mut out = Vec::new();
        space.successors(&s, &mut out);
        for (v, _, c) in &out {
            prop_assert!(*c >= 0.0);
            prop_assert!(space.heuristic(&s) <= c + space.heuristic(v) + 1e-12);
        }
        let at_goal = DiscreteState { phi: space.goal_phi(), ..s };
        prop_assert_eq!(space.heuristic(&at_goal), 0.0);
    }

    /// The same for one hand, whose rotations move one contact point.
    #[test]
    fn the_one_hand_heuristic_is_consistent(phi in -24i32..24, left in 0u16..16, goal in -12i32..12) {
        let task = task("push_box_single_arm.toml");
        let mut space = StateSpace::new(&task, GridSettings::default()).expect("space");
        space.set_goal(goal as f64 * space.step());
        let s = DiscreteState { phi, left, right: 0 };
        let mut out = Vec::new();
        space.successors(&s, &mut out);
        prop_assert!(!out.is_empty());
        for (v, _, c) in &out {
            prop_assert!(*c >= 0.0);
            prop_assert!(space.heuristic(&s) <= c + space.heuristic(v) + 1e-12);
        }
    }
}

#[test]
fn a_star_finds_the_optimal_structure_and_the_heuristic_prunes() {
    for (name, goal_deg) in [("box_translate_rotate.toml", 90.0f64), ("dyadic_box_rotate_180.toml", 180.0)] {
        let task = task(name);
        let mut space = StateSpace::new(&task, GridSettings::default()).expect("space");
        space.set_goal(goal_deg.to_radians());
        let start = start_of(&space, &task);
        let informed = astar(&space, start, SearchLimits::default());
        let dijkstra = astar(&Uninformed(&space), start, SearchLimits::default());
        let (SearchOutcome::Found { nodes, edges, cost }, SearchOutcome::Found { cost: optimal, .. }) =
            (&informed.outcome, &dijkstra.outcome)
        else {
            panic!("{name}: {:?} / {:?}", informed.outcome, dijkstra.outcome)
        };
        assert!((cost - optimal).abs() < 1e-9, "{name}: {cost} vs {optimal}");
        assert!(informed.expanded < dijkstra.expanded, "{name}");
        // The path is made of feasible states, turns to the goal, and changes grip.
        assert!(nodes.iter().all(|n| space.is_feasible(n) || n == &start));
        assert_eq!(nodes.last().expect("goal").phi, space.goal_phi());
        let regrasps = edges.iter().filter(|e| matches!(e, Transition::Regrasp { .. })).count();
        println!(
            "{name}: {} transitions ({regrasps} regrasps), cost {cost:.3}, expanded {} (Dijkstra {}), graph {}, effective branching {:.1}",
            edges.len(),
            informed.expanded,
            dijkstra.expanded,
            informed.generated,
            informed.effective_branching()
        );
        assert!(regrasps >= 1, "{name}: {edges:?}");
    }
}

#[test]
fn an_orientation_no_structure_reaches_is_unreachable() {
    // With no torque allowed about a lone hand no hand may ever let go, and the start's grip
    // cannot be turned far: the goal is unreachable and the search says so.
    let task = task("box_translate_rotate.toml");
    let mut space =
        StateSpace::new(&task, GridSettings { max_pivot_torque: Some(0.0), ..Default::default() }).expect("space");
    space.set_goal(std::f64::consts::PI);
    let start = start_of(&space, &task);
    let r = astar(&space, start, SearchLimits::default());
    assert_eq!(r.outcome, SearchOutcome::Unreachable, "{:?}", r.outcome);
}

/// SPEC §5's unsupported rotation: the partner gives no torque and only part of the weight, so
/// while the left hand moves the right one must hold the box from below. The outer level alone
/// proposes a path that never turns away from the goal; the inner level turns the box the
/// other way during the regrasp (which brings the right hand under it), and the outer level
/// searches again from the orientation reached.
#[test]
fn an_unsupported_rotation_first_turns_the_object_away_from_the_goal() {
    let task = task("unsupported_rotation_90.toml");
    let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
    let mut space = planner.space().clone();
    space.set_goal(task.goal.pose.phi);
    let start = start_of(&space, &task);
    let SearchOutcome::Found { nodes, .. } = astar(&space, start, SearchLimits::default()).outcome else {
        panic!("the outer level finds a path")
    };
    assert!(nodes.windows(2).all(|w| w[1].phi >= w[0].phi), "the outer level turns towards the goal only: {nodes:?}");

    let outcome = planner.plan(&mut |_, _| {});
    assert_eq!(outcome.status, PlanStatus::Ok);
    assert_eq!(outcome.fallbacks, 0);
    assert!(outcome.deviations >= 1, "the inner level ends the regrasp elsewhere than aimed");
    let plan = outcome.plan.expect("plan");
    let deg = f64::to_radians;
    let first_turn = plan.knots.iter().find(|k| k.pose.phi.abs() > deg(10.0)).expect("the object turns");
    let lowest = plan.knots.iter().map(|k| k.pose.phi).fold(f64::INFINITY, f64::min);
    println!("first turn to {:.1}°, lowest {:.1}°", first_turn.pose.phi.to_degrees(), lowest.to_degrees());
    assert!(first_turn.pose.phi < 0.0 && lowest < deg(-30.0), "turns away first");
    let end = plan.knots.last().expect("knots").pose;
    assert!(end.x.hypot(end.z) < 0.01 && (end.phi - task.goal.pose.phi).abs() < deg(1.0), "{end:?}");
    // Carried: inside the scenario's corridor all the way.
    let corridor = task.corridor.expect("the scenario's corridor");
    assert!(plan.knots.iter().all(|k| k.pose.x.abs().max(k.pose.z.abs()) <= corridor.half_width + 1e-6));
    // While the left hand is off, the turn brings the right hand's contact under the object's
    // centre: its horizontal offset shrinks to under half of what it was at the release.
    let offsets: Vec<f64> = plan
        .knots
        .iter()
        .filter(|k| !k.end_effectors[0].in_contact)
        .map(|k| (k.end_effectors[1].position.x - k.pose.x).abs())
        .collect();
    let (first, last) = (offsets.first().expect("a free run"), offsets.last().expect("a free run"));
    println!("right hand's horizontal offset from the centre: {first:.3} m at the release, {last:.3} m at the landing");
    assert!(last < &(0.5 * first), "{offsets:?}");
}

/// Both hands changing their grip in one transition (rule ii) become three HOLM segments:
/// the first hand lets go, lands as the second lets go (`Cnt2Sw&Sw2Cnt` or its mirror), and
/// the second lands; the plan reaches the goal with a hand on the object at every knot.
#[test]
fn a_simultaneous_regrasp_is_planned_as_a_handover() {
    let task = task("dyadic_box_rotate_180.toml");
    let mut settings = PlannerSettings::for_task(&task);
    settings.grid.simultaneous_regrasp = true;
    let planner = Planner::new(&task, settings).expect("planner");
    let outcome = planner.plan(&mut |_, _| {});
    let names: Vec<String> = outcome.segments.iter().map(|s| s.primitive.name()).collect();
    println!("{names:?}");
    assert_eq!(outcome.status, PlanStatus::Ok);
    assert_eq!(outcome.fallbacks, 0);
    let handover = names.iter().position(|n| *n == "Cnt2Sw&Sw2Cnt" || *n == "Sw2Cnt&Cnt2Sw").expect("a handover");
    assert!(handover >= 1 && handover + 1 < names.len(), "{names:?}");
    let plan = outcome.plan.expect("plan");
    assert!(plan.knots.iter().all(|k| k.end_effectors.iter().any(|e| e.in_contact)), "a hand holds at every knot");
    let end = plan.knots.last().expect("knots").pose;
    let goal = task.goal.pose;
    assert!((end.x - goal.x).hypot(end.z - goal.z) < 0.02 && (end.phi - goal.phi).abs() < 2f64.to_radians());
}

/// `time.max_total` holds for the whole plan, not per segment: a budget that the plan cannot
/// meet gives `Incomplete` with the reason, and a plan reported OK ends within it.
#[test]
fn the_time_bound_holds_for_the_whole_plan() {
    let mut task = task("dyadic_box_rotate_180.toml");
    let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
    let outcome = planner.plan(&mut |_, _| {});
    let (_, end) = outcome.plan.as_ref().and_then(Plan::span).expect("a plan");
    println!("{:?}: {end:.1} s of {:.1} s", outcome.status, task.time.max_total);
    if outcome.status == PlanStatus::Ok {
        assert!(end <= task.time.max_total + 1e-6);
    }
    // Two contact phases per segment at least: 8 segments cannot fit in 1 s.
    task.time.max_total = 1.0;
    let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
    let outcome = planner.plan(&mut |_, _| {});
    match &outcome.status {
        PlanStatus::Incomplete(why) => assert!(why.contains("time.max_total"), "{why}"),
        other => panic!("expected Incomplete, got {other:?}"),
    }
    let planned = outcome.plan.as_ref().and_then(Plan::span).map_or(0.0, |(_, end)| end);
    assert!(planned <= 1.0 + 1e-6, "what was planned stays within the bound: {planned} s");
}

/// For a carried task (speed-bounded: the object cannot be let fall onto the other hand) a
/// lone hand must hold the object quasi-statically with the partner's spring as it is: a hand
/// at the side of the box cannot, one under its centre can, and not when the partner twists
/// the box towards a goal half a turn away.
#[test]
fn a_carried_object_is_held_alone_only_from_where_it_can_be() {
    let mut task = task("dyadic_box_rotate_180.toml");
    let (side, under) = (0u16, 12u16); // 0° and 270° in the object frame
    let loose = StateSpace::new(&task, GridSettings::default()).expect("space");
    assert!(loose.holds_alone(0, side), "the torque rule alone lets the side hand hold");
    task.carrying = Some(dcm_core::Carrying::default());
    task.corridor = Some(dcm_core::Corridor::for_radius(task.object.shape.spline().max_radius()));
    let twisted = StateSpace::new(&task, GridSettings::default()).expect("space");
    assert!(!twisted.holds_alone(0, side));
    assert!(!twisted.holds_alone(0, under), "the partner pulls towards 180° with 2 N·m/rad");
    task.goal.pose.phi = 0.0;
    if let Some(p) = &mut task.partner {
        p.initial.goal.phi = 0.0;
    }
    let still = StateSpace::new(&task, GridSettings::default()).expect("space");
    assert!(!still.holds_alone(0, side) && still.holds_alone(0, under));
}

/// dyadic_box_rotate_180's task turned to `deg`, its partner aiming there too (as `dcm bench
/// bilevel` poses its tasks).
fn turn_with_the_partner(deg: f64) -> Task {
    let mut task = task("dyadic_box_rotate_180.toml");
    task.goal.pose.phi = deg.to_radians();
    task.partner.as_mut().expect("partner").initial.goal.phi = deg.to_radians();
    task
}

/// A box turned by a partner far from their goal (`K_p,φ (φ* − φ)` = 2 N·m/rad × 354°): hands
/// at the sides' centres hold its weight but not that torque, hands that reach round the
/// corners do; a partner at their goal leaves the weight only, and no partner no torque.
#[test]
fn a_start_holds_against_the_partners_torque_or_not() {
    let task = turn_with_the_partner(-354.0);
    let mut space = StateSpace::new(&task, GridSettings::default()).expect("space");
    let sides = DiscreteState { phi: 0, left: 7, right: 0 };
    assert!(space.is_feasible(&sides), "rules (1)-(4) with the weight only");
    assert!(!space.holds_against_partner(&sides), "12.4 N·m is more than side friction gives");
    let corners = (0..16u16)
        .flat_map(|l| (0..16u16).map(move |r| DiscreteState { phi: 0, left: l, right: r }))
        .filter(|s| space.is_feasible(s) && space.holds_against_partner(s))
        .count();
    assert!(corners > 0, "some grasp holds the start");
    // The same hands where the partner is 30° from their goal (0.6 N·m): they hold.
    assert!(space.holds_against_partner(&DiscreteState { phi: -11, ..sides }));
    space.set_partner(None);
    assert!(space.holds_against_partner(&sides));
}

/// The partner swings the box round while a hand is off (the inner level plans it so: one
/// hand cannot hold 10 N·m), and the hands would end where no transition goes on: the landing
/// is aimed again at a slot that carries the object where the partner turned it (or, failing
/// that, transitions are taken back until one leads on), and the plan reaches the goal.
#[test]
fn a_dead_end_the_inner_level_led_to_is_landed_clear_of_or_backed_out_of() {
    let mut task = turn_with_the_partner(-302.47);
    let goal = task.goal.pose.phi;
    task.time.max_total = 100.8;
    task.start_contacts = vec![
        dcm_core::ContactAngle { side: dcm_core::Side::Left, beta: 112.5f64.to_radians() },
        dcm_core::ContactAngle { side: dcm_core::Side::Right, beta: 270f64.to_radians() },
    ];
    let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
    let outcome = planner.plan(&mut |_, _| {});
    assert_eq!(outcome.status, PlanStatus::Ok);
    let re_aimed =
        outcome.segments.iter().filter(|s| s.transition.ends_with("where the partner turned the object")).count();
    println!("{re_aimed} landings aimed again, {} rescues", outcome.rescues);
    assert!(re_aimed + outcome.rescues >= 1, "the dead end was avoided or backed out of");
    let end = outcome.plan.expect("plan").knots.last().expect("knots").pose;
    assert!(end.x.hypot(end.z) < 0.02 && (end.phi - goal).abs() < 2f64.to_radians(), "{end:?}");
}

/// A goal that changes after the plan has ended: the plan holds the object where it left it
/// until then (no replanned leg before the partner changed their mind), with forces that hold
/// it at rest against its weight and the partner's spring inside the cones, and the new leg
/// starts at the switch.
#[test]
fn a_goal_changed_after_the_plan_ended_is_held_for_until_then() {
    let task = task("cylinder_m45_to_90.toml");
    let (session, first) = plan_with_switches(&task, PlannerSettings::for_task(&task), &mut |_, _| {}).expect("plans");
    let first_end = first.plan.as_ref().and_then(Plan::span).expect("first plan").1;
    let at = task.goal_switches[0].0;
    assert!(first_end < at, "the first plan ends at {first_end} s, before the switch at {at} s");
    let plan = session.plan().expect("plan");
    let holds: Vec<_> =
        plan.segments.iter().filter(|s| matches!(s.origin, dcm_core::plan::SegmentOrigin::Hold)).collect();
    assert_eq!(holds.len(), 1, "{:?}", plan.segments);
    assert!((holds[0].start - first_end).abs() < 1e-9 && (holds[0].end - at).abs() < 1e-9, "{:?}", holds[0]);
    assert_eq!(session.replans()[0].from, at);
    assert_eq!(session.reports().len(), plan.segments.len());
    // At rest, and the held forces balance the weight and the partner at the held pose.
    let held: Vec<_> = plan.knots.iter().filter(|k| k.t > first_end + 1e-9 && k.t <= at + 1e-9).collect();
    assert!(!held.is_empty());
    for k in held {
        assert!(k.velocity.to_array().iter().all(|v| v.abs() < 1e-12));
        let p = task.partner.as_ref().expect("partner").params_at(first_end);
        let lambda = p.wrench(k.pose.to_array(), [0.0; 3]);
        let sum = k.end_effectors.iter().fold(dcm_core::Vec2::default(), |s, e| s + e.force);
        let weight = task.object.mass * task.gravity.acceleration();
        assert!((sum.x + lambda[0]).abs() < 1e-4 && (sum.z + lambda[1] - weight).abs() < 1e-4, "{sum:?}");
    }
    assert!(session.reached_goal());
}

/// A landing's window is the face round its slot: on the 0.36 × 0.64 m box the right face's
/// centre (0°) gets a window inside that face (its corners at ±60.6°) over most of it, and a
/// slot on a rounded corner gets none.
#[test]
fn a_landing_is_kept_on_its_face() {
    let task = task("dyadic_box_rotate_180.toml");
    let spline = task.object.shape.spline();
    let corner = 0.32f64.atan2(0.18);
    let [lo, hi] = face_around(spline, 0.0).expect("a window on the right face");
    assert!(lo > -corner && hi < corner && hi - lo > corner, "[{lo}, {hi}] against corners at ±{corner}");
    assert!(face_around(spline, corner).is_none());
    // The top face's centre (90°) gets the top face.
    let [lo, hi] = face_around(spline, std::f64::consts::FRAC_PI_2).expect("a window on the top face");
    assert!(lo > corner && hi < std::f64::consts::PI - corner, "[{lo}, {hi}]");
}

/// Under a partner who pulls towards 330° with 2 N·m/rad (11.5 N·m at the start: one hand
/// holds at most about 3.6 N·m), the object turns on while a hand is off; the landing holds it
/// where it gets to. The plan is OK, without fallbacks, ends on the goal at rest with both hands
/// on and able to carry the weight there, and every landing keeps to the face of its slot.
#[test]
fn a_turn_the_partner_drives_lands_where_the_hands_carry_it() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/dyadic_box_rotate_180.toml");
    let scenario = Scenario::load(&path).expect("scenario");
    let task = scenario.variant("rotate_330").expect("variant").clone();
    let planner = Planner::new(&task, PlannerSettings::for_task(&task)).expect("planner");
    let outcome = planner.plan(&mut |_, _| {});
    println!("{:?}: {} segments, {} fallbacks", outcome.status, outcome.segments.len(), outcome.fallbacks);
    assert_eq!(outcome.status, PlanStatus::Ok);
    assert_eq!(outcome.fallbacks, 0);
    let plan = outcome.plan.expect("plan");
    let (end, goal) = (plan.knots.last().expect("knots"), task.goal.pose);
    assert!((end.pose.x - goal.x).hypot(end.pose.z - goal.z) < 0.02 && (end.pose.phi - goal.phi).abs() < 0.02);
    let betas: Vec<f64> = end.end_effectors.iter().filter_map(|e| e.contact_angle).collect();
    assert_eq!(betas.len(), 2, "both hands on at the end");
    let at = SegmentStart {
        state: State { pose: end.pose, velocity: end.velocity },
        end_effectors: betas.iter().map(|&beta| EndEffectorStart::Contact { beta }).collect(),
    };
    assert!(planner.carries(&at), "the hands at {betas:?} carry the object at 330°");
    // Each landing (a contact run that starts after a flight) is on a face, off the corners.
    let spline = task.object.shape.spline();
    for k in plan.knots.windows(2) {
        for (a, b) in k[0].end_effectors.iter().zip(&k[1].end_effectors) {
            if let (false, Some(beta)) = (a.in_contact, b.contact_angle.filter(|_| b.in_contact)) {
                let kappa = spline.curvature(beta) * spline.max_radius();
                assert!(kappa <= FACE_CURVATURE + 1e-6, "landed at {:.1}° (κ r̄ = {kappa:.2})", beta.to_degrees());
            }
        }
    }
}

/// A box too heavy for the hands' force bound cannot be planned, and the reason says so in the
/// task's own terms (the force bound and the weight, where the hands are), not in the
/// planner's internals.
#[test]
fn a_box_too_heavy_for_the_force_bound_is_refused_with_the_cause() {
    let mut heavy = task("dyadic_box_rotate_180.toml");
    heavy.object.mass *= 50.0;
    let outcome = match Planner::new(&heavy, PlannerSettings::for_task(&heavy)) {
        Ok(planner) => planner.plan(&mut |_, _| {}),
        Err(e) => panic!("the planner refused the task itself: {e}"),
    };
    let PlanStatus::Infeasible(why) = &outcome.status else { panic!("{:?}", outcome.status) };
    assert!(why.contains("agent.max_force") && why.contains("weight"), "{why}");
    assert!(!why.contains("DiscreteState") && !why.contains('{'), "{why}");
}
