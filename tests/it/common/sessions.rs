//! Synthetic sessions for the twin's end-to-end tests: a scenario generated
//! by `rotortwin synth`'s library and recorded to MCAP with its truth and
//! scenario in the session metadata, as the bundled sessions are.

use rotortwin::ingest::{ChannelKind, Recorder, RecorderOptions, SessionHeader};
use rotortwin::synth::{self, Scenario, Truth};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The entries of directory `dir`, in path order.
pub fn sorted_entries(dir: &Path) -> Vec<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    entries
}

/// The bundled config's text with its state in `state_dir` and the twin's
/// maps in the tests' shared cache (each map is computed once per build).
pub fn config_text(state_dir: &Path) -> String {
    let text = std::fs::read_to_string(root().join("configs/rotortwin.toml")).unwrap();
    text.replacen(
        "[daemon]",
        &format!(
            "[daemon]\nstate_dir = \"{}\"\ncache_dir = \"{}\"",
            state_dir.display(),
            Path::new(env!("CARGO_TARGET_TMPDIR"))
                .join("twin-cache")
                .display()
        ),
        1,
    )
}

/// configs/two-sensors.toml with its state in `state_dir` and the maps in
/// the tests' shared cache.
pub fn two_sensor_text(state_dir: &Path) -> String {
    let text = std::fs::read_to_string(root().join("configs/two-sensors.toml")).unwrap();
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR")).join("twin-cache");
    text.replacen(
        "state_dir = \"state/two-sensors\"",
        &format!(
            "state_dir = \"{}\"\ncache_dir = \"{}\"",
            state_dir.display(),
            cache.display()
        ),
        1,
    )
}

/// [`config_text`] written to `dir/rotortwin.toml`, its state in
/// `dir/state`, its machine file `machine` (the bundled config names it
/// relative to configs/).
pub fn config_in(dir: &Path, machine: &Path) -> PathBuf {
    let text = config_text(&dir.join("state")).replacen(
        "machine = \"szlh420.toml\"",
        &format!("machine = \"{}\"", machine.display()),
        1,
    );
    let path = dir.join("rotortwin.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The first capture time at which the truth crosses `limit` (by `f`).
pub fn crossing(truth: &[Truth], f: impl Fn(&Truth) -> f64, limit: f64) -> Option<i64> {
    truth.iter().find(|t| f(t) >= limit).map(|t| t.t_ns)
}

/// A bundled scenario of `replay/scenarios/`, edited.
pub fn scenario(base: &str, edit: impl FnOnce(&mut Scenario)) -> Scenario {
    let text = std::fs::read_to_string(root().join(format!("replay/scenarios/{base}.toml"))).unwrap();
    let mut sc = synth::parse(&text).unwrap();
    edit(&mut sc);
    sc
}

/// Generates `sc` from the bundled machine file and records it in `dir`.
pub fn generate(sc: &Scenario, dir: &Path) -> PathBuf {
    let m = rotortwin::files::load_machine(&root().join("configs/szlh420.toml"), &[]).unwrap();
    let (msgs, truth) = synth::generate(&m.file, sc, &|| {}).unwrap();
    let out = dir.join(format!("{}.mcap", sc.name));
    let md = BTreeMap::from([
        ("synthetic".to_string(), "true".to_string()),
        ("truth".to_string(), serde_json::to_string(&truth).unwrap()),
        ("scenario".to_string(), toml::to_string(sc).unwrap()),
    ]);
    let header = SessionHeader {
        metadata: BTreeMap::from([("rotortwin.session".to_string(), md)]),
        attachments: vec![],
    };
    let mut kinds = HashMap::from([("plant/mill-1/speed".to_string(), ChannelKind::SpeedJsonV1)]);
    for (_, topic, _) in sc.sensors() {
        kinds.insert(topic.to_string(), ChannelKind::AccelJsonV1);
    }
    let mut r = Recorder::create(&out, RecorderOptions::default(), header, kinds).unwrap();
    for msg in msgs {
        r.write(&msg.topic, msg.log_time_ns, &msg.payload).unwrap();
    }
    r.finish().unwrap();
    out
}

/// Runs the `rotortwin` binary.
pub fn rotortwin(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_rotortwin"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// `rotortwin commission --config CONFIG --asset ASSET SESSION`, checked to
/// succeed.
pub fn commission_cli(config: &str, asset: &str, session: &Path) -> std::process::Output {
    let out = rotortwin(&[
        "commission",
        "--config",
        config,
        "--asset",
        asset,
        session.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// `rotortwin replay ... --json`'s summary (the last line).
pub fn replay_summary(args: &[&str]) -> serde_json::Value {
    let mut a = vec!["replay", "--json"];
    a.extend_from_slice(args);
    let out = rotortwin(&a);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

/// The alarms a summary lists, "kind severity", sorted.
pub fn raised(s: &serde_json::Value) -> Vec<String> {
    let mut v: Vec<String> = s["alarms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            format!(
                "{} {}",
                a["kind"].as_str().unwrap(),
                a["severity"].as_str().unwrap()
            )
        })
        .collect();
    v.sort();
    v
}
