//! The `mmae` command line. Every failure is one [`mmae::Error`]; this is the only place that turns it
//! into an exit status ([`mmae::Error::exit_code`]: 2 bad input or usage, 1 anything else; 130 after
//! Ctrl-C, with partial outputs removed).
use clap::Parser;
use mmae::cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    // before any thread starts (it sets an environment variable)
    mmae_core::bank::gpu::adapter::quiet_xdg_runtime_dir();
    let cli = Cli::parse();
    mmae::io::out::install_interrupt_cleanup(mmae::error::EXIT_INTERRUPTED);
    let run = mmae::run::Run::new().quiet(cli.command.quiet());
    // one run in this process: on the main thread and rayon's global pool
    let r = run.run_here(|| match cli.command {
        Command::Demo(a) => mmae::pipeline::demo::demo(a),
        Command::Simulate(a) => mmae::pipeline::simulate::simulate(a),
        Command::Identify(a) => mmae::pipeline::identify::identify(a),
        Command::Fleet(a) => mmae::pipeline::fleet::fleet(a),
        Command::Attitude(a) => mmae::pipeline::attitude::attitude(a),
        Command::Allan(a) => mmae::pipeline::allan::allan(a),
        Command::Bench(a) => mmae::pipeline::bench::bench(a),
        Command::Convert(a) => mmae::pipeline::convert::convert(a),
    });
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
