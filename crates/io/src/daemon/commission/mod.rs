//! Commissioning an asset's twin from a recorded healthy baseline, and
//! loading it: `rotortwin commission`, `replay --commission-from`, and the
//! start-up of `run` and `replay` (docs/twin.md, "Commissioning").
//!
//! The method is the core's (`rotortwin_monitor::twin::commission`); this
//! module replays the baseline through the daemon's own pipeline, computes
//! the calibrated model's map (cached like any map), and writes
//! `<state_dir>/commissioning/<asset>.json` (versioned, with the SHA-256 of
//! the session and of the machine file). A file whose machine-file hash no
//! longer matches is not used: the twin runs uncommissioned, and health and
//! `check` say why.

use super::config::{ActiveCommissioning, Commissioning, Settings, SplitCommissioning};
use super::core::{Action, Core};
use super::replay::{replay_with, ReplaySettings};
use super::twin::{map_of, spec_for};
use rotortwin_model::machine::{with_sets, MachineFile};
use rotortwin_model::progress::Progress;
use rotortwin_monitor::monitor::iso::boundaries_mm_per_s;
use rotortwin_monitor::monitor::mounting::Location;
use rotortwin_monitor::twin::commission::{
    self, calibrate::targets, calibrate::Setup, Baseline, BaselineWindow, Calibration, Refusal,
};
use rotortwin_monitor::twin::commissioned::{iso_alert_mm_s, Correction};
use rotortwin_monitor::twin::map::{MapSpec, SensitivityMap};
use rotortwin_monitor::twin::model::{Params, Probe, RunSpec};
use rotortwin_monitor::twin::reference::{correction_from, residuals};
use rotortwin_monitor::twin::settings::Prediction;
use serde_json::{json, Value};
use sha2::Digest;
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod split;
#[cfg(test)]
mod tests;

/// The file format's name and version.
pub const FORMAT: &str = "rotortwin-commissioning";
pub const VERSION: u64 = 1;

#[derive(Debug, thiserror::Error)]
pub enum CommissionError {
    #[error("commissioning of {asset} refused, nothing written: {refusal}")]
    Refused { asset: String, refusal: Refusal },
    #[error("no asset `{0}` in the config (the names are its [[asset]] name keys)")]
    NoAsset(String),
    #[error("asset {0} has no twin (its [asset.twin] is disabled or no sensor has x and y mapped)")]
    NoTwin(String),
    #[error("cannot read the baseline session: {0}")]
    Session(#[from] crate::ingest::recording::SessionError),
    #[error(transparent)]
    Daemon(#[from] super::DaemonError),
    #[error("cannot write {}: {source} (check that the state directory is writable)", path.display())]
    Write { path: PathBuf, source: std::io::Error },
}

/// A commissioning made: its file's content, and what the twin needs.
pub struct Commissioned {
    pub json: Value,
    pub active: ActiveCommissioning,
    pub baseline: Baseline,
    pub calibration: Calibration,
}

/// Where an asset's commissioning lives.
pub fn path_of(s: &Settings, asset: &str) -> PathBuf {
    s.state_dir.join("commissioning").join(format!("{asset}.json"))
}

fn sha256_hex(bytes: &[u8]) -> String {
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The cache identity of a calibrated machine file.
pub(crate) fn machine_key(source_sha256: &str, overrides: &[String]) -> String {
    sha256_hex(format!("{source_sha256}\n{}", overrides.join("\n")).as_bytes())
}

/// The calibrated machine file of a base one and its overrides.
pub(crate) fn calibrated(base: &MachineFile, overrides: &[String]) -> Result<MachineFile, String> {
    with_sets(base, Path::new("machine file"), overrides).map_err(|e| e.to_string())
}

/// The baseline's windows of the asset's twin sensor, replayed through the
/// daemon's pipeline: uncommissioned, on the smallest map and with the
/// map's prediction, since what the twin measured depends on neither
/// (`MapSpec::for_measuring`).
pub(super) fn baseline_windows(
    s: &Settings,
    ai: usize,
    session: &Path,
    progress: &dyn Progress,
) -> Result<Vec<BaselineWindow>, CommissionError> {
    let mut s = s.clone();
    s.assets[ai].commissioning = Commissioning::None;
    s.assets[ai].twin.prediction = Prediction::Map;
    // Only this asset's twin; the others' windows are not needed.
    let mut maps = vec![None; s.assets.len()];
    if let Some(spec) = spec_for(&s, ai) {
        let a = &s.assets[ai];
        maps[ai] = Some(map_of(
            &s,
            ai,
            &a.machine.file,
            &a.machine.source_sha256,
            spec.for_measuring(),
            progress,
        )?);
    }
    let mut out = Vec::new();
    // Its uncommissioned twin may fail conformance on the healthy baseline
    // of a plant that is not its model: that raises nothing.
    replay_with(
        Core::with_twins(&s, maps).measuring_only(),
        session,
        &ReplaySettings::default(),
        |a, _| {
            if let Action::Twin(step) = a {
                if step.asset == s.assets[ai].name {
                    out.push(step.measured.clone());
                }
            }
        },
    )?;
    Ok(out)
}

/// The value of a free parameter in the machine file (1 for a gain), or
/// why there is none.
fn nominal_in(tree: &toml::Value, key: &str) -> Result<f64, String> {
    if commission::spec::gain_axis(key).is_some() {
        return Ok(1.0);
    }
    let v = rotortwin_model::calibrate::check::lookup(tree, key)?;
    v.as_float()
        .or_else(|| v.as_integer().map(|i| i as f64))
        .ok_or_else(|| "not a number".into())
}

/// The machine file as a TOML tree, for [`nominal_in`].
fn tree_of(file: &MachineFile) -> toml::Value {
    toml::Value::try_from(file).unwrap_or(toml::Value::Table(Default::default()))
}

/// Commissions asset `asset` on `session` at the stated state (None: the
/// machine file's), or says why not. Writes nothing.
pub fn commission(
    s: &Settings,
    asset: &str,
    session: &Path,
    state: (Option<f64>, Option<f64>),
    progress: &dyn Progress,
) -> Result<Commissioned, CommissionError> {
    let ai = s
        .assets
        .iter()
        .position(|a| a.name == asset)
        .ok_or_else(|| CommissionError::NoAsset(asset.into()))?;
    let a = &s.assets[ai];
    let (Some(spec), Some(si)) = (spec_for(s, ai), a.twin_sensor) else {
        return Err(CommissionError::NoTwin(asset.into()));
    };
    let refused = |refusal| CommissionError::Refused {
        asset: asset.into(),
        refusal,
    };
    let nominal = rotortwin_monitor::twin::model::nominal(&a.machine.file);
    let state = Params {
        clearance_m: state.0.map_or(nominal.clearance_m, |c| c * 1e-6),
        eccentricity_m: state.1.unwrap_or(nominal.eccentricity_m),
    };
    let windows = baseline_windows(s, ai, session, progress)?;
    let iso = boundaries_mm_per_s(a.group, a.foundation);
    let cs = &a.commissioning_spec;
    let rpm = (spec.speed_rpm[0], spec.speed_rpm[spec.speed_rpm.len() - 1]);
    let baseline = Baseline::of(&windows, cs, rpm, (iso[1], iso[2])).map_err(refused)?;
    check_state(&spec, state).map_err(refused)?;
    let free = free_set(s, ai, si);
    let nominal = nominals(&a.machine.file, &free).map_err(refused)?;
    let setup = setup(s, ai, si, &spec, state, &free, nominal);
    let good: Vec<&BaselineWindow> = baseline.good.iter().map(|&i| &windows[i]).collect();
    let targets = targets(&good);
    let calibration = commission::calibrate(&setup, &targets, cs, progress).map_err(refused)?;
    let overrides = calibration.overrides();
    let machine = calibrated(&a.machine.file, &overrides).map_err(|e| refused(Refusal::Model(e)))?;
    let key = machine_key(&a.machine.source_sha256, &overrides);
    let map = map_of(s, ai, &machine, &key, spec, progress)?;
    let alert = iso_alert_mm_s(baseline.velocity_mm_s[0], iso[1]);
    let correction = correct(&map, &good, state, alert);
    commission::baseline::check_correction(&correction, good.len(), cs).map_err(refused)?;
    let inputs = split::SplitInputs {
        machine: (&machine, &key),
        state,
        own: (&windows, &baseline),
        limits: (rpm, (iso[1], iso[2])),
        alert,
        calibration: (&setup, &targets),
    };
    let split = split::commission_split(s, ai, session, inputs, progress)?;
    let (json, correction, split) = document(
        s,
        ai,
        session,
        (&baseline, &calibration, &overrides),
        correction,
        split,
    );
    Ok(Commissioned {
        json,
        active: ActiveCommissioning {
            file: None,
            correction,
            machine,
            machine_key: key,
            split,
            split_unused: None,
        },
        baseline,
        calibration,
    })
}

/// The free parameters of asset `ai`: the declared ones, else the default
/// set for the bearing under the twin's sensor `si`.
fn free_set(s: &Settings, ai: usize, si: usize) -> Vec<commission::FreeParameter> {
    let a = &s.assets[ai];
    let node = a.sensors[si].node;
    let bearing = a
        .machine
        .file
        .bearings
        .ordered()
        .into_iter()
        .find(|(_, b)| b.node == node)
        .map_or(1, |(n, _)| n);
    let tree = tree_of(&a.machine.file);
    a.commissioning_spec
        .free_or_default(bearing, &|k| nominal_in(&tree, k).ok())
}

/// Each free parameter's value in the machine file; a refusal naming a key
/// that is not a numeric machine-file key or a sensor gain.
fn nominals(file: &MachineFile, free: &[commission::FreeParameter]) -> Result<Vec<f64>, Refusal> {
    let tree = tree_of(file);
    free.iter()
        .map(|p| {
            nominal_in(&tree, &p.key).map_err(|why| {
                Refusal::Model(format!(
                    "[asset.commissioning] free: `{}` is not a numeric machine-file key or a sensor gain ({why})",
                    p.key
                ))
            })
        })
        .collect()
}

/// The calibration's model runs: the map's, at the stated state.
fn setup<'a>(
    s: &'a Settings,
    ai: usize,
    si: usize,
    spec: &MapSpec,
    state: Params,
    free: &'a [commission::FreeParameter],
    nominal: Vec<f64>,
) -> Setup<'a> {
    let a = &s.assets[ai];
    let sensor = &a.sensors[si];
    Setup {
        machine: &a.machine.file,
        state,
        probe: Probe {
            node: sensor.node,
            pedestal: sensor.location == Location::Pedestal,
        },
        run: RunSpec {
            fs_hz: spec.fs_hz,
            samples: spec.samples,
            settle_s: spec.settle_s,
            oversample: spec.oversample,
            fast_integrator: true,
        },
        nominal,
        free,
    }
}

fn check_state(spec: &MapSpec, p: Params) -> Result<(), Refusal> {
    let (c, e) = (&spec.clearance_um, &spec.eccentricity_m);
    let cu = p.clearance_m * 1e6;
    let inside =
        cu >= c[0] && cu <= c[c.len() - 1] && p.eccentricity_m >= e[0] && p.eccentricity_m <= e[e.len() - 1];
    match inside {
        true => Ok(()),
        false => Err(Refusal::StateOutsideMap {
            what: format!("clearance {cu:.1} um, eccentricity {:.5} m", p.eccentricity_m),
            range: format!(
                "clearance {}-{} um, eccentricity {}-{} m",
                c[0],
                c[c.len() - 1],
                e[0],
                e[e.len() - 1]
            ),
        }),
    }
}

/// The correction of the good windows against the calibrated map at the
/// stated state, each window at its own speed.
fn correct(map: &Arc<SensitivityMap>, good: &[&BaselineWindow], state: Params, alert: f64) -> Correction {
    let r: Vec<_> = good
        .iter()
        .map(|w| residuals(w.speed_rpm, &w.features, &map.predict(w.speed_rpm, state)))
        .collect();
    correction_from(&r, state, alert, String::new())
}

/// The file's content, and the correction with its id (the SHA-256 of the
/// content without the id).
fn document(
    s: &Settings,
    ai: usize,
    session: &Path,
    (baseline, calibration, overrides): (&Baseline, &Calibration, &[String]),
    mut correction: Correction,
    mut split: Option<SplitCommissioning>,
) -> (Value, Correction, Option<SplitCommissioning>) {
    let a = &s.assets[ai];
    let session_sha = std::fs::read(session).map(|b| sha256_hex(&b)).unwrap_or_default();
    let mut doc = json!({
        "format": FORMAT,
        "version": VERSION,
        "asset": a.name,
        "rotortwin": env!("CARGO_PKG_VERSION"),
        "model_revision": rotortwin_model::MODEL_REVISION,
        "session": {"path": session.display().to_string(), "sha256": session_sha},
        "machine": {"path": a.machine.path.display().to_string(), "sha256": a.machine.source_sha256},
        "state": {"clearance_um": correction.state.clearance_m * 1e6, "eccentricity_m": correction.state.eccentricity_m},
        "baseline": baseline,
        "calibration": calibration,
        "overrides": overrides,
        "correction": correction,
    });
    if let Some(sp) = &split {
        doc["split"] = json!(sp);
    }
    let id = sha256_hex(doc.to_string().as_bytes());
    correction.id = id.clone();
    doc["correction"]["id"] = Value::String(id.clone());
    // The two-bearing references carry the same id: the filters' state is
    // relative to the one commissioning.
    if let Some(sp) = split.as_mut() {
        for (k, c) in sp.corrections.iter_mut().enumerate() {
            c.id = id.clone();
            doc["split"]["corrections"][k]["id"] = Value::String(id.clone());
        }
        for (h, hc) in sp.hypotheses.iter_mut().enumerate() {
            for (k, c) in hc.corrections.iter_mut().enumerate() {
                c.id = id.clone();
                doc["split"]["hypotheses"][h]["corrections"][k]["id"] = Value::String(id.clone());
            }
        }
    }
    (doc, correction, split)
}

/// Writes a commissioning to its place in the state directory.
pub fn write(s: &Settings, asset: &str, doc: &Value) -> Result<PathBuf, CommissionError> {
    let path = path_of(s, asset);
    let bytes = serde_json::to_vec_pretty(doc).map_err(|e| CommissionError::Write {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    std::fs::create_dir_all(path.parent().unwrap_or(Path::new(".")))
        .and_then(|_| super::state::write_atomic(&path, &bytes))
        .map_err(|source| CommissionError::Write {
            path: path.clone(),
            source,
        })?;
    Ok(path)
}

/// Reads a commissioning file for asset `ai`: the active commissioning, or
/// why it cannot be used.
pub fn read(s: &Settings, ai: usize, path: &Path) -> Result<ActiveCommissioning, String> {
    let a = &s.assets[ai];
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read it: {e}"))?;
    let doc: Value = serde_json::from_slice(&bytes).map_err(|e| format!("not JSON: {e}"))?;
    if doc["format"] != FORMAT || doc["version"] != VERSION {
        return Err(format!(
            "not a {FORMAT} file of version {VERSION} (format {}, version {}): commission the asset again",
            doc["format"], doc["version"]
        ));
    }
    if doc["asset"] != a.name.as_str() {
        return Err(format!("made for asset {}, not {}", doc["asset"], a.name));
    }
    let sha = doc["machine"]["sha256"].as_str().unwrap_or_default();
    if sha != a.machine.source_sha256 {
        return Err(format!(
            "made for another machine file (SHA-256 {sha:.12}..., this one {:.12}...): the machine file changed since; commission the asset again",
            a.machine.source_sha256
        ));
    }
    let overrides: Vec<String> =
        serde_json::from_value(doc["overrides"].clone()).map_err(|e| format!("bad `overrides`: {e}"))?;
    let correction: Correction =
        serde_json::from_value(doc["correction"].clone()).map_err(|e| format!("bad `correction`: {e}"))?;
    if !correction.is_valid() {
        return Err("its correction holds numbers out of range".into());
    }
    let machine =
        calibrated(&a.machine.file, &overrides).map_err(|e| format!("its overrides do not apply: {e}"))?;
    let split = match doc.get("split") {
        None | Some(Value::Null) => None,
        Some(v) => {
            let sp: SplitCommissioning =
                serde_json::from_value(v.clone()).map_err(|e| format!("bad `split`: {e}"))?;
            let hypotheses = sp.hypotheses.iter().flat_map(|h| h.corrections.iter());
            if !sp.corrections.iter().chain(hypotheses).all(Correction::is_valid) {
                return Err("its two-bearing corrections hold numbers out of range".into());
            }
            Some(sp)
        }
    };
    // Its corrections are offsets against the two-sensor maps: against
    // maps of other speeds (an older rotortwin's) they do not hold.
    let speeds = crate::daemon::twin::split_spec_for(s, ai).map(|spec| spec.speed_rpm);
    let (split, split_unused) = match (split, speeds) {
        (Some(sp), Some(speeds)) if !sp.is_of(&speeds) => (
            None,
            Some("the commissioning's two-sensor references were taken against maps of other speeds, by an older rotortwin: commission the asset again".to_string()),
        ),
        (split, _) => (split, None),
    };
    Ok(ActiveCommissioning {
        file: Some(path.to_path_buf()),
        correction,
        machine,
        machine_key: machine_key(&a.machine.source_sha256, &overrides),
        split,
        split_unused,
    })
}

/// Attaches each asset's commissioning from the state directory, if any.
pub fn attach(s: &mut Settings) {
    for ai in 0..s.assets.len() {
        let path = path_of(s, &s.assets[ai].name);
        if !path.exists() {
            continue;
        }
        s.assets[ai].commissioning = match read(s, ai, &path) {
            Ok(a) => {
                tracing::info!(asset = %s.assets[ai].name, file = %path.display(), id = %a.correction.id, "twin commissioned");
                if let Some(why) = &a.split_unused {
                    tracing::warn!(asset = %s.assets[ai].name, file = %path.display(), %why, "the two-bearing fit learns its references from the first windows");
                }
                Commissioning::Active(Box::new(a))
            }
            Err(reason) => {
                tracing::warn!(asset = %s.assets[ai].name, file = %path.display(), %reason, "commissioning not used; the twin runs uncommissioned");
                Commissioning::Unusable { file: path, reason }
            }
        };
    }
}
