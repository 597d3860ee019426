//! The daemon config (`configs/rotortwin.toml`): a typed schema with
//! `deny_unknown_fields`, checked as a whole at load. Every error names its
//! key (1-based array numbers, as in the machine file) and a fix. The typed
//! file is kept apart from the runtime settings it builds ([`Settings`]),
//! which have machine files loaded and paths resolved.
//!
//! Loading is two steps:
//! - [`parse`]: TOML, the schema and every check that needs nothing but the
//!   text (pure: no file, environment or network access);
//! - [`resolve`]: reads the machine files, the password and TLS files, takes
//!   the state directory from `$STATE_DIRECTORY` (passed in), and builds
//!   [`Settings`].
//!
//! [`load`] does both and reports the issues of both steps together, in the
//! order of the file.
//!
//! Each section's schema and checks live beside the module that uses it:
//! `[mqtt]` in [`crate::ingest::mqtt::config`], `[record]` in
//! [`crate::ingest::recording_config`], `[asset.analysis]` in
//! [`rotortwin_monitor::monitor::config`], `[asset.twin]` in
//! [`rotortwin_monitor::twin`]; the daemon's own sections are here.

pub mod commands;
mod resolve;
mod validate;

use crate::ingest::mqtt::config::MqttSection;
use crate::ingest::mqtt::MqttSettings;
use crate::ingest::recording_config::{RecordSection, RecordSettings};
use crate::ingest::DecodeLimits;
use rotortwin_codec::PayloadFormat;
use rotortwin_model::machine::{self, Issue, Machine, MachineFile};
use rotortwin_monitor::monitor::config::AnalysisSection;
use rotortwin_monitor::monitor::mounting::{AxisMap, Location};
use rotortwin_monitor::monitor::{Foundation, MachineGroup, PipelineConfig};
use rotortwin_monitor::twin::commission::CommissioningSpec;
use rotortwin_monitor::twin::commissioned::Correction;
use rotortwin_monitor::twin::schedule::ScheduleConfig;
use rotortwin_monitor::twin::TwinSettings;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use validate::Found;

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
    pub commands: commands::CommandsSection,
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
    /// The most payload bytes received but not yet analysed [MB].
    pub queue_mb: f64,
}

impl Default for DaemonSection {
    fn default() -> Self {
        DaemonSection {
            state_dir: None,
            cache_dir: None,
            health_interval_s: 10.0,
            queue_capacity: 4096,
            queue_mb: 64.0,
        }
    }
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

impl LimitsSection {
    pub fn limits(&self) -> DecodeLimits {
        DecodeLimits {
            max_payload_bytes: self.max_payload_bytes,
            max_samples_per_axis: self.max_samples_per_axis,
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
    pub twin: TwinSettings,
    /// `[asset.commissioning]`: what `rotortwin commission` fits.
    #[serde(default)]
    pub commissioning: CommissioningSpec,
    #[serde(default)]
    pub sensor: Vec<SensorSection>,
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
    /// The gateway's interval between captures [s] (absent: learnt from
    /// the captures; docs/twin.md, "Plant time").
    #[serde(default)]
    pub capture_interval_s: Option<f64>,
    /// Silent after this many intervals without a window (default 3).
    #[serde(default)]
    pub overdue_factor: Option<f64>,
    /// Silent after this long without a window while the interval is
    /// unknown [s] (default a week).
    #[serde(default)]
    pub max_interval_s: Option<f64>,
}

impl SensorSection {
    /// Its schedule keys, with the defaults for those left out.
    pub fn schedule(&self) -> ScheduleConfig {
        let d = ScheduleConfig::default();
        ScheduleConfig {
            capture_interval_s: self.capture_interval_s,
            overdue_factor: self.overdue_factor.unwrap_or(d.overdue_factor),
            max_interval_s: self.max_interval_s.unwrap_or(d.max_interval_s),
        }
    }
}

fn default_format() -> PayloadFormat {
    PayloadFormat::JsonV1
}
fn default_location() -> Location {
    Location::Pedestal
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
    /// When its silence is alarmed (`[[asset.sensor]]`'s schedule keys).
    pub schedule: ScheduleConfig,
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
    pub twin: TwinSettings,
    /// The sensor (0-based) the twin follows: the first with x and y mapped.
    pub twin_sensor: Option<usize>,
    /// The sensors (0-based) on the housings of bearing 1 and bearing 2
    /// (x and y mapped, on the pedestal) when the machine has two bearings
    /// and the twin's sensor is one of them: the twin then estimates
    /// clearance per bearing.
    pub split_sensors: Option<[usize; 2]>,
    pub commissioning_spec: CommissioningSpec,
    /// The asset's commissioning, as found in the state directory
    /// (`crate::daemon::commission::attach`).
    pub commissioning: Commissioning,
}

/// Whether an asset's twin runs commissioned.
#[derive(Debug, Clone, Default)]
pub enum Commissioning {
    /// No commissioning file: the twin runs uncommissioned.
    #[default]
    None,
    /// A file that cannot be used (another machine file, unreadable): the
    /// twin runs uncommissioned, and health and `check` say why.
    Unusable {
        file: PathBuf,
        reason: String,
    },
    Active(Box<ActiveCommissioning>),
}

/// A commissioning in use.
#[derive(Debug, Clone)]
pub struct ActiveCommissioning {
    /// Its file (None: made in this process, `replay --commission-from`).
    pub file: Option<PathBuf>,
    pub correction: Correction,
    /// The calibrated machine file the twin's map and live model run.
    pub machine: MachineFile,
    /// Its identity for the map's cache: the source's SHA-256 and the
    /// calibration's overrides, hashed.
    pub machine_key: String,
    /// With a sensor at each bearing: each sensor's correction and the
    /// state at installation, for the two-bearing fit (None: commissioned
    /// with one sensor; the two-bearing fit then learns its own).
    pub split: Option<SplitCommissioning>,
    /// Why the file's two-sensor references are not used (None: they are,
    /// or it has none): the two-bearing fit learns its own, and `rotortwin
    /// check` says why.
    pub split_unused: Option<String>,
}

/// A commissioning's references for the two-bearing fit.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitCommissioning {
    /// Bearing 1's sensor's, then bearing 2's.
    pub corrections: [Correction; 2],
    pub state: rotortwin_monitor::twin::split::map::SplitParams,
    /// The pedestal hypotheses commissioned beside the machine file's
    /// (docs/twin.md, "Pedestal hypotheses"); none in a file of before them.
    #[serde(default)]
    pub hypotheses: Vec<HypothesisCommissioning>,
    /// The speeds of the two-sensor maps the corrections were taken against
    /// [r/min] (empty in a file of before 2026-12-24, whose maps had 7 and
    /// 3 speeds). A commissioning of other speeds does not serve the
    /// two-bearing fit (`commission::read` leaves it out): it learns its
    /// references from the first windows, with a warning, and `rotortwin
    /// check` says so.
    #[serde(default)]
    pub map_speeds_rpm: Vec<f64>,
}

impl SplitCommissioning {
    /// Whether its corrections were taken against a two-sensor map of
    /// these speeds [r/min].
    pub fn is_of(&self, speeds_rpm: &[f64]) -> bool {
        self.map_speeds_rpm.len() == speeds_rpm.len()
            && self
                .map_speeds_rpm
                .iter()
                .zip(speeds_rpm)
                .all(|(a, b)| (a - b).abs() <= 1e-9 * b.abs().max(1.0))
    }
}

/// One commissioned pedestal hypothesis.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HypothesisCommissioning {
    pub pedestal: rotortwin_monitor::twin::split::hypothesis::PedestalHypothesis,
    /// Its machine file: the pinned pedestal, then its calibration's
    /// overrides.
    pub overrides: Vec<String>,
    /// Its calibration's chi^2 on the baseline (the machine file's is the
    /// commissioning's `calibration.chi2`).
    pub calibration_chi2: f64,
    /// Each sensor's correction against its map (the two-sensor map of
    /// its machine file, cached as any map).
    pub corrections: [Correction; 2],
}

impl Asset {
    /// The machine file the twin runs and its cache identity: the
    /// calibrated one when commissioned.
    pub fn twin_machine(&self) -> (&MachineFile, &str) {
        match &self.commissioning {
            Commissioning::Active(a) => (&a.machine, &a.machine_key),
            _ => (&self.machine.file, &self.machine.source_sha256),
        }
    }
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
    /// The byte budget of the same queue.
    pub queue_bytes: usize,
    pub mqtt: Option<MqttSettings>,
    pub topic_prefix: String,
    pub metrics_listen: Option<SocketAddr>,
    pub record: RecordSettings,
    pub limits: DecodeLimits,
    /// Who may acknowledge and shelve (no keys: nobody).
    pub commands: commands::CommandSettings,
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

/// A config file that parsed and passed every check that needs only its
/// text; [`resolve`] turns it into [`Settings`].
#[derive(Debug, Clone)]
pub struct ValidFile {
    path: PathBuf,
    text: String,
    file: DaemonFile,
}

impl ValidFile {
    /// Where the file is; relative paths in it are relative to its folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn file(&self) -> &DaemonFile {
        &self.file
    }
}

/// Reads and validates a daemon config; machine files are loaded relative to
/// the config's folder.
pub fn load(path: &Path) -> Result<Settings, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut s = from_text(&text, path)?;
    // Each asset's commissioning in the state directory (a file that cannot
    // be used is reported, and the twin runs uncommissioned).
    crate::daemon::commission::attach(&mut s);
    Ok(s)
}

/// Parses, validates and resolves config text (`path` locates relative
/// files; the state directory defaults to `$STATE_DIRECTORY`). The issues
/// of [`parse`] and [`resolve`] are reported together.
pub fn from_text(text: &str, path: &Path) -> Result<Settings, ConfigError> {
    let (file, found) = check(text, path)?;
    match file {
        Some(file) => settings(
            &file,
            path,
            text,
            std::env::var_os("STATE_DIRECTORY").as_deref(),
            found,
        ),
        None => Err(invalid(path, found)),
    }
}

/// Parses and validates config text without touching a file, the
/// environment or the network: the typed file, or every issue found.
/// `path` is only remembered, to locate relative files in [`resolve`].
pub fn parse(text: &str, path: &Path) -> Result<ValidFile, ConfigError> {
    match check(text, path)? {
        (Some(file), found) if found.is_empty() => Ok(ValidFile {
            path: path.to_path_buf(),
            text: text.to_string(),
            file,
        }),
        (_, found) => Err(invalid(path, found)),
    }
}

/// Reads what a valid file names (machine files, password and TLS files)
/// and builds the runtime settings. `state_directory` is the value of
/// `$STATE_DIRECTORY` (systemd's `StateDirectory=`), used when the file
/// sets no `daemon.state_dir`.
pub fn resolve(valid: &ValidFile, state_directory: Option<&OsStr>) -> Result<Settings, ConfigError> {
    settings(
        &valid.file,
        &valid.path,
        &valid.text,
        state_directory,
        Found::default(),
    )
}

/// The pure step: syntax, schema, checks.
fn check(text: &str, path: &Path) -> Result<(Option<DaemonFile>, Found), ConfigError> {
    let tree: toml::Value = toml::from_str::<toml::Table>(text)
        .map(toml::Value::Table)
        .map_err(|e| ConfigError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let (file, schema_issues) = machine::deserialize_collecting::<DaemonFile>(tree);
    let mut found = Found::default();
    found.schema(schema_issues);
    if let Some(file) = &file {
        validate::validate(file, &mut found);
    }
    Ok((file, found))
}

/// The resolve step, adding its issues to those already `found`.
fn settings(
    file: &DaemonFile,
    path: &Path,
    text: &str,
    state_directory: Option<&OsStr>,
    mut found: Found,
) -> Result<Settings, ConfigError> {
    let settings = resolve::build(file, path, text, state_directory, &mut found);
    if found.is_empty() {
        Ok(settings)
    } else {
        Err(invalid(path, found))
    }
}

fn invalid(path: &Path, found: Found) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_path_buf(),
        issues: found.into_issues(),
    }
}

#[cfg(test)]
mod tests;
