//! The `vkmarch` binary: parse arguments, call the library, print the error
//! chain on one line and exit non-zero on failure.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match cli.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("vkmarch: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
