//! What each command takes: plain option structs, one per command ([`IdentifyOptions`], [`AttitudeOptions`],
//! ...) with the groups they share ([`InputOptions`], [`BiasBankOptions`], [`OutputOptions`],
//! [`CommonOptions`]). The command line ([`crate::cli`]) and the Python package both build them, from the same
//! definitions: their clap attributes are the options' command-line spelling, help and defaults, so a default
//! is written once (`Default` of each struct is its command line with nothing given, [`IdentifyOptions::new`]
//! and the like with the one required file). A Rust caller fills the fields directly:
//!
//! ```no_run
//! use mmae::options::IdentifyOptions;
//! use mmae::pipeline::{identify::identify_report, input::Input};
//! let mut opt = IdentifyOptions::new("gyro.csv");
//! opt.bank.grid = Some("32x32".into());
//! opt.common.quiet = true;
//! let report = identify_report(opt, Input::File)?;
//! println!("{}", report.table());
//! # Ok::<(), mmae::Error>(())
//! ```
//!
//! Every enumerated option is a clap `ValueEnum` (the engine's own enums, which know nothing of clap, through
//! [`backend_value`] and [`preset_value`]), so a bad value fails before any work with the choices listed (and
//! `--help` lists them too).
#[cfg(test)]
use crate::cli::{Cli, Command};
use crate::io::{RateUnits, TimeUnit};
use crate::pipeline::identify::wref::WRef;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Args, ValueEnum};
use mmae_core::bank::Backend;
use mmae_core::model::units::Preset;
use std::path::PathBuf;

/// The command line's names of the readers' and commands' enums (those crates and modules know no clap): a
/// value parser per enum that lists the names (and their help) in `--help` and refuses any other value
/// before work starts.
macro_rules! value_enum {
    ($(#[$doc:meta])* $name:ident: $ty:ty { $($variant:path => $value:expr),* $(,)? }) => {
        $(#[$doc])*
        pub fn $name() -> impl TypedValueParser<Value = $ty> {
            let all: Vec<($ty, PossibleValue)> = vec![$(($variant, $value)),*];
            PossibleValuesParser::new(all.iter().map(|(_, p)| p.clone()).collect::<Vec<_>>())
                .map(move |s| all.iter().find(|(_, p)| p.matches(&s, false)).expect("one of the possible values").0)
        }
    };
}

value_enum!(
    /// `--units`' values.
    units_value: RateUnits {
    RateUnits::RadPerS => PossibleValue::new("rad/s").alias("rad_s"),
    RateUnits::DegPerS => PossibleValue::new("deg/s").alias("deg_s"),
});
value_enum!(
    /// `--time-unit`'s values.
    time_unit_value: TimeUnit {
    TimeUnit::S => PossibleValue::new("s"),
    TimeUnit::Ms => PossibleValue::new("ms"),
    TimeUnit::Us => PossibleValue::new("us"),
    TimeUnit::Ns => PossibleValue::new("ns"),
});
value_enum!(
    /// `--time-source`'s values.
    time_source_value: crate::io::logs::TimeSource {
    crate::io::logs::TimeSource::Header => PossibleValue::new("header"),
    crate::io::logs::TimeSource::Receive => PossibleValue::new("receive"),
});
value_enum!(
    /// `--export`'s values.
    export_value: crate::io::export::Format {
    crate::io::export::Format::Kalibr => PossibleValue::new("kalibr"),
    crate::io::export::Format::Openvins => PossibleValue::new("openvins"),
    crate::io::export::Format::Vins => PossibleValue::new("vins"),
    crate::io::export::Format::Orbslam3 => PossibleValue::new("orbslam3"),
    crate::io::export::Format::Px4 => PossibleValue::new("px4"),
    crate::io::export::Format::Ardupilot => PossibleValue::new("ardupilot"),
});
value_enum!(
    /// `--w-ref`'s values.
    w_ref_value: WRef {
    WRef::Zero => PossibleValue::new("zero").help("w_ref = 0: a static record (the gyro reads bias plus noise)"),
    WRef::Truth => PossibleValue::new("truth").help(
        "The true rate: the simulator's, or else the rate differentiated from the truth attitude, w_ref[k] = log(q[k]* (x) q[k+1]) / (t[k+1] - t[k]) (the paper's robot arm took it from joint encoders)"
    ),
    WRef::Rest => PossibleValue::new("rest").help("w_ref = 0 on samples where the `moving` mask is 0; other samples only predict"),
});

/// `--backend`'s values: the engine's [`Backend`]s by name, each with its help line.
pub fn backend_value() -> impl TypedValueParser<Value = Backend> {
    PossibleValuesParser::new(Backend::ALL.map(|b| PossibleValue::new(b.name()).help(b.help())))
        .map(|s| s.parse::<Backend>().expect("one of the possible values"))
}

/// `--preset`'s values: the engine's datasheet [`Preset`]s by name and alias.
pub fn preset_value() -> impl TypedValueParser<Value = Preset> {
    PossibleValuesParser::new(Preset::ALL.map(|p| PossibleValue::new(p.name()).aliases(p.aliases()).help(p.help())))
        .map(|s| s.parse::<Preset>().expect("one of the possible values"))
}

/// `mmae simulate --profile`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Profile {
    /// At rest.
    Static,
    /// A constant rate (`--rate`).
    Constant,
    /// The demo's multi-axis slew.
    Slew,
    /// Hand-held-like motion (rates to 0.5 rad/s, periods 1.7-3.1 s).
    HandHeld,
}

/// `--gyro-offset`: estimated from the data, or given in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GyroOffset {
    /// Estimated from the data: by `attitude` from the gyro and the attitude readings alone (the bank's
    /// offset search); by `identify` and `allan` from the truth attitude's rate when the file has one
    /// (`pipeline::attitude::offset`), else 0.
    Auto,
    /// The gyro's lag behind the attitude readings (or the truth) \[s\].
    Seconds(f64),
}

impl std::str::FromStr for GyroOffset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(GyroOffset::Auto);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v.abs() <= 1.0 => Ok(GyroOffset::Seconds(v)),
            _ => Err(format!("'{s}': expected auto or a number of seconds within +-1")),
        }
    }
}

/// `mmae attitude --att-point`: which point of the attitude bank's posterior the EKF is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttPoint {
    /// The most probable hypothesis (the maximum-likelihood grid point under the flat grid prior).
    Map,
    /// The posterior means E\[Q\], E\[R\].
    Mean,
    /// The posterior geometric means exp(E[ln Q]), exp(E[ln R]).
    LogMean,
    /// The online posterior means after each block (causal: the EKF never uses later data).
    Online,
}

/// `mmae attitude --att-model`: the attitude filter's model of the gyro.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttModel {
    /// The one of the three below whose star innovations give the highest evidence.
    Auto,
    /// The paper's 6-state filter: attitude and bias.
    Paper,
    /// Attitude, bias and the three scale factors (9 states).
    Scale,
    /// Attitude, bias, scale factors and the six misalignments (15 states).
    Full,
}

/// `mmae attitude --att-likelihood`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttLikelihood {
    Gaussian,
    StudentT,
}

/// `mmae bench --bank`: which hypothesis filter the bank runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BankKind {
    /// The paper's scalar bias filter (one sample: a 3-axis bias-channel reading).
    Bias,
    /// The attitude EKF (one sample: a gyro reading, a star update every 20th; about 500 flops).
    Attitude,
    /// The composite-model filter of `identify --model` (--model, default wn+rw+gm: four parameters, two
    /// states): one batch run over --samples readings per N (rounded to a power of the parameter count),
    /// per backend.
    Composite,
}

/// `mmae bench --mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchMode {
    Both,
    Batch,
    Streaming,
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InputFormat {
    Auto,
    Csv,
    Ros1,
    Mcap,
    Sqlite,
    Ulog,
}

#[derive(Args, Debug, Clone)]
pub struct ConvertOptions {
    #[command(flatten)]
    pub input: InputOptions,
    /// Output CSV file.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
    /// Hide the progress of a long read and write.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Common options")]
pub struct CommonOptions {
    /// Bank backend: auto (a hardware GPU if wgpu finds one, else the CPU, saying why), cpu (the fast f64
    /// engine), reference (the simple f64 oracle), gpu (the WGSL kernels on any wgpu adapter, software ones such as llvmpipe
    /// included; WGPU_BACKEND, WGPU_ADAPTER_NAME and WGPU_POWER_PREF choose it).
    #[arg(long, value_parser = backend_value(), default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug, Clone)]
pub struct DemoOptions {
    /// Output folder.
    #[arg(long, default_value = "mmae-out")]
    pub out: PathBuf,
    /// Random seed (same seed, same results).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Grid size n for the n x n bank (odd, so the truth is a grid point).
    #[arg(long, default_value_t = 7)]
    pub grid_n: usize,
    #[command(flatten)]
    pub common: CommonOptions,
}

#[derive(Args, Debug, Clone)]
pub struct SimulateOptions {
    /// Output CSV file.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Duration \[s\].
    #[arg(long, default_value_t = 600.0)]
    pub duration: f64,
    /// Sample interval \[s\].
    #[arg(long, default_value_t = 0.01)]
    pub dt: f64,
    /// True Q [(rad/s)^2 per step]: one value or three comma-separated (per axis); default 1e-8.
    #[arg(long)]
    pub q: Option<String>,
    /// True R [(rad/s)^2]: one value or three comma-separated (per axis); default 1e-4.
    #[arg(long)]
    pub r: Option<String>,
    /// Rate profile; default slew.
    #[arg(long, value_enum)]
    pub profile: Option<Profile>,
    /// Rate for --profile constant [rad/s], "x,y,z"; default 0,0,0.1.
    #[arg(long)]
    pub rate: Option<String>,
    /// The gyro's lag behind the written truth attitude \[s\]; default 0.
    #[arg(long, allow_negative_numbers = true)]
    pub gyro_offset: Option<f64>,
    /// Scale-factor errors (relative): one value or three comma-separated; default 0.
    #[arg(long, allow_negative_numbers = true)]
    pub scale_factor: Option<String>,
    /// Axis misalignment, a small rotation vector \[rad\]: one value or three comma-separated; default 0.
    #[arg(long, allow_negative_numbers = true)]
    pub misalignment: Option<String>,
    /// Non-orthogonality of the axes (relative), the symmetric off-diagonal of the gyro's M (xy, xz, yz):
    /// one value or three comma-separated; default 0.
    #[arg(long, allow_negative_numbers = true)]
    pub nonorthogonality: Option<String>,
    /// Write only the time and gyro columns (t_s, gx_rad_s, gy_rad_s, gz_rad_s): a quarter of the size, for
    /// long records (Allan deviation, identification) that need no truth.
    #[arg(long)]
    pub gyro_only: bool,
    /// Simulate a static gyro under a composite noise model instead (e.g. `wn+rw+gm`; see `identify
    /// --model`): each axis independent, gyro columns only; needs --theta. --q, --r and the motion options
    /// are refused with it.
    #[arg(long)]
    pub noise_model: Option<String>,
    /// The composite model's parameters in its order, comma-separated, natural units: R [(rad/s)^2],
    /// Q [(rad/s)^2 per step], each Gauss-Markov term's variance [(rad/s)^2] and time constant \[s\],
    /// the oscillation's variance [(rad/s)^2], frequency \[Hz\] and damping time \[s\], the moving-average
    /// and quantization variances [(rad/s)^2]; e.g. `4e-5,1.5e-12,2.25e-8,100` for wn+rw+gm.
    #[arg(long)]
    pub theta: Option<String>,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
    /// Hide the progress of a long write.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Input")]
pub struct InputOptions {
    /// Gyro file: CSV (.csv or .csv.gz; columns in README.md, "Quick start", and docs/reference.md), a ROS 1
    /// bag, a ROS 2 bag (its folder, or its .mcap or .db3 file) or a PX4 ULog (.ulg), found by its content.
    pub file: PathBuf,
    /// The gyro topic of a bag (sensor_msgs/Imu) or ULog (sensor_combined, sensor_gyro, sensor_gyro.1, ...);
    /// by default the only one (a ULog's sensor_combined).
    #[arg(long)]
    pub topic: Option<String>,
    /// The input's format: auto (found from the content: a bag's or ULog's first bytes, else CSV), or one of
    /// csv, ros1, mcap, sqlite, ulog to read it as that (the reader then says what does not fit).
    #[arg(long, value_enum, default_value_t = InputFormat::Auto)]
    pub format: InputFormat,
    /// A bag message's time: its header stamp (when the sensor measured; the default) or the bag's record
    /// time (when the recorder received it; for drivers that leave the stamp empty or wrong).
    #[arg(long, value_parser = time_source_value(), default_value = "header")]
    pub time_source: crate::io::logs::TimeSource,
    /// A ULog topic's instance (multi_id) where a vehicle logs several (`--instance 1` is `--topic
    /// sensor_gyro.1`; without --topic, of sensor_gyro).
    #[arg(long, value_name = "N")]
    pub instance: Option<u8>,
    /// Units of unsuffixed gx,gy,gz columns.
    #[arg(long, value_parser = units_value(), default_value = "rad/s")]
    pub units: RateUnits,
    /// Unit of the t_s column (loggers often write ms or ns).
    #[arg(long, value_parser = time_unit_value(), default_value = "s")]
    pub time_unit: TimeUnit,
    /// Sample interval \[s\] for files without t_s (with t_s: checked against the file's median interval).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Sample rate \[Hz\], the same as --dt 1/HZ.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// The time and gyro columns of a header the reader does not know: T,X,Y,Z (or X,Y,Z with no time
    /// column, then --dt or --rate-hz), names or 1-based field numbers, in --time-unit and --units. EuRoC / ASL headers (`#timestamp
    /// \[ns\],w_RS_S_x [rad s^-1],...`) are recognised without it.
    #[arg(long)]
    pub columns: Option<String>,
    /// The longest interval between readings, in median intervals, before it is an error (a gap); a larger
    /// value accepts a log's dropouts, across which the readings are then treated as consecutive.
    #[arg(long, default_value_t = crate::io::csv_in::DEFAULT_MAX_GAP)]
    pub max_gap: f64,
    /// Gyro full scale [deg/s]: a reading beyond it is reported as a corrupt value.
    #[arg(long, default_value_t = crate::io::csv_in::DEFAULT_FULL_SCALE_DEG_S)]
    pub full_scale: f64,
    /// Gyro time offset \[s\], the gyro's lag behind the attitude readings. identify and allan: the truth is
    /// resampled by it; auto (the default) estimates it from the truth attitude's rate when the file has one
    /// (BROAD: about 0.0059). attitude: the gyro is aligned to the star (or motion-capture) readings; auto
    /// estimates it from the gyro and those readings alone, never from the truth.
    #[arg(long, default_value = "auto", allow_negative_numbers = true)]
    pub gyro_offset: GyroOffset,
    /// Reference rate for the bias channel (default: chosen from the file's columns: truth rate, rest phases
    /// when there is a `moving` column, else zero).
    #[arg(long, value_parser = w_ref_value())]
    pub w_ref: Option<WRef>,
}

#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Bias-channel bank")]
pub struct BiasBankOptions {
    /// Grid density NQxNR (default 64x64 with data-chosen ranges).
    #[arg(long)]
    pub grid: Option<String>,
    /// Q range LO:HI [(rad/s)^2 per step].
    #[arg(long)]
    pub q_range: Option<String>,
    /// R range LO:HI [(rad/s)^2].
    #[arg(long)]
    pub r_range: Option<String>,
    /// Probability floor (0 = off: the exact posterior; 1e-30 lets weights recover when the noise changes).
    #[arg(long, default_value_t = 0.0)]
    pub floor: f64,
    /// Samples per block (normalisation once per block).
    #[arg(long, default_value_t = 100)]
    pub block: usize,
    /// 1-sigma prior of the initial bias [rad/s].
    #[arg(long, default_value_t = 0.1)]
    pub bias_prior_sigma: f64,
}

/// Where a file command's results go.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Output")]
pub struct OutputOptions {
    /// Print the summary JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the identified noise as the file each estimator reads (comma-separated or repeated): one file
    /// per format into --out (kalibr.yaml, openvins.yaml, vins.yaml, orbslam3.yaml, px4.params,
    /// ardupilot.param), or a single format to stdout without --out. `identify` writes the per-axis MMAE
    /// banks' N and K, `allan` the Allan deviation's (none that the curve does not show), `attitude` the
    /// attitude bank's effective noise; each file's comments say which.
    #[arg(long, value_parser = export_value(), value_delimiter = ',')]
    pub export: Vec<crate::io::export::Format>,
    /// Output folder for summary.json, CSV and figures (none written if not given).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
pub struct IdentifyOptions {
    #[command(flatten)]
    pub input: InputOptions,
    #[command(flatten)]
    pub bank: BiasBankOptions,
    /// Only the pooled bank (one (Q, R) shared by the three axes, as in the paper); by default each axis
    /// also gets its own bank and the axes-equal test.
    #[arg(long)]
    pub pooled_only: bool,
    /// Also identify a composite noise model per axis: `auto` ranks the catalogue (wn+rw, wn+gm,
    /// wn+rw+gm, wn+gm+gm, wn+rw+gm+gm, wn+rw+qn, wn+gm+ma, wn+rw+gm+ma, wn+gm+gm+ma, wn+gm+osc,
    /// wn+gm+osc+ma, wn+rw+osc+ma) by Bayesian evidence; or a model such as `wn+rw+gm` (components wn
    /// white noise, rw random walk, gm Gauss-Markov, osc damped oscillation (a spectral line), ma
    /// two-sample moving average, qn quantization, joined by `+`; at most five filter states).
    #[arg(long)]
    pub model: Option<String>,
    /// The axes `--model` runs on, comma-separated (default all three). A five-state model's bank takes
    /// minutes per axis of 1e6 readings; this runs the one axis in question.
    #[arg(long, value_name = "x,y,z")]
    pub model_axes: Option<String>,
    /// Grid points per parameter of the chosen model's final bank (default: the most that keep it within
    /// 65536 hypotheses: 64, 40, 16, 9, 6 for 2 to 6 parameters). Every candidate is first ranked on a
    /// bank of at most 4096 hypotheses.
    #[arg(long)]
    pub model_points: Option<usize>,
    /// How `--model auto` screens the catalogue before the exact fits: `whittle` (the default) fits
    /// every model by Whittle's likelihood of the binned periodogram first (seconds) and runs the exact
    /// Kalman fits and banks only on the models that can still win; `none` runs them on every model
    /// (the Whittle fits are still made and reported, for comparison). Records under 50,000 readings
    /// are not screened.
    #[arg(long, value_enum, default_value = "whittle")]
    pub model_screen: ModelScreen,
    /// The evidence `--model auto` ranks the kept models by: `exact` (the default) runs the exact ML fit
    /// and a bank on every model that could win (minutes a model on 1e6 readings); `whittle` values each
    /// model on a lattice of Whittle's likelihood (seconds) and runs the exact fit and bank only on the
    /// paper's model, the chosen one and any model whose Whittle value, moved by 10 nats, would change
    /// the choice. Whittle's values are within 3 nats of the exact ones on simulated records of 1e6
    /// readings but up to 190 nats off on the ADIS16405 record, where the models misfit, and there they
    /// change an axis' choice: a quick look, not a verdict. Records under 50,000 readings take the exact
    /// path.
    #[arg(long, value_enum, default_value = "exact")]
    pub model_evidence: ModelEvidence,
    /// Fit `--model` on the first FRACTION of the record (0 < FRACTION < 1) and report how well each
    /// fitted model's Allan deviation predicts the rest's (the median |ln ratio| over 0.01-1000 s and the
    /// taus inside the held-out data's 95 % intervals), the paper's model beside the chosen one. The
    /// banks (Q, R) and the Allan report still use the whole record.
    #[arg(long, value_name = "FRACTION")]
    pub validate: Option<f64>,
    /// Segments of the stationarity test of each axis' chosen model (`--model`): the model refitted on
    /// this many consecutive parts of the record, a likelihood-ratio test of one parameter set for all of
    /// them, and the parameters that move; 0 for none. Each segment needs at least 1000 readings; by
    /// default 4, fewer on a record too short for 4 (said in a warning), none under 2000 readings.
    #[arg(long)]
    pub segments: Option<usize>,
    #[command(flatten)]
    pub output: OutputOptions,
    #[command(flatten)]
    pub common: CommonOptions,
}

/// `mmae fleet`: identify's options, applied to every recording of a fleet. The first recording takes the
/// place of identify's file argument (its name and help changed here); the rest follow it.
#[derive(Args, Debug, Clone)]
#[command(mut_arg("file", |a| a.value_name("PATH").help(
    "Recordings: files (any input identify reads), folders (searched, recursively, for CSV, .csv.gz, ROS 1 \
     and ROS 2 bags and ULogs) or globs (`units/*.csv`, quoted so that the tool expands them)"
)))]
pub struct FleetOptions {
    #[command(flatten)]
    pub identify: IdentifyOptions,
    /// More recordings, as the first.
    #[arg(value_name = "PATH", index = 2)]
    pub more: Vec<PathBuf>,
    /// Recordings identified at once (default: the machine's cores; each one's banks use every core too,
    /// so more recordings at once fill the cores in the stages that do not). Memory is bounded by this
    /// many recordings, not by the fleet's size.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// A unit is outside the batch where its robust z score (docs/fleet.md) of the banks' N or K on any
    /// axis exceeds this. Default: 3.5 (Iglewicz & Hoaglin's rule), raised where the batch is large so
    /// that a batch of units alike but for their estimation noise shows any mark with a chance of at most
    /// 5 % (Bonferroni over the batch's scores: about 4.1 for 200 units, 4.5 for 1000).
    #[arg(long)]
    pub outlier_z: Option<f64>,
}

#[derive(Args, Debug, Clone)]
pub struct AllanOptions {
    #[command(flatten)]
    pub input: InputOptions,
    #[command(flatten)]
    pub bank: BiasBankOptions,
    /// Averaging times per decade (log-spaced, from one sample to a quarter of the record).
    #[arg(long, default_value_t = 5)]
    pub per_decade: usize,
    /// Confidence of the Allan-deviation intervals and credibility of the model's band, in (0, 1).
    #[arg(long, default_value_t = 0.95)]
    pub confidence: f64,
    /// Skip the per-axis MMAE identification (no model band, no fit test): the Allan deviation alone.
    #[arg(long)]
    pub no_model: bool,
    #[command(flatten)]
    pub output: OutputOptions,
    #[command(flatten)]
    pub common: CommonOptions,
}

#[derive(Args, Debug, Clone)]
pub struct AttitudeOptions {
    #[command(flatten)]
    pub input: InputOptions,
    #[command(flatten)]
    pub bank: BiasBankOptions,
    /// A bag's pose or orientation topic (geometry_msgs/PoseStamped, PoseWithCovarianceStamped,
    /// QuaternionStamped, TransformStamped, nav_msgs/Odometry: motion capture, a star tracker) used as the
    /// measured attitude, each message at its header stamp, as a CSV's mq_w..mq_z columns are.
    #[arg(long, value_name = "TOPIC")]
    pub attitude_topic: Option<String>,
    /// Simulated star-tracker rate \[Hz\].
    #[arg(long, default_value_t = 5.0)]
    pub star_rate: f64,
    /// Simulated star-tracker noise, 1 sigma per axis \[rad\].
    #[arg(long, default_value_t = 1e-3)]
    pub star_sigma: f64,
    /// Seed of the star-tracker noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Datasheet preset for the fixed-noise EKF.
    #[arg(long, value_parser = preset_value(), default_value_t = Preset::Adis16400)]
    pub preset: Preset,
    /// Attitude-bank grid density NQxNR (default 13x25 over the ranges below).
    #[arg(long)]
    pub att_grid: Option<String>,
    /// Attitude-bank Q range LO:HI [(rad/s)^2 per step] (default 1e-18:1e-6).
    #[arg(long)]
    pub att_q_range: Option<String>,
    /// Attitude-bank R range LO:HI [(rad/s)^2] (default 1e-7:1e-1).
    #[arg(long)]
    pub att_r_range: Option<String>,
    /// Innovation likelihood of the attitude bank: student-t (heavy-tailed, the default) or gaussian (the paper's).
    #[arg(long, value_enum, default_value_t = AttLikelihood::StudentT)]
    pub att_likelihood: AttLikelihood,
    /// Degrees of freedom of the student-t likelihood.
    #[arg(long, default_value_t = 4.0)]
    pub att_nu: f64,
    /// Star-tracker sigmas the attitude bank's filters may assume: "auto" (the default: --star-sigma times
    /// 2^(k/2), k = -2..4, chosen by the banks' evidence), "off" (--star-sigma only), or a comma list \[rad\].
    #[arg(long, default_value = "auto")]
    pub att_star_sigmas: String,
    /// Attitude-bank probability floor (0 = the exact posterior; > 0 a tracking mode for noise that changes;
    /// measured on BROAD 09 it does not beat the best fixed tuning: ARCHITECTURE.md; with a floor the evidence
    /// that --att-star-sigmas compares is no longer the marginal likelihood).
    #[arg(long, default_value_t = 0.0)]
    pub att_floor: f64,
    /// Attitude-bank samples per block (normalisation, floor and the online estimate once per block).
    #[arg(long, default_value_t = 1000)]
    pub att_block: usize,
    /// Refinement rounds of the attitude bank's search over (gyro offset, star sigma, Q, R) after the
    /// starting grid, at most (0: the starting grid alone, at the offset estimated from the star readings).
    #[arg(long, default_value_t = 6)]
    pub att_refine: usize,
    /// Which point of the attitude bank's posterior the "mmae" EKF uses.
    #[arg(long, value_enum, default_value_t = AttPoint::Map)]
    pub att_point: AttPoint,
    /// The attitude filter's gyro model: the paper's 6 states, or with the gyro's calibration (scale
    /// factors, misalignments) as states; auto weighs them by the evidence of their star innovations.
    #[arg(long, value_enum, default_value_t = AttModel::Auto)]
    pub att_model: AttModel,
    /// Prior 1 sigma of each calibration entry (scale factor, misalignment; relative: 0.01 is 1 %),
    /// comma-separated: each calibrated model is searched with the middle value (the upper middle one of an
    /// even count) and weighed by its evidence with each of the others on that search's final grid; the
    /// prior with the highest evidence is kept (and searched in full where it is not the middle one).
    #[arg(long, value_delimiter = ',', default_value = "0.001,0.003,0.01,0.03")]
    pub att_cal_sigma: Vec<f64>,
    /// Random-walk intensity of each calibration entry [1/sqrt(s)] (0: constant over the record),
    /// comma-separated: with the prior kept, each value is weighed by its evidence on the same grid and the
    /// highest kept where it beats 0 by 3 nats (1e-3 drifts an entry by 1.3 %, 1 sigma, over 3 minutes).
    #[arg(long, value_delimiter = ',', default_value = "0,1e-5,1e-4,1e-3")]
    pub att_cal_walk: Vec<f64>,
    /// Also search the attitude bank's grid for the lowest RMS error against the truth (an oracle, known
    /// only in hindsight: the best any fixed tuning could do).
    #[arg(long)]
    pub best_fixed: bool,
    /// User-given Q for a third EKF [(rad/s)^2 per step] (with --user-r).
    #[arg(long)]
    pub user_q: Option<f64>,
    /// User-given R for a third EKF [(rad/s)^2] (with --user-q).
    #[arg(long)]
    pub user_r: Option<f64>,
    #[command(flatten)]
    pub output: OutputOptions,
    #[command(flatten)]
    pub common: CommonOptions,
}

#[derive(Args, Debug, Clone)]
pub struct BenchOptions {
    /// Bank sizes, comma-separated perfect squares.
    #[arg(long, value_delimiter = ',', value_parser = count::<u64>, default_value = "49,1024,4096,16384,65536,262144,1048576")]
    pub n: Vec<u64>,
    /// Backends, comma-separated (gpu is skipped with a note without an adapter; auto is not timed).
    #[arg(long, value_parser = backend_value(), value_delimiter = ',', default_value = "reference,cpu,gpu")]
    pub backends: Vec<Backend>,
    /// Which measurements (bias and attitude banks); default both.
    #[arg(long, value_enum)]
    pub mode: Option<BenchMode>,
    /// Which hypothesis filter the bank runs.
    #[arg(long, value_enum, default_value_t = BankKind::Bias)]
    pub bank: BankKind,
    /// BROAD-style file for the attitude peer (numpy_mekf_bank.py) with --bank attitude --peers.
    #[arg(long, default_value = "../shared/data/broad/broad_02_slow_rotation_B.csv")]
    pub peers_data: PathBuf,
    /// Samples per block in batch mode (bias and attitude banks); default 1000.
    #[arg(long)]
    pub block: Option<usize>,
    /// Time budget per measurement \[s\] (bias and attitude banks); default 1.
    #[arg(long)]
    pub budget: Option<f64>,
    /// Seed of the benchmark data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The composite model of --bank composite (as `identify --model`; default wn+rw+gm).
    #[arg(long)]
    pub model: Option<String>,
    /// That model's true parameters for the simulated readings, in its order and units (as `simulate
    /// --theta`); needed for any model but wn+rw+gm, whose default is 4e-5,1e-11,1e-7,20.
    #[arg(long)]
    pub theta: Option<String>,
    /// Readings per run with --bank composite (an integer, or one written like 1e5); default 1e5.
    #[arg(long, value_parser = count::<usize>)]
    pub samples: Option<usize>,
    /// The attitude filter timed with --bank attitude: the paper's 6-state filter, or a calibration filter
    /// (scale: 9 states, full: 15; their prior 1 sigma 0.01, constant), as `attitude --att-model`.
    #[arg(long, value_enum, default_value_t = AttModel::Paper)]
    pub att_model: AttModel,
    /// Also run ../shared/peers' numpy and filterpy banks on the same N (installs them into a venv).
    #[arg(long)]
    pub peers: bool,
    /// Folder with numpy_bank.py and filterpy_bank.py.
    #[arg(long, default_value = "../shared/peers")]
    pub peers_dir: PathBuf,
    /// Python virtual environment for the peers (created when missing).
    #[arg(long, default_value = "target/peers-venv")]
    pub venv: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "mmae-bench")]
    pub out: PathBuf,
    /// Overwrite an earlier run in --out.
    #[arg(long)]
    pub force: bool,
    /// Hide progress.
    #[arg(long)]
    pub quiet: bool,
}

/// `T` as its command line with nothing but `required` given: the defaults the clap attributes hold.
fn defaults<T: Args + clap::FromArgMatches>(required: &[&std::ffi::OsStr]) -> T {
    let cmd = T::augment_args(clap::Command::new("mmae").no_binary_name(true));
    let m = cmd.try_get_matches_from(required).expect("every option but the required ones has a default");
    T::from_arg_matches(&m).expect("the defaults are valid")
}

macro_rules! with_defaults {
    ($($t:ident),*) => {$(
        impl Default for $t {
            /// The command line's defaults.
            fn default() -> Self {
                defaults(&[])
            }
        }
    )*};
}
with_defaults!(CommonOptions, BiasBankOptions, OutputOptions, DemoOptions, BenchOptions);

macro_rules! on_file {
    ($($t:ident),*) => {$(
        impl $t {
            /// The command's options for the input `file` (its path, or the name an in-memory record goes
            /// by), every other option at its command-line default.
            pub fn new(file: impl AsRef<std::path::Path>) -> Self {
                defaults(&[file.as_ref().as_os_str()])
            }
        }
    )*};
}
on_file!(InputOptions, IdentifyOptions, AllanOptions, AttitudeOptions, FleetOptions);

macro_rules! to_file {
    ($($t:ident),*) => {$(
        impl $t {
            /// The command's options writing to `out`, every other option at its command-line default.
            pub fn new(out: impl AsRef<std::path::Path>) -> Self {
                defaults(&[std::ffi::OsStr::new("--out"), out.as_ref().as_os_str()])
            }
        }
    )*};
}
to_file!(SimulateOptions);

impl ConvertOptions {
    /// Converts `file` into the CSV `out`, every other option at its command-line default.
    pub fn new(file: impl AsRef<std::path::Path>, out: impl AsRef<std::path::Path>) -> Self {
        defaults(&[file.as_ref().as_os_str(), std::ffi::OsStr::new("--out"), out.as_ref().as_os_str()])
    }
}

/// A count given as an integer or in scientific notation ("1e5", "1.5e6"), which must be a whole number.
fn count<T: TryFrom<u64>>(s: &str) -> Result<T, String> {
    let v: u64 = match s.trim().parse::<u64>() {
        Ok(v) => v,
        Err(_) => {
            let f: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a count (write 100000 or 1e5)"))?;
            if !(f.is_finite() && f >= 0.0 && f.fract() == 0.0 && f <= 9.007_199_254_740_992e15) {
                return Err(format!("'{s}' is not a whole, non-negative count"));
            }
            f as u64
        }
    };
    T::try_from(v).map_err(|_| format!("'{s}' is too large"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructors_hold_the_command_lines_defaults() {
        use clap::Parser;
        let Command::Identify(cli) = Cli::parse_from(["mmae", "identify", "a.csv"]).command else { unreachable!() };
        let built = IdentifyOptions::new("a.csv");
        assert_eq!(format!("{cli:?}"), format!("{built:?}"));
        let Command::Attitude(cli) = Cli::parse_from(["mmae", "attitude", "a.csv"]).command else { unreachable!() };
        assert_eq!(format!("{cli:?}"), format!("{:?}", AttitudeOptions::new("a.csv")));
        let Command::Simulate(cli) = Cli::parse_from(["mmae", "simulate", "--out", "s.csv"]).command else { unreachable!() };
        assert_eq!(format!("{cli:?}"), format!("{:?}", SimulateOptions::new("s.csv")));
        let Command::Bench(cli) = Cli::parse_from(["mmae", "bench"]).command else { unreachable!() };
        assert_eq!(format!("{cli:?}"), format!("{:?}", BenchOptions::default()));
        let Command::Convert(cli) = Cli::parse_from(["mmae", "convert", "a.bag", "--out", "a.csv"]).command else { unreachable!() };
        assert_eq!(format!("{cli:?}"), format!("{:?}", ConvertOptions::new("a.bag", "a.csv")));
        assert_eq!(built.bank.block, 100);
        assert_eq!(built.common.backend, Backend::Auto);
        assert_eq!(built.input.file, PathBuf::from("a.csv"));
    }

    #[test]
    fn counts_take_scientific_notation_and_refuse_fractions() {
        assert_eq!(count::<usize>("100000"), Ok(100_000));
        assert_eq!(count::<usize>("1e5"), Ok(100_000));
        assert_eq!(count::<u64>("1.5e6"), Ok(1_500_000));
        assert!(count::<usize>("1.5").unwrap_err().contains("whole"));
        assert!(count::<usize>("-3").unwrap_err().contains("whole"));
        assert!(count::<usize>("ten").unwrap_err().contains("not a count"));
    }
}

/// `--model-evidence`: how `--model auto` ranks the models it keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelEvidence {
    Exact,
    Whittle,
}

/// `--model-screen`: whether the exact fits run on every catalogue model or only on those Whittle's
/// screen keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelScreen {
    Whittle,
    None,
}
