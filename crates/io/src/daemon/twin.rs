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
        &s.assets[ai].name,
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
        &s.assets[ai].name,
        (&path, &k, n, "two-bearing map"),
        |m: &SplitMap| &m.key,
        progress,
        |tick| SplitMap::compute(machine, machine_sha256, spec, tick),
    )
}

/// A map from its cache file when that holds the key, else computed (with
/// `points` ticks of progress) and cached.
///
/// Several processes may want the same map at once (the daemon and a
/// `commission`, or the test binaries of a run, which share one cache): a
/// lock file per content key (`<file>.lock`, an advisory lock of the whole
/// file) lets one compute while the others wait, then read what it wrote.
/// A lock that cannot be had (a read-only cache folder) is logged and the
/// map computed without it: the write is atomic under a unique temporary
/// name, so the worst case is the work done twice.
fn cached<T: serde::Serialize + serde::de::DeserializeOwned>(
    asset: &str,
    (path, k, points, what): (&Path, &str, usize, &str),
    key_of: fn(&T) -> &String,
    progress: &dyn Progress,
    compute: impl FnOnce(&(dyn Fn() + Sync)) -> Result<T, rotortwin_model::solve::SolveError>,
) -> Result<Arc<T>, super::DaemonError> {
    if let Some(m) = from_cache(path, k, key_of, what, false) {
        tracing::info!(asset = %asset, file = %path.display(), "{what} from cache");
        return Ok(Arc::new(m));
    }
    let _lock = lock_for(path, what);
    if let Some(m) = from_cache(path, k, key_of, what, true) {
        tracing::info!(asset = %asset, file = %path.display(), "{what} from cache (computed by another process)");
        return Ok(Arc::new(m));
    }
    tracing::info!(asset = %asset, points, "computing the twin's {what} (cached afterwards)");
    progress.start(&format!("{what} for {asset}"), points as u64);
    let tick = || progress.tick();
    let m = compute(&tick);
    progress.finish();
    let m = m.map_err(|source| super::DaemonError::Map {
        asset: asset.to_string(),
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

/// The cached map at `path` if it holds key `k` (`quiet`: a missing file
/// is not worth a line; a stale or damaged one is always logged).
fn from_cache<T: serde::de::DeserializeOwned>(
    path: &Path,
    k: &str,
    key_of: fn(&T) -> &String,
    what: &str,
    quiet: bool,
) -> Option<T> {
    let bytes = std::fs::read(path).ok()?;
    match serde_json::from_slice::<T>(&bytes) {
        Ok(m) if key_of(&m) == k => Some(m),
        Ok(_) if !quiet => {
            tracing::warn!(file = %path.display(), "stale {what} cache (other key); recomputing");
            None
        }
        Err(e) if !quiet => {
            tracing::warn!(error = %e, file = %path.display(), "unreadable {what} cache; recomputing");
            None
        }
        _ => None,
    }
}

/// The exclusive lock of a cache file's computation, held until dropped
/// (None, logged, when the lock file cannot be opened or locked).
fn lock_for(path: &Path, what: &str) -> Option<std::fs::File> {
    let mut name = path.file_name()?.to_os_string();
    name.push(".lock");
    let lock_path = path.with_file_name(name);
    let locked = lock_path
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|_| {
            std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .write(true)
                .open(&lock_path)
        })
        .and_then(|f| {
            if f.try_lock().is_err() {
                tracing::info!(file = %lock_path.display(), "another process is computing the {what}; waiting for it");
                f.lock()?;
            }
            Ok(f)
        });
    match locked {
        Ok(f) => Some(f),
        Err(e) => {
            tracing::warn!(error = %e, file = %lock_path.display(), "cannot lock the {what} cache; computing without the lock");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize, serde::Deserialize)]
    struct Doc {
        key: String,
        value: u32,
    }

    fn key_of(d: &Doc) -> &String {
        &d.key
    }

    /// Another process's computation, held by its lock: a second caller
    /// waits for it and reads what it wrote, computing nothing.
    #[test]
    fn a_map_being_computed_elsewhere_should_be_waited_for_and_read_not_computed_again() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cache/map-1.json");
        let held = lock_for(&path, "test map").expect("the lock");
        let computed = std::sync::atomic::AtomicBool::new(false);
        let got = std::thread::scope(|sc| {
            let waiter = sc.spawn(|| {
                cached("mill-1", (&path, "k1", 1, "test map"), key_of, &Quiet, |_| {
                    computed.store(true, std::sync::atomic::Ordering::SeqCst);
                    Ok(Doc {
                        key: "k1".into(),
                        value: 2,
                    })
                })
                .unwrap()
            });
            std::thread::sleep(std::time::Duration::from_millis(300));
            assert!(!waiter.is_finished(), "the second caller waits for the lock");
            let doc = serde_json::to_vec(&Doc {
                key: "k1".into(),
                value: 1,
            })
            .unwrap();
            crate::daemon::state::write_atomic(&path, &doc).unwrap();
            drop(held);
            waiter.join().unwrap()
        });
        assert_eq!(got.value, 1, "read the other's map");
        assert!(!computed.load(std::sync::atomic::Ordering::SeqCst));
    }

    /// A cache of another key (a changed machine file) is computed again,
    /// under the lock, and replaced.
    #[test]
    fn a_stale_cache_should_be_computed_again_and_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map-2.json");
        let doc = serde_json::to_vec(&Doc {
            key: "old".into(),
            value: 1,
        })
        .unwrap();
        crate::daemon::state::write_atomic(&path, &doc).unwrap();
        let got = cached("mill-1", (&path, "new", 1, "test map"), key_of, &Quiet, |_| {
            Ok(Doc {
                key: "new".into(),
                value: 3,
            })
        })
        .unwrap();
        assert_eq!(got.value, 3);
        let back: Doc = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!((back.key.as_str(), back.value), ("new", 3));
    }
}
