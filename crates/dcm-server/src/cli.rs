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
        /// SQP iteration limit.
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
        /// Hessian handling: `exact` (exact Hessian made convex by augmentation and shift) or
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
        Command::Solve { scenario, structure, knots, max_iterations, hessian, json, plot } => {
            let options = crate::solve::SolveOptions {
                structure,
                knots: knots.map(|k| k as usize),
                max_iterations: max_iterations as usize,
                block_hessian: hessian == "block",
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
        let drawn = dcm_core::Scenario::load(scenario)
            .map_err(|e| e.to_string())
            .and_then(|s| crate::plot::hybrid_plan(plan, &s.base().object, path));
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
