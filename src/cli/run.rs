//! `rotortwin run --config FILE`: the daemon.

use super::CliError;
use crate::daemon::run::{run as run_daemon, RunOptions};
use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

/// Run the daemon: subscribe to the sensors over MQTT, analyse each window,
/// serve metrics and publish health until SIGTERM or SIGINT.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The daemon config (configs/rotortwin.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Also record every received message to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds (default: run until a signal).
    #[arg(long, value_name = "T")]
    pub duration_s: Option<f64>,
    /// Write each window's report as a JSON line to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    pub windows_out: Option<PathBuf>,
}

pub(crate) fn duration(d: Option<f64>) -> Result<Option<Duration>, CliError> {
    match d {
        None => Ok(None),
        Some(t) => match Duration::try_from_secs_f64(t) {
            Ok(d) if t > 0.0 => Ok(Some(d)),
            _ => Err(CliError::Argument {
                arg: "--duration-s",
                message: format!("{t} is not a positive number of seconds"),
            }),
        },
    }
}

pub(crate) fn block_on<F: std::future::Future>(f: F) -> Result<F::Output, CliError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::Runtime(anyhow::anyhow!("cannot start the async runtime: {e}")))?;
    Ok(rt.block_on(f))
}

pub fn run(a: &RunArgs) -> Result<(), CliError> {
    let s = crate::daemon::load(&a.config)?;
    let opts = RunOptions {
        progress: Some(std::sync::Arc::new(super::Bar::new("model runs"))),
        record_out: a.record.clone(),
        duration: duration(a.duration_s)?,
        windows_out: a.windows_out.clone(),
    };
    let summary = block_on(run_daemon(s, opts))??;
    eprintln!(
        "rotortwin: {} messages, {} windows{}",
        summary.messages,
        summary.windows,
        if summary.recorded_files.is_empty() {
            String::new()
        } else {
            format!(
                ", recorded {} messages to {}",
                summary.recorded_messages,
                summary
                    .recorded_files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    Ok(())
}
