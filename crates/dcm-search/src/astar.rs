//! A* over an implicit graph: the problem gives successors, edge costs and a heuristic; the
//! search returns the cheapest path and how much of the graph it touched.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::hash::Hash;

/// A graph to search: nodes, their successors with edge costs, the goal and a heuristic.
pub trait SearchProblem {
    /// A node.
    type Node: Clone + Eq + Hash;
    /// What an edge is (kept along the path).
    type Edge: Clone;
    /// Appends the successors of `node` to `out` as `(successor, edge, cost ≥ 0)`.
    fn successors(&self, node: &Self::Node, out: &mut Vec<(Self::Node, Self::Edge, f64)>);
    /// Whether `node` is a goal.
    fn is_goal(&self, node: &Self::Node) -> bool;
    /// A lower bound on the cost from `node` to a goal (0 at goals).
    fn heuristic(&self, node: &Self::Node) -> f64;
}

/// Limits of a search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchLimits {
    /// Stop after expanding this many nodes.
    pub max_expansions: usize,
}

impl Default for SearchLimits {
    fn default() -> Self {
        Self { max_expansions: 1_000_000 }
    }
}

/// How a search ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SearchOutcome<N, E> {
    /// The cheapest path: `nodes[0]` the start, `edges[i]` from `nodes[i]` to `nodes[i + 1]`.
    Found {
        /// Nodes.
        nodes: Vec<N>,
        /// Edges.
        edges: Vec<E>,
        /// Its cost.
        cost: f64,
    },
    /// Every reachable node was expanded and none is a goal.
    Unreachable,
    /// The expansion limit was reached first.
    LimitReached,
}

/// The outcome and the search's statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchResult<N, E> {
    /// Path, or why not.
    pub outcome: SearchOutcome<N, E>,
    /// Nodes expanded.
    pub expanded: usize,
    /// Nodes generated (distinct nodes ever given a cost): the graph size.
    pub generated: usize,
}

impl<N, E> SearchResult<N, E> {
    /// Average successors per expanded node that entered the open list: the effective
    /// branching of this search.
    pub fn effective_branching(&self) -> f64 {
        if self.expanded == 0 { 0.0 } else { self.generated as f64 / self.expanded as f64 }
    }
}

struct Open {
    f: f64,
    g: f64,
    index: usize,
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    // A max-heap on this order pops the least f, then the largest g (deeper first among equal
    // f), then the earliest generated: deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g)).then(other.index.cmp(&self.index))
    }
}

/// A* from `start`.
pub fn astar<P: SearchProblem>(problem: &P, start: P::Node, limits: SearchLimits) -> SearchResult<P::Node, P::Edge> {
    // Every node seen, by index: the node, its best cost, its parent and edge, closed or not.
    let mut nodes: Vec<P::Node> = vec![start.clone()];
    let mut g: Vec<f64> = vec![0.0];
    let mut parent: Vec<Option<(usize, P::Edge)>> = vec![None];
    let mut closed: Vec<bool> = vec![false];
    let mut index: HashMap<P::Node, usize> = HashMap::from([(start.clone(), 0)]);
    let mut open = BinaryHeap::from([Open { f: problem.heuristic(&start), g: 0.0, index: 0 }]);
    let mut expanded = 0;
    let mut successors = Vec::new();
    while let Some(Open { g: g_popped, index: i, .. }) = open.pop() {
        if closed[i] || g_popped > g[i] {
            continue;
        }
        if problem.is_goal(&nodes[i]) {
            let cost = g[i];
            let (mut path, mut edges, mut at) = (vec![nodes[i].clone()], Vec::new(), i);
            while let Some((p, e)) = parent[at].clone() {
                path.push(nodes[p].clone());
                edges.push(e);
                at = p;
            }
            path.reverse();
            edges.reverse();
            return SearchResult {
                outcome: SearchOutcome::Found { nodes: path, edges, cost },
                expanded,
                generated: nodes.len(),
            };
        }
        if expanded >= limits.max_expansions {
            return SearchResult { outcome: SearchOutcome::LimitReached, expanded, generated: nodes.len() };
        }
        closed[i] = true;
        expanded += 1;
        successors.clear();
        problem.successors(&nodes[i], &mut successors);
        for (node, edge, cost) in successors.drain(..) {
            let tentative = g[i] + cost;
            let j = match index.get(&node) {
                Some(&j) => {
                    if closed[j] || tentative >= g[j] {
                        continue;
                    }
                    j
                }
                None => {
                    let j = nodes.len();
                    index.insert(node.clone(), j);
                    nodes.push(node);
                    g.push(f64::INFINITY);
                    parent.push(None);
                    closed.push(false);
                    j
                }
            };
            g[j] = tentative;
            parent[j] = Some((i, edge));
            open.push(Open { f: tentative + problem.heuristic(&nodes[j]), g: tentative, index: j });
        }
    }
    SearchResult { outcome: SearchOutcome::Unreachable, expanded, generated: nodes.len() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A grid with blocked cells and positive random edge costs, searched with a zero heuristic
    /// (Dijkstra) and with an admissible one: both find the same cost, the informed search
    /// expands no more nodes.
    struct Grid {
        size: i32,
        blocked: Vec<bool>,
        weights: Vec<f64>,
        goal: (i32, i32),
        informed: bool,
    }

    impl SearchProblem for Grid {
        type Node = (i32, i32);
        type Edge = ();
        fn successors(&self, &(x, y): &(i32, i32), out: &mut Vec<((i32, i32), (), f64)>) {
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= self.size || v >= self.size {
                    continue;
                }
                let cell = (v * self.size + u) as usize;
                if !self.blocked[cell] {
                    out.push(((u, v), (), 1.0 + self.weights[cell]));
                }
            }
        }
        fn is_goal(&self, n: &(i32, i32)) -> bool {
            *n == self.goal
        }
        fn heuristic(&self, &(x, y): &(i32, i32)) -> f64 {
            if self.informed { ((x - self.goal.0).abs() + (y - self.goal.1).abs()) as f64 } else { 0.0 }
        }
    }

    proptest! {
        #[test]
        fn an_admissible_heuristic_finds_dijkstras_cost_with_fewer_expansions(
            blocked in proptest::collection::vec(proptest::bool::weighted(0.2), 100),
            weights in proptest::collection::vec(0.0f64..3.0, 100),
        ) {
            let mut blocked = blocked;
            blocked[0] = false;
            blocked[99] = false;
            let grid = |informed| Grid { size: 10, blocked: blocked.clone(), weights: weights.clone(), goal: (9, 9), informed };
            let dijkstra = astar(&grid(false), (0, 0), SearchLimits::default());
            let informed = astar(&grid(true), (0, 0), SearchLimits::default());
            match (&dijkstra.outcome, &informed.outcome) {
                (SearchOutcome::Found { cost: a, nodes, .. }, SearchOutcome::Found { cost: b, .. }) => {
                    prop_assert!((a - b).abs() < 1e-9, "{a} vs {b}");
                    prop_assert_eq!(nodes.first(), Some(&(0, 0)));
                    prop_assert_eq!(nodes.last(), Some(&(9, 9)));
                    prop_assert!(informed.expanded <= dijkstra.expanded);
                }
                (SearchOutcome::Unreachable, SearchOutcome::Unreachable) => {}
                other => prop_assert!(false, "{other:?}"),
            }
        }
    }

    #[test]
    fn the_expansion_limit_is_reported() {
        let grid = Grid { size: 10, blocked: vec![false; 100], weights: vec![0.0; 100], goal: (9, 9), informed: false };
        let r = astar(&grid, (0, 0), SearchLimits { max_expansions: 5 });
        assert_eq!(r.outcome, SearchOutcome::LimitReached);
        assert_eq!(r.expanded, 5);
    }
}
