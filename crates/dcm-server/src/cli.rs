//! Command-line interface (clap).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use dcm_core::Scenario;

/// dcm — planning for dyadic collaborative manipulation.
#[derive(Debug, Parser)]
#[command(name = "dcm", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Scenario files: check them.
    Scenario {
        #[command(subcommand)]
        command: ScenarioCommand,
    },
    /// Solve a scenario for a fixed structure of the motion (hybrid trajectory optimisation).
    Solve {
        /// Scenario file.
        scenario: PathBuf,
        /// Structure of the motion, e.g. `left=CFC,right=CCC` (default: the scenario's).
        #[arg(long)]
        structure: Option<String>,
        /// Intervals per phase (default: the scenario's).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
        knots: Option<u32>,
        /// Solve this variant of the scenario instead of its base task.
        #[arg(long)]
        variant: Option<String>,
        /// Iteration limit.
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
        /// NLP method: `interior` (primal-dual interior point, the default) or `sqp` (SQP
        /// over Clarabel).
        #[arg(long, default_value = "interior", value_parser = ["interior", "sqp"])]
        method: String,
        /// SQP only: `exact` (exact Hessian made convex by augmentation and shift) or
        /// `block` (per-block convexified, slower to converge but steadier on whole paths).
        #[arg(long, default_value = "exact", value_parser = ["exact", "block"])]
        hessian: String,
        /// Print JSON (with the plan) instead of a summary.
        #[arg(long)]
        json: bool,
        /// Draw the hybrid-plan figure into this PNG file (when the solve converged).
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
    },
    /// Benchmarks: medians and ratios.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// The SQP solver on the Hock–Schittkowski collection and a constrained Rosenbrock.
    Nlp {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Solves per problem for the medians.
        #[arg(long, default_value_t = 25, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        repeats: u32,
    },
    /// Every HOLM primitive on a seeded task set, dcm against CasADi + IPOPT on the same NLP.
    Holm {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Tasks per reference object (circle, square, box).
        #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        per_object: u32,
        /// Seed of the task set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only these primitives, comma-separated (e.g. `Cnt2Sw,Cnt&Sw2Cnt`).
        #[arg(long, value_delimiter = ',')]
        primitives: Vec<String>,
        /// Intervals per phase.
        #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(2..=1000))]
        knots: u32,
        /// SQP iteration limit.
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
        /// Skip the CasADi + IPOPT baseline.
        #[arg(long)]
        no_baseline: bool,
        /// Write the task set as the baseline reads it into this file, and stop.
        #[arg(long, value_name = "FILE.json")]
        export_tasks: Option<PathBuf>,
    },
    /// Whole-path TO on box_translate_rotate with 1–4 contact changes per arm: variables and
    /// time per SQP iteration, next to SPEC §2's scaling table.
    Scaling {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The scenario (with variants `changes_2`, `changes_3`, `changes_4`).
        #[arg(long, default_value = "examples/scenarios/box_translate_rotate.toml")]
        scenario: PathBuf,
        /// SQP iterations timed per solve.
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        iterations: u32,
        /// Solves per row for the medians.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
        repeats: u32,
    },
}

#[derive(Debug, Subcommand)]
enum ScenarioCommand {
    /// Load and validate scenario files; one summary line per file, errors on stderr, non-zero
    /// exit if any file is invalid. A directory stands for the `.toml` files in it.
    Check {
        /// Scenario files or directories of them.
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
    },
}

/// Parses the command line and runs the command.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Scenario { command: ScenarioCommand::Check { files } } => scenario_check(&files),
        Command::Bench { command: BenchCommand::Nlp { json, repeats } } => bench_nlp(json, repeats as usize),
        Command::Bench {
            command:
                BenchCommand::Holm { json, per_object, seed, primitives, knots, max_iterations, no_baseline, export_tasks },
        } => {
            let options = crate::bench::holm::HolmOptions {
                per_object: per_object as usize,
                seed,
                primitives,
                knots_per_phase: knots as usize,
                max_iterations: max_iterations as usize,
                baseline: !no_baseline,
                ..Default::default()
            };
            bench_holm(&options, json, export_tasks.as_deref())
        }
        Command::Bench { command: BenchCommand::Scaling { json, scenario, iterations, repeats } } => {
            let report = crate::bench::scaling::run(&scenario, iterations as usize, repeats as usize);
            print_report(report, json, crate::bench::scaling::table)
        }
        Command::Solve { scenario, structure, knots, variant, max_iterations, method, hessian, json, plot } => {
            let options = crate::solve::SolveOptions {
                structure,
                knots: knots.map(|k| k as usize),
                max_iterations: max_iterations as usize,
                block_hessian: hessian == "block",
                sqp: method == "sqp",
                variant,
            };
            solve(&scenario, &options, json, plot.as_deref())
        }
    }
}

fn solve(scenario: &Path, options: &crate::solve::SolveOptions, json: bool, plot: Option<&Path>) -> ExitCode {
    let summary = match crate::solve::solve(scenario, options) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let printed = if json {
        print_json(&summary)
    } else {
        print!("{}", crate::solve::describe(&summary));
        ExitCode::SUCCESS
    };
    let Some(plan) = &summary.plan else { return ExitCode::FAILURE };
    if let Some(path) = plot {
        let drawn = dcm_core::Scenario::load(scenario).map_err(|e| e.to_string()).and_then(|s| {
            let task = options.variant.as_deref().and_then(|v| s.variant(v)).unwrap_or(s.base());
            crate::plot::hybrid_plan(plan, &task.object, path)
        });
        match drawn {
            Ok(()) => eprintln!("plot written to {}", path.display()),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    printed
}

/// Prints a report as JSON or as its table, or the error that stopped it.
fn print_report<T: serde::Serialize, E: std::fmt::Display>(
    report: Result<T, E>,
    json: bool,
    table: fn(&T) -> String,
) -> ExitCode {
    match report {
        Ok(report) if json => print_json(&report),
        Ok(report) => {
            print!("{}", table(&report));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Prints a value as pretty JSON on stdout.
fn print_json<T: serde::Serialize>(value: &T) -> ExitCode {
    match serde_json::to_string_pretty(value) {
        Ok(text) => {
            println!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: cannot write JSON: {e}");
            ExitCode::FAILURE
        }
    }
}

fn bench_holm(options: &crate::bench::holm::HolmOptions, json: bool, export: Option<&Path>) -> ExitCode {
    if let Some(path) = export {
        return match crate::bench::holm::export(options, path) {
            Ok(()) => {
                eprintln!("tasks written to {}", path.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    print_report(crate::bench::holm::run(options), json, crate::bench::holm::table)
}

fn bench_nlp(json: bool, repeats: usize) -> ExitCode {
    let report = crate::bench::nlp(repeats);
    if json {
        return print_json(&report);
    }
    print!("{}", crate::bench::nlp_table(&report));
    ExitCode::SUCCESS
}

fn scenario_check(inputs: &[PathBuf]) -> ExitCode {
    let mut files = Vec::new();
    for input in inputs {
        match expand(input) {
            Ok(mut found) => files.append(&mut found),
            Err(message) => {
                eprintln!("error: {message}");
                return ExitCode::FAILURE;
            }
        }
    }
    let mut failed = 0usize;
    for file in &files {
        match Scenario::load(file) {
            Ok(scenario) => println!("ok      {}  {}", file.display(), scenario.summary()),
            Err(e) => {
                failed += 1;
                println!("INVALID {}", file.display());
                eprintln!("error: {e}");
            }
        }
    }
    let total = files.len();
    println!("{} of {total} scenario files valid", total - failed);
    if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE }
}

/// A file as itself; a directory as its `.toml` files, sorted.
fn expand(path: &Path) -> Result<Vec<PathBuf>, String> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let entries = std::fs::read_dir(path).map_err(|e| format!("{}: cannot read directory: {e}", path.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no .toml files in this directory", path.display()));
    }
    Ok(files)
}
