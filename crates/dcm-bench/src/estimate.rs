//! `dcm bench estimate`: the partner's intention estimated online, with no oracle, against the
//! oracle, case by case (docs/estimate.md).
//!
//! - **Cases**: `goal_change_150_to_m55` (150° → −55° at 6 s); `partner_goal_swing` with its
//!   partner changing their mind from 30° to 60° at 1.5 s; a seeded set of
//!   random partners on the catalogue's box ([`random_partners`]: K 0–200 N/m with at least 80 %
//!   of them from 10 N/m, D 0–50 N·s/m, the rotation's gains a tenth of them per m², goals
//!   within ±0.5 m and ±180°, one or two switches at random times, a quarter of the switches
//!   changing the gains too); and noise-only runs without switches, held for a minute each.
//! - **The robot** is told each task without its switches (`Task::without_switches`) and
//!   plans it once; the simulated partner has the switches, hidden. Each case runs twice under
//!   the hybrid MPC with replanning: with the estimator (no oracle), and with the oracle
//!   telling every switch as it happens. Both with sensor noise of 2 N, 1 mm, 0.2°.
//! - **A leader's switch** (K ≥ 10 N/m at it) moves the task's goal with the partner's: a
//!   follower's moves only their own, which exerts no force — unidentifiable, counted apart
//!   and kept out of the latency and error figures.
//! - **Per switch**: the detection latency (the first change raised within 2 s after it), and
//!   1 s after it the estimate's goal error and, where the estimate identifies it, K's relative
//!   error. **Per case**: the false alarms (changes raised outside every switch's 2 s), and
//!   whether the object ends within 5 cm and 5° of the task's last goal, with the estimator and
//!   with the oracle.

use std::path::PathBuf;
use std::time::Instant;

use dcm_core::rng::SplitMix64;
use dcm_core::{Partner, PartnerParams, Plan, Pose, Scenario, Task, Twist};
use dcm_server::control::{EstimatorSettings, MpcOptions, MpcRun, execute_mpc, mpc_settings, told_switches};
use dcm_server::sim::{WATCH_AFTER_SWITCH, disturbances_of, execution_settings_for};
use dcm_sim::SimPartner;
use serde::Serialize;

/// A change raised this long after a switch is its detection (s).
pub const DETECTION_WINDOW: f64 = 2.0;
/// The estimate is judged this long after each switch (s).
pub const JUDGED_AFTER: f64 = 1.0;
/// A noise-only run lasts this long (s).
pub const NOISE_ONLY_DURATION: f64 = 60.0;
/// The stiffness from which a partner's switch moves the shared goal (N/m): a leader's.
pub const LEADER_STIFFNESS: f64 = 10.0;

/// What to run.
#[derive(Clone, Debug)]
pub struct EstimateBenchOptions {
    /// The catalogue's directory.
    pub scenarios: PathBuf,
    /// Random partners.
    pub partners: usize,
    /// Noise-only runs.
    pub noise_only: usize,
    /// Seed of the partners, their switches and the sensor noise.
    pub seed: u64,
    /// Only these cases, by name (all when empty).
    pub only: Vec<String>,
    /// The MPC's ticks without a time budget or deadline (`MpcSettings::untimed`).
    pub untimed: bool,
}

impl Default for EstimateBenchOptions {
    fn default() -> Self {
        Self {
            scenarios: PathBuf::from("examples/scenarios"),
            partners: 20,
            noise_only: 10,
            seed: 1,
            only: Vec::new(),
            untimed: false,
        }
    }
}

/// One switch of a case, and how the estimator did on it.
#[derive(Clone, Debug, Serialize)]
pub struct SwitchOutcome {
    /// When (s).
    pub at: f64,
    /// The partner's goal from then on `[x, z, φ°]`.
    pub goal: [f64; 3],
    /// The partner's stiffness from then on (N/m, N/m, N·m/rad).
    pub stiffness: [f64; 3],
    /// Whether the partner's forces reveal it (a leader's switch).
    pub identifiable: bool,
    /// Seconds from the switch to the first change the estimator raised (none within 2 s:
    /// missed).
    pub detection_latency_s: Option<f64>,
    /// 1 s after the switch: the estimated goal's distance from the partner's in x, z (m).
    pub goal_error_m: Option<f64>,
    /// … and in φ (degrees).
    pub goal_error_deg: Option<f64>,
    /// … K's relative error, over the DoFs where the estimate identifies K (median of them).
    pub stiffness_rel_error: Option<f64>,
}

/// One case.
#[derive(Clone, Debug, Serialize)]
pub struct EstimateCase {
    /// Its name.
    pub name: String,
    /// `catalogue`, `random` or `noise-only`.
    pub kind: String,
    /// The partner at the start.
    pub partner: PartnerParams,
    /// Its switches, and how each went.
    pub switches: Vec<SwitchOutcome>,
    /// The task's last goal `[x, z, φ°]`.
    pub final_goal: [f64; 3],
    /// How the first plan came about, and its duration (s).
    pub planned: String,
    /// Simulated time with the estimator (s).
    pub simulated_s: f64,
    /// Changes raised outside every switch's detection window.
    pub false_alarms: usize,
    /// With the estimator: whether the object ends within 5 cm and 5° of the last goal.
    pub success: Option<bool>,
    /// … its final errors (m, degrees).
    pub final_error: Option<(f64, f64)>,
    /// Replans with the estimator: for the partner, and for a lost plan.
    pub replans: (usize, usize),
    /// The estimator run's replans: when, why and what came of them.
    pub replan_log: Vec<dcm_server::control::ReplanRecord>,
    /// The changes the estimator raised: when, in which DoF.
    pub detections: Vec<(f64, &'static str)>,
    /// With the oracle: whether it ends there.
    pub oracle_success: Option<bool>,
    /// … its final errors.
    pub oracle_final_error: Option<(f64, f64)>,
    /// Why a run did not happen or failed outright.
    pub error: Option<String>,
    /// Wall time of the case (ms).
    pub wall_ms: f64,
}

/// Totals.
#[derive(Clone, Debug, Serialize)]
pub struct EstimateBenchSummary {
    /// Median detection latency over the identifiable switches detected (s).
    pub detection_latency_s_median: f64,
    /// Its 90th percentile (s).
    pub detection_latency_s_p90: f64,
    /// False alarms of the noise-only runs, per 10 minutes of them.
    pub false_alarms_per_10_min: f64,
    /// False alarms over every run (noise-only or not), per 10 minutes simulated.
    pub false_alarms_per_10_min_all: f64,
    /// Median goal error in φ 1 s after an identifiable switch (degrees).
    pub goal_error_deg_median: f64,
    /// Median goal error in x, z 1 s after it (m).
    pub goal_error_m_median: f64,
    /// Median relative error of K 1 s after it, where identified.
    pub stiffness_rel_error_median: f64,
    /// Success with the estimator over the cases with switches.
    pub success_rate: f64,
    /// Success with the oracle over them.
    pub oracle_success_rate: f64,
    /// The estimator's success over the oracle's.
    pub success_ratio: f64,
    /// Switches in all, identifiable ones, unidentifiable ones (a follower's).
    pub switches: usize,
    /// Identifiable switches.
    pub identifiable: usize,
    /// Unidentifiable switches (counted apart).
    pub unidentifiable: usize,
    /// Identifiable switches not detected within 2 s.
    pub missed: usize,
    /// Noise-only time simulated (s).
    pub noise_only_s: f64,
    /// Cases that could not be run (no plan).
    pub not_run: usize,
}

/// The report.
#[derive(Clone, Debug, Serialize)]
pub struct EstimateBenchReport {
    /// Every case.
    pub cases: Vec<EstimateCase>,
    /// Totals.
    pub summary: EstimateBenchSummary,
}

/// A case to run: the task as it is (with its switches) and its kind.
struct CaseSpec {
    name: String,
    kind: &'static str,
    truth: Task,
}

/// The seeded random partners on the catalogue's box (`goal_change_150_to_m55`'s object, hands
/// and workspace): each with a goal and one or two switches (see the module's docs).
pub fn random_partners(base: &Task, count: usize, seed: u64) -> Vec<Task> {
    let mut rng = SplitMix64::new(seed);
    let draw_goal = |rng: &mut SplitMix64| {
        Pose::new(rng.unit() - 0.5, rng.unit() - 0.5, std::f64::consts::PI * (2.0 * rng.unit() - 1.0))
    };
    (0..count)
        .map(|i| {
            // One partner in five is a follower-like K < 10 N/m (at most 20 %: the rest lead).
            let gains = |rng: &mut SplitMix64, leader: bool| {
                let k = if leader { 10.0 + 190.0 * rng.unit() } else { 10.0 * rng.unit() };
                let d = 50.0 * rng.unit();
                ([k, k, 0.1 * k], [d, d, 0.1 * d])
            };
            let leader = i % 5 != 4;
            let (stiffness, damping) = gains(&mut rng, leader);
            let goal = draw_goal(&mut rng);
            let initial = PartnerParams { goal, goal_velocity: Twist::default(), stiffness, damping };
            let mut task = base.clone();
            task.name = format!("random_partner_{i:02}");
            task.variant = None;
            task.goal.pose = goal;
            task.goal_switches.clear();
            let mut switches = Vec::new();
            let count = 1 + (rng.unit() < 0.5) as usize;
            let mut at = 0.0;
            let mut params = initial;
            for _ in 0..count {
                at += 2.0 + 4.0 * rng.unit();
                let goal = draw_goal(&mut rng);
                params = PartnerParams { goal, ..params };
                if rng.unit() < 0.25 {
                    (params.stiffness, params.damping) = gains(&mut rng, leader);
                }
                switches.push((at, params));
                // A leader takes the shared goal with them; a follower's goal is their own.
                if params.stiffness[0] >= LEADER_STIFFNESS {
                    task.goal_switches.push((at, goal));
                }
            }
            task.partner = Some(Partner { initial, switches });
            task.time.max_total = task.time.max_total.max(at + 40.0);
            task
        })
        .collect()
}

fn cases(options: &EstimateBenchOptions) -> Result<Vec<CaseSpec>, String> {
    let load = |name: &str| -> Result<Task, String> {
        let path = options.scenarios.join(format!("{name}.toml"));
        Ok(Scenario::load(&path).map_err(|e| e.to_string())?.base().clone())
    };
    let mut all = Vec::new();
    let change = load("goal_change_150_to_m55")?;
    all.push(CaseSpec { name: change.full_name(), kind: "catalogue", truth: change.clone() });
    let mut swing = load("partner_goal_swing")?;
    // A second into the swing's 4.6 s, the partner turns for 60° instead (after the estimator's
    // 1 s warm-up, in which no change is raised).
    let at = 1.5;
    if let Some(p) = &mut swing.partner {
        let goal = Pose { phi: 60f64.to_radians(), ..p.initial.goal };
        p.switches = vec![(at, PartnerParams { goal, ..p.initial })];
        swing.goal_switches = vec![(at, goal)];
    }
    all.push(CaseSpec { name: "partner_goal_swing/30_to_60".into(), kind: "catalogue", truth: swing });
    for task in random_partners(&change, options.partners, options.seed) {
        all.push(CaseSpec { name: task.full_name(), kind: "random", truth: task });
    }
    for (i, mut task) in
        random_partners(&change, options.noise_only, options.seed.wrapping_add(1000)).into_iter().enumerate()
    {
        task.name = format!("noise_only_{i:02}");
        task.goal_switches.clear();
        if let Some(p) = &mut task.partner {
            p.switches.clear();
        }
        all.push(CaseSpec { name: task.full_name(), kind: "noise-only", truth: task });
    }
    if !options.only.is_empty() {
        if let Some(missing) = options.only.iter().find(|o| !all.iter().any(|c| &c.name == *o)) {
            return Err(format!("--only: no case `{missing}` in the bench"));
        }
        all.retain(|c| options.only.contains(&c.name));
    }
    Ok(all)
}

/// The first plan for the task as the robot is told it: its fixed structure solved, or the
/// bilevel planner's.
fn first_plan(told: &Task) -> Result<(Plan, String), String> {
    if told.structure.is_some() {
        let options = dcm_server::solve::SolveOptions { max_iterations: 300, ..Default::default() };
        let solved = dcm_server::solve::solve_task(told, &options).map_err(|e| e.to_string())?;
        let plan = solved.plan.ok_or_else(|| format!("no plan: {}", solved.message))?;
        Ok((plan, format!("solved: {}", solved.status)))
    } else {
        let planned = dcm_server::planning::plan_task(told, &Default::default(), None, &mut |_, _| {})
            .map_err(|e| e.to_string())?;
        let status = planned.report.status.name().to_string();
        let plan = planned.report.plan.ok_or_else(|| format!("the planner found no plan ({status})"))?;
        Ok((plan, format!("planned: {status}")))
    }
}

/// The final pose's errors against `goal` (m, degrees), and whether within 5 cm and 5°.
fn judged(run: &MpcRun, goal: Pose) -> ((f64, f64), bool) {
    let p = run.trace.touch.final_state.pose;
    let errors = ((p.x - goal.x).hypot(p.z - goal.z), (p.phi - goal.phi).abs().to_degrees());
    (errors, errors.0 <= 0.05 && errors.1 <= 5.0)
}

fn run_case(spec: &CaseSpec, options: &EstimateBenchOptions, index: u64) -> EstimateCase {
    let started = Instant::now();
    let truth = &spec.truth;
    let told = truth.without_switches();
    let partner = truth.partner.clone();
    let switches = partner.as_ref().map(|p| p.switches.clone()).unwrap_or_default();
    let final_goal = truth.goal_at(f64::INFINITY);
    let mut case = EstimateCase {
        name: spec.name.clone(),
        kind: spec.kind.into(),
        partner: partner.as_ref().map_or(
            PartnerParams {
                goal: told.goal.pose,
                goal_velocity: Twist::default(),
                stiffness: [0.0; 3],
                damping: [0.0; 3],
            },
            |p| p.initial,
        ),
        switches: switches
            .iter()
            .map(|(at, p)| SwitchOutcome {
                at: *at,
                goal: [p.goal.x, p.goal.z, p.goal.phi.to_degrees()],
                stiffness: p.stiffness,
                identifiable: p.stiffness[0] >= LEADER_STIFFNESS,
                detection_latency_s: None,
                goal_error_m: None,
                goal_error_deg: None,
                stiffness_rel_error: None,
            })
            .collect(),
        final_goal: [final_goal.x, final_goal.z, final_goal.phi.to_degrees()],
        planned: String::new(),
        simulated_s: 0.0,
        false_alarms: 0,
        success: None,
        final_error: None,
        replans: (0, 0),
        replan_log: Vec::new(),
        detections: Vec::new(),
        oracle_success: None,
        oracle_final_error: None,
        error: None,
        wall_ms: 0.0,
    };
    let (plan, planned) = match first_plan(&told) {
        Ok(p) => p,
        Err(e) => {
            case.error = Some(e);
            case.wall_ms = started.elapsed().as_secs_f64() * 1e3;
            return case;
        }
    };
    let end = plan.span().map_or(0.0, |(_, e)| e);
    case.planned = format!("{planned}, {:.2} s", end);
    let mut execute = execution_settings_for(&told);
    let watch_until = match switches.last() {
        Some((at, _)) => at + WATCH_AFTER_SWITCH,
        None => NOISE_ONLY_DURATION,
    };
    execute.settle = execute.settle.max(watch_until - end).min(600.0);
    let noise = disturbances_of([0.0; 4], &[], Some((2.0, 1e-3, 0.2)), options.seed.wrapping_add(index));
    let mut settings = match mpc_settings(100.0) {
        Ok(s) => s,
        Err(e) => {
            case.error = Some(e.to_string());
            return case;
        }
    };
    if options.untimed {
        settings = settings.untimed();
    }
    let sim_partner = || partner.clone().map(SimPartner::new);
    let estimated = MpcOptions { estimate: Some(EstimatorSettings::default()), ..MpcOptions::new(settings.clone()) };
    match execute_mpc(&plan, &told, sim_partner(), &execute, &noise, &estimated) {
        Ok(run) => {
            let (errors, success) = judged(&run, final_goal);
            (case.final_error, case.success) = (Some(errors), Some(success));
            case.simulated_s =
                run.trace.motion.trajectory.last().map_or(0.0, |(t, _)| *t) - plan.span().map_or(0.0, |(s, _)| s);
            let partner_replans = run
                .summary
                .replans
                .iter()
                .filter(|r| matches!(r.cause, dcm_server::control::ReplanCause::Partner { .. }));
            case.replans = (partner_replans.count(), run.summary.replans.len());
            case.replans.1 -= case.replans.0;
            case.replan_log = run.summary.replans.clone();
            judge_estimates(&mut case, &run, &switches);
        }
        Err(e) => case.error = Some(format!("with the estimator: {e}")),
    }
    if !switches.is_empty() {
        let oracle = MpcOptions { told: told_switches(truth), ..MpcOptions::new(settings) };
        match execute_mpc(&plan, &told, sim_partner(), &execute, &noise, &oracle) {
            Ok(run) => {
                let (errors, success) = judged(&run, final_goal);
                (case.oracle_final_error, case.oracle_success) = (Some(errors), Some(success));
            }
            Err(e) => case.error = Some(format!("with the oracle: {e}")),
        }
    }
    case.wall_ms = started.elapsed().as_secs_f64() * 1e3;
    case
}

/// Detections, false alarms and the estimate 1 s after each of `switches` (the truth's).
fn judge_estimates(case: &mut EstimateCase, run: &MpcRun, switches: &[(f64, PartnerParams)]) {
    let Some(estimate) = &run.summary.estimate else { return };
    let times: Vec<f64> = estimate.changes.iter().map(|c| c.t).collect();
    case.detections = estimate.changes.iter().map(|c| (c.t, c.dof)).collect();
    case.false_alarms =
        times.iter().filter(|t| !case.switches.iter().any(|s| **t >= s.at && **t < s.at + DETECTION_WINDOW)).count();
    for (s, (_, truth)) in case.switches.iter_mut().zip(switches) {
        s.detection_latency_s = times.iter().find(|t| **t >= s.at && **t < s.at + DETECTION_WINDOW).map(|t| t - s.at);
        let judged_at = s.at + JUDGED_AFTER;
        let Some(e) = run.estimates.iter().find(|e| e.t >= judged_at - 1e-9) else { continue };
        let goal = truth.goal.to_array();
        let (x, z, phi) = (&e.dofs[0], &e.dofs[1], &e.dofs[2]);
        if let (Some(gx), Some(gz)) = (x.goal, z.goal) {
            s.goal_error_m = Some((gx - goal[0]).hypot(gz - goal[1]));
        }
        s.goal_error_deg = phi.goal.map(|g| (g - goal[2]).abs().to_degrees());
        let errors: Vec<f64> = e
            .dofs
            .iter()
            .zip(truth.stiffness)
            .filter(|(d, k)| d.stiffness_identified && *k >= 1.0)
            .map(|(d, k)| (d.stiffness - k).abs() / k)
            .collect();
        if !errors.is_empty() {
            s.stiffness_rel_error = Some(crate::median(errors));
        }
    }
}

/// Runs the bench.
pub fn run(options: &EstimateBenchOptions) -> Result<EstimateBenchReport, String> {
    let all = cases(options)?;
    let cases: Vec<EstimateCase> = all.iter().enumerate().map(|(i, spec)| run_case(spec, options, i as u64)).collect();
    let summary = summarise(&cases);
    Ok(EstimateBenchReport { cases, summary })
}

fn summarise(cases: &[EstimateCase]) -> EstimateBenchSummary {
    let identifiable: Vec<&SwitchOutcome> =
        cases.iter().flat_map(|c| c.switches.iter()).filter(|s| s.identifiable).collect();
    let latencies: Vec<f64> = identifiable.iter().filter_map(|s| s.detection_latency_s).collect();
    let noise_only: Vec<&EstimateCase> = cases.iter().filter(|c| c.kind == "noise-only" && c.error.is_none()).collect();
    let noise_s: f64 = noise_only.iter().map(|c| c.simulated_s).sum();
    let noise_alarms: usize = noise_only.iter().map(|c| c.false_alarms).sum();
    let all_s: f64 = cases.iter().map(|c| c.simulated_s).sum();
    let all_alarms: usize = cases.iter().map(|c| c.false_alarms).sum();
    let with_switches: Vec<&EstimateCase> =
        cases.iter().filter(|c| !c.switches.is_empty() && c.success.is_some() && c.oracle_success.is_some()).collect();
    let rate = |f: &dyn Fn(&EstimateCase) -> bool| {
        if with_switches.is_empty() {
            f64::NAN
        } else {
            with_switches.iter().filter(|c| f(c)).count() as f64 / with_switches.len() as f64
        }
    };
    let success_rate = rate(&|c| c.success == Some(true));
    let oracle_success_rate = rate(&|c| c.oracle_success == Some(true));
    let per_10_min = |alarms: usize, s: f64| if s > 0.0 { alarms as f64 * 600.0 / s } else { f64::NAN };
    EstimateBenchSummary {
        detection_latency_s_median: crate::median(latencies.clone()),
        detection_latency_s_p90: crate::percentile(latencies, 0.9),
        false_alarms_per_10_min: per_10_min(noise_alarms, noise_s),
        false_alarms_per_10_min_all: per_10_min(all_alarms, all_s),
        goal_error_deg_median: crate::median(identifiable.iter().filter_map(|s| s.goal_error_deg).collect()),
        goal_error_m_median: crate::median(identifiable.iter().filter_map(|s| s.goal_error_m).collect()),
        stiffness_rel_error_median: crate::median(identifiable.iter().filter_map(|s| s.stiffness_rel_error).collect()),
        success_rate,
        oracle_success_rate,
        success_ratio: success_rate / oracle_success_rate,
        switches: cases.iter().map(|c| c.switches.len()).sum(),
        identifiable: identifiable.len(),
        unidentifiable: cases.iter().flat_map(|c| c.switches.iter()).filter(|s| !s.identifiable).count(),
        missed: identifiable.iter().filter(|s| s.detection_latency_s.is_none()).count(),
        noise_only_s: noise_s,
        not_run: cases.iter().filter(|c| c.success.is_none()).count(),
    }
}

/// The report as a table.
pub fn table(r: &EstimateBenchReport) -> String {
    let opt =
        |v: Option<f64>, scale: f64, digits: usize| v.map_or("—".into(), |v| format!("{:.*}", digits, v * scale));
    let ok = |v: Option<bool>| match v {
        Some(true) => "yes",
        Some(false) => "no",
        None => "—",
    };
    let mut out = format!(
        "{:<30} {:<10} {:>6} {:>8} {:>9} {:>8} {:>7} {:>6} {:>4} {:>6}\n",
        "case", "kind", "t sw", "latency", "goal cm", "goal °", "K err", "alarms", "ok", "oracle"
    );
    for c in &r.cases {
        let first = c.switches.first();
        out += &format!(
            "{:<30} {:<10} {:>6} {:>8} {:>9} {:>8} {:>7} {:>6} {:>4} {:>6}{}\n",
            c.name,
            c.kind,
            first.map_or("—".into(), |s| format!("{:.2}{}", s.at, if s.identifiable { "" } else { "*" })),
            opt(first.and_then(|s| s.detection_latency_s), 1.0, 2),
            opt(first.and_then(|s| s.goal_error_m), 100.0, 1),
            opt(first.and_then(|s| s.goal_error_deg), 1.0, 1),
            opt(first.and_then(|s| s.stiffness_rel_error), 100.0, 0),
            c.false_alarms,
            ok(c.success),
            ok(c.oracle_success),
            c.error.as_ref().map_or(String::new(), |e| format!("  ({e})"))
        );
        for s in c.switches.iter().skip(1) {
            out += &format!(
                "{:<30} {:<10} {:>6} {:>8} {:>9} {:>8} {:>7}\n",
                "",
                "",
                format!("{:.2}{}", s.at, if s.identifiable { "" } else { "*" }),
                opt(s.detection_latency_s, 1.0, 2),
                opt(s.goal_error_m, 100.0, 1),
                opt(s.goal_error_deg, 1.0, 1),
                opt(s.stiffness_rel_error, 100.0, 0)
            );
        }
    }
    let s = &r.summary;
    out += &format!(
        "\n{} switches, {} identifiable ({} missed), {} unidentifiable (*: a follower's, counted apart)\n",
        s.switches, s.identifiable, s.missed, s.unidentifiable
    );
    out += &format!(
        "detection latency median {:.2} s, p90 {:.2} s; 1 s after a switch: goal {:.1} cm, {:.1}° median, K {:.0} % median\n",
        s.detection_latency_s_median,
        s.detection_latency_s_p90,
        100.0 * s.goal_error_m_median,
        s.goal_error_deg_median,
        100.0 * s.stiffness_rel_error_median
    );
    out += &format!(
        "false alarms: {:.2} per 10 min of noise only ({:.0} s), {:.2} per 10 min over every run\n",
        s.false_alarms_per_10_min, s.noise_only_s, s.false_alarms_per_10_min_all
    );
    out += &format!(
        "success: {:.0} % with the estimator, {:.0} % with the oracle (ratio {:.2}); {} cases not run\n",
        100.0 * s.success_rate,
        100.0 * s.oracle_success_rate,
        s.success_ratio,
        s.not_run
    );
    out
}

/// The cases' names (for `--only`).
pub fn case_names(options: &EstimateBenchOptions) -> Result<Vec<String>, String> {
    Ok(cases(options)?.into_iter().map(|c| c.name).collect())
}
