//! The state space on catalogue tasks: the rules, the heuristic's admissibility and
//! consistency, and A* paths.

use dcm_core::{Scenario, Task};
use proptest::prelude::*;

use super::*;

fn task(name: &str) -> Task {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios").join(name);
    Scenario::load(&path).expect("scenario").base().clone()
}

fn start_of(space: &StateSpace, task: &Task) -> DiscreteState {
    let beta = |side| task.start_contacts.iter().find(|c| c.side == side).expect("contact").beta;
    space.state_of(task.start.pose.phi, [beta(dcm_core::Side::Left), beta(dcm_core::Side::Right)])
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
    let single = self::task("push_box_single_arm.toml");
    let e = StateSpace::new(&single, GridSettings::default()).expect_err("refused");
    assert!(e.to_string().contains("a left and a right hand"), "{e}");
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
