//! The `vkmarch` binary: parse arguments, call the library, print the error
//! chain on one line and exit non-zero on failure: 128 + the signal's number
//! (130, 143) when SIGINT or SIGTERM stopped a render, else 1.

#![deny(unsafe_code)]

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    cli::install_logger();
    let cli = cli::Cli::parse();
    match cli.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            match cli::flag_hint(&err) {
                Some(hint) => eprintln!("vkmarch: error: {err:#} ({hint})"),
                None => eprintln!("vkmarch: error: {err:#}"),
            }
            cli::signals::exit_status().map_or(ExitCode::FAILURE, ExitCode::from)
        }
    }
}
