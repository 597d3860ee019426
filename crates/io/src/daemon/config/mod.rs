//! The daemon config (`configs/rotortwin.toml`): a typed schema with
//! `deny_unknown_fields`, checked as a whole at load. Every error names its
//! key (1-based array numbers, as in the machine file) and a fix. The typed
//! file is kept apart from the runtime settings it builds ([`Settings`]),
//! which have machine files loaded and paths resolved.

use crate::ingest::mqtt::{MqttSettings, Protocol, TlsSettings};
use crate::ingest::DecodeLimits;
use rotortwin_model::machine::{self, Issue, Machine};
use rotortwin_monitor::monitor::{Foundation, MachineGroup, PipelineConfig};
use serde::Deserialize;
use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonFile {
    #[serde(default)]
    pub daemon: DaemonSection,
    #[serde(default)]
    pub mqtt: Option<MqttSection>,
    #[serde(default)]
    pub metrics: MetricsSection,
    #[serde(default)]
    pub record: RecordSection,
    #[serde(default)]
    pub limits: LimitsSection,
    #[serde(default)]
    pub asset: Vec<AssetSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonSection {
    pub state_dir: Option<String>,
    /// Where the twins' model maps are cached (default: <state_dir>/cache).
    pub cache_dir: Option<String>,
    pub health_interval_s: f64,
    pub queue_capacity: usize,
}

impl Default for DaemonSection {
    fn default() -> Self {
        DaemonSection {
            state_dir: None,
            cache_dir: None,
            health_interval_s: 10.0,
            queue_capacity: 4096,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ProtocolName {
    #[serde(rename = "5")]
    V5,
    #[serde(rename = "3.1.1")]
    V311,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MqttSection {
    pub host: String,
    pub port: u16,
    pub protocol: ProtocolName,
    pub client_id: String,
    pub clean_session: bool,
    pub session_expiry_s: u32,
    pub keep_alive_s: u64,
    pub username: Option<String>,
    pub password: Option<String>,
    pub password_file: Option<String>,
    pub tls: Option<TlsSection>,
    pub reconnect_initial_ms: u64,
    pub reconnect_max_ms: u64,
    pub max_packet_bytes: usize,
    pub topic_prefix: String,
}

impl Default for MqttSection {
    fn default() -> Self {
        MqttSection {
            host: "127.0.0.1".into(),
            port: 1883,
            protocol: ProtocolName::V5,
            client_id: "rotortwin".into(),
            clean_session: false,
            session_expiry_s: 3600,
            keep_alive_s: 30,
            username: None,
            password: None,
            password_file: None,
            tls: None,
            reconnect_initial_ms: 250,
            reconnect_max_ms: 30_000,
            max_packet_bytes: 4 << 20,
            topic_prefix: "rotortwin".into(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSection {
    pub ca_file: String,
    #[serde(default)]
    pub client_cert_file: Option<String>,
    #[serde(default)]
    pub client_key_file: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSection {
    pub enabled: bool,
    pub listen: String,
}

impl Default for MetricsSection {
    fn default() -> Self {
        MetricsSection {
            enabled: true,
            listen: "127.0.0.1:9464".into(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    pub enabled: bool,
    pub dir: String,
    pub rotate_size_mb: Option<f64>,
    pub rotate_interval_s: Option<f64>,
    pub zstd_level: u32,
    pub chunk_kb: u64,
}

impl Default for RecordSection {
    fn default() -> Self {
        RecordSection {
            enabled: false,
            dir: "recordings".into(),
            rotate_size_mb: Some(512.0),
            rotate_interval_s: Some(3600.0),
            zstd_level: 3,
            chunk_kb: 1024,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsSection {
    pub max_payload_bytes: usize,
    pub max_samples_per_axis: usize,
}

impl Default for LimitsSection {
    fn default() -> Self {
        let d = DecodeLimits::default();
        LimitsSection {
            max_payload_bytes: d.max_payload_bytes,
            max_samples_per_axis: d.max_samples_per_axis,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssetSection {
    pub name: String,
    pub machine: String,
    #[serde(default)]
    pub speed: SpeedSection,
    #[serde(default)]
    pub analysis: AnalysisSection,
    #[serde(default)]
    pub twin: rotortwin_monitor::twin::TwinSettings,
    #[serde(default)]
    pub sensor: Vec<SensorSection>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PayloadFormat {
    JsonV1,
    SparkplugB,
}

impl PayloadFormat {
    /// The topics a stream on `topic` arrives on: Sparkplug B devices also
    /// publish a birth certificate (DBIRTH) that declares the metric
    /// aliases their data (DDATA) use.
    pub fn topics(self, topic: &str) -> Vec<String> {
        match self {
            PayloadFormat::JsonV1 => vec![topic.to_string()],
            PayloadFormat::SparkplugB => {
                let birth = topic.replacen("/DDATA/", "/DBIRTH/", 1);
                if birth == topic {
                    vec![topic.to_string()]
                } else {
                    vec![topic.to_string(), birth]
                }
            }
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedSection {
    pub fixed_rpm: Option<f64>,
    pub topic: Option<String>,
    pub format: PayloadFormat,
    pub stale_after_s: f64,
}

impl Default for SpeedSection {
    fn default() -> Self {
        SpeedSection {
            fixed_rpm: None,
            topic: None,
            format: PayloadFormat::JsonV1,
            stale_after_s: 10.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FoundationName {
    Rigid,
    Flexible,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisSection {
    pub window_samples: usize,
    pub overlap: f64,
    pub reorder_depth: usize,
    pub time_tolerance_samples: f64,
    pub machine_group: u8,
    pub foundation: FoundationName,
    pub envelope_band_hz: [f64; 2],
    pub search_bins: usize,
}

impl Default for AnalysisSection {
    fn default() -> Self {
        AnalysisSection {
            window_samples: 4096,
            overlap: 0.5,
            reorder_depth: 4,
            time_tolerance_samples: 0.5,
            machine_group: 2,
            foundation: FoundationName::Rigid,
            envelope_band_hz: [500.0, 1200.0],
            search_bins: 3,
        }
    }
}

/// Which DOF of the model a housing accelerometer sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Location {
    /// The bearing pedestal (housing) DOF at the node.
    Pedestal,
    /// The shaft / outer-ring DOF at the node (no pedestal modelled).
    Shaft,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSection {
    pub id: String,
    pub topic: String,
    #[serde(default = "default_format")]
    pub format: PayloadFormat,
    pub node: usize,
    #[serde(default = "default_location")]
    pub location: Location,
    /// Sensor axis (`x`, `y`, `z`) -> rotor direction (`+x`, `-x`, `+y`, `-y`, `axial`).
    pub axes: BTreeMap<String, String>,
}

fn default_format() -> PayloadFormat {
    PayloadFormat::JsonV1
}
fn default_location() -> Location {
    Location::Pedestal
}

/// A rotor direction a sensor axis maps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    X,
    Y,
    Axial,
}

impl Direction {
    pub fn label(self) -> &'static str {
        match self {
            Direction::X => "x",
            Direction::Y => "y",
            Direction::Axial => "axial",
        }
    }
}

/// One sensor axis -> (rotor direction, sign).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    pub sensor_axis: usize,
    pub direction: Direction,
    pub sign: f64,
}

#[derive(Debug, Clone)]
pub struct Sensor {
    pub id: String,
    pub topic: String,
    pub format: PayloadFormat,
    /// 1-based node number, as in the paper.
    pub node: usize,
    pub location: Location,
    pub axes: Vec<AxisMap>,
}

#[derive(Debug, Clone)]
pub struct Asset {
    pub name: String,
    pub machine: Machine,
    pub fixed_rpm: f64,
    pub speed_topic: Option<String>,
    pub speed_format: PayloadFormat,
    pub speed_stale_ns: i64,
    pub pipeline: PipelineConfig,
    pub group: MachineGroup,
    pub foundation: Foundation,
    pub envelope_band_hz: (f64, f64),
    pub search_bins: usize,
    pub sensors: Vec<Sensor>,
    pub twin: rotortwin_monitor::twin::TwinSettings,
    /// The sensor (0-based) the twin follows: the first with x and y mapped.
    pub twin_sensor: Option<usize>,
}

/// Runtime settings built from a valid file.
#[derive(Debug, Clone)]
pub struct Settings {
    pub path: PathBuf,
    /// The config text as read, for recordings.
    pub text: String,
    pub state_dir: PathBuf,
    pub cache_dir: PathBuf,
    pub health_interval_s: f64,
    pub queue_capacity: usize,
    pub mqtt: Option<MqttSettings>,
    pub topic_prefix: String,
    pub metrics_listen: Option<SocketAddr>,
    pub record: RecordSection,
    pub limits: DecodeLimits,
    pub assets: Vec<Asset>,
}

#[derive(Debug)]
pub enum ConfigError {
    Io { path: PathBuf, source: std::io::Error },
    Syntax { path: PathBuf, message: String },
    Invalid { path: PathBuf, issues: Vec<Issue> },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { path, source } => write!(
                f,
                "cannot read config {}: {source} (check the path and permissions)",
                path.display()
            ),
            ConfigError::Syntax { path, message } => {
                write!(f, "config {} is not valid TOML: {message}", path.display())
            }
            ConfigError::Invalid { path, issues } => {
                writeln!(f, "config {} has {} error(s):", path.display(), issues.len())?;
                for i in issues {
                    writeln!(f, "  {i}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ConfigError {}

fn issue(key: impl Into<String>, message: impl Into<String>, fix: impl Into<String>) -> Issue {
    Issue {
        key: key.into(),
        message: message.into(),
        fix: fix.into(),
    }
}

/// Reads and validates a daemon config; machine files are loaded relative to
/// the config's folder.
pub fn load(path: &Path) -> Result<Settings, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Parses and validates config text (`path` locates relative files).
pub fn parse(text: &str, path: &Path) -> Result<Settings, ConfigError> {
    let tree: toml::Value = toml::from_str::<toml::Table>(text)
        .map(toml::Value::Table)
        .map_err(|e| ConfigError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let (file, mut issues) = machine::deserialize_collecting::<DaemonFile>(tree);
    let Some(file) = file else {
        return Err(ConfigError::Invalid {
            path: path.to_path_buf(),
            issues,
        });
    };
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let settings = build(&file, &base, path, text, &mut issues);
    if issues.is_empty() {
        Ok(settings.expect("no issues means settings were built"))
    } else {
        Err(ConfigError::Invalid {
            path: path.to_path_buf(),
            issues,
        })
    }
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

fn valid_topic(s: &str) -> bool {
    !s.is_empty() && s.len() <= 1024 && !s.contains(['+', '#', '\0'])
}

fn read_file(base: &Path, key: &str, p: &str, issues: &mut Vec<Issue>) -> Option<Vec<u8>> {
    let full = resolve(base, p);
    match std::fs::read(&full) {
        Ok(b) => Some(b),
        Err(e) => {
            issues.push(issue(
                key,
                format!("cannot read `{}`: {e}", full.display()),
                "give the path of a readable file (relative paths are relative to the config file)",
            ));
            None
        }
    }
}

fn build(f: &DaemonFile, base: &Path, path: &Path, text: &str, issues: &mut Vec<Issue>) -> Option<Settings> {
    let d = &f.daemon;
    if !(d.health_interval_s.is_finite() && d.health_interval_s >= 0.1) {
        issues.push(issue(
            "daemon.health_interval_s",
            format!("{} is not a time of at least 0.1 s", d.health_interval_s),
            "use a number of seconds such as 10",
        ));
    }
    if !(16..=1_000_000).contains(&d.queue_capacity) {
        issues.push(issue(
            "daemon.queue_capacity",
            format!("{} is outside 16..=1000000", d.queue_capacity),
            "use a few thousand, e.g. 4096",
        ));
    }
    let state_dir = match (&d.state_dir, std::env::var_os("STATE_DIRECTORY")) {
        (Some(s), _) => resolve(base, s),
        // systemd's StateDirectory= sets this (possibly a colon-separated list).
        (None, Some(env)) => PathBuf::from(env.to_string_lossy().split(':').next().unwrap_or("state")),
        (None, None) => resolve(base, "state"),
    };

    let mqtt = f.mqtt.as_ref().map(|m| {
        if m.host.is_empty() {
            issues.push(issue(
                "mqtt.host",
                "empty host",
                "give the broker's host name or address",
            ));
        }
        if m.port == 0 {
            issues.push(issue("mqtt.port", "port 0", "use 1883 (plain) or 8883 (TLS)"));
        }
        if m.client_id.is_empty() || m.client_id.len() > 64 {
            issues.push(issue(
                "mqtt.client_id",
                "client id must be 1 to 64 characters",
                "use a fixed id per daemon, such as `rotortwin-line1`",
            ));
        }
        if m.reconnect_initial_ms == 0 || m.reconnect_max_ms < m.reconnect_initial_ms {
            issues.push(issue(
                "mqtt.reconnect_max_ms",
                format!(
                    "backoff {}..{} ms is not a positive increasing range",
                    m.reconnect_initial_ms, m.reconnect_max_ms
                ),
                "e.g. reconnect_initial_ms = 250, reconnect_max_ms = 30000",
            ));
        }
        if m.max_packet_bytes < 1024 {
            issues.push(issue(
                "mqtt.max_packet_bytes",
                "below 1024 bytes",
                "use e.g. 4194304",
            ));
        }
        if !valid_topic(&m.topic_prefix) {
            issues.push(issue(
                "mqtt.topic_prefix",
                "not a valid topic prefix",
                "use plain levels without + or #, e.g. `rotortwin`",
            ));
        }
        if m.password.is_some() && m.password_file.is_some() {
            issues.push(issue(
                "mqtt.password_file",
                "both `password` and `password_file` are set",
                "keep one; `password_file` keeps the secret out of the config",
            ));
        }
        if (m.password.is_some() || m.password_file.is_some()) && m.username.is_none() {
            issues.push(issue(
                "mqtt.username",
                "a password without a username",
                "add `username = ...`",
            ));
        }
        let password = match (&m.password, &m.password_file) {
            (Some(p), _) => Some(p.clone()),
            (None, Some(pf)) => read_file(base, "mqtt.password_file", pf, issues).map(|b| {
                String::from_utf8_lossy(&b)
                    .trim_end_matches(['\n', '\r'])
                    .to_string()
            }),
            _ => None,
        };
        let tls = m.tls.as_ref().and_then(|t| {
            let ca = read_file(base, "mqtt.tls.ca_file", &t.ca_file, issues);
            let client = match (&t.client_cert_file, &t.client_key_file) {
                (Some(c), Some(k)) => Some((
                    read_file(base, "mqtt.tls.client_cert_file", c, issues),
                    read_file(base, "mqtt.tls.client_key_file", k, issues),
                )),
                (None, None) => None,
                _ => {
                    issues.push(issue(
                        "mqtt.tls.client_key_file",
                        "a client certificate needs both a cert and a key",
                        "set both client_cert_file and client_key_file, or neither",
                    ));
                    None
                }
            };
            let client_auth = match client {
                Some((Some(c), Some(k))) => Some((c, k)),
                _ => None,
            };
            ca.map(|ca_pem| TlsSettings { ca_pem, client_auth })
        });
        MqttSettings {
            host: m.host.clone(),
            port: m.port,
            protocol: match m.protocol {
                ProtocolName::V5 => Protocol::V5,
                ProtocolName::V311 => Protocol::V311,
            },
            client_id: m.client_id.clone(),
            clean_session: m.clean_session,
            session_expiry_s: m.session_expiry_s,
            keep_alive_s: m.keep_alive_s,
            username: m.username.clone(),
            password,
            tls,
            reconnect_initial_ms: m.reconnect_initial_ms,
            reconnect_max_ms: m.reconnect_max_ms,
            max_packet_bytes: m.max_packet_bytes,
        }
    });

    let metrics_listen = if f.metrics.enabled {
        match f.metrics.listen.parse::<SocketAddr>() {
            Ok(a) => Some(a),
            Err(_) => {
                issues.push(issue(
                    "metrics.listen",
                    format!("`{}` is not an address:port", f.metrics.listen),
                    "use e.g. \"127.0.0.1:9464\" (loopback) or \"0.0.0.0:9464\"",
                ));
                None
            }
        }
    } else {
        None
    };

    let r = &f.record;
    for (key, v) in [
        ("record.rotate_size_mb", r.rotate_size_mb),
        ("record.rotate_interval_s", r.rotate_interval_s),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                issues.push(issue(
                    key,
                    format!("{v} is not positive"),
                    "use a positive number, or remove the key",
                ));
            }
        }
    }
    if !(1..=19).contains(&r.zstd_level) {
        issues.push(issue(
            "record.zstd_level",
            format!("{} is outside 1..=19", r.zstd_level),
            "use 3",
        ));
    }
    if !(16..=65536).contains(&r.chunk_kb) {
        issues.push(issue(
            "record.chunk_kb",
            format!("{} is outside 16..=65536", r.chunk_kb),
            "use 1024",
        ));
    }

    let l = &f.limits;
    if !(1024..=(256 << 20)).contains(&l.max_payload_bytes) {
        issues.push(issue(
            "limits.max_payload_bytes",
            format!("{} is outside 1 KiB..256 MiB", l.max_payload_bytes),
            "use e.g. 4194304",
        ));
    }
    if !(1..=(1 << 22)).contains(&l.max_samples_per_axis) {
        issues.push(issue(
            "limits.max_samples_per_axis",
            format!("{} is outside 1..=4194304", l.max_samples_per_axis),
            "use e.g. 65536",
        ));
    }

    if f.asset.is_empty() {
        issues.push(issue(
            "asset",
            "no asset is configured",
            "add an [[asset]] table with name, machine and [[asset.sensor]] entries",
        ));
    }
    let mut names = HashSet::new();
    let mut topics: HashSet<String> = HashSet::new();
    let mut assets = Vec::new();
    for (ai, a) in f.asset.iter().enumerate() {
        let k = |s: &str| format!("asset.{}.{s}", ai + 1);
        if !valid_name(&a.name) {
            issues.push(issue(
                k("name"),
                format!("`{}` is not a valid asset name", a.name),
                "use 1-64 letters, digits, `-` or `_` (it appears in topics and metric labels)",
            ));
        } else if !names.insert(a.name.clone()) {
            issues.push(issue(
                k("name"),
                format!("asset `{}` is named twice", a.name),
                "give each asset its own name",
            ));
        }
        let machine = match crate::files::load_machine(&resolve(base, &a.machine), &[]) {
            Ok(m) => Some(m),
            Err(e) => {
                issues.push(issue(
                    k("machine"),
                    e.to_string(),
                    "fix the machine file (`rotortwin check --machine FILE` lists its errors) or the path",
                ));
                None
            }
        };
        let an = &a.analysis;
        if !an.window_samples.is_power_of_two() || !(256..=65536).contains(&an.window_samples) {
            issues.push(issue(
                k("analysis.window_samples"),
                format!("{} is not a power of two in 256..=65536", an.window_samples),
                "use 4096 (1.6 s at 2560 Hz) or 8192",
            ));
        }
        if !(an.overlap.is_finite() && (0.0..=0.95).contains(&an.overlap)) {
            issues.push(issue(
                k("analysis.overlap"),
                format!("{} is outside 0..=0.95", an.overlap),
                "use 0.5",
            ));
        }
        if !(1..=1024).contains(&an.reorder_depth) {
            issues.push(issue(
                k("analysis.reorder_depth"),
                format!("{} is outside 1..=1024", an.reorder_depth),
                "use 4",
            ));
        }
        if !(an.time_tolerance_samples.is_finite() && an.time_tolerance_samples > 0.0) {
            issues.push(issue(
                k("analysis.time_tolerance_samples"),
                "not positive",
                "use 0.5",
            ));
        }
        let group = match an.machine_group {
            1 => MachineGroup::Group1,
            2 => MachineGroup::Group2,
            g => {
                issues.push(issue(
                    k("analysis.machine_group"),
                    format!("ISO 20816-3 has machine groups 1 and 2, not {g}"),
                    "use 2 for 15-300 kW (the SZLH420 is about 110 kW) or 1 for 300 kW-50 MW",
                ));
                MachineGroup::Group2
            }
        };
        let [lo, hi] = an.envelope_band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            issues.push(issue(
                k("analysis.envelope_band_hz"),
                format!("[{lo}, {hi}] is not an increasing positive band"),
                "use e.g. [500.0, 1200.0], below half the sample rate",
            ));
        }
        if !(1..=64).contains(&an.search_bins) {
            issues.push(issue(k("analysis.search_bins"), "outside 1..=64", "use 3"));
        }
        let t = &a.twin;
        for (key, v) in [
            ("clearance_alert_um", t.clearance_alert_um),
            ("clearance_danger_um", t.clearance_danger_um),
            ("eccentricity_alert_mm", t.eccentricity_alert_mm),
            ("eccentricity_danger_mm", t.eccentricity_danger_mm),
            ("frequency_tolerance", t.frequency_tolerance),
            ("amplitude_tolerance", t.amplitude_tolerance),
            ("time_amplitude_tolerance", t.time_amplitude_tolerance),
            ("dead_axis_rms_m_per_s2", t.dead_axis_rms_m_per_s2),
            ("saturation_m_per_s2", t.saturation_m_per_s2),
            ("no_data_s", t.no_data_s),
            ("model_floor", t.model_floor),
            ("sample_rate_hz", t.sample_rate_hz),
            ("clearance_rate_change_um", t.clearance_rate_change_um),
            ("eccentricity_walk_mm", t.eccentricity_walk_mm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                issues.push(issue(
                    k(&format!("twin.{key}")),
                    format!("{v} is not positive"),
                    "use a positive number",
                ));
            }
        }
        if t.clearance_danger_um <= t.clearance_alert_um {
            issues.push(issue(
                k("twin.clearance_danger_um"),
                "danger must be above alert",
                "e.g. clearance_alert_um = 40, clearance_danger_um = 70",
            ));
        }
        if t.eccentricity_danger_mm <= t.eccentricity_alert_mm {
            issues.push(issue(
                k("twin.eccentricity_danger_mm"),
                "danger must be above alert",
                "e.g. eccentricity_alert_mm = 0.5, eccentricity_danger_mm = 1.5",
            ));
        }
        if t.persistence == 0 || t.conformance_persistence == 0 {
            issues.push(issue(
                k("twin.persistence"),
                "persistence counts start at 1",
                "use 3",
            ));
        }
        let s = &a.speed;
        let fixed_rpm = s
            .fixed_rpm
            .or_else(|| machine.as_ref().map(|m| m.file.speed_rpm))
            .unwrap_or(0.0);
        if !(fixed_rpm.is_finite() && fixed_rpm > 0.0) {
            issues.push(issue(
                k("speed.fixed_rpm"),
                format!("{fixed_rpm} r/min is not a positive speed"),
                "give the shaft speed in r/min (the SZLH420 runs at 300)",
            ));
        }
        if !(s.stale_after_s.is_finite() && s.stale_after_s > 0.0) {
            issues.push(issue(k("speed.stale_after_s"), "not positive", "use e.g. 10"));
        }
        if let Some(t) = &s.topic {
            if !valid_topic(t) {
                issues.push(issue(
                    k("speed.topic"),
                    format!("`{t}` is not a valid topic"),
                    "no + or # wildcards",
                ));
            } else if !topics.insert(t.clone()) {
                issues.push(issue(
                    k("speed.topic"),
                    format!("topic `{t}` is used twice"),
                    "one topic per source",
                ));
            }
        }
        if a.sensor.is_empty() {
            issues.push(issue(
                k("sensor"),
                "the asset has no sensor",
                "add an [[asset.sensor]] table",
            ));
        }
        let nodes = machine
            .as_ref()
            .map(|m| m.file.shaft.elements.len() + 1)
            .unwrap_or(usize::MAX);
        let mut sensors = Vec::new();
        let mut ids = HashSet::new();
        for (si, sc) in a.sensor.iter().enumerate() {
            let sk = |s: &str| format!("asset.{}.sensor.{}.{s}", ai + 1, si + 1);
            if sc.id.is_empty() || sc.id.len() > 128 {
                issues.push(issue(
                    sk("id"),
                    "empty or over 128 characters",
                    "use the sensor's id, e.g. A302-0017",
                ));
            } else if !ids.insert(sc.id.clone()) {
                issues.push(issue(
                    sk("id"),
                    format!("sensor `{}` appears twice", sc.id),
                    "list each sensor once",
                ));
            }
            if !valid_topic(&sc.topic) {
                issues.push(issue(
                    sk("topic"),
                    format!("`{}` is not a valid topic", sc.topic),
                    "no + or # wildcards",
                ));
            } else if !topics.insert(sc.topic.clone()) {
                issues.push(issue(
                    sk("topic"),
                    format!("topic `{}` is used twice", sc.topic),
                    "give each sensor its own topic",
                ));
            }
            if sc.format == PayloadFormat::SparkplugB {
                let parts: Vec<&str> = sc.topic.split('/').collect();
                if parts.len() != 5 || parts[0] != "spBv1.0" || parts[2] != "DDATA" {
                    issues.push(issue(
                        sk("topic"),
                        format!("`{}` is not a Sparkplug B DDATA topic", sc.topic),
                        "use spBv1.0/<group>/DDATA/<edge>/<device>",
                    ));
                } else if parts[4] != sc.id {
                    issues.push(issue(
                        sk("id"),
                        format!(
                            "the Sparkplug device in the topic is `{}`, not `{}`",
                            parts[4], sc.id
                        ),
                        "the device id is the sensor id: make them equal",
                    ));
                }
            }
            if sc.node == 0 || sc.node > nodes {
                issues.push(issue(
                    sk("node"),
                    format!("node {} does not exist", sc.node),
                    format!(
                        "use a 1-based node number 1..={} (bearing 1 is at node 2)",
                        nodes.min(999)
                    ),
                ));
            }
            let mut axes = Vec::new();
            let mut used = HashSet::new();
            for (ax, dir) in &sc.axes {
                let sensor_axis = match ax.as_str() {
                    "x" => 0,
                    "y" => 1,
                    "z" => 2,
                    _ => {
                        issues.push(issue(
                            sk(&format!("axes.{ax}")),
                            format!("`{ax}` is not a sensor axis"),
                            "use x, y or z",
                        ));
                        continue;
                    }
                };
                let (direction, sign) = match dir.as_str() {
                    "+x" | "x" => (Direction::X, 1.0),
                    "-x" => (Direction::X, -1.0),
                    "+y" | "y" => (Direction::Y, 1.0),
                    "-y" => (Direction::Y, -1.0),
                    "axial" => (Direction::Axial, 1.0),
                    _ => {
                        issues.push(issue(
                            sk(&format!("axes.{ax}")),
                            format!("`{dir}` is not a rotor direction"),
                            "use +x, -x, +y, -y or axial (x and y are the paper's transverse directions)",
                        ));
                        continue;
                    }
                };
                if !used.insert(direction) {
                    issues.push(issue(
                        sk(&format!("axes.{ax}")),
                        format!("two sensor axes map to {}", direction.label()),
                        "map each rotor direction once",
                    ));
                }
                axes.push(AxisMap {
                    sensor_axis,
                    direction,
                    sign,
                });
            }
            if sc.axes.is_empty() {
                issues.push(issue(
                    sk("axes"),
                    "no axis is mapped",
                    "add e.g. axes = { x = \"+x\", y = \"+y\" }",
                ));
            }
            sensors.push(Sensor {
                id: sc.id.clone(),
                topic: sc.topic.clone(),
                format: sc.format,
                node: sc.node,
                location: sc.location,
                axes,
            });
        }
        if let Some(machine) = machine {
            assets.push(Asset {
                name: a.name.clone(),
                machine,
                fixed_rpm,
                speed_topic: s.topic.clone(),
                speed_format: s.format,
                speed_stale_ns: (s.stale_after_s * 1e9) as i64,
                pipeline: PipelineConfig {
                    window_samples: an.window_samples,
                    overlap: an.overlap,
                    reorder_depth: an.reorder_depth,
                    time_tolerance_samples: an.time_tolerance_samples,
                },
                group,
                foundation: match an.foundation {
                    FoundationName::Rigid => Foundation::Rigid,
                    FoundationName::Flexible => Foundation::Flexible,
                },
                envelope_band_hz: (lo, hi),
                search_bins: an.search_bins,
                twin_sensor: sensors.iter().position(|sn| {
                    sn.axes.iter().any(|m| m.direction == Direction::X)
                        && sn.axes.iter().any(|m| m.direction == Direction::Y)
                }),
                sensors,
                twin: a.twin.clone(),
            });
        }
    }
    if !issues.is_empty() {
        return None;
    }
    Some(Settings {
        path: path.to_path_buf(),
        text: text.to_string(),
        cache_dir: d
            .cache_dir
            .as_deref()
            .map(|c| resolve(base, c))
            .unwrap_or_else(|| state_dir.join("cache")),
        state_dir,
        health_interval_s: d.health_interval_s,
        queue_capacity: d.queue_capacity,
        topic_prefix: f
            .mqtt
            .as_ref()
            .map(|m| m.topic_prefix.clone())
            .unwrap_or_else(|| "rotortwin".into()),
        mqtt,
        metrics_listen,
        record: f.record.clone(),
        limits: DecodeLimits {
            max_payload_bytes: l.max_payload_bytes,
            max_samples_per_axis: l.max_samples_per_axis,
        },
        assets,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(body: &str) -> String {
        format!(
            r#"
[mqtt]
host = "127.0.0.1"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
{body}
"#
        )
    }

    fn parse_here(text: &str) -> Result<Settings, ConfigError> {
        parse(
            text,
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml"),
        )
    }

    fn keys(e: ConfigError) -> Vec<String> {
        match e {
            ConfigError::Invalid { issues, .. } => issues.into_iter().map(|i| i.key).collect(),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn the_bundled_config_should_be_valid() {
        let s = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/rotortwin.toml")).unwrap();
        assert_eq!(s.assets[0].name, "mill-1");
        assert_eq!(s.assets[0].sensors[0].node, 2);
        assert_eq!(s.assets[0].fixed_rpm, 300.0);
    }

    #[test]
    fn every_error_should_be_reported_with_its_key() {
        let text = cfg(r#"
[asset.analysis]
window_samples = 1000
machine_group = 3
[[asset.sensor]]
id = "A302-0017"
topic = "a/b"
node = 40
axes = { x = "+x", q = "+y", z = "up" }
[[asset.sensor]]
id = "A302-0018"
topic = "a/b"
node = 9
axes = {}
"#);
        let k = keys(parse_here(&text).unwrap_err());
        for want in [
            "asset.1.analysis.window_samples",
            "asset.1.analysis.machine_group",
            "asset.1.sensor.1.node",
            "asset.1.sensor.1.axes.q",
            "asset.1.sensor.1.axes.z",
            "asset.1.sensor.2.topic",
            "asset.1.sensor.2.axes",
        ] {
            assert!(k.contains(&want.to_string()), "{want} missing from {k:?}");
        }
    }

    #[test]
    fn a_misspelt_key_should_be_named_with_a_suggestion() {
        let text = cfg("[asset.speed]\nfixed_rmp = 300.0\n[[asset.sensor]]\nid=\"s\"\ntopic=\"t\"\nnode=2\naxes={x=\"+x\"}\n");
        let e = parse_here(&text).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("asset.1.speed.fixed_rmp") && msg.contains("fixed_rpm"),
            "{msg}"
        );
    }

    #[test]
    fn a_sparkplug_sensor_should_have_a_ddata_topic_naming_it() {
        let text = cfg(
            "[[asset.sensor]]\nid=\"A302-1\"\nformat=\"sparkplug-b\"\ntopic=\"spBv1.0/g/DDATA/e/A302-2\"\nnode=2\naxes={x=\"+x\"}\n",
        );
        assert_eq!(keys(parse_here(&text).unwrap_err()), vec!["asset.1.sensor.1.id"]);
    }
}
