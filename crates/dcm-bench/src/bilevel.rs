//! `dcm bench bilevel`: the bilevel planner on SPEC §5's five task groups (seeded tasks with
//! random start contacts, grouped by the rotation they need) and the goal-change scenario,
//! next to the reference's table.

use std::path::Path;

use dcm_core::nlp::Method;
use dcm_core::{ContactAngle, Pose, Scenario, Side};
use dcm_search::{GridSettings, PlanStatus, Planner, PlannerSettings, StateSpace, plan_with_switches};
use serde::Serialize;

use super::median;

/// SPEC §5 [ref] per group: name, Δφ range (degrees), graph size, first segment (s), per
/// segment (s), full path with HOLM (s).
pub const REFERENCE: [(&str, f64, f64, usize, f64, f64, f64); 5] = [
    ("i", 0.0, 20.0, 1_011, 0.24, 0.24, 0.02),
    ("ii", 20.0, 120.0, 11_567, 1.08, 0.45, 0.09),
    ("iii", 120.0, 140.0, 18_510, 1.52, 0.53, 0.13),
    ("iv", 140.0, 200.0, 47_097, 4.86, 1.07, 0.18),
    ("v", 200.0, 360.0, 102_329, 8.23, 2.93, 0.25),
];

/// One group's figures (medians over its tasks unless said otherwise).
#[derive(Clone, Debug, Serialize)]
pub struct GroupRow {
    /// `i` … `v`.
    pub group: String,
    /// Δφ range (degrees).
    pub rotation_deg: (f64, f64),
    /// Tasks run.
    pub tasks: usize,
    /// Share of tasks planned to the goal (status OK, within 5 cm and 5°).
    pub success_rate: f64,
    /// Contact changes.
    pub contact_changes: f64,
    /// Segments.
    pub segments: f64,
    /// Nodes of the largest search.
    pub graph_size: f64,
    /// Time to the first segment (ms).
    pub first_segment_ms: f64,
    /// Solve time per segment (ms).
    pub per_segment_ms: f64,
    /// Whole plan (ms).
    pub full_path_ms: f64,
    /// Motion horizon (s).
    pub horizon_s: f64,
    /// Segments that fell back to the interpolated trajectory (total over the tasks).
    pub fallbacks: usize,
    /// Failed segments rescued by another structure (total).
    pub rescues: usize,
    /// Tasks where a rescue happened and the goal was reached.
    pub rescued_tasks: usize,
    /// Why each failed task failed.
    pub failures: Vec<String>,
    /// [ref] graph size, first segment, per segment and full path (ms).
    pub reference: (usize, f64, f64, f64),
}

/// The goal-change scenario.
#[derive(Clone, Debug, Serialize)]
pub struct GoalChange {
    /// Scenario.
    pub scenario: String,
    /// Latency of the replanned first segment (ms).
    pub first_segment_ms: f64,
    /// Time for the rest of the replanned path (ms).
    pub rest_ms: f64,
    /// Whether the final plan reaches the new goal.
    pub reached_goal: bool,
    /// [ref] first segment and rest (ms).
    pub reference: (f64, f64),
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct BilevelReport {
    /// The base scenario the tasks come from.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// The NLP method of every segment (`interior-point` or `sqp`).
    pub method: String,
    /// Groups.
    pub groups: Vec<GroupRow>,
    /// The goal change.
    pub goal_change: GoalChange,
    /// Peak resident memory of the process over the bench (MB).
    pub peak_rss_mb: f64,
}

/// One task's figures.
struct TaskRun {
    ok: bool,
    changes: usize,
    segments: usize,
    graph: usize,
    first_ms: f64,
    per_segment_ms: Vec<f64>,
    total_ms: f64,
    horizon: f64,
    fallbacks: usize,
    rescues: usize,
}

/// Peak resident set size (MB) from /proc, or NaN where there is none.
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Runs the bench: `per_group` tasks per group from `scenario`'s base task, seeded.
pub fn run(
    scenario: &Path,
    goal_change: &Path,
    per_group: usize,
    seed: u64,
    grid_settings: GridSettings,
    method: Method,
) -> Result<BilevelReport, String> {
    let base = Scenario::load(scenario).map_err(|e| e.to_string())?.base().clone();
    let grid = StateSpace::new(&base, GridSettings::default()).map_err(|e| e.to_string())?;
    let mut rng = dcm_core::rng::SplitMix64::new(seed);
    let mut groups = Vec::new();
    for &(name, lo, hi, ref_graph, ref_first, ref_per, ref_full) in &REFERENCE {
        let mut rows: Vec<TaskRun> = Vec::new();
        let mut failures = Vec::new();
        for _ in 0..per_group {
            // A rotation in the group's range, either way, and random feasible start contacts.
            let delta = (lo + (hi - lo) * rng.unit()).to_radians() * if rng.unit() < 0.5 { -1.0 } else { 1.0 };
            // Feasible as the outer level's rules have it, the partner's torque included: the
            // hands hold the object at rest at the start (its partner aims at the task's goal).
            let goal = Pose::new(base.start.pose.x, base.start.pose.z, base.start.pose.phi + delta);
            let mut grid = grid.clone();
            let partner = base.partner.as_ref().map(|p| dcm_core::PartnerParams { goal, ..p.initial });
            grid.set_partner(partner.as_ref());
            let holds = |l: u16, r: u16| {
                let state = dcm_search::DiscreteState { phi: 0, left: l, right: r };
                grid.is_feasible(&state) && grid.holds_against_partner(&state)
            };
            if !(0..16).any(|l| (0..16).any(|r| holds(l, r))) {
                failures.push(format!("Δφ {:.0}°: no start contacts hold against the partner", delta.to_degrees()));
                rows.push(TaskRun {
                    ok: false,
                    changes: 0,
                    segments: 0,
                    graph: 0,
                    first_ms: f64::NAN,
                    per_segment_ms: Vec::new(),
                    total_ms: f64::NAN,
                    horizon: 0.0,
                    fallbacks: 0,
                    rescues: 0,
                });
                continue;
            }
            let (left, right) = loop {
                let (l, r) = ((rng.unit() * 16.0) as u16 % 16, (rng.unit() * 16.0) as u16 % 16);
                if holds(l, r) {
                    break (l, r);
                }
            };
            let mut task = base.clone();
            task.structure = None;
            task.start_contacts = vec![
                ContactAngle { side: Side::Left, beta: grid.slot_angle(left) },
                ContactAngle { side: Side::Right, beta: grid.slot_angle(right) },
            ];
            task.goal.pose = goal;
            // The scenario's time bound is for the turn it asks for; a longer turn gets
            // proportionally more (the bound holds for the whole plan).
            let asked = (base.goal.pose.phi - base.start.pose.phi).abs().max(1e-9);
            task.time.max_total = base.time.max_total * (delta.abs() / asked).max(1.0);
            // The partner wants the same goal (the scenario's partner aims at the scenario's).
            if let Some(p) = &mut task.partner {
                p.initial.goal = task.goal.pose;
            }
            let mut settings = PlannerSettings { grid: grid_settings, ..PlannerSettings::for_task(&task) };
            settings.solver.method = method;
            let planner = Planner::new(&task, settings).map_err(|e| e.to_string())?;
            let o = planner.plan(&mut |_, _| {});
            let reached = o.plan.as_ref().and_then(|p| p.knots.last()).is_some_and(|k| {
                (k.pose.x - task.goal.pose.x).hypot(k.pose.z - task.goal.pose.z) < 0.05
                    && (k.pose.phi - task.goal.pose.phi).abs() < 5f64.to_radians()
            });
            let ok = o.status == PlanStatus::Ok && reached;
            if !ok {
                let end = o.plan.as_ref().and_then(|p| p.knots.last()).map(|k| k.pose);
                failures.push(match (&o.status, end) {
                    (PlanStatus::Infeasible(why), _) => {
                        format!("Δφ {:.2}°, slots {left}/{right}: INFEASIBLE: {why}", delta.to_degrees())
                    }
                    (PlanStatus::Ok | PlanStatus::Incomplete(_), Some(p)) => format!(
                        "Δφ {:.2}°, slots {left}/{right}: ended at ({:.3}, {:.3}, {:.1}°), {} fallbacks; segments {}",
                        delta.to_degrees(),
                        p.x,
                        p.z,
                        p.phi.to_degrees(),
                        o.fallbacks,
                        o.segments
                            .iter()
                            .map(|s| format!(
                                "{} {}{}",
                                s.transition,
                                s.status,
                                if s.exact_goal { " (exact)" } else { "" }
                            ))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    (PlanStatus::Ok | PlanStatus::Incomplete(_), None) => {
                        format!("Δφ {:.0}°: no plan", delta.to_degrees())
                    }
                    (PlanStatus::Cancelled | PlanStatus::DeadlineExceeded, _) => {
                        format!("Δφ {:.0}°: stopped: {:?}", delta.to_degrees(), o.status)
                    }
                });
            }
            let per: Vec<f64> = o.segments.iter().filter(|s| !s.fallback).map(|s| s.solve_ms).collect();
            let horizon = o.plan.as_ref().and_then(|p| p.span()).map_or(0.0, |(a, b)| b - a);
            rows.push(TaskRun {
                ok,
                changes: o.contact_changes,
                segments: o.segments.len(),
                graph: o.graph_size,
                first_ms: o.first_segment_ms,
                per_segment_ms: per,
                total_ms: o.total_ms,
                horizon,
                fallbacks: o.fallbacks,
                rescues: o.rescues,
            });
        }
        // Over the tasks that were posed (one with no start to hold has no timings).
        let m = |f: &dyn Fn(&TaskRun) -> f64| median(rows.iter().map(f).filter(|v| !v.is_nan()).collect());
        groups.push(GroupRow {
            group: name.into(),
            rotation_deg: (lo, hi),
            tasks: rows.len(),
            success_rate: rows.iter().filter(|r| r.ok).count() as f64 / rows.len().max(1) as f64,
            contact_changes: m(&|r| r.changes as f64),
            segments: m(&|r| r.segments as f64),
            graph_size: m(&|r| r.graph as f64),
            first_segment_ms: m(&|r| r.first_ms),
            per_segment_ms: median(rows.iter().flat_map(|r| r.per_segment_ms.iter().copied()).collect()),
            full_path_ms: m(&|r| r.total_ms),
            horizon_s: m(&|r| r.horizon),
            fallbacks: rows.iter().map(|r| r.fallbacks).sum(),
            rescues: rows.iter().map(|r| r.rescues).sum(),
            rescued_tasks: rows.iter().filter(|r| r.rescues > 0 && r.ok).count(),
            failures,
            reference: (ref_graph, ref_first * 1e3, ref_per * 1e3, ref_full * 1e3),
        });
    }
    let change_task = Scenario::load(goal_change).map_err(|e| e.to_string())?.base().clone();
    let mut settings = PlannerSettings { grid: grid_settings, ..PlannerSettings::for_task(&change_task) };
    settings.solver.method = method;
    let (session, _) = plan_with_switches(&change_task, settings, &mut |_, _| {}).map_err(|e| e.to_string())?;
    let replan = session.replans().first().ok_or("the goal-change scenario has no switch")?;
    let goal_change = GoalChange {
        scenario: goal_change.display().to_string(),
        first_segment_ms: replan.first_segment_ms,
        rest_ms: replan.rest_ms,
        reached_goal: session.reached_goal(),
        reference: (950.0, 1130.0),
    };
    Ok(BilevelReport {
        scenario: scenario.display().to_string(),
        seed,
        method: method.name().to_string(),
        groups,
        goal_change,
        peak_rss_mb: peak_rss_mb(),
    })
}

/// The report as a table.
pub fn table(r: &BilevelReport) -> String {
    let mut out = format!(
        "Bilevel planner: {} tasks per group from {} (seed {}), segments solved by the {}\n",
        r.groups.first().map_or(0, |g| g.tasks),
        r.scenario,
        r.seed,
        r.method
    );
    out += "group  Δφ (°)    tasks success changes segs  graph  first ms  per-seg ms  full ms  fallbacks rescues | [ref] graph  first ms  per-seg ms  full ms\n";
    for g in &r.groups {
        out += &format!(
            "{:<5} {:>3.0}–{:<4.0} {:>5} {:>6.0}% {:>7.1} {:>5.1} {:>6.0} {:>9.1} {:>11.1} {:>8.1} {:>9} {:>7} | {:>11} {:>9.0} {:>11.0} {:>8.0}\n",
            g.group,
            g.rotation_deg.0,
            g.rotation_deg.1,
            g.tasks,
            100.0 * g.success_rate,
            g.contact_changes,
            g.segments,
            g.graph_size,
            g.first_segment_ms,
            g.per_segment_ms,
            g.full_path_ms,
            g.fallbacks,
            g.rescues,
            g.reference.0,
            g.reference.1,
            g.reference.2,
            g.reference.3
        );
    }
    for g in &r.groups {
        for f in &g.failures {
            out += &format!("  group {} failed: {f}\n", g.group);
        }
    }
    let c = &r.goal_change;
    out += &format!(
        "goal change ({}): replanned first segment {:.1} ms, the rest {:.1} ms, goal reached: {} ([ref] 950 ms, 1130 ms)\n",
        c.scenario, c.first_segment_ms, c.rest_ms, c.reached_goal
    );
    out += &format!(
        "peak resident memory {:.0} MB; medians over the tasks; [ref] full path is the reference's HOLM column\n",
        r.peak_rss_mb
    );
    out
}
