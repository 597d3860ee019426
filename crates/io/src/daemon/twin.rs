//! Start-up of the twins: each asset's sensitivity map (and its two-bearing
//! map, with a sensor at each bearing), loaded from the cache in the state
//! directory (keyed by the SHA-256 of the machine file and the map's grid)
//! or computed with a progress bar and cached.

use super::config::Settings;
use rotortwin_model::machine::MachineFile;
use rotortwin_monitor::monitor::mounting::Location;
use rotortwin_monitor::twin::map::{key, MapSpec, SensitivityMap};
use rotortwin_monitor::twin::split::{self, map::SplitMap, map::SplitSpec};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The map spec of an asset's twin (None: no twin for this asset).
pub fn spec_for(s: &Settings, asset: usize) -> Option<MapSpec> {
    let a = &s.assets[asset];
    let si = a.twin_sensor?;
    if !a.twin.enabled {
        return None;
    }
    let sn = &a.sensors[si];
    let mut spec = MapSpec::default_for(a.fixed_rpm, sn.node, sn.location == Location::Pedestal);
    spec.samples = a.pipeline.window_samples;
    spec.fs_hz = a.twin.sample_rate_hz;
    Some(spec)
}

pub fn cache_path(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("map-{}.json", &key[..16]))
}

/// Where a long computation (the maps' model runs) reports its progress.
pub use rotortwin_model::progress::{Progress, Quiet};

/// Loads or computes every asset's map (of the machine file its twin runs:
/// the calibrated one when commissioned).
pub fn maps(
    s: &Settings,
    progress: &dyn Progress,
) -> Result<Vec<Option<Arc<SensitivityMap>>>, super::DaemonError> {
    (0..s.assets.len())
        .map(|ai| match spec_for(s, ai) {
            None => Ok(None),
            Some(spec) => {
                let (machine, sha) = s.assets[ai].twin_machine();
                map_of(s, ai, machine, sha, spec, progress).map(Some)
            }
        })
        .collect()
}

/// The map of asset `ai` with `machine` (identified by `machine_sha256`
/// in the cache), from the cache or computed and cached.
pub fn map_of(
    s: &Settings,
    ai: usize,
    machine: &MachineFile,
    machine_sha256: &str,
    spec: MapSpec,
    progress: &dyn Progress,
) -> Result<Arc<SensitivityMap>, super::DaemonError> {
    let k = key(machine_sha256, &spec);
    let n = spec.points();
    let path = cache_path(&s.cache_dir, &k);
    cached(
        s,
        ai,
        (&path, &k, n, "twin map"),
        |m: &SensitivityMap| &m.key,
        progress,
        |tick| SensitivityMap::compute(machine, machine_sha256, spec, tick),
    )
}

/// The core with every asset's twin: the maps (and two-bearing maps) from
/// the cache or computed, progress reported to `progress`.
pub fn core_with_twins(
    s: &Settings,
    progress: &dyn Progress,
) -> Result<super::core::Core, super::DaemonError> {
    let maps = maps(s, progress)?;
    let splits = split_maps(s, progress)?;
    Ok(super::core::Core::with_twins(s, maps).with_splits(s, splits))
}

/// The two-sensor map spec of an asset (None: it has no sensor at each
/// bearing, or no twin).
pub fn split_spec_for(s: &Settings, ai: usize) -> Option<SplitSpec> {
    let a = &s.assets[ai];
    let [s1, s2] = a.split_sensors?;
    let one = spec_for(s, ai)?;
    let nodes = [a.sensors[s1].node, a.sensors[s2].node];
    let mut spec = SplitSpec::default_for(a.fixed_rpm, nodes, true);
    spec.samples = one.samples;
    spec.fs_hz = one.fs_hz;
    Some(spec)
}

/// An asset's two-sensor maps: its twin's machine file's, and each
/// commissioned pedestal hypothesis's, in the commissioning's order (None
/// for one whose machine file no longer builds).
#[derive(Debug, Clone)]
pub struct SplitMaps {
    pub base: Arc<SplitMap>,
    pub hypotheses: Vec<Option<Arc<SplitMap>>>,
}

/// Every asset's two-sensor maps (None without a sensor at each bearing),
/// of the machine files its twin runs.
pub fn split_maps(
    s: &Settings,
    progress: &dyn Progress,
) -> Result<Vec<Option<SplitMaps>>, super::DaemonError> {
    (0..s.assets.len())
        .map(|ai| match split_spec_for(s, ai) {
            None => Ok(None),
            Some(spec) => {
                let a = &s.assets[ai];
                let (machine, sha) = a.twin_machine();
                let base = split_map_of(s, ai, machine, sha, spec.clone(), progress)?;
                let commissioned = match &a.commissioning {
                    super::config::Commissioning::Active(c) => c.split.as_ref().map(|sc| sc.hypotheses.as_slice()),
                    _ => None,
                };
                let hypothesis_spec = split::hypothesis::map_spec(&spec);
                let mut hypotheses = Vec::new();
                for h in commissioned.unwrap_or_default() {
                    let file = match super::commission::calibrated(&a.machine.file, &h.overrides) {
                        Ok(f) => f,
                        Err(why) => {
                            tracing::warn!(asset = %a.name, hypothesis = %h.pedestal.label(), %why, "a pedestal hypothesis's machine file does not build; it is left out");
                            hypotheses.push(None);
                            continue;
                        }
                    };
                    let key = super::commission::machine_key(&a.machine.source_sha256, &h.overrides);
                    hypotheses.push(Some(split_map_of(s, ai, &file, &key, hypothesis_spec.clone(), progress)?));
                }
                Ok(Some(SplitMaps { base, hypotheses }))
            }
        })
        .collect()
}

/// The two-sensor map of asset `ai` with `machine`, cached as the map is.
pub fn split_map_of(
    s: &Settings,
    ai: usize,
    machine: &MachineFile,
    machine_sha256: &str,
    spec: SplitSpec,
    progress: &dyn Progress,
) -> Result<Arc<SplitMap>, super::DaemonError> {
    let k = split::map::key(machine_sha256, &spec);
    let n = spec.points();
    let path = s.cache_dir.join(format!("split-map-{}.json", &k[..16]));
    cached(
        s,
        ai,
        (&path, &k, n, "two-bearing map"),
        |m: &SplitMap| &m.key,
        progress,
        |tick| SplitMap::compute(machine, machine_sha256, spec, tick),
    )
}

/// A map from its cache file when that holds the key, else computed (with
/// `points` ticks of progress) and cached.
fn cached<T: serde::Serialize + serde::de::DeserializeOwned>(
    s: &Settings,
    ai: usize,
    (path, k, points, what): (&Path, &str, usize, &str),
    key_of: fn(&T) -> &String,
    progress: &dyn Progress,
    compute: impl FnOnce(&(dyn Fn() + Sync)) -> Result<T, rotortwin_model::solve::SolveError>,
) -> Result<Arc<T>, super::DaemonError> {
    let a = &s.assets[ai];
    if let Ok(bytes) = std::fs::read(path) {
        match serde_json::from_slice::<T>(&bytes) {
            Ok(m) if key_of(&m) == k => {
                tracing::info!(asset = %a.name, file = %path.display(), "{what} from cache");
                return Ok(Arc::new(m));
            }
            Ok(_) => tracing::warn!(file = %path.display(), "stale {what} cache (other key); recomputing"),
            Err(e) => {
                tracing::warn!(error = %e, file = %path.display(), "unreadable {what} cache; recomputing")
            }
        }
    }
    tracing::info!(asset = %a.name, points, "computing the twin's {what} (cached afterwards)");
    progress.start(&format!("{what} for {}", a.name), points as u64);
    let tick = || progress.tick();
    let m = compute(&tick);
    progress.finish();
    let m = m.map_err(|source| super::DaemonError::Map {
        asset: a.name.clone(),
        source,
    })?;
    let written = serde_json::to_vec(&m)
        .map_err(std::io::Error::other)
        .and_then(|b| super::state::write_atomic(path, &b));
    if let Err(e) = written {
        tracing::warn!(error = %e, file = %path.display(), "cannot cache the {what}");
    }
    Ok(Arc::new(m))
}
