//! Start-up of the twins: each asset's sensitivity map, loaded from the
//! cache in the state directory (keyed by the SHA-256 of the machine file
//! and the map's grid) or computed with a progress bar and cached.

use super::config::Settings;
use rotortwin_model::machine::MachineFile;
use rotortwin_monitor::monitor::mounting::Location;
use rotortwin_monitor::twin::map::{key, MapSpec, SensitivityMap};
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
    let a = &s.assets[ai];
    let k = key(machine_sha256, &spec);
    let path = cache_path(&s.cache_dir, &k);
    if let Ok(bytes) = std::fs::read(&path) {
        match serde_json::from_slice::<SensitivityMap>(&bytes) {
            Ok(m) if m.key == k => {
                tracing::info!(asset = %a.name, file = %path.display(), "twin map from cache");
                return Ok(Arc::new(m));
            }
            Ok(_) => tracing::warn!(file = %path.display(), "stale twin map cache (other key); recomputing"),
            Err(e) => {
                tracing::warn!(error = %e, file = %path.display(), "unreadable twin map cache; recomputing")
            }
        }
    }
    let n = spec.points();
    tracing::info!(asset = %a.name, points = n, "computing the twin's sensitivity map (cached afterwards)");
    progress.start(&format!("twin map for {}", a.name), n as u64);
    let tick = || progress.tick();
    let m = SensitivityMap::compute(machine, machine_sha256, spec, &tick);
    progress.finish();
    let m = m.map_err(|source| super::DaemonError::Map {
        asset: a.name.clone(),
        source,
    })?;
    let written = serde_json::to_vec(&m)
        .map_err(std::io::Error::other)
        .and_then(|b| super::state::write_atomic(&path, &b));
    if let Err(e) = written {
        tracing::warn!(error = %e, file = %path.display(), "cannot cache the twin map");
    }
    Ok(Arc::new(m))
}
