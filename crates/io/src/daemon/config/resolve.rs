//! The resolve step: reads what a checked file names (machine files, the
//! MQTT password and TLS files), places the state directory, checks what
//! needs the machine files (the speed they give, node numbers) and builds
//! the runtime [`Settings`].

use super::validate::{asset_key, check_node, check_rpm, sensor_key, AssetStep, Found, SensorStep, Step};
use super::{Asset, AssetSection, DaemonFile, Sensor, SensorSection, Settings};
use rotortwin_model::machine::checks::Checks;
use rotortwin_model::machine::Machine;
use rotortwin_monitor::monitor::mounting::{Direction, Location};
use rotortwin_monitor::monitor::MachineGroup;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// `p` as written in the config: absolute, or relative to `base`.
fn relative_to(base: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

fn read_file(base: &Path, key: &str, p: &str, found: &mut Found) -> Option<Vec<u8>> {
    let full = relative_to(base, p);
    match std::fs::read(&full) {
        Ok(b) => {
            if matches!(key, "mqtt.password_file" | "mqtt.tls.client_key_file") {
                warn_if_shared(key, &full);
            }
            Some(b)
        }
        Err(e) => {
            found.at(Step::MqttFiles, "", |c| {
                c.push(
                    key,
                    format!("cannot read `{}`: {e}", full.display()),
                    "give the path of a readable file (relative paths are relative to the config file)",
                )
            });
            None
        }
    }
}

/// Warns when a secret's file can be read by its group or by others.
fn warn_if_shared(key: &str, path: &Path) {
    if let Some(mode) = shared_mode(path) {
        tracing::warn!(
            key,
            path = %path.display(),
            mode = format!("{mode:o}"),
            "a secret's file is readable by its group or others; make it 0600 (chmod 600) or use systemd's LoadCredential= (docs/deploy.md)"
        );
    }
}

/// The file's permission bits when its group or others may read it.
fn shared_mode(path: &Path) -> Option<u32> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path).ok()?.permissions().mode() & 0o777;
        (mode & 0o044 != 0).then_some(mode)
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

#[cfg(all(test, unix))]
#[test]
fn a_secret_file_readable_by_others_should_be_told_apart_from_a_private_one() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("pw");
    std::fs::write(&f, "x").unwrap();
    std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).unwrap();
    assert_eq!(shared_mode(&f), Some(0o644));
    std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o640)).unwrap();
    assert_eq!(shared_mode(&f), Some(0o640));
    std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
    assert_eq!(shared_mode(&f), None);
}

/// The state directory: `daemon.state_dir`, else the first of
/// `$STATE_DIRECTORY` (systemd's StateDirectory= may set a colon-separated
/// list), else `state` beside the config.
fn state_dir(configured: Option<&str>, base: &Path, state_directory: Option<&OsStr>) -> PathBuf {
    match (configured, state_directory) {
        (Some(s), _) => relative_to(base, s),
        (None, Some(env)) => PathBuf::from(env.to_string_lossy().split(':').next().unwrap_or("state")),
        (None, None) => relative_to(base, "state"),
    }
}

/// The settings of `f` (meaningful only if no issue is added to `found`).
pub(super) fn build(
    f: &DaemonFile,
    path: &Path,
    text: &str,
    state_directory: Option<&OsStr>,
    found: &mut Found,
) -> Settings {
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let d = &f.daemon;
    let state_dir = state_dir(d.state_dir.as_deref(), &base, state_directory);
    let mqtt = f
        .mqtt
        .as_ref()
        .map(|m| m.settings(&mut |key: &str, p: &str| read_file(&base, key, p, found)));
    let assets = f
        .asset
        .iter()
        .enumerate()
        .filter_map(|(ai, a)| asset(ai, a, &base, found))
        .collect();
    Settings {
        path: path.to_path_buf(),
        text: text.to_string(),
        cache_dir: d
            .cache_dir
            .as_deref()
            .map(|c| relative_to(&base, c))
            .unwrap_or_else(|| state_dir.join("cache")),
        record: f.record.settings(&state_dir),
        state_dir,
        health_interval_s: d.health_interval_s,
        queue_capacity: d.queue_capacity,
        queue_bytes: (d.queue_mb * 1e6) as usize,
        topic_prefix: f
            .mqtt
            .as_ref()
            .map(|m| m.topic_prefix.clone())
            .unwrap_or_else(|| "rotortwin".into()),
        mqtt,
        metrics_listen: f.metrics.listen_addr(),
        limits: f.limits.limits(),
        commands: commands(&f.commands, &base, found),
        assets,
    }
}

/// The operators' keys, read from `[commands] keys_file`.
fn commands(
    c: &super::commands::CommandsSection,
    base: &Path,
    found: &mut Found,
) -> super::commands::CommandSettings {
    let mut out = super::commands::CommandSettings {
        max_age_s: c.max_age_s,
        ..Default::default()
    };
    let Some(p) = &c.keys_file else {
        return out;
    };
    let full = relative_to(base, p);
    let r = std::fs::read_to_string(&full)
        .map_err(|e| {
            (
                format!("cannot read `{}`: {e}", full.display()),
                "give the path of a readable file (relative paths are relative to the config file)"
                    .to_string(),
            )
        })
        .and_then(|text| super::commands::parse_keys(&text));
    match r {
        Ok(keys) => {
            warn_if_shared("commands.keys_file", &full);
            out.keys = keys;
        }
        Err((message, fix)) => found.at(Step::Commands, "commands", |ch| {
            ch.push("keys_file", message, fix)
        }),
    }
    out
}

/// Loads the asset's machine file and checks the speed and nodes against it;
/// None without a machine.
fn asset(ai: usize, a: &AssetSection, base: &Path, found: &mut Found) -> Option<Asset> {
    let at = asset_key(ai);
    let machine = match crate::files::load_machine(&relative_to(base, &a.machine), &[]) {
        Ok(m) => Some(m),
        Err(e) => {
            found.at(Step::Asset(ai, AssetStep::Machine), &at, |c| {
                c.push(
                    "machine",
                    e.to_string(),
                    "fix the machine file (`rotortwin check --machine FILE` lists its errors) or the path",
                )
            });
            None
        }
    };
    let s = &a.speed;
    let fixed_rpm = s
        .fixed_rpm
        .or_else(|| machine.as_ref().map(|m| m.file.speed_rpm))
        .unwrap_or(0.0);
    if s.fixed_rpm.is_none() {
        let step = Step::Asset(ai, AssetStep::FixedRpm);
        found.at(step, &format!("{at}.speed"), |c| check_rpm(c, fixed_rpm));
    }
    let nodes = machine
        .as_ref()
        .map(|m| m.file.shaft.elements.len() + 1)
        .unwrap_or(usize::MAX);
    for (si, sc) in a.sensor.iter().enumerate() {
        let step = Step::Asset(ai, AssetStep::Sensor(si, SensorStep::Node));
        found.at(step, &sensor_key(ai, si), |c| check_node(c, sc.node, nodes));
    }
    let machine: Machine = machine?;
    let sensors: Vec<Sensor> = a.sensor.iter().map(sensor).collect();
    let split = split_sensors(&machine, &sensors);
    let an = &a.analysis;
    Some(Asset {
        name: a.name.clone(),
        machine,
        fixed_rpm,
        speed_topic: s.topic.clone(),
        speed_format: s.format,
        speed_stale_ns: (s.stale_after_s * 1e9) as i64,
        pipeline: an.pipeline(),
        group: an.group().unwrap_or(MachineGroup::Group2),
        foundation: an.foundation(),
        envelope_band_hz: an.envelope_band(),
        search_bins: an.search_bins,
        twin_sensor: sensors.iter().position(has_xy),
        split_sensors: split,
        sensors,
        twin: a.twin.clone(),
        commissioning_spec: a.commissioning.clone(),
        commissioning: Default::default(),
    })
}

fn has_xy(sn: &Sensor) -> bool {
    sn.axes.iter().any(|m| m.direction == Direction::X) && sn.axes.iter().any(|m| m.direction == Direction::Y)
}

/// The sensors on the housings of bearing 1 and 2, when the machine has
/// two bearings, each has one (x and y mapped, on its pedestal), and the
/// twin's sensor (the first with x and y) is one of them.
fn split_sensors(machine: &Machine, sensors: &[Sensor]) -> Option<[usize; 2]> {
    let bearings = machine.file.bearings.ordered();
    if bearings.len() != 2 {
        return None;
    }
    let at = |node: usize| {
        sensors
            .iter()
            .position(|sn| sn.node == node && sn.location == Location::Pedestal && has_xy(sn))
    };
    let pair = [at(bearings[0].1.node)?, at(bearings[1].1.node)?];
    let twin = sensors.iter().position(has_xy)?;
    pair.contains(&twin).then_some(pair)
}

fn sensor(sc: &SensorSection) -> Sensor {
    // The file passed its checks: no axis is left out here.
    let mut unused = Vec::new();
    Sensor {
        id: sc.id.clone(),
        topic: sc.topic.clone(),
        format: sc.format,
        node: sc.node,
        location: sc.location,
        axes: sc.axis_maps(&mut Checks::new("", &mut unused)),
        schedule: sc.schedule(),
    }
}
