//! `rotortwin ack --config FILE --asset NAME --by WHO [--kind K] [--severity S]`:
//! acknowledge (or with `--shelve-s T`, shelve) alarms of a running daemon
//! through its MQTT command topic `<prefix>/<asset>/alarms/ack` (`/shelve`).

use super::run::block_on;
use super::CliError;
use crate::ingest::mqtt::{self, SourceEvent};
use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

/// Acknowledge or shelve alarms of a running daemon over MQTT.
#[derive(Debug, Args)]
pub struct AckArgs {
    /// The daemon config (its [mqtt] table says where the broker is).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    #[arg(long)]
    pub asset: String,
    /// conformance, clearance, eccentricity, iso20816 or sensor (default: all).
    #[arg(long)]
    pub kind: Option<String>,
    /// alert or danger (default: both).
    #[arg(long)]
    pub severity: Option<String>,
    /// Who acknowledges (kept with the alarm for the audit trail).
    #[arg(long)]
    pub by: String,
    #[arg(long, default_value = "")]
    pub comment: String,
    /// Shelve for this many seconds instead of acknowledging (needs --kind and --severity).
    #[arg(long, value_name = "T")]
    pub shelve_s: Option<f64>,
}

pub fn run(a: &AckArgs) -> Result<(), CliError> {
    let s = crate::daemon::load(&a.config)?;
    let Some(mut m) = s.mqtt.clone() else {
        return Err(CliError::Argument {
            arg: "--config",
            message: "the config has no [mqtt] table".into(),
        });
    };
    if !s.assets.iter().any(|x| x.name == a.asset) {
        return Err(CliError::Argument {
            arg: "--asset",
            message: format!("no asset `{}` in {}", a.asset, a.config.display()),
        });
    }
    for (arg, v, allowed) in [
        (
            "--kind",
            &a.kind,
            &["conformance", "clearance", "eccentricity", "iso20816", "sensor"][..],
        ),
        ("--severity", &a.severity, &["alert", "danger"][..]),
    ] {
        if let Some(v) = v {
            if !allowed.contains(&v.as_str()) {
                return Err(CliError::Argument {
                    arg,
                    message: format!("`{v}`: use one of {}", allowed.join(", ")),
                });
            }
        }
    }
    if let Some(d) = a.shelve_s {
        if a.kind.is_none() || a.severity.is_none() {
            return Err(CliError::Argument {
                arg: "--shelve-s",
                message: "shelving needs --kind and --severity".into(),
            });
        }
        if crate::twin::AssetTwin::shelve_until(0, d).is_none() {
            return Err(CliError::Argument {
                arg: "--shelve-s",
                message: format!(
                    "{d} is not a positive number of seconds up to {} (30 days)",
                    crate::twin::MAX_SHELVE_S
                ),
            });
        }
    }
    // Never the daemon's own client id: the broker would disconnect it.
    m.client_id = format!("{}-cli-{}", m.client_id, std::process::id());
    m.clean_session = true;
    let verb = if a.shelve_s.is_some() { "shelve" } else { "ack" };
    let topic = format!("{}/{}/alarms/{verb}", s.topic_prefix, a.asset);
    let body = serde_json::json!({
        "kind": a.kind, "severity": a.severity, "by": a.by, "comment": a.comment, "duration_s": a.shelve_s,
    });
    let result: Result<(), String> = block_on(async move {
        let (tx, mut rx) = tokio::sync::mpsc::channel(16);
        let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let (publisher, task) = mqtt::spawn(m, vec![], None, tx, stop_rx);
        let connected = tokio::time::timeout(Duration::from_secs(10), async {
            while let Some(ev) = rx.recv().await {
                if let SourceEvent::Connected { .. } = ev {
                    return true;
                }
            }
            false
        })
        .await
        .unwrap_or(false);
        if !connected {
            return Err("cannot reach the MQTT broker within 10 s; check [mqtt] in the config".to_string());
        }
        publisher
            .publish(&topic, serde_json::to_vec(&body).unwrap_or_default(), false)
            .await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        publisher.disconnect().await;
        let _ = tokio::time::timeout(Duration::from_secs(2), task).await;
        println!("sent {verb} to {topic}");
        Ok(())
    })?;
    result.map_err(|e| CliError::Runtime(anyhow::anyhow!(e)))
}
