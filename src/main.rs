//! `gyroscan`: parse the command line, run, print any error on one line.
//! Exit codes: 0 success, 1 runtime failure, 2 bad input.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = gyroscan::cli::Cli::parse();
    match gyroscan::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Every error's message already carries its cause.
            eprintln!("gyroscan: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
