//! `dcm solve SCENARIO`: the hybrid trajectory optimisation for a fixed structure of the motion.

use std::path::Path;

use dcm_core::model::{Structure, StructureRow};
use dcm_core::nlp::{Convexification, Method, Settings};
use dcm_core::transcription::{Seed, Segment, SegmentSpec, TranscriptionOptions, check_plan};
use dcm_core::{Scenario, Side, Task};
use serde::Serialize;

/// The summary `dcm solve` prints.
#[derive(Debug, Serialize)]
pub struct SolveSummary {
    /// Task (scenario/variant).
    pub task: String,
    /// Structure, one row per end-effector (`C` contact, `F` free).
    pub structure: Vec<String>,
    /// HOLM name or `whole-path`.
    pub problem: String,
    /// NLP method: `interior-point` or `sqp`.
    pub method: String,
    /// Solver status.
    pub status: String,
    /// The solver's message.
    pub message: String,
    /// SQP iterations.
    pub iterations: usize,
    /// Solve time (ms).
    pub solve_ms: f64,
    /// Decision variables.
    pub variables: usize,
    /// Constraint rows.
    pub constraints: usize,
    /// Phase durations (s), when solved.
    pub phase_durations: Vec<f64>,
    /// Per end-effector, the contact angle of each contact run (degrees), when solved.
    pub contact_angles_deg: Vec<Vec<f64>>,
    /// Largest violation found by the independent checker, when solved.
    pub checker_worst: Option<(String, f64)>,
    /// The plan, when solved (JSON only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<dcm_core::Plan>,
}

/// Parses `left=CFC,right=CCC` (or `CFC,CCC` in the end-effectors' order).
pub fn parse_structure(text: &str, sides: &[Side]) -> Result<Structure, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).filter(|p| !p.is_empty()).collect();
    if parts.len() != sides.len() {
        return Err(format!("--structure: {} rows for {} end-effectors", parts.len(), sides.len()));
    }
    let mut rows = Vec::new();
    for (i, part) in parts.iter().enumerate() {
        let (side, phases) = match part.split_once('=') {
            Some((name, phases)) => {
                (Side::parse(name.trim()).ok_or_else(|| format!("--structure: unknown end-effector `{name}`"))?, phases)
            }
            None => (sides[i], *part),
        };
        let in_contact = phases
            .chars()
            .map(|c| match c {
                'C' | 'c' | '1' => Ok(true),
                'F' | 'f' | '0' => Ok(false),
                other => Err(format!("--structure: `{other}` is neither C (contact) nor F (free)")),
            })
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(StructureRow { end_effector: side, in_contact });
    }
    rows.sort_by_key(|r| r.end_effector);
    if rows.iter().map(|r| r.end_effector).collect::<Vec<_>>() != sides {
        return Err("--structure: rows must name the task's end-effectors".into());
    }
    if rows.iter().any(|r| r.in_contact.len() != rows[0].in_contact.len() || r.in_contact.is_empty()) {
        return Err("--structure: every row needs the same, non-zero number of phases".into());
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
}

/// The scenario's base task, or its variant `variant`.
pub fn pick_task<'a>(scenario: &'a Scenario, variant: Option<&str>) -> Result<&'a Task, String> {
    match variant {
        None => Ok(scenario.base()),
        Some(name) => scenario.variant(name).ok_or_else(|| {
            let names: Vec<String> = scenario.tasks().iter().filter_map(|t| t.variant.clone()).collect();
            format!("--variant: {} has no variant `{name}` (it has: {})", scenario.name, names.join(", "))
        }),
    }
}

/// Loads the scenario, solves its base task (or `options.variant`) and returns the summary.
pub fn solve(path: &Path, options: &SolveOptions) -> Result<SolveSummary, String> {
    let scenario = Scenario::load(path).map_err(|e| e.to_string())?;
    let task = pick_task(&scenario, options.variant.as_deref())?;
    solve_task(task, options)
}

/// Solves `task` for its structure (or `options.structure`) and returns the summary.
pub fn solve_task(task: &Task, options: &SolveOptions) -> Result<SolveSummary, String> {
    let (structure, knots, max_iterations) = (options.structure.as_deref(), options.knots, options.max_iterations);
    if task.impact.is_some() {
        return Err(format!(
            "{}: impact-aware tasks are not a fixed-structure solve: plan them with `dcm plan`",
            task.full_name()
        ));
    }
    let sides = task.agent.sides();
    let structure = match structure {
        Some(text) => parse_structure(text, &sides)?,
        None => task.structure.clone().ok_or_else(|| {
            format!(
                "{}: the scenario has no [structure]; give one with --structure (e.g. left=CFC,right=CCC)",
                task.full_name()
            )
        })?,
    };
    let spec = SegmentSpec::from_task(task, &structure).map_err(|e| format!("{}: {e}", task.full_name()))?;
    // A fixed structure has a fixed number of phases: bounding the time between knots would
    // bound the whole motion, so a whole-path solve keeps the scenario's phase bounds (the
    // reference formulation; SPEC §2's tables are posed this way).
    let transcription = TranscriptionOptions {
        knots_per_phase: knots.unwrap_or(task.knots_per_phase),
        max_knot_interval: None,
        ..TranscriptionOptions::for_task(task)
    };
    let segment = Segment::new(spec.clone(), transcription).map_err(|e| format!("{}: {e}", task.full_name()))?;
    let convexification =
        if options.block_hessian { Convexification::BlockEigenvalues } else { Convexification::Exact };
    let method = if options.sqp { Method::Sqp } else { Method::InteriorPoint };
    let settings = Settings::builder()
        .method(method)
        .max_iterations(max_iterations)
        .convexification(convexification)
        .build()
        .map_err(|e| format!("--max-iterations: {e}"))?;
    let solution = segment.solve(&Seed::Interpolated, &settings).map_err(|e| e.to_string())?;
    let r = &solution.result;
    let mut summary = SolveSummary {
        task: task.full_name(),
        structure: structure
            .rows
            .iter()
            .map(|row| format!("{}={}", row.end_effector, Structure::row_string(row)))
            .collect(),
        problem: segment.name(),
        method: if options.sqp { "sqp" } else { "interior-point" }.to_string(),
        status: r.status.name().to_string(),
        message: r.message.clone(),
        iterations: r.iteration_count(),
        solve_ms: r.solve_ms,
        variables: segment.variables(),
        constraints: segment.problem().num_constraints(),
        phase_durations: Vec::new(),
        contact_angles_deg: Vec::new(),
        checker_worst: None,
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

/// The summary in words.
pub fn describe(s: &SolveSummary) -> String {
    let mut out = format!(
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
