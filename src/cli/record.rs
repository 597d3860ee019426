//! `rotortwin record --config FILE --out FILE.mcap [--duration-s T]`.

use super::run::{block_on, duration};
use super::CliError;
use crate::daemon::run::{run as run_daemon, RunOptions};
use clap::Args;
use std::path::PathBuf;

/// Record every message the daemon receives to MCAP (the daemon runs as
/// with `run`, so metrics and health are live while recording).
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The daemon config (configs/rotortwin.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The MCAP file to write (rotated files get -001, -002, ...).
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until SIGTERM or SIGINT).
    #[arg(long, value_name = "T")]
    pub duration_s: Option<f64>,
}

pub fn run(a: &RecordArgs) -> Result<(), CliError> {
    let s = crate::daemon::load(&a.config)?;
    let opts = RunOptions {
        progress: Some(std::sync::Arc::new(super::Bar::new("model runs"))),
        record_out: Some(a.out.clone()),
        duration: duration(a.duration_s)?,
        windows_out: None,
    };
    let summary = block_on(run_daemon(s, opts))??;
    for f in &summary.recorded_files {
        println!("{}", f.display());
    }
    eprintln!("rotortwin: recorded {} messages", summary.recorded_messages);
    Ok(())
}
