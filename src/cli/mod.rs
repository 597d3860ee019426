//! The `rotortwin` command line: one file per subcommand, over the library.
//!
//! Exit codes: 0 success, 1 an analysis failed, 2 the input (machine file,
//! `--set`, arguments) is invalid, 3 a commissioning was refused (its
//! message names the reason and what to record instead).

mod ack;
mod calibrate;
mod campbell;
mod check;
mod commission;
mod modes;
mod record;
mod replay;
mod run;
mod simulate;
mod statics;
mod sweep;
mod synth;
mod twinmap;

use crate::machine::{Machine, MachineError, Override};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "rotortwin", version, about = "Digital twin of a ring-die pellet-mill rotor", long_about = None)]
pub struct Cli {
    /// More log output on stderr (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Natural frequencies, damping and whirl at one speed.
    Modes(modes::ModesArgs),
    /// Campbell diagram over a speed range (plot, CSV and JSON).
    Campbell(campbell::CampbellArgs),
    /// Static equilibrium (gravity, contacts, mean mesh, die force) and bearing reactions.
    Static(statics::StaticArgs),
    /// Validate a machine file (--machine) or a daemon config and every machine
    /// file it names (--config), without running anything.
    Check(check::CheckArgs),
    /// Time response of the full nonlinear model (figures, CSV, JSON).
    Simulate(simulate::SimulateArgs),
    /// Bifurcation diagram over a machine-file key (parallel, with progress).
    Sweep(sweep::SweepArgs),
    /// Fit machine-file parameters to measured targets (model updating):
    /// fitted values, standard errors, identifiability, calibrated machine file.
    Calibrate(calibrate::CalibrateArgs),
    Run(run::RunArgs),
    Record(record::RecordArgs),
    Replay(replay::ReplayArgs),
    Synth(synth::SynthArgs),
    Ack(ack::AckArgs),
    TwinMap(twinmap::TwinMapArgs),
    Commission(commission::CommissionArgs),
}

/// The time integrator, shared by `simulate`, `sweep` and `calibrate`.
#[derive(Debug, Clone, Copy, clap::ValueEnum, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorArg {
    /// Newmark in discrete modal coordinates with a linearised condensed
    /// Newton step (its accuracy against the reference is in docs/performance.md).
    Fast,
    /// The full band model with Newton converged to 1e-13 m (the reference).
    Reference,
}

/// Integrator options of the commands that run time responses.
#[derive(Debug, Args, Clone)]
pub struct IntegratorArgs {
    /// Time integrator.
    #[arg(long, value_enum, default_value_t = IntegratorArg::Fast)]
    pub integrator: IntegratorArg,
    /// Fast integrator: keep at most this many modes, replacing the others by
    /// their static response (faster, approximate; default: every mode, which
    /// reproduces the reference's linear part exactly).
    #[arg(long)]
    pub max_modes: Option<usize>,
}

impl IntegratorArgs {
    pub fn integrator(&self) -> crate::solve::Integrator {
        match self.integrator {
            IntegratorArg::Fast => crate::solve::Integrator::fast(self.max_modes),
            IntegratorArg::Reference => crate::solve::Integrator::Reference,
        }
    }
}

/// Options shared by every command that reads a machine file.
#[derive(Debug, Args, Clone)]
pub struct MachineArgs {
    /// Machine file (TOML), e.g. configs/szlh420.toml.
    #[arg(long, value_name = "FILE")]
    pub machine: PathBuf,
    /// Override a machine-file value: dotted key, 1-based numbers
    /// (e.g. --set shaft.elements.7.length_mm=120 --set bearings.1.clearance_um=40).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl MachineArgs {
    pub fn load(&self) -> Result<Machine, CliError> {
        let overrides = self
            .set
            .iter()
            .map(|s| Override::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(crate::files::load_machine(&self.machine, &overrides)?)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Machine(#[from] MachineError),
    #[error("invalid argument {arg}: {message}")]
    Argument { arg: &'static str, message: String },
    #[error(transparent)]
    Solve(#[from] crate::solve::SolveError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Config(#[from] crate::daemon::config::ConfigError),
    #[error(transparent)]
    Session(#[from] crate::ingest::recording::SessionError),
    #[error("{0:#}")]
    Runtime(#[from] anyhow::Error),
    #[error(transparent)]
    Daemon(#[from] crate::daemon::DaemonError),
    #[error(transparent)]
    Calibrate(#[from] crate::calibrate::CalibrateError),
    #[error(transparent)]
    Commission(#[from] crate::daemon::commission::CommissionError),
    #[error("cannot read {path}: {source} (check the path and permissions)")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Nothing could be read from a session: not MCAP, or no message (of
    /// the topics and times asked).
    #[error("nothing was read from {path}: {reason} (is it an MCAP recording of rotortwin record or run? check --topic, --start-ns and --end-ns)")]
    Unreadable { path: PathBuf, reason: String },
    /// A session damaged after some good data: the summary printed covers
    /// what was read.
    #[error("{path} is damaged after {messages} good messages: {reason}; the summary above covers those")]
    Damaged {
        path: PathBuf,
        messages: u64,
        reason: String,
    },
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Machine(_)
            | CliError::Argument { .. }
            | CliError::Config(_)
            | CliError::Read { .. }
            | CliError::Calibrate(crate::calibrate::CalibrateError::Spec { .. })
            | CliError::Commission(
                crate::daemon::commission::CommissionError::NoAsset(_)
                | crate::daemon::commission::CommissionError::NoTwin(_),
            ) => 2,
            CliError::Commission(crate::daemon::commission::CommissionError::Refused { .. }) => 3,
            CliError::Unreadable { .. } => 4,
            CliError::Damaged { .. } => 5,
            _ => 1,
        }
    }
}

pub(crate) fn write_file(path: &std::path::Path, contents: &str) -> Result<(), CliError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(path, contents).map_err(|source| CliError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Progress reports drawn as a bar on a terminal (nothing otherwise: logs
/// and pipes stay clean).
pub struct Bar {
    unit: &'static str,
    /// The length is an upper bound (a fit's `max_iterations`, which it
    /// usually stops well before): show the time spent, not a time left
    /// that would overstate it.
    at_most: bool,
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl Bar {
    pub fn new(unit: &'static str) -> Self {
        Bar {
            unit,
            at_most: false,
            bar: std::sync::Mutex::new(None),
        }
    }

    /// A bar whose length is only an upper bound.
    pub fn at_most(unit: &'static str) -> Self {
        Bar {
            at_most: true,
            ..Bar::new(unit)
        }
    }

    fn with_bar(&self, f: impl FnOnce(&indicatif::ProgressBar)) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            f(b);
        }
    }
}

impl crate::progress::Progress for Bar {
    fn start(&self, what: &str, len: u64) {
        let bar = if self.at_most {
            styled_bar(
                len,
                &format!("{} at most", self.unit),
                "{elapsed} elapsed",
                what.to_string(),
            )
        } else {
            progress_bar(len, self.unit, what.to_string())
        };
        *self.bar.lock().unwrap_or_else(|p| p.into_inner()) = bar;
    }
    fn tick(&self) {
        self.with_bar(|b| b.inc(1));
    }
    fn note(&self, message: &str) {
        self.with_bar(|b| b.set_message(message.to_string()));
    }
    fn finish(&self) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|p| p.into_inner()).take() {
            b.finish_and_clear();
        }
    }
}

/// A progress bar on a terminal (None otherwise: logs and pipes stay clean).
pub fn progress_bar(len: u64, unit: &str, msg: String) -> Option<indicatif::ProgressBar> {
    styled_bar(len, unit, "{eta} left", msg)
}

/// A progress bar ending in `tail` (an indicatif template field such as
/// `{eta} left`), on a terminal only.
fn styled_bar(len: u64, unit: &str, tail: &str, msg: String) -> Option<indicatif::ProgressBar> {
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        return None;
    }
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {tail}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(msg);
    Some(b)
}

pub(crate) fn to_json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).expect("results serialise")
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = match &cli.command {
        Command::Modes(a) => modes::run(a),
        Command::Campbell(a) => campbell::run(a),
        Command::Static(a) => statics::run(a),
        Command::Check(a) => check::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Run(a) => run::run(a),
        Command::Record(a) => record::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Ack(a) => ack::run(a),
        Command::TwinMap(a) => twinmap::run(a),
        Command::Commission(a) => commission::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
