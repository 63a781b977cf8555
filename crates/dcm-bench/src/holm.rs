//! `dcm bench holm`: every HOLM primitive on a seeded task set, solved by dcm and by an
//! equivalent CasADi + IPOPT formulation (`bench/holm_casadi.py`), with medians and ratios.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use dcm_core::nlp::{Method, Settings, SolveResult, Solver, Sqp, solver_for};
use dcm_core::transcription::{Primitive, Seed, Segment, TranscriptionError, TranscriptionOptions, check_plan};

use crate::tasks::{PrimitiveTask, bench_tasks, primitive_spec};
use serde::{Deserialize, Serialize};

use super::{median, percentile};

/// What to run.
#[derive(Clone, Debug)]
pub struct HolmOptions {
    /// Tasks per reference object (three objects).
    pub per_object: usize,
    /// Seed of the task set.
    pub seed: u64,
    /// Primitives by name; all when empty.
    pub primitives: Vec<String>,
    /// Intervals per phase.
    pub knots_per_phase: usize,
    /// Iteration limit.
    pub max_iterations: usize,
    /// The NLP method; with the SQP, the interior point solves the same tasks beside it.
    pub method: Method,
    /// Run the CasADi + IPOPT baseline (needs Python; the bench installs CasADi into its own
    /// virtual environment under `bench/.venv`).
    pub baseline: bool,
    /// The folder with `holm_casadi.py` and `requirements.txt`.
    pub baseline_dir: PathBuf,
}

impl Default for HolmOptions {
    fn default() -> Self {
        Self {
            per_object: 15,
            seed: 1,
            primitives: Vec::new(),
            knots_per_phase: 6,
            max_iterations: 500,
            method: Method::InteriorPoint,
            baseline: true,
            baseline_dir: default_baseline_dir(),
        }
    }
}

/// `bench/` of the source tree this binary was built from, or of the working directory.
pub fn default_baseline_dir() -> PathBuf {
    let here = PathBuf::from("bench");
    if here.join("holm_casadi.py").is_file() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench")
}

/// One task's outcome.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TaskOutcome {
    /// Converged (or acceptable).
    pub success: bool,
    /// Iterations.
    pub iterations: usize,
    /// Solve time (ms), problem construction excluded.
    pub solve_ms: f64,
    /// Final objective.
    pub objective: f64,
    /// The independent checker's largest violation of the plan, when it converged (dcm only).
    #[serde(default)]
    pub checker_worst: Option<f64>,
    /// The control case (dcm only): the task solved in the control formulation (the reference
    /// one with [`WARM_OBJECT_SMOOTHNESS`]), then shifted by 10 ms along its solution and
    /// re-solved from the shifted primal and dual solution; `None` when that cold solve did
    /// not converge or its first phase cannot be 10 ms shorter.
    #[serde(default)]
    pub warm: Option<WarmOutcome>,
    /// The same shift of this task's own solution, in the reference formulation (whose
    /// solutions chatter, docs/nlp.md), when it converged.
    #[serde(default)]
    pub reference_warm: Option<WarmOutcome>,
    /// Whether the control formulation's cold solve converged (dcm only).
    #[serde(default)]
    pub control_success: Option<bool>,
}

/// A warm start, the control case: a solved segment started [`WARM_SHIFT_S`] later along its
/// solution (the goal unchanged, the first phase that much shorter), re-solved from its
/// solution resampled at the new knots and its multipliers, by the same method — the SQP
/// with its QPs kept from the cold solve and updated in place.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WarmOutcome {
    /// Converged (or acceptable).
    pub success: bool,
    /// Iterations.
    pub iterations: usize,
    /// Solve time (ms), the shifted NLP's construction excluded.
    pub solve_ms: f64,
    /// Clarabel solvers built (none when the cold solve's are updated in place).
    pub qp_builds: usize,
    /// Iterations whose step needed a Clarabel QP (the others' came from the EQP on the
    /// active set carried over).
    pub clarabel_iterations: usize,
    /// Time computing steps (QP and EQP solves) per iteration (ms).
    pub step_ms_per_iteration: f64,
}

/// The shift of the warm-start measurement (s).
pub const WARM_SHIFT_S: f64 = 0.010;

/// The control case's smoothness weight (`CostWeights::object_smoothness`): the reference
/// formulation's solutions chatter, so that the segment 10 ms on is a different problem; 1e-3
/// takes the warm starts' median to 2–3 SQP iterations on every primitive (1e-4 leaves one
/// primitive at 4, with 28 of 45 above 3; 3e-3 measures as 1e-3; docs/nlp.md).
pub const WARM_OBJECT_SMOOTHNESS: f64 = 1e-3;

/// One row of the report.
#[derive(Clone, Debug, Serialize)]
pub struct PrimitiveRow {
    /// e.g. `Cnt&Sw2Cnt`.
    pub name: String,
    /// Tasks run.
    pub tasks: usize,
    /// NLP variables (the largest over the objects; they differ only by fixed start values).
    pub variables: usize,
    /// Share of tasks that converged.
    pub success_rate: f64,
    /// Median solve time over the successful tasks (ms).
    pub median_ms: f64,
    /// 90th percentile solve time over the successful tasks (ms).
    pub p90_ms: f64,
    /// Median iterations over the successful tasks.
    pub median_iterations: f64,
    /// The NLP method of these figures (`interior-point` or `sqp`).
    pub method: String,
    /// Share of the converged plans the independent checker passes (largest violation ≤ 1e-6).
    pub checked_rate: f64,
    /// With `--method sqp`: the interior point on the same tasks, in the same run.
    pub interior_success_rate: Option<f64>,
    /// With `--method sqp`: the interior point's median solve time over its successes (ms).
    pub interior_median_ms: Option<f64>,
    /// With `--method sqp`: the interior point's median iterations.
    pub interior_median_iterations: Option<f64>,
    /// With `--method sqp`: `median_ms / interior_median_ms`.
    pub time_ratio: Option<f64>,
    /// The control case's `object_smoothness` ([`WARM_OBJECT_SMOOTHNESS`]).
    pub warm_object_smoothness: f64,
    /// Share of the tasks the control formulation's cold solve converged on.
    pub control_success_rate: f64,
    /// Warm starts run (one per task converged in the control formulation whose first phase
    /// can be 10 ms shorter).
    pub warm_tasks: usize,
    /// Share of the warm starts that converged.
    pub warm_success_rate: f64,
    /// Median iterations of the converged warm starts.
    pub warm_median_iterations: f64,
    /// Share of the warm starts that converged within 3 iterations.
    pub warm_within_three_rate: f64,
    /// Median time of the converged warm starts (ms).
    pub warm_median_ms: f64,
    /// Clarabel solvers built over all warm starts (0: every QP updated in place).
    pub warm_qp_builds: usize,
    /// Median over the converged warm starts of the step time per iteration (ms).
    pub warm_median_step_ms: f64,
    /// With `--method sqp`: the interior point's warm starts from the same shifted solutions
    /// (its own cold solutions), median iterations and time (ms).
    pub interior_warm_median_iterations: Option<f64>,
    /// See `interior_warm_median_iterations`.
    pub interior_warm_median_ms: Option<f64>,
    /// The same shift in the reference formulation: warm starts run.
    pub reference_warm_tasks: usize,
    /// Their share that converged.
    pub reference_warm_success_rate: f64,
    /// Median iterations of those that converged.
    pub reference_warm_median_iterations: f64,
    /// Median time of those that converged (ms).
    pub reference_warm_median_ms: f64,
    /// Baseline: variables of its NLP.
    pub casadi_variables: Option<usize>,
    /// Baseline: share of tasks IPOPT solved.
    pub casadi_success_rate: Option<f64>,
    /// Baseline: median IPOPT solve time over its successful tasks (ms).
    pub casadi_median_ms: Option<f64>,
    /// Baseline: median IPOPT iterations.
    pub casadi_median_iterations: Option<f64>,
    /// `casadi_median_ms / median_ms`.
    pub speedup: Option<f64>,
    /// Per task, dcm's outcome.
    pub outcomes: Vec<TaskOutcome>,
    /// Per task, the baseline's.
    pub casadi_outcomes: Vec<TaskOutcome>,
}

/// The report of `dcm bench holm`.
#[derive(Clone, Debug, Serialize)]
pub struct HolmReport {
    /// Task-set seed.
    pub seed: u64,
    /// Tasks per primitive.
    pub tasks_per_primitive: usize,
    /// Intervals per phase.
    pub knots_per_phase: usize,
    /// Why the baseline did not run, if it did not.
    pub baseline_error: Option<String>,
    /// One row per primitive.
    pub primitives: Vec<PrimitiveRow>,
}

/// Errors that stop the bench.
#[derive(Debug, thiserror::Error)]
pub enum HolmError {
    /// An unknown primitive name.
    #[error("unknown primitive `{0}` (expected one of {1})")]
    UnknownPrimitive(String, String),
    /// The transcription refused a task.
    #[error("{0}")]
    Transcription(String),
}

fn selected(options: &HolmOptions) -> Result<Vec<Primitive>, HolmError> {
    let all = Primitive::all();
    let primitives: Vec<Primitive> = if options.primitives.is_empty() {
        all.clone()
    } else {
        options
            .primitives
            .iter()
            .map(|name| {
                Primitive::parse(name).ok_or_else(|| {
                    HolmError::UnknownPrimitive(
                        name.clone(),
                        all.iter().map(|p| p.name()).collect::<Vec<_>>().join(", "),
                    )
                })
            })
            .collect::<Result<_, _>>()?
    };
    Ok(primitives)
}

/// The reference formulation's transcription: no soft switch and no friction margin (the
/// baseline has neither).
fn reference_transcription(options: &HolmOptions) -> TranscriptionOptions {
    TranscriptionOptions {
        knots_per_phase: options.knots_per_phase,
        soft_switch: false,
        friction_margin: 0.0,
        ..Default::default()
    }
}

/// The control case's transcription: the reference one with [`WARM_OBJECT_SMOOTHNESS`].
fn control_transcription(reference: &TranscriptionOptions) -> TranscriptionOptions {
    let mut options = reference.clone();
    options.weights.object_smoothness = WARM_OBJECT_SMOOTHNESS;
    options
}

/// Writes the task file the baseline reads (`bench/holm_casadi.py FILE`).
pub fn export(options: &HolmOptions, path: &Path) -> Result<(), HolmError> {
    let primitives = selected(options)?;
    let tasks = bench_tasks(options.per_object, options.seed);
    let transcription = reference_transcription(options);
    std::fs::write(path, task_file(&primitives, &tasks, &transcription))
        .map_err(|e| HolmError::Transcription(format!("cannot write {}: {e}", path.display())))
}

/// Runs the bench.
pub fn run(options: &HolmOptions) -> Result<HolmReport, HolmError> {
    let primitives = selected(options)?;
    let tasks = bench_tasks(options.per_object, options.seed);
    let transcription = reference_transcription(options);
    let settings_for = |method: Method| {
        Settings::builder()
            .method(method)
            .max_iterations(options.max_iterations)
            .build()
            .map_err(|e| HolmError::Transcription(e.to_string()))
    };
    let settings = settings_for(options.method)?;
    let interior =
        (options.method != Method::InteriorPoint).then(|| settings_for(Method::InteriorPoint)).transpose()?;

    let mut rows = Vec::new();
    for primitive in &primitives {
        let (variables, outcomes) = solve_all(*primitive, &tasks, &transcription, &settings)?;
        let mut row = row(primitive.name(), variables, outcomes);
        row.method = options.method.name().to_string();
        if let Some(interior) = &interior {
            let (_, theirs) = solve_all(*primitive, &tasks, &transcription, interior)?;
            let ok: Vec<&TaskOutcome> = theirs.iter().filter(|o| o.success).collect();
            let ms = median(ok.iter().map(|o| o.solve_ms).collect());
            row.interior_success_rate = Some(ok.len() as f64 / theirs.len().max(1) as f64);
            row.interior_median_ms = Some(ms);
            row.interior_median_iterations = Some(median(ok.iter().map(|o| o.iterations as f64).collect()));
            row.time_ratio = (ms.is_finite() && row.median_ms.is_finite()).then(|| row.median_ms / ms);
            let warm: Vec<&WarmOutcome> = theirs.iter().filter_map(|o| o.warm.as_ref()).filter(|w| w.success).collect();
            row.interior_warm_median_iterations = Some(median(warm.iter().map(|w| w.iterations as f64).collect()));
            row.interior_warm_median_ms = Some(median(warm.iter().map(|w| w.solve_ms).collect()));
        }
        rows.push(row);
    }

    let mut baseline_error = None;
    if options.baseline {
        match baseline(&primitives, &tasks, options, &transcription) {
            Ok(groups) => {
                for row in &mut rows {
                    let mine: Vec<&BaselineGroup> = groups.iter().filter(|g| g.primitive == row.name).collect();
                    let outcomes: Vec<TaskOutcome> = mine.iter().flat_map(|g| g.results.iter().cloned()).collect();
                    if outcomes.len() != row.tasks {
                        baseline_error =
                            Some(format!("the baseline returned {} tasks for {}", outcomes.len(), row.name));
                        continue;
                    }
                    let ok: Vec<&TaskOutcome> = outcomes.iter().filter(|o| o.success).collect();
                    row.casadi_variables = mine.iter().map(|g| g.variables).max();
                    row.casadi_success_rate = Some(ok.len() as f64 / outcomes.len() as f64);
                    let ms = median(ok.iter().map(|o| o.solve_ms).collect());
                    row.casadi_median_ms = Some(ms);
                    row.casadi_median_iterations = Some(median(ok.iter().map(|o| o.iterations as f64).collect()));
                    row.speedup = (ms.is_finite() && row.median_ms.is_finite()).then(|| ms / row.median_ms);
                    row.casadi_outcomes = outcomes;
                }
            }
            Err(e) => baseline_error = Some(e),
        }
    }
    Ok(HolmReport {
        seed: options.seed,
        tasks_per_primitive: tasks.len(),
        knots_per_phase: options.knots_per_phase,
        baseline_error,
        primitives: rows,
    })
}

/// Solves `primitive` on every task from the zero (rest) guess: the largest NLP's variables and
/// each task's outcome, converged plans held to the independent checker and warm-started
/// shifted by [`WARM_SHIFT_S`].
fn solve_all(
    primitive: Primitive,
    tasks: &[PrimitiveTask],
    transcription: &TranscriptionOptions,
    settings: &Settings,
) -> Result<(usize, Vec<TaskOutcome>), HolmError> {
    let mut outcomes = Vec::with_capacity(tasks.len());
    let mut variables = 0;
    let failed = |e: TranscriptionError| HolmError::Transcription(e.to_string());
    let control = control_transcription(transcription);
    for task in tasks {
        let spec = primitive_spec(primitive, task);
        let segment = Segment::new(spec.clone(), transcription.clone()).map_err(failed)?;
        variables = variables.max(segment.variables());
        let x0 = segment.seed(&Seed::Rest).map_err(failed)?;
        let started = Instant::now();
        let (result, sqp) = solve_cold(&segment, &x0, settings);
        let wall = started.elapsed().as_secs_f64() * 1e3;
        let solution = segment.solution(result);
        let r = &solution.result;
        let reference_warm = solution.plan.as_ref().and_then(|_| warm_start(&segment, r, sqp, settings));
        let (control_success, warm) = control_case(&spec, &control, settings).map_err(failed)?;
        outcomes.push(TaskOutcome {
            success: r.status.is_success() && solution.plan.is_some(),
            iterations: r.iteration_count(),
            solve_ms: wall,
            objective: r.objective,
            checker_worst: solution.plan.as_ref().map(|plan| {
                let report = check_plan(plan, &spec);
                if report.refused.is_some() { f64::INFINITY } else { report.worst().1 }
            }),
            warm,
            reference_warm,
            control_success: Some(control_success),
        });
    }
    Ok((variables, outcomes))
}

/// `segment` solved from `x0` by the settings' method, with the SQP's solver kept for a warm
/// start (its QPs updated in place).
fn solve_cold<'s>(segment: &'s Segment, x0: &[f64], settings: &Settings) -> (SolveResult, Option<Sqp<'s>>) {
    match settings.method {
        Method::Sqp => {
            let mut sqp = Sqp::new(segment.problem(), settings.clone());
            (sqp.solve_from(x0, None), Some(sqp))
        }
        Method::InteriorPoint => (solver_for(segment.problem(), settings.clone()).solve_from(x0, None), None),
    }
}

/// The control case of one task: solved cold in the control formulation, then warm-started
/// shifted (see [`TaskOutcome::warm`]); whether the cold solve converged, and the warm start.
fn control_case(
    spec: &dcm_core::transcription::SegmentSpec,
    control: &TranscriptionOptions,
    settings: &Settings,
) -> Result<(bool, Option<WarmOutcome>), TranscriptionError> {
    let segment = Segment::new(spec.clone(), control.clone())?;
    let x0 = segment.seed(&Seed::Rest)?;
    let (result, sqp) = solve_cold(&segment, &x0, settings);
    if !result.status.is_success() {
        return Ok((false, None));
    }
    Ok((true, warm_start(&segment, &result, sqp, settings)))
}

/// The warm start of a converged segment (see [`WarmOutcome`]); `None` when its first phase
/// is too short to be shifted.
fn warm_start(segment: &Segment, cold: &SolveResult, sqp: Option<Sqp<'_>>, settings: &Settings) -> Option<WarmOutcome> {
    let (shifted, seed) = segment.shifted(&cold.x, WARM_SHIFT_S).ok()?;
    let started = Instant::now();
    let r = match sqp {
        Some(sqp) => sqp.rebind(shifted.problem()).solve_from(&seed, Some(cold.multipliers())),
        None => solver_for(shifted.problem(), settings.clone()).solve_from(&seed, Some(cold.multipliers())),
    };
    let solve_ms = started.elapsed().as_secs_f64() * 1e3;
    let iterations = r.iteration_count();
    Some(WarmOutcome {
        success: r.status.is_success(),
        iterations,
        solve_ms,
        qp_builds: r.qp_builds,
        clarabel_iterations: r.iterations.iter().filter(|it| it.sqp().is_some_and(|own| own.qp_iterations > 0)).count(),
        step_ms_per_iteration: r.step_ms() / iterations.max(1) as f64,
    })
}

fn row(name: String, variables: usize, outcomes: Vec<TaskOutcome>) -> PrimitiveRow {
    let ok: Vec<&TaskOutcome> = outcomes.iter().filter(|o| o.success).collect();
    let ms: Vec<f64> = ok.iter().map(|o| o.solve_ms).collect();
    let warm: Vec<&WarmOutcome> = outcomes.iter().filter_map(|o| o.warm.as_ref()).collect();
    let warm_ok: Vec<&&WarmOutcome> = warm.iter().filter(|w| w.success).collect();
    let reference: Vec<&WarmOutcome> = outcomes.iter().filter_map(|o| o.reference_warm.as_ref()).collect();
    let reference_ok: Vec<&&WarmOutcome> = reference.iter().filter(|w| w.success).collect();
    let controlled = outcomes.iter().filter(|o| o.control_success == Some(true)).count();
    PrimitiveRow {
        name,
        warm_object_smoothness: WARM_OBJECT_SMOOTHNESS,
        control_success_rate: controlled as f64 / outcomes.len().max(1) as f64,
        warm_within_three_rate: warm_ok.iter().filter(|w| w.iterations <= 3).count() as f64 / warm.len().max(1) as f64,
        reference_warm_tasks: reference.len(),
        reference_warm_success_rate: reference_ok.len() as f64 / reference.len().max(1) as f64,
        reference_warm_median_iterations: median(reference_ok.iter().map(|w| w.iterations as f64).collect()),
        reference_warm_median_ms: median(reference_ok.iter().map(|w| w.solve_ms).collect()),
        warm_tasks: warm.len(),
        warm_success_rate: warm_ok.len() as f64 / warm.len().max(1) as f64,
        warm_median_iterations: median(warm_ok.iter().map(|w| w.iterations as f64).collect()),
        warm_median_ms: median(warm_ok.iter().map(|w| w.solve_ms).collect()),
        warm_qp_builds: warm.iter().map(|w| w.qp_builds).sum(),
        warm_median_step_ms: median(warm_ok.iter().map(|w| w.step_ms_per_iteration).collect()),
        interior_warm_median_iterations: None,
        interior_warm_median_ms: None,
        tasks: outcomes.len(),
        variables,
        success_rate: ok.len() as f64 / outcomes.len().max(1) as f64,
        median_ms: median(ms.clone()),
        p90_ms: percentile(ms, 0.9),
        median_iterations: median(ok.iter().map(|o| o.iterations as f64).collect()),
        method: Method::InteriorPoint.name().to_string(),
        checked_rate: ok.iter().filter(|o| o.checker_worst.is_some_and(|w| w <= 1e-6)).count() as f64
            / ok.len().max(1) as f64,
        interior_success_rate: None,
        interior_median_ms: None,
        interior_median_iterations: None,
        time_ratio: None,
        casadi_variables: None,
        casadi_success_rate: None,
        casadi_median_ms: None,
        casadi_median_iterations: None,
        speedup: None,
        outcomes,
        casadi_outcomes: Vec::new(),
    }
}

#[derive(Debug, Deserialize)]
struct BaselineGroup {
    primitive: String,
    variables: usize,
    results: Vec<TaskOutcome>,
}

#[derive(Debug, Deserialize)]
struct BaselineReport {
    groups: Vec<BaselineGroup>,
}

/// Writes the task groups (primitive × object) as JSON for the baseline.
pub fn task_file(primitives: &[Primitive], tasks: &[PrimitiveTask], transcription: &TranscriptionOptions) -> String {
    let mut groups = Vec::new();
    for primitive in primitives {
        for object in dcm_core::model::ReferenceObject::ALL {
            let mine: Vec<PrimitiveTask> = tasks.iter().filter(|t| t.object == object).copied().collect();
            if !mine.is_empty() {
                groups.push(super::holm_export::group(*primitive, &mine, transcription));
            }
        }
    }
    serde_json::json!({ "groups": groups }).to_string()
}

/// Runs `holm_casadi.py` in its virtual environment, creating it first if needed.
fn baseline(
    primitives: &[Primitive],
    tasks: &[PrimitiveTask],
    options: &HolmOptions,
    transcription: &TranscriptionOptions,
) -> Result<Vec<BaselineGroup>, String> {
    let dir = &options.baseline_dir;
    let script = dir.join("holm_casadi.py");
    if !script.is_file() {
        return Err(format!("{} not found", script.display()));
    }
    let python = ensure_venv(dir)?;
    // Tasks in the same order as dcm's: per primitive, the objects in order, then the tasks.
    let file = std::env::temp_dir().join(format!("dcm-holm-tasks-{}.json", std::process::id()));
    std::fs::write(&file, task_file(primitives, tasks, transcription))
        .map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    let output = Command::new(&python).arg(&script).arg(&file).output();
    let _ = std::fs::remove_file(&file);
    let output = output.map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !output.status.success() {
        return Err(format!(
            "the baseline failed ({}): {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).lines().last().unwrap_or("")
        ));
    }
    let report: BaselineReport =
        serde_json::from_slice(&output.stdout).map_err(|e| format!("cannot read the baseline's report: {e}"))?;
    Ok(report.groups)
}

/// `bench/.venv` with the pinned requirements; returns its Python.
fn ensure_venv(dir: &Path) -> Result<PathBuf, String> {
    let venv = dir.join(".venv");
    let python = venv.join("bin").join("python");
    let stamp = venv.join(".requirements-installed");
    let requirements = dir.join("requirements.txt");
    let wanted =
        std::fs::read_to_string(&requirements).map_err(|e| format!("cannot read {}: {e}", requirements.display()))?;
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) && python.is_file() {
        return Ok(python);
    }
    eprintln!("installing the CasADi baseline into {} …", venv.display());
    let run = |cmd: &mut Command| -> Result<(), String> {
        let out = cmd.output().map_err(|e| format!("cannot run {cmd:?}: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!("{cmd:?} failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")))
        }
    };
    run(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    run(Command::new(&python).args(["-m", "pip", "install", "--quiet", "-r"]).arg(&requirements))?;
    std::fs::write(&stamp, wanted).map_err(|e| format!("cannot write {}: {e}", stamp.display()))?;
    Ok(python)
}

/// The report as a table.
pub fn table(report: &HolmReport) -> String {
    let mut out = format!(
        "HOLM bench: {} tasks per primitive (seed {}), {} intervals per phase, zero initial guess\n",
        report.tasks_per_primitive, report.seed, report.knots_per_phase
    );
    out.push_str(&format!(
        "{:<15} {:>5} {:>6} {:>9} {:>7} {:>7} {:>6} | {:>5} {:>6} {:>9} {:>6} | {:>7}\n",
        "primitive",
        "vars",
        "solved",
        "median ms",
        "p90 ms",
        "iter",
        "",
        "vars",
        "solved",
        "median ms",
        "iter",
        "speedup"
    ));
    let opt = |v: Option<f64>, prec: usize| v.map_or("-".to_string(), |x| format!("{x:.prec$}"));
    for r in &report.primitives {
        out.push_str(&format!(
            "{:<15} {:>5} {:>5.0}% {:>9.1} {:>7.1} {:>7.0} {:>6} | {:>5} {:>6} {:>9} {:>6} | {:>7}\n",
            r.name,
            r.variables,
            100.0 * r.success_rate,
            r.median_ms,
            r.p90_ms,
            r.median_iterations,
            "",
            r.casadi_variables.map_or("-".into(), |v| v.to_string()),
            r.casadi_success_rate.map_or("-".into(), |s| format!("{:.0}%", 100.0 * s)),
            opt(r.casadi_median_ms, 1),
            opt(r.casadi_median_iterations, 0),
            r.speedup.map_or("-".into(), |s| format!("{s:.1}×")),
        ));
    }
    let method = report.primitives.first().map_or("interior-point", |r| r.method.as_str());
    out.push_str(&format!("left: dcm ({method}); right: CasADi + IPOPT (exact Hessian, MUMPS) on the same NLP; times are medians over solved tasks; speedup = IPOPT median / dcm median\n"));
    if report.primitives.iter().any(|r| r.interior_success_rate.is_some()) {
        out.push_str(&format!(
            "\n{:<15} {:>6} {:>9} {:>6} {:>8} | {:>6} {:>9} {:>6} | {:>6}\n",
            "primitive", method, "median ms", "iter", "checked", "ip", "median ms", "iter", "ratio"
        ));
        for r in &report.primitives {
            out.push_str(&format!(
                "{:<15} {:>5.0}% {:>9.1} {:>6.0} {:>7.0}% | {:>6} {:>9} {:>6} | {:>6}\n",
                r.name,
                100.0 * r.success_rate,
                r.median_ms,
                r.median_iterations,
                100.0 * r.checked_rate,
                r.interior_success_rate.map_or("-".into(), |s| format!("{:.0}%", 100.0 * s)),
                opt(r.interior_median_ms, 1),
                opt(r.interior_median_iterations, 0),
                r.time_ratio.map_or("-".into(), |t| format!("{t:.2}×")),
            ));
        }
        out.push_str(&format!("ratio = {method} median / interior-point median, the same tasks in the same run\n"));
    }
    out.push_str(&format!(
        "\n{:<15} {:>6} {:>6} {:>9} {:>6} {:>6} {:>8} | {:>7} {:>9} | {:>6} {:>6}\n",
        "warm start", "tasks", "solved", "median ms", "iter", "≤ 3", "step ms", "ip iter", "ip ms", "ref", "iter"
    ));
    for r in &report.primitives {
        out.push_str(&format!(
            "{:<15} {:>6} {:>5.0}% {:>9.2} {:>6.0} {:>5.0}% {:>8.3} | {:>7} {:>9} | {:>5.0}% {:>6.0}\n",
            r.name,
            r.warm_tasks,
            100.0 * r.warm_success_rate,
            r.warm_median_ms,
            r.warm_median_iterations,
            100.0 * r.warm_within_three_rate,
            r.warm_median_step_ms,
            opt(r.interior_warm_median_iterations, 0),
            opt(r.interior_warm_median_ms, 2),
            100.0 * r.reference_warm_success_rate,
            r.reference_warm_median_iterations,
        ));
    }
    let builds: usize = report.primitives.iter().map(|r| r.warm_qp_builds).sum();
    out.push_str(&format!(
        "warm start, the control case: each task solved in the control formulation (object smoothness {:e}), shifted by {:.0} ms along its solution and re-solved from the shifted primal and dual solution ({method}); Clarabel solvers built for them: {builds}; step ms = QP/EQP time per iteration; ref = the same shift in the reference formulation, whose solutions chatter\n",
        WARM_OBJECT_SMOOTHNESS,
        1e3 * WARM_SHIFT_S
    ));
    if let Some(e) = &report.baseline_error {
        out.push_str(&format!("baseline not run: {e}\n"));
    }
    out
}
