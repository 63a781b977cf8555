//! `dcm solve SCENARIO`: the hybrid trajectory optimisation for a fixed structure of the motion.

use std::path::Path;

use dcm_core::impact::{ImpactMethod, ImpactSettings, problem_of};
use dcm_core::model::{Structure, StructureRow};
use dcm_core::nlp::{Convexification, Method, Settings, SqpSettings, check_blocks};
use dcm_core::rng::SplitMix64;
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions, check_plan};
use dcm_core::{Scenario, Side, Task};
use serde::Serialize;

use crate::error::{AppError, Field};

/// The summary `dcm solve` prints.
#[derive(Clone, Debug, Serialize)]
pub struct SolveSummary {
    /// Task (scenario/variant).
    pub task: String,
    /// Structure, one row per end-effector (`C` contact, `F` free).
    pub structure: Vec<String>,
    /// What was solved: a HOLM primitive (`Cnt&Sw2Cnt`) or `whole-path`.
    pub problem: dcm_core::plan::SegmentKind,
    /// NLP method: `interior-point` or `sqp`.
    pub method: String,
    /// Solver status.
    pub status: dcm_core::nlp::Status,
    /// The solver's message.
    pub message: String,
    /// Iterations of the NLP method.
    pub iterations: usize,
    /// Solve time (ms).
    pub solve_ms: f64,
    /// The NLP's objective where the solve ended (a local optimum when it converged).
    pub objective: f64,
    /// Decision variables.
    pub variables: usize,
    /// Constraint rows.
    pub constraints: usize,
    /// Contact changes the structure makes (a free phase followed by contact, per row).
    pub contact_changes: usize,
    /// Phase durations (s), when solved.
    pub phase_durations: Vec<f64>,
    /// Per end-effector, the contact angle of each contact run (degrees), when solved.
    pub contact_angles_deg: Vec<Vec<f64>>,
    /// Largest violation found by the independent checker, when solved.
    pub checker_worst: Option<(String, f64)>,
    /// Every iteration's statistics, when asked (`--trace`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace: Option<Vec<dcm_core::nlp::IterationStats>>,
    /// The plan, when solved (JSON only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<dcm_core::Plan>,
}

/// Parses `left=CFC,right=CCC` (or `CFC,CCC` in the end-effectors' order).
pub fn parse_structure(text: &str, sides: &[Side]) -> Result<Structure, AppError> {
    let refuse = |problem: String| AppError::option(Field::Structure, problem);
    let parts: Vec<&str> = text.split(',').map(str::trim).filter(|p| !p.is_empty()).collect();
    if parts.len() != sides.len() {
        return Err(refuse(format!("{} rows for {} end-effectors", parts.len(), sides.len())));
    }
    let mut rows = Vec::new();
    for (i, part) in parts.iter().enumerate() {
        let (side, phases) = match part.split_once('=') {
            Some((name, phases)) => {
                (Side::parse(name.trim()).ok_or_else(|| refuse(format!("unknown end-effector `{name}`")))?, phases)
            }
            None => (sides[i], *part),
        };
        let in_contact = phases
            .chars()
            .map(|c| match c {
                'C' | 'c' | '1' => Ok(true),
                'F' | 'f' | '0' => Ok(false),
                other => Err(refuse(format!("`{other}` is neither C (contact) nor F (free)"))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(StructureRow { end_effector: side, in_contact });
    }
    rows.sort_by_key(|r| r.end_effector);
    if rows.iter().map(|r| r.end_effector).collect::<Vec<_>>() != sides {
        return Err(refuse("rows must name the task's end-effectors".into()));
    }
    if rows.iter().any(|r| r.in_contact.len() != rows[0].in_contact.len() || r.in_contact.is_empty()) {
        return Err(refuse("every row needs the same, non-zero number of phases".into()));
    }
    Ok(Structure { rows })
}

/// What `dcm solve` was asked for.
#[derive(Clone, Debug, Default)]
pub struct SolveOptions {
    /// Structure of the motion (default: the scenario's).
    pub structure: Option<String>,
    /// Intervals per phase (default: the scenario's).
    pub knots: Option<usize>,
    /// SQP iteration limit.
    pub max_iterations: usize,
    /// Per-block convexified Hessian instead of the exact one (SQP).
    pub block_hessian: bool,
    /// The SQP instead of the interior point.
    pub sqp: bool,
    /// A variant of the scenario instead of its base task.
    pub variant: Option<String>,
    /// Keep every iteration's statistics in the summary (`dcm solve --trace`).
    pub trace: bool,
}

/// The scenario's base task, or its variant `variant`.
pub fn pick_task<'a>(scenario: &'a Scenario, variant: Option<&str>) -> Result<&'a Task, AppError> {
    match variant {
        None => Ok(scenario.base()),
        Some(name) => scenario.variant(name).ok_or_else(|| {
            let names: Vec<String> = scenario.tasks().iter().filter_map(|t| t.variant.clone()).collect();
            let problem = format!("{} has no variant `{name}` (it has: {})", scenario.name, names.join(", "));
            AppError::option(Field::Variant, problem)
        }),
    }
}

/// Loads the scenario, solves its base task (or `options.variant`) and returns the summary.
pub fn solve(path: &Path, options: &SolveOptions) -> Result<SolveSummary, AppError> {
    let scenario = Scenario::load(path)?;
    let task = pick_task(&scenario, options.variant.as_deref())?;
    solve_task(task, options)
}

/// The segment `dcm solve` solves for `task`: its structure (or `options.structure`), the
/// scenario's phase bounds, the knots asked for.
fn segment_of(task: &Task, options: &SolveOptions) -> Result<(Segment, Structure, SegmentSpec), AppError> {
    let refuse = |why: String| AppError::Task(format!("{}: {why}", task.full_name()));
    if task.impact.is_some() {
        return Err(refuse("impact-aware tasks are not a fixed-structure solve: plan them with `dcm plan`".into()));
    }
    let sides = task.agent.sides();
    let structure = match options.structure.as_deref() {
        Some(text) => parse_structure(text, &sides)?,
        None => task.structure.clone().ok_or_else(|| {
            refuse("the scenario has no [structure] to solve for: give a structure (e.g. left=CFC,right=CCC), or plan the task (the bilevel planner finds one)".into())
        })?,
    };
    let spec = SegmentSpec::from_task(task, &structure).map_err(|e| refuse(e.to_string()))?;
    // A fixed structure has a fixed number of phases: bounding the time between knots would
    // bound the whole motion, so a whole-path solve keeps the scenario's phase bounds (the
    // reference formulation; SPEC §2's tables are posed this way).
    let transcription = TranscriptionOptions {
        knots_per_phase: options.knots.unwrap_or(task.knots_per_phase),
        max_knot_interval: None,
        ..TranscriptionOptions::for_task(task)
    };
    let segment = Segment::new(spec.clone(), transcription).map_err(|e| refuse(e.to_string()))?;
    Ok((segment, structure, spec))
}

/// Solves `task` for its structure (or `options.structure`) and returns the summary.
pub fn solve_task(task: &Task, options: &SolveOptions) -> Result<SolveSummary, AppError> {
    if options.max_iterations == 0 {
        return Err(AppError::option(Field::MaxIterations, "must be at least 1, got 0"));
    }
    if options.knots == Some(0) {
        return Err(AppError::option(Field::KnotsPerPhase, "must be at least 1, got 0"));
    }
    let (segment, structure, spec) = segment_of(task, options)?;
    let sides = task.agent.sides();
    let convexification =
        if options.block_hessian { Convexification::BlockEigenvalues } else { Convexification::Exact };
    let method = if options.sqp { Method::Sqp } else { Method::InteriorPoint };
    let settings = Settings::builder()
        .method(method)
        .max_iterations(options.max_iterations)
        .sqp(SqpSettings { convexification, ..SqpSettings::default() })
        .build()
        .map_err(|e| AppError::option(Field::MaxIterations, e.to_string()))?;
    let solution = segment.solve(&Seed::Interpolated, &settings).map_err(|e| AppError::Task(e.to_string()))?;
    let r = &solution.result;
    let mut summary = SolveSummary {
        task: task.full_name(),
        structure: structure
            .rows
            .iter()
            .map(|row| format!("{}={}", row.end_effector, Structure::row_string(row)))
            .collect(),
        problem: segment.kind(),
        method: method.name().to_string(),
        status: r.status,
        message: r.message.clone(),
        iterations: r.iteration_count(),
        solve_ms: r.solve_ms,
        objective: r.objective,
        variables: segment.variables(),
        constraints: segment.problem().num_constraints(),
        contact_changes: structure.rows.iter().map(|r| r.in_contact.windows(2).filter(|w| !w[0] && w[1]).count()).sum(),
        phase_durations: Vec::new(),
        contact_angles_deg: Vec::new(),
        checker_worst: None,
        trace: options.trace.then(|| r.iterations.clone()),
        plan: None,
    };
    if let Some(plan) = solution.plan {
        summary.phase_durations = plan.phases.iter().map(|p| p.duration).collect();
        summary.contact_angles_deg = (0..sides.len())
            .map(|e| {
                let mut angles: Vec<f64> = Vec::new();
                let mut previous = false;
                for knot in &plan.knots {
                    let ee = &knot.end_effectors[e];
                    if ee.in_contact && !previous {
                        angles.push(ee.contact_angle.unwrap_or(f64::NAN).to_degrees());
                    }
                    previous = ee.in_contact;
                }
                angles
            })
            .collect();
        let report = check_plan(&plan, &spec);
        let (name, value) = report.worst();
        summary.checker_worst = Some((report.refused.clone().unwrap_or_else(|| name.to_string()), value));
        summary.plan = Some(plan);
    }
    Ok(summary)
}

/// The iterations in words, one line each as IPOPT prints them: the objective, the
/// constraint violation and the scaled dual and complementarity residuals, the Hessian's shift
/// δ and augmentation ρ, the step length (`s` after a second-order correction), and each
/// method's own figures.
pub fn describe_trace(trace: &[dcm_core::nlp::IterationStats]) -> String {
    use dcm_core::nlp::MethodIteration;
    let mut out = String::from("iter    objective     inf_pr     inf_du      compl    delta      rho  alpha   own\n");
    for it in trace {
        let own = match &it.method {
            MethodIteration::Sqp(s) => format!(
                "qp {:>3} it, penalty {:.1e}{}{}",
                s.qp_iterations,
                s.penalty,
                if s.elastic { ", elastic" } else { "" },
                if s.convexified { ", convexified" } else { "" }
            ),
            MethodIteration::InteriorPoint(i) => format!(
                "mu {:.1e}, {} factorisations{}",
                i.barrier,
                i.factorisations,
                if i.restoration { ", restoration" } else { "" }
            ),
        };
        out += &format!(
            "{:>4} {:>12.5e} {:>10.3e} {:>10.3e} {:>10.3e} {:>8.1e} {:>8.1e} {:>6.3}{} {own}\n",
            it.iteration,
            it.objective,
            it.constraint_violation,
            it.kkt.dual,
            it.kkt.complementarity,
            it.regularization,
            it.augmentation,
            it.step_length,
            if it.second_order_correction { "s" } else { " " },
        );
    }
    out
}

/// The summary in words (with the iterations first, when traced).
pub fn describe(s: &SolveSummary) -> String {
    let mut out = s.trace.as_deref().map(describe_trace).unwrap_or_default();
    out += &format!(
        "{}: {} [{}], {} variables, {} constraints\n{} ({}) after {} iterations in {:.1} ms: {}\n",
        s.task,
        s.problem,
        s.structure.join(", "),
        s.variables,
        s.constraints,
        s.status,
        s.method,
        s.iterations,
        s.solve_ms,
        s.message
    );
    if s.plan.is_some() {
        let durations: Vec<String> = s.phase_durations.iter().map(|d| format!("{d:.3}")).collect();
        out.push_str(&format!("phase durations (s): {}\n", durations.join(", ")));
        for (row, angles) in s.structure.iter().zip(&s.contact_angles_deg) {
            let a: Vec<String> = angles.iter().map(|v| format!("{v:.1}°")).collect();
            out.push_str(&format!("contact angles {}: {}\n", row.split('=').next().unwrap_or(""), a.join(", ")));
        }
        if let Some((name, value)) = &s.checker_worst {
            out.push_str(&format!("independent check: largest violation {value:.2e} ({name})\n"));
        }
    } else {
        out.push_str("no plan: the solve did not converge\n");
    }
    out
}

/// One block of `dcm solve --check-derivatives`.
#[derive(Clone, Debug, Serialize)]
pub struct BlockDerivatives {
    /// The block's name, e.g. `dynamics/3`.
    pub name: String,
    /// Largest relative error of its Jacobian: |AD − FD| / max(1, |AD|, |FD|).
    pub jacobian_error: f64,
    /// Largest relative error of its weighted Hessian, over every pair of its free variables.
    pub hessian_error: f64,
}

/// What `dcm solve --check-derivatives` prints.
#[derive(Clone, Debug, Serialize)]
pub struct DerivativeReport {
    /// Task (scenario/variant).
    pub task: String,
    /// The problem checked: the HOLM name or `whole-path`, or the impact transcriptions.
    pub problem: String,
    /// Decision variables.
    pub variables: usize,
    /// Where: the solver's seed, each free variable moved by up to `perturbation` (seeded).
    pub perturbation: f64,
    /// Central-difference step.
    pub step: f64,
    /// Errors at or below this pass.
    pub tolerance: f64,
    /// Every block, in the problem's order (a cost term's name is prefixed `cost:`).
    pub blocks: Vec<BlockDerivatives>,
    /// The largest error of any block.
    pub max_error: f64,
    /// The block with it.
    pub worst_block: Option<String>,
    /// `max_error ≤ tolerance`.
    pub ok: bool,
}

const DERIVATIVE_STEP: f64 = 1e-6;
const DERIVATIVE_TOLERANCE: f64 = 1e-4;
const PERTURBATION: f64 = 1e-2;

/// Loads the scenario and checks the derivatives of its base task's (or `options.variant`'s)
/// problem: every block's Jacobian and Hessian against central differences.
pub fn check_derivatives(path: &Path, options: &SolveOptions) -> Result<DerivativeReport, AppError> {
    let scenario = Scenario::load(path)?;
    let task = pick_task(&scenario, options.variant.as_deref())?;
    check_task_derivatives(task, options)
}

/// Checks every block of the problem `dcm solve` would solve for `task` (for an impact task:
/// of both impact transcriptions, aware and agnostic), at the seed moved by up to 1e-2 in each
/// free variable, with constraint weights in [−1, 1] (both from a fixed seed).
pub fn check_task_derivatives(task: &Task, options: &SolveOptions) -> Result<DerivativeReport, AppError> {
    let label = task.full_name();
    let mut rng = SplitMix64::new(1);
    let mut blocks = Vec::new();
    let mut variables = 0;
    let refuse = |e: String| AppError::Task(format!("{label}: {e}"));
    let mut check = |prefix: &str, problem: &dcm_core::nlp::Problem, seed: &[f64]| -> Result<(), AppError> {
        variables += problem.num_variables();
        let (lo, hi) = problem.variable_bounds();
        let x: Vec<f64> = seed
            .iter()
            .enumerate()
            .map(|(j, v)| (v + PERTURBATION * (2.0 * rng.unit() - 1.0)).clamp(lo[j], hi[j]))
            .collect();
        let weights: Vec<f64> = (0..problem.num_constraints()).map(|_| 2.0 * rng.unit() - 1.0).collect();
        let checks = check_blocks(problem, &x, &weights, DERIVATIVE_STEP).map_err(|e| refuse(e.to_string()))?;
        blocks.extend(checks.into_iter().map(|c| BlockDerivatives {
            name: format!("{prefix}{}{}", if c.cost { "cost:" } else { "" }, c.name),
            jacobian_error: c.jacobian_error,
            hessian_error: c.hessian_error,
        }));
        Ok(())
    };
    let problem_name = if task.impact.is_some() {
        for method in ImpactMethod::ALL {
            let settings = ImpactSettings::for_task(task, method);
            let (problem, seed) = problem_of(task, &settings).map_err(|e| refuse(e.to_string()))?;
            check(&format!("{}/", method.name()), &problem, &seed)?;
        }
        "impact-aware and impact-agnostic".to_string()
    } else {
        let (segment, _, _) = segment_of(task, options)?;
        let seed = segment.seed(&Seed::Interpolated).map_err(|e| refuse(e.to_string()))?;
        check("", segment.problem(), &seed)?;
        segment.name()
    };
    let worst = blocks
        .iter()
        .max_by(|a, b| a.jacobian_error.max(a.hessian_error).total_cmp(&b.jacobian_error.max(b.hessian_error)));
    let max_error = worst.map_or(0.0, |b| b.jacobian_error.max(b.hessian_error));
    Ok(DerivativeReport {
        task: task.full_name(),
        problem: problem_name,
        variables,
        perturbation: PERTURBATION,
        step: DERIVATIVE_STEP,
        tolerance: DERIVATIVE_TOLERANCE,
        worst_block: worst.map(|b| b.name.clone()),
        ok: max_error <= DERIVATIVE_TOLERANCE,
        max_error,
        blocks,
    })
}

/// The derivative check in words: one line per block, then the verdict.
pub fn describe_derivatives(r: &DerivativeReport) -> String {
    let mut out = format!(
        "{}: {} ({} variables), derivatives against central differences (step {:.0e}) at the seed moved by up to {:.0e}\n",
        r.task, r.problem, r.variables, r.step, r.perturbation
    );
    out.push_str(&format!("{:<40} {:>14} {:>14}\n", "block", "jacobian", "hessian"));
    for b in &r.blocks {
        out.push_str(&format!("{:<40} {:>14.2e} {:>14.2e}\n", b.name, b.jacobian_error, b.hessian_error));
    }
    out.push_str(&format!(
        "{} blocks; largest error {:.2e}{} — {}\n",
        r.blocks.len(),
        r.max_error,
        r.worst_block.as_ref().map_or(String::new(), |b| format!(" ({b})")),
        if r.ok { format!("ok (≤ {:.0e})", r.tolerance) } else { format!("FAILED (> {:.0e})", r.tolerance) }
    ));
    out
}
