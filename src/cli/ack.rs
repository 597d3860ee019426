//! `rotortwin ack --config FILE --asset NAME --by WHO [--kind K] [--severity S]`:
//! acknowledge (or with `--shelve-s T`, shelve) alarms of a running daemon
//! through its MQTT command topic `<prefix>/<asset>/alarms/ack` (`/shelve`).

use super::run::block_on;
use super::CliError;
use crate::ingest::mqtt::{self, SourceEvent};
use crate::twin::{Kind, Severity};
use clap::builder::{PossibleValuesParser, TypedValueParser};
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
    /// The alarm kind (default: all).
    #[arg(long, value_parser = kind_parser())]
    pub kind: Option<Kind>,
    /// The alarm severity (default: both).
    #[arg(long, value_parser = severity_parser())]
    pub severity: Option<Severity>,
    /// Who acknowledges (kept with the alarm for the audit trail).
    #[arg(long)]
    pub by: String,
    #[arg(long, default_value = "")]
    pub comment: String,
    /// Shelve for this many seconds instead of acknowledging (needs --kind and --severity).
    #[arg(long, value_name = "T")]
    pub shelve_s: Option<f64>,
    /// The operator's key (hex, as in the daemon's `[commands] keys_file`);
    /// default: the key of `--by` in the config's keys file.
    #[arg(long, value_name = "FILE")]
    pub key_file: Option<PathBuf>,
}

/// The operator's key: `--key-file`, else `--by`'s entry in the keys file.
fn operator_key(a: &AckArgs, s: &crate::daemon::Settings) -> Result<Vec<u8>, CliError> {
    if let Some(p) = &a.key_file {
        let text = std::fs::read_to_string(p).map_err(|e| CliError::Argument {
            arg: "--key-file",
            message: format!("cannot read {}: {e}", p.display()),
        })?;
        return hex::decode(text.trim()).map_err(|e| CliError::Argument {
            arg: "--key-file",
            message: format!("{} is not a hex key: {e}", p.display()),
        });
    }
    s.commands.keys.0.get(&a.by).cloned().ok_or_else(|| CliError::Argument {
        arg: "--by",
        message: format!(
            "no key for operator `{}`: give --key-file, or add the operator to the keys file of [commands] in {} (docs/reliability.md, \"Commands\")",
            a.by,
            a.config.display()
        ),
    })
}

/// 16 random bytes, hex: a command's nonce.
fn nonce() -> Result<String, CliError> {
    let mut b = [0u8; 16];
    getrandom::getrandom(&mut b)
        .map_err(|e| CliError::Runtime(anyhow::anyhow!("no randomness for the command's nonce: {e}")))?;
    Ok(hex::encode(b))
}

/// Every alarm kind, in the order of the enum.
const KINDS: [Kind; 5] = [
    Kind::Conformance,
    Kind::Clearance,
    Kind::Eccentricity,
    Kind::Iso20816,
    Kind::Sensor,
];
const SEVERITIES: [Severity; 2] = [Severity::Alert, Severity::Danger];

/// Fails to compile when a kind or severity is added but not listed above.
const _: fn(Kind, Severity) = |k, s| {
    match k {
        Kind::Conformance | Kind::Clearance | Kind::Eccentricity | Kind::Iso20816 | Kind::Sensor => {}
    }
    match s {
        Severity::Alert | Severity::Danger => {}
    }
};

/// `--kind`: one of the kinds' labels (their serde names).
fn kind_parser() -> impl clap::builder::TypedValueParser<Value = Kind> {
    PossibleValuesParser::new(KINDS.map(Kind::label))
        .map(|v| *KINDS.iter().find(|k| k.label() == v).expect("a possible value"))
}

/// `--severity`: one of the severities' labels (their serde names).
fn severity_parser() -> impl clap::builder::TypedValueParser<Value = Severity> {
    PossibleValuesParser::new(SEVERITIES.map(Severity::label)).map(|v| {
        *SEVERITIES
            .iter()
            .find(|s| s.label() == v)
            .expect("a possible value")
    })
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
    check_shelve(a)?;
    let key = operator_key(a, &s)?;
    // Never the daemon's own client id: the broker would disconnect it.
    m.client_id = format!("{}-cli-{}", m.client_id, std::process::id());
    m.clean_session = true;
    let verb = if a.shelve_s.is_some() { "shelve" } else { "ack" };
    let topic = format!("{}/{}/alarms/{verb}", s.topic_prefix, a.asset);
    let mut cmd = crate::daemon::core::Command {
        kind: a.kind,
        severity: a.severity,
        by: a.by.clone(),
        comment: a.comment.clone(),
        duration_s: a.shelve_s,
        ts_ms: None,
        nonce: None,
        mac: None,
    };
    cmd.sign(
        &key,
        &topic,
        crate::daemon::clock::wall_now_ns() / 1_000_000,
        nonce()?,
    );
    let payload = serde_json::to_vec(&cmd).unwrap_or_default();
    let result: Result<(), String> = block_on(send(m, topic, payload, verb))?;
    result.map_err(|e| CliError::Runtime(anyhow::anyhow!(e)))
}

/// Shelving names one alarm and a duration the daemon accepts.
fn check_shelve(a: &AckArgs) -> Result<(), CliError> {
    let Some(d) = a.shelve_s else { return Ok(()) };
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
    Ok(())
}

/// Connects with its own client id, publishes the command once and
/// disconnects.
async fn send(
    m: mqtt::MqttSettings,
    topic: String,
    payload: Vec<u8>,
    verb: &'static str,
) -> Result<(), String> {
    let (tx, mut rx) = tokio::sync::mpsc::channel(16);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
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
        .publish(&topic, payload, false)
        .await
        .map_err(|e| e.to_string())?;
    mqtt::close(&publisher, task, &stop_tx).await;
    println!("sent {verb} to {topic}");
    Ok(())
}
