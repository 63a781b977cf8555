//! The `dcm` command-line tool.

use std::process::ExitCode;

fn main() -> ExitCode {
    dcm_server::cli::run()
}
