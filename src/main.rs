//! The `mmae` command line. Errors print one line naming the file, line and field where known, and exit
//! with status 2 for bad input, 1 for other failures.
use clap::Parser;
use mmae::cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Demo(a) => mmae::pipeline::commands::demo(a),
        Command::Simulate(a) => mmae::pipeline::commands::simulate(a),
        Command::Identify(a) => mmae::pipeline::commands::identify(a),
        Command::Attitude(a) => mmae::pipeline::commands::attitude(a),
        Command::Bench(a) => mmae::pipeline::commands::bench(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
