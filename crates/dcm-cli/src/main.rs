//! The `dcm` command-line tool: arguments, human and JSON output, progress, plots and the demo,
//! over dcm-server's application layer and dcm-bench's benchmarks.

mod cli;
mod demo;
mod plot;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::run()
}
