//! The command line: [`Cli`] and its [`Command`]s, each holding the options struct of [`crate::options`] its
//! command's function takes. Each command's work lives in [`crate::pipeline`].
use crate::options::*;
use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "mmae",
    version,
    about = "Identify MEMS-gyro noise (Q, R) with a multiple-model adaptive estimation bank and feed it to an attitude EKF (Stearns & Tomizuka)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// The paper's simulation on the embedded default scenario: identification, EKF with MMAE vs mis-set
    /// noise vs oracle; table, figures, CSVs and summary.json.
    Demo(DemoOptions),
    /// Simulate a scenario and write it as CSV with the truth columns.
    Simulate(SimulateOptions),
    /// Identify (Q, R) from a recorded gyro file with the MMAE bank.
    Identify(IdentifyOptions),
    /// The attitude EKF bank tuned from absolute attitude readings alone (a star tracker's or motion
    /// capture's: `mq_w..mq_z` columns or a bag's attitude topic; simulated from a truth attitude where a
    /// record has none): the gyro's time offset, the reading noise, Q and R, and the filter's gyro model
    /// (with the gyro's scale factors and misalignments as states where the evidence asks for them),
    /// against the datasheet preset, and against the hindsight-best fixed tuning where a truth attitude
    /// scores them.
    Attitude(AttitudeOptions),
    /// The noise report of a recorded file per axis: overlapping Allan deviation with confidence intervals,
    /// the IEEE 952 coefficients N, B, K, the Allan deviation the MMAE posterior implies, and the model's
    /// goodness of fit; table, allan.png, allan.csv, summary.json.
    Allan(AllanOptions),
    /// Bank size against cost: batch throughput and streaming latency for every backend over a sweep of
    /// N; table, bench.csv, summary.json and log-log plots; --peers adds numpy and filterpy banks.
    Bench(BenchOptions),
    /// Identify every recording of a fleet (files, folders, globs) in parallel: fleet.csv (a row per
    /// recording and axis), each recording's summary.json, the units outside the batch marked (robust z
    /// of N and K), report.html with the batch's figures. Resumable: a run started again skips the
    /// recordings already done.
    Fleet(FleetOptions),
    /// Any file the other commands read (CSV, ROS 1 or ROS 2 bag, PX4 ULog) written as the tool's CSV: the
    /// times and rad/s values those commands use, every number exact.
    Convert(ConvertOptions),
}

impl Command {
    /// Whether the command was asked to print no progress and no notes (`--quiet`).
    pub fn quiet(&self) -> bool {
        match self {
            Command::Demo(a) => a.common.quiet,
            Command::Identify(a) => a.common.quiet,
            Command::Fleet(a) => a.identify.common.quiet,
            Command::Attitude(a) => a.common.quiet,
            Command::Allan(a) => a.common.quiet,
            Command::Bench(a) => a.quiet,
            Command::Convert(a) => a.quiet,
            Command::Simulate(a) => a.quiet,
        }
    }
}
