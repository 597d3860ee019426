//! `rotortwin replay --config FILE SESSION.mcap [--json]`: the daemon's
//! pipeline over a recording, as fast as it can (or paced).

use super::CliError;
use crate::daemon::replay::{replay, ReplaySettings};
use crate::daemon::run::WindowSink;
use crate::ingest::ReplayOptions;
use clap::Args;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Replay a recorded session through the same decode and analysis path as
/// live data and print a summary.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The daemon config (its [mqtt] table is not needed).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The MCAP session to replay.
    #[arg(value_name = "SESSION.mcap")]
    pub session: PathBuf,
    /// End with one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// Replay at this multiple of the recorded pace (default: as fast as possible).
    #[arg(long, value_name = "K")]
    pub pace: Option<f64>,
    /// Only these topics (repeatable).
    #[arg(long = "topic", value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// Only messages logged at or after this UTC time [ns].
    #[arg(long, value_name = "NS")]
    pub start_ns: Option<u64>,
    /// Only messages logged before this UTC time [ns].
    #[arg(long, value_name = "NS")]
    pub end_ns: Option<u64>,
    /// Write each window's report as a JSON line to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    pub windows_out: Option<PathBuf>,
}

#[derive(Serialize)]
struct Summary {
    session: String,
    messages: u64,
    windows: u64,
    wall_s: f64,
    decode_errors: BTreeMap<String, u64>,
    missing_blocks: u64,
    error: Option<String>,
    synthetic: Option<String>,
}

pub fn run(a: &ReplayArgs) -> Result<(), CliError> {
    if let Some(k) = a.pace {
        if !(k.is_finite() && k > 0.0) {
            return Err(CliError::Argument {
                arg: "--pace",
                message: format!("{k} is not a positive factor"),
            });
        }
    }
    let s = crate::daemon::load(&a.config)?;
    let opts = ReplaySettings {
        session: ReplayOptions {
            topics: (!a.topics.is_empty()).then(|| a.topics.clone()),
            start_ns: a.start_ns,
            end_ns: a.end_ns,
            ..Default::default()
        },
        pace: a.pace,
    };
    let mut sink = a.windows_out.as_deref().map(WindowSink::create).transpose()?;
    let r = replay(&s, &a.session, &opts, |w, _| {
        if let Some(sink) = &mut sink {
            if let Err(e) = sink.write(w) {
                tracing::error!(error = %e, "cannot write the window report");
            }
        }
    })?;
    if let Some(sink) = &mut sink {
        sink.flush().map_err(|source| CliError::Write {
            path: a.windows_out.clone().unwrap_or_default(),
            source,
        })?;
    }
    let text = r.core.metrics.render();
    let mut decode_errors = BTreeMap::new();
    for line in text
        .lines()
        .filter(|l| l.starts_with("rotortwin_decode_errors_total{"))
    {
        if let (Some(reason), Some(v)) = (
            line.split("reason=\"").nth(1).and_then(|x| x.split('"').next()),
            line.rsplit(' ').next().and_then(|v| v.parse::<f64>().ok()),
        ) {
            *decode_errors.entry(reason.to_string()).or_insert(0) += v as u64;
        }
    }
    let summary = Summary {
        session: a.session.display().to_string(),
        messages: r.messages,
        windows: r.windows,
        wall_s: r.wall.as_secs_f64(),
        decode_errors,
        missing_blocks: r.core.metrics.sum("rotortwin_ingest_missing_blocks_total", &[]) as u64,
        error: r.error.clone(),
        synthetic: r
            .header
            .metadata
            .get("rotortwin.session")
            .and_then(|m| m.get("synthetic").cloned()),
    };
    if let Some(e) = &r.error {
        eprintln!("warning: {e}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&summary).expect("summary serialises"));
    } else {
        println!("session          {}", summary.session);
        println!("messages         {}", summary.messages);
        println!("windows          {}", summary.windows);
        println!("missing blocks   {}", summary.missing_blocks);
        for (k, v) in &summary.decode_errors {
            println!("decode errors    {k}: {v}");
        }
        println!("wall time        {:.3} s", summary.wall_s);
        for h in r.core.health(0) {
            for sn in h.sensors {
                if let Some(w) = sn.last_window {
                    for ax in w.axes {
                        println!(
                            "{} node {} {:<5}  v_rms {:.3} mm/s (zone {:?}), a_rms {:.3} m/s2, 1X {:.4} m/s2",
                            h.asset,
                            sn.node,
                            ax.direction.label(),
                            ax.indicators.velocity_rms_m_per_s * 1e3,
                            ax.indicators.iso_zone,
                            ax.indicators.acceleration_rms_m_per_s2,
                            ax.indicators.one_x.amplitude_m_per_s2
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
