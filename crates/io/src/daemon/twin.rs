//! Start-up of the twins: each asset's sensitivity map, loaded from the
//! cache in the state directory (keyed by the SHA-256 of the machine file
//! and the map's grid) or computed with a progress bar and cached.

use super::config::Settings;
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

/// Loads or computes every asset's map.
pub fn maps(
    s: &Settings,
    progress: &dyn Progress,
) -> Result<Vec<Option<Arc<SensitivityMap>>>, super::DaemonError> {
    let dir = s.cache_dir.clone();
    let mut out = Vec::new();
    for (ai, a) in s.assets.iter().enumerate() {
        let Some(spec) = spec_for(s, ai) else {
            out.push(None);
            continue;
        };
        let k = key(&a.machine.source_sha256, &spec);
        let path = cache_path(&dir, &k);
        if let Ok(bytes) = std::fs::read(&path) {
            match serde_json::from_slice::<SensitivityMap>(&bytes) {
                Ok(m) if m.key == k => {
                    tracing::info!(asset = %a.name, file = %path.display(), "twin map from cache");
                    out.push(Some(Arc::new(m)));
                    continue;
                }
                Ok(_) => {
                    tracing::warn!(file = %path.display(), "stale twin map cache (other key); recomputing")
                }
                Err(e) => {
                    tracing::warn!(error = %e, file = %path.display(), "unreadable twin map cache; recomputing")
                }
            }
        }
        let n = spec.points();
        tracing::info!(asset = %a.name, points = n, "computing the twin's sensitivity map (cached afterwards)");
        progress.start(&format!("twin map for {}", a.name), n as u64);
        let tick = || progress.tick();
        let m = SensitivityMap::compute(&a.machine.file, &a.machine.source_sha256, spec, &tick);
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
        out.push(Some(Arc::new(m)));
    }
    Ok(out)
}
