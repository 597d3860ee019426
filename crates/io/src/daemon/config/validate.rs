//! The pure checks of a daemon config that parsed against the schema: each
//! section checks itself, and this walk calls them in file order, checks
//! what spans sections (asset names, topics used twice) and tags every issue
//! with where in the walk it was found, so that the issues [`super::resolve`]
//! adds later still come out in the order of the file.

use super::{
    AssetSection, DaemonFile, DaemonSection, LimitsSection, MetricsSection, SensorSection, SpeedSection,
};
use crate::ingest::mqtt::config::valid_topic;
use rotortwin_codec::PayloadFormat;
use rotortwin_model::machine::checks::{positive, Checks};
use rotortwin_model::machine::Issue;
use rotortwin_monitor::monitor::mounting::{AxisMap, Direction};
use std::collections::HashSet;
use std::net::SocketAddr;

/// Where in the walk of the file an issue was found; issues are reported
/// in this order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Step {
    Schema,
    Daemon,
    Mqtt,
    /// The password and TLS files (read by resolve).
    MqttFiles,
    MqttTls,
    Metrics,
    Record,
    Limits,
    /// `[commands]`, and its keys file (read by resolve).
    Commands,
    Assets,
    Asset(usize, AssetStep),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum AssetStep {
    Name,
    /// The machine file (read by resolve).
    Machine,
    Sections,
    /// The speed, from the config or else the machine file.
    FixedRpm,
    Speed,
    Sensor(usize, SensorStep),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum SensorStep {
    Ident,
    /// The node number, against the machine file's nodes (resolve).
    Node,
    Axes,
}

/// Issues found so far, each with its step.
#[derive(Debug, Default)]
pub(super) struct Found(Vec<(Step, Issue)>);

impl Found {
    /// Runs `check` on the issues under `prefix`, found at `step`.
    pub(super) fn at(&mut self, step: Step, prefix: &str, check: impl FnOnce(&mut Checks)) {
        let mut issues = Vec::new();
        check(&mut Checks::new(prefix, &mut issues));
        self.0.extend(issues.into_iter().map(|i| (step, i)));
    }

    pub(super) fn schema(&mut self, issues: Vec<Issue>) {
        self.0.extend(issues.into_iter().map(|i| (Step::Schema, i)));
    }

    pub(super) fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The issues in file order (the sort is stable: within a step, in the
    /// order found).
    pub(super) fn into_issues(mut self) -> Vec<Issue> {
        self.0.sort_by_key(|(step, _)| *step);
        self.0.into_iter().map(|(_, i)| i).collect()
    }
}

pub(super) fn asset_key(ai: usize) -> String {
    format!("asset.{}", ai + 1)
}

pub(super) fn sensor_key(ai: usize, si: usize) -> String {
    format!("asset.{}.sensor.{}", ai + 1, si + 1)
}

/// Every check that needs only the file.
pub(super) fn validate(f: &DaemonFile, found: &mut Found) {
    found.at(Step::Daemon, "daemon", |c| f.daemon.validate(c));
    if let Some(m) = &f.mqtt {
        found.at(Step::Mqtt, "mqtt", |c| m.validate(c));
        if let Some(t) = &m.tls {
            found.at(Step::MqttTls, "mqtt.tls", |c| t.validate(c));
        }
    }
    found.at(Step::Metrics, "metrics", |c| f.metrics.validate(c));
    found.at(Step::Record, "record", |c| f.record.validate(c));
    found.at(Step::Limits, "limits", |c| f.limits.validate(c));
    found.at(Step::Commands, "commands", |c| f.commands.validate(c));
    if f.asset.is_empty() {
        found.at(Step::Assets, "", |c| {
            c.push(
                "asset",
                "no asset is configured",
                "add an [[asset]] table with name, machine and [[asset.sensor]] entries",
            )
        });
    }
    let mut names = HashSet::new();
    let mut topics = HashSet::new();
    for (ai, a) in f.asset.iter().enumerate() {
        validate_asset(ai, a, &mut names, &mut topics, found);
    }
}

fn validate_asset(
    ai: usize,
    a: &AssetSection,
    names: &mut HashSet<String>,
    topics: &mut HashSet<String>,
    found: &mut Found,
) {
    let at = asset_key(ai);
    let step = |s| Step::Asset(ai, s);
    found.at(step(AssetStep::Name), &at, |c| a.validate_name(c, names));
    found.at(step(AssetStep::Sections), &format!("{at}.analysis"), |c| {
        a.analysis.validate(c)
    });
    found.at(step(AssetStep::Sections), &format!("{at}.twin"), |c| {
        a.twin.validate(c)
    });
    found.at(step(AssetStep::Sections), &format!("{at}.commissioning"), |c| {
        for (key, message, fix) in a.commissioning.check() {
            c.push(&key, message, fix);
        }
    });
    if let Some(rpm) = a.speed.fixed_rpm {
        found.at(step(AssetStep::FixedRpm), &format!("{at}.speed"), |c| {
            check_rpm(c, rpm)
        });
    }
    found.at(step(AssetStep::Speed), &format!("{at}.speed"), |c| {
        a.speed.validate(c, topics)
    });
    if a.sensor.is_empty() {
        found.at(step(AssetStep::Speed), &at, |c| {
            c.push(
                "sensor",
                "the asset has no sensor",
                "add an [[asset.sensor]] table",
            )
        });
    }
    let mut ids = HashSet::new();
    for (si, s) in a.sensor.iter().enumerate() {
        let at = sensor_key(ai, si);
        let step = |s| Step::Asset(ai, AssetStep::Sensor(si, s));
        found.at(step(SensorStep::Ident), &at, |c| {
            s.validate_ident(c, &mut ids, topics)
        });
        found.at(step(SensorStep::Axes), &at, |c| {
            s.axis_maps(c);
        });
    }
}

/// The shaft speed must be positive (key `fixed_rpm`).
pub(super) fn check_rpm(c: &mut Checks, rpm: f64) {
    if !positive(rpm) {
        c.push(
            "fixed_rpm",
            format!("{rpm} r/min is not a positive speed"),
            "give the shaft speed in r/min (the SZLH420 runs at 300)",
        );
    }
}

/// The node must be one of the machine's `nodes` (key `node`).
pub(super) fn check_node(c: &mut Checks, node: usize, nodes: usize) {
    if node == 0 || node > nodes {
        c.push(
            "node",
            format!("node {node} does not exist"),
            format!(
                "use a 1-based node number 1..={} (bearing 1 is at node 2)",
                nodes.min(999)
            ),
        );
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl DaemonSection {
    pub fn validate(&self, issues: &mut Checks) {
        if !(self.health_interval_s.is_finite() && self.health_interval_s >= 0.1) {
            issues.push(
                "health_interval_s",
                format!("{} is not a time of at least 0.1 s", self.health_interval_s),
                "use a number of seconds such as 10",
            );
        }
        issues.within(
            "queue_capacity",
            self.queue_capacity,
            16..=1_000_000,
            "use a few thousand, e.g. 4096",
        );
        issues.within(
            "queue_mb",
            self.queue_mb,
            1.0..=4096.0,
            "use 64 (well under the unit's MemoryHigh=512M)",
        );
    }
}

impl MetricsSection {
    /// The address to serve metrics on; None when disabled (or invalid).
    pub fn listen_addr(&self) -> Option<SocketAddr> {
        self.enabled.then(|| self.listen.parse().ok()).flatten()
    }

    pub fn validate(&self, issues: &mut Checks) {
        if self.enabled && self.listen.parse::<SocketAddr>().is_err() {
            issues.push(
                "listen",
                format!("`{}` is not an address:port", self.listen),
                "use e.g. \"127.0.0.1:9464\" (loopback) or \"0.0.0.0:9464\"",
            );
        }
    }
}

impl LimitsSection {
    pub fn validate(&self, issues: &mut Checks) {
        if !(1024..=(256 << 20)).contains(&self.max_payload_bytes) {
            issues.push(
                "max_payload_bytes",
                format!("{} is outside 1 KiB..256 MiB", self.max_payload_bytes),
                "use e.g. 4194304",
            );
        }
        issues.within(
            "max_samples_per_axis",
            self.max_samples_per_axis,
            1..=(1 << 22),
            "use e.g. 65536",
        );
    }
}

/// A name, id or topic that must be valid and used once: an issue under
/// `key` when it is not valid (`invalid`: message and fix) or already in
/// `seen` (`twice`: message and fix); added to `seen` otherwise.
fn unique(
    issues: &mut Checks,
    key: &str,
    value: &str,
    valid: bool,
    seen: &mut HashSet<String>,
    invalid: (String, &str),
    twice: (String, &str),
) {
    if !valid {
        issues.push(key, invalid.0, invalid.1);
    } else if !seen.insert(value.to_string()) {
        issues.push(key, twice.0, twice.1);
    }
}

/// A topic that must be valid and used once.
fn unique_topic(issues: &mut Checks, topic: &str, topics: &mut HashSet<String>, fix_twice: &str) {
    unique(
        issues,
        "topic",
        topic,
        valid_topic(topic),
        topics,
        (format!("`{topic}` is not a valid topic"), "no + or # wildcards"),
        (format!("topic `{topic}` is used twice"), fix_twice),
    );
}

impl AssetSection {
    fn validate_name(&self, issues: &mut Checks, names: &mut HashSet<String>) {
        unique(
            issues,
            "name",
            &self.name,
            valid_name(&self.name),
            names,
            (
                format!("`{}` is not a valid asset name", self.name),
                "use 1-64 letters, digits, `-` or `_` (it appears in topics and metric labels)",
            ),
            (
                format!("asset `{}` is named twice", self.name),
                "give each asset its own name",
            ),
        );
    }
}

impl SpeedSection {
    /// Checks all but `fixed_rpm` (which may come from the machine file);
    /// the topic must not be in `topics`, and is added to it.
    pub fn validate(&self, issues: &mut Checks, topics: &mut HashSet<String>) {
        if !positive(self.stale_after_s) {
            issues.push("stale_after_s", "not positive", "use e.g. 10");
        }
        if let Some(t) = &self.topic {
            unique_topic(issues, t, topics, "one topic per source");
        }
    }
}

impl SensorSection {
    /// Checks the id and topic (`ids` and `topics` collect those seen).
    fn validate_ident(&self, issues: &mut Checks, ids: &mut HashSet<String>, topics: &mut HashSet<String>) {
        unique(
            issues,
            "id",
            &self.id,
            !self.id.is_empty() && self.id.len() <= 128,
            ids,
            (
                "empty or over 128 characters".to_string(),
                "use the sensor's id, e.g. A302-0017",
            ),
            (
                format!("sensor `{}` appears twice", self.id),
                "list each sensor once",
            ),
        );
        unique_topic(issues, &self.topic, topics, "give each sensor its own topic");
        if self.format == PayloadFormat::SparkplugB {
            self.validate_sparkplug_topic(issues);
        }
        for (key, problem, fix) in self.schedule().problems() {
            issues.push(key, problem, fix);
        }
    }

    fn validate_sparkplug_topic(&self, issues: &mut Checks) {
        let parts: Vec<&str> = self.topic.split('/').collect();
        if parts.len() != 5 || parts[0] != "spBv1.0" || parts[2] != "DDATA" {
            issues.push(
                "topic",
                format!("`{}` is not a Sparkplug B DDATA topic", self.topic),
                "use spBv1.0/<group>/DDATA/<edge>/<device>",
            );
        } else if parts[4] != self.id {
            issues.push(
                "id",
                format!(
                    "the Sparkplug device in the topic is `{}`, not `{}`",
                    parts[4], self.id
                ),
                "the device id is the sensor id: make them equal",
            );
        }
    }

    /// The axis map, with an issue for each axis or direction that is not
    /// one (those are left out) and for a direction mapped twice.
    pub fn axis_maps(&self, issues: &mut Checks) -> Vec<AxisMap> {
        let mut axes = Vec::new();
        let mut used = HashSet::new();
        for (ax, dir) in &self.axes {
            let key = format!("axes.{ax}");
            let Some(sensor_axis) = AxisMap::sensor_axis(ax) else {
                issues.push(&key, format!("`{ax}` is not a sensor axis"), "use x, y or z");
                continue;
            };
            let Some((direction, sign)) = Direction::parse_signed(dir) else {
                issues.push(
                    &key,
                    format!("`{dir}` is not a rotor direction"),
                    "use +x, -x, +y, -y or axial (x and y are the paper's transverse directions)",
                );
                continue;
            };
            if !used.insert(direction) {
                issues.push(
                    &key,
                    format!("two sensor axes map to {}", direction.label()),
                    "map each rotor direction once",
                );
            }
            axes.push(AxisMap {
                sensor_axis,
                direction,
                sign,
            });
        }
        if self.axes.is_empty() {
            issues.push(
                "axes",
                "no axis is mapped",
                "add e.g. axes = { x = \"+x\", y = \"+y\" }",
            );
        }
        axes
    }
}
