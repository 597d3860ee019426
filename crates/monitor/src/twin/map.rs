//! The sensitivity map: the model's features over a grid of (speed,
//! clearance, eccentricity), computed once and interpolated per window.
//! Values are interpolated in log (they span decades), frequencies and
//! amplitudes linearly.

use super::features::{features, Features, Lines, N};
use super::model::{sensor_accel, Params, Probe, RunSpec};
use crate::monitor::defects::from_contact;
use rayon::prelude::*;
use rotortwin_model::machine::MachineFile;
use rotortwin_model::model::Rotor;
use rotortwin_model::solve::SolveError;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSpec {
    pub speed_rpm: Vec<f64>,
    pub clearance_um: Vec<f64>,
    pub eccentricity_m: Vec<f64>,
    pub fs_hz: f64,
    pub samples: usize,
    pub settle_s: f64,
    pub oversample: usize,
    /// Run the fast integrator (true) or the reference.
    pub fast_integrator: bool,
    pub node: usize,
    pub pedestal: bool,
}

impl MapSpec {
    /// The default grid around the SZLH420's operating point.
    pub fn default_for(speed_rpm: f64, node: usize, pedestal: bool) -> Self {
        MapSpec {
            // Every 1.25 % over +-3.75 %: the mesh line and the support band move
            // by 10-15 % between 295 and 300 r/min (a resonance near the mesh
            // frequency), which a coarser grid does not interpolate.
            speed_rpm: (-3..=3).map(|k| speed_rpm * (1.0 + 0.0125 * k as f64)).collect(),
            // Every 2 um up to 20 um: below about 20 um the support band is
            // not a smooth function of clearance (it changes by a factor of 2
            // between 0 and 2 um, and again between 18 and 20 um), and the
            // roughness estimate below needs grid points at that scale to see
            // it. Every 5 um to 40 um, then every 10 um.
            clearance_um: vec![
                0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0,
                60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0,
            ],
            eccentricity_m: vec![0.0995, 0.1000, 0.1005, 0.1010, 0.1015],
            fs_hz: 2560.0,
            samples: 4096,
            settle_s: 0.6,
            oversample: 4,
            fast_integrator: true,
            node,
            pedestal,
        }
    }

    /// The smallest grid with this one's nominal speed and ranges: the
    /// nominal speed and the speed range's ends, by the clearance and
    /// eccentricity ranges' ends (12 model runs, against 805 for the
    /// default grid). For a replay that keeps only what the twin measured
    /// (the baseline's windows, in commissioning): the measured features
    /// come from the window's spectra and the machine file's lines at the
    /// nominal speed, never from the map (`AssetTwin::on_window`), so the
    /// map's other runs would be computed for nothing.
    pub fn for_measuring(&self) -> MapSpec {
        let ends = |v: &[f64]| match v.len() {
            0..=2 => v.to_vec(),
            n => vec![v[0], v[n - 1]],
        };
        let s = &self.speed_rpm;
        let speed_rpm = match s.len() {
            0..=3 => s.clone(),
            n => vec![s[0], self.nominal_rpm(), s[n - 1]],
        };
        MapSpec {
            speed_rpm,
            clearance_um: ends(&self.clearance_um),
            eccentricity_m: ends(&self.eccentricity_m),
            ..self.clone()
        }
    }

    /// The speed the grid is centred on: the asset's nominal speed [r/min].
    pub fn nominal_rpm(&self) -> f64 {
        self.speed_rpm[self.speed_rpm.len() / 2]
    }

    /// The number of grid points.
    pub fn points(&self) -> usize {
        self.speed_rpm.len() * self.clearance_um.len() * self.eccentricity_m.len()
    }

    /// The clearance of grid node `ic` [m] (the spec, stored in the cache,
    /// keeps the machine file's micrometres).
    fn clearance_m(&self, ic: usize) -> f64 {
        self.clearance_um[ic] * 1e-6
    }

    fn point(&self, i: usize) -> (f64, Params) {
        let ne = self.eccentricity_m.len();
        let nc = self.clearance_um.len();
        let (is, rest) = (i / (nc * ne), i % (nc * ne));
        let (ic, ie) = (rest / ne, rest % ne);
        (
            self.speed_rpm[is],
            Params {
                clearance_m: self.clearance_m(ic),
                eccentricity_m: self.eccentricity_m[ie],
            },
        )
    }
}

/// Lines of a speed for the bearing at `node`.
pub fn lines_at(f: &MachineFile, node: usize, speed_rpm: f64) -> Lines {
    let rotor = Rotor::from_machine(f);
    let shaft_hz = speed_rpm / 60.0;
    let b = rotor
        .bearing_at_or_first(node)
        .map(|b| from_contact(&b.contact, shaft_hz));
    Lines {
        mesh_hz: f.gear.gear_teeth as f64 * shaft_hz,
        vc_hz: b.map(|d| d.bpfo_hz).unwrap_or(0.0),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MapFile")]
pub struct SensitivityMap {
    pub spec: MapSpec,
    /// SHA-256 of the machine file and the spec: the cache key.
    pub key: String,
    /// Features at each grid point (speed-major, then clearance, then eccentricity).
    pub points: Vec<Features>,
    /// The map's own interpolation error at each grid point, per feature
    /// (log units): see [`roughness`]. Derived from the points whenever a
    /// map is made or read, so it is not stored.
    #[serde(skip_serializing)]
    pub roughness: Vec<[f64; N]>,
}

/// A map as stored in the cache. Reading one checks that its grid is usable
/// and that it has a point for every grid node, so a damaged cache file is
/// refused (and recomputed) instead of indexing out of range later.
#[derive(Deserialize)]
struct MapFile {
    spec: MapSpec,
    key: String,
    points: Vec<Features>,
}

/// Why a stored map is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MapFileError {
    #[error("map grid {0} is empty, not finite or not ascending")]
    Grid(&'static str),
    #[error("map has {points} points for a grid of {grid}")]
    Points { points: usize, grid: usize },
}

impl TryFrom<MapFile> for SensitivityMap {
    type Error = MapFileError;

    fn try_from(f: MapFile) -> Result<Self, MapFileError> {
        let s = &f.spec;
        for (name, g) in [
            ("speed_rpm", &s.speed_rpm),
            ("clearance_um", &s.clearance_um),
            ("eccentricity_m", &s.eccentricity_m),
        ] {
            if g.is_empty() || g.iter().any(|v| !v.is_finite()) || g.windows(2).any(|w| w[1] <= w[0]) {
                return Err(MapFileError::Grid(name));
            }
        }
        if f.points.len() != s.points() {
            return Err(MapFileError::Points {
                points: f.points.len(),
                grid: s.points(),
            });
        }
        Ok(SensitivityMap::assemble(f.key, f.spec, f.points))
    }
}

/// How far each feature departs from a smooth function of the parameters
/// around each grid point, in log units: the leave-one-out residual of a
/// node (its value against the linear interpolation of its two neighbours,
/// along speed and along clearance), as an RMS over the node and its
/// neighbours in both axes.
///
/// Where a feature is smooth this is its curvature over two grid steps,
/// which bounds the linear interpolation's error between nodes. Where it is
/// rough (the support band below 20 um, every feature in the resonant region
/// above 60 um), the values between nodes are as uncertain as the scatter
/// between them, and the residual measures that scatter: for independent
/// scatter of variance s^2 its variance is 1.5 s^2, and a value interpolated
/// between two nodes is off by about the same. The fit and the conformance
/// checks take it as part of the model's spread, so they do not trust an
/// interpolated value the model itself does not support.
pub fn roughness(spec: &MapSpec, points: &[Features]) -> Vec<[f64; N]> {
    let (ns, nc, ne) = (
        spec.speed_rpm.len(),
        spec.clearance_um.len(),
        spec.eccentricity_m.len(),
    );
    let idx = |a: usize, b: usize, c: usize| a * nc * ne + b * ne + c;
    let lv = |i: usize, k: usize| points[i].values[k].max(1e-12).ln();
    // Squared leave-one-out residual at each node, summed over the two axes.
    let mut r2 = vec![[0.0; N]; points.len()];
    for a in 0..ns {
        for b in 0..nc {
            for c in 0..ne {
                for k in 0..N {
                    let along_s = loo(&spec.speed_rpm, a, &|i| lv(idx(i, b, c), k));
                    let along_c = loo(&spec.clearance_um, b, &|i| lv(idx(a, i, c), k));
                    r2[idx(a, b, c)][k] = along_s + along_c;
                }
            }
        }
    }
    let mut out = vec![[0.0; N]; points.len()];
    for a in 0..ns {
        for b in 0..nc {
            for c in 0..ne {
                let mut acc = [0.0; N];
                let mut n = 0.0;
                for da in a.saturating_sub(1)..=(a + 1).min(ns - 1) {
                    for db in b.saturating_sub(1)..=(b + 1).min(nc - 1) {
                        for k in 0..N {
                            acc[k] += r2[idx(da, db, c)][k];
                        }
                        n += 1.0;
                    }
                }
                for k in 0..N {
                    out[idx(a, b, c)][k] = (acc[k] / n).sqrt();
                }
            }
        }
    }
    out
}

/// Bracketing indices and weight of `v` on an ascending grid (clamped).
pub(crate) fn bracket(g: &[f64], v: f64) -> (usize, usize, f64) {
    if g.len() == 1 || v <= g[0] {
        return (0, 0, 0.0);
    }
    let last = g.len() - 1;
    if v >= g[last] {
        return (last, last, 0.0);
    }
    let i = g.partition_point(|x| *x <= v).saturating_sub(1).min(last - 1);
    (i, i + 1, (v - g[i]) / (g[i + 1] - g[i]))
}

/// The squared leave-one-out residual of node `at` of grid `g` (values
/// `f(i)`, log) against its neighbours' linear interpolation (0 at an end).
pub(crate) fn loo(g: &[f64], at: usize, f: &dyn Fn(usize) -> f64) -> f64 {
    if at == 0 || at + 1 >= g.len() {
        return 0.0;
    }
    let (x0, x1, x2) = (g[at - 1], g[at], g[at + 1]);
    let interp = (f(at - 1) * (x2 - x1) + f(at + 1) * (x1 - x0)) / (x2 - x0);
    (f(at) - interp).powi(2)
}

/// The features of a run of two windows (`n` samples each, the second
/// starting `hop` samples after the first: `n` for consecutive windows):
/// the mean of their logs, and their difference as the model's own
/// window-to-window spread.
pub(crate) fn two_windows(
    x: &[f64],
    y: &[f64],
    (n, hop): (usize, usize),
    fs_hz: f64,
    lines: Lines,
) -> Features {
    let a = features(&x[..n], &y[..n], fs_hz, lines);
    let b = features(&x[hop..hop + n], &y[hop..hop + n], fs_hz, lines);
    let mut m = a;
    for k in 0..N {
        let (la, lb) = (a.values[k].max(1e-12).ln(), b.values[k].max(1e-12).ln());
        m.values[k] = ((la + lb) / 2.0).exp();
        m.spread[k] = (la - lb).abs() / std::f64::consts::SQRT_2;
    }
    m
}

/// The cache key of a map.
pub fn key(machine_sha256: &str, spec: &MapSpec) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    h.update(machine_sha256.as_bytes());
    h.update(serde_json::to_vec(spec).unwrap_or_default());
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    // Bumped whenever the sensor model or the features change, so a cache
    // made by other code is never reused.
    h.update(b"rotortwin-map-format-3");
    h.update(rotortwin_model::MODEL_REVISION.to_le_bytes());
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

impl SensitivityMap {
    /// Runs the model at every grid point (in parallel). `progress` is
    /// called once a point is done.
    pub fn compute(
        f: &MachineFile,
        machine_sha256: &str,
        spec: MapSpec,
        progress: &(dyn Fn() + Sync),
    ) -> Result<Self, SolveError> {
        let run = RunSpec {
            fs_hz: spec.fs_hz,
            // Two consecutive windows: their difference is the model's own
            // window-to-window variability.
            samples: 2 * spec.samples,
            settle_s: spec.settle_s,
            oversample: spec.oversample,
            fast_integrator: spec.fast_integrator,
        };
        let probe = Probe {
            node: spec.node,
            pedestal: spec.pedestal,
        };
        let points = (0..spec.points())
            .into_par_iter()
            .map(|i| {
                let (speed, p) = spec.point(i);
                let (x, y) = sensor_accel(f, p, speed, probe, &run)?;
                progress();
                let lines = lines_at(f, spec.node, speed);
                Ok(two_windows(
                    &x,
                    &y,
                    (spec.samples, spec.samples),
                    spec.fs_hz,
                    lines,
                ))
            })
            .collect::<Result<Vec<_>, SolveError>>()?;
        Ok(SensitivityMap::assemble(key(machine_sha256, &spec), spec, points))
    }

    /// A map from its grid and points (which must match).
    pub(crate) fn assemble(key: String, spec: MapSpec, points: Vec<Features>) -> Self {
        SensitivityMap {
            roughness: roughness(&spec, &points),
            key,
            spec,
            points,
        }
    }

    /// The grid's parameter range: ((c_min, c_max) [m], (e_min, e_max) [m]).
    pub fn range(&self) -> ((f64, f64), (f64, f64)) {
        let s = &self.spec;
        let e = &s.eccentricity_m;
        (
            (s.clearance_m(0), s.clearance_m(s.clearance_um.len() - 1)),
            (e[0], e[e.len() - 1]),
        )
    }

    /// The grid points of the cell that holds a speed and parameter point,
    /// with their trilinear weights: up to eight (index into `points`,
    /// weight > 0), one at a node.
    fn corners(&self, speed_rpm: f64, p: Params) -> ([(usize, f64); 8], usize) {
        let s = &self.spec;
        let (s0, s1, ws) = bracket(&s.speed_rpm, speed_rpm);
        // The grid stays in the spec's um and the parameter is converted to
        // it, not the reverse: the fit's nodes fall on the map's, and
        // whether a neighbour gets a (tiny) weight, and with it its
        // roughness in `predict`, depends on the conversion's last bit.
        let (c0, c1, wc) = bracket(&s.clearance_um, p.clearance_m * 1e6);
        let (e0, e1, we) = bracket(&s.eccentricity_m, p.eccentricity_m);
        let (nc, ne) = (s.clearance_um.len(), s.eccentricity_m.len());
        let mut out = [(0, 0.0); 8];
        let mut n = 0;
        for (a, wa) in [(s0, 1.0 - ws), (s1, ws)] {
            for (b, wb) in [(c0, 1.0 - wc), (c1, wc)] {
                for (c, wcc) in [(e0, 1.0 - we), (e1, we)] {
                    let w = wa * wb * wcc;
                    if w > 0.0 {
                        out[n] = (a * nc * ne + b * ne + c, w);
                        n += 1;
                    }
                }
            }
        }
        (out, n)
    }

    /// The grid points whose cell holds a speed and parameter point (up to
    /// eight; one at a node).
    pub fn bracketing(&self, speed_rpm: f64, p: Params) -> Vec<&Features> {
        let (corners, n) = self.corners(speed_rpm, p);
        corners[..n].iter().map(|&(i, _)| &self.points[i]).collect()
    }

    /// Predicted features at a speed and parameter point: values trilinear
    /// in log, frequencies and amplitudes linear. The spread is the model's
    /// own window-to-window spread (interpolated) with the map's roughness
    /// added: the largest of the cell's nodes, as the interpolation's
    /// uncertainty.
    pub fn predict(&self, speed_rpm: f64, p: Params) -> Features {
        let mut logv = [0.0; N];
        let mut var = [0.0f64; N];
        let mut out = Features::default();
        let (corners, n) = self.corners(speed_rpm, p);
        for &(i, w) in &corners[..n] {
            let (f, r) = (&self.points[i], &self.roughness[i]);
            for k in 0..N {
                logv[k] += w * f.values[k].max(1e-12).ln();
                out.spread[k] += w * f.spread[k];
                var[k] = var[k].max(r[k] * r[k]);
            }
            for d in 0..2 {
                out.mesh_hz[d] += w * f.mesh_hz[d];
                out.mode_hz[d] += w * f.mode_hz[d];
            }
        }
        for k in 0..N {
            out.values[k] = logv[k].exp();
            out.spread[k] = (out.spread[k].powi(2) + var[k]).sqrt();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::features::Feature;
    use super::*;

    /// A 600 Hz line of amplitude 1 over the first window and 3 after it:
    /// with the second window half a window on, it holds half of each, so
    /// its line reads (1 + 3) / 2 = 2 (the Hann window weighs its halves
    /// alike), the node's value sqrt(1 x 2) and its spread ln 2 / sqrt 2.
    /// Consecutive windows would read 3 for the second.
    #[test]
    fn a_second_window_a_hop_on_should_start_a_hop_after_the_first() {
        let (fs, n) = (2560.0, 4096);
        let lines = Lines {
            mesh_hz: 600.0,
            vc_hz: 40.0,
        };
        let tone = |len: usize| -> Vec<f64> {
            (0..len)
                .map(|i| {
                    let a = if i < n { 1.0 } else { 3.0 };
                    a * (2.0 * std::f64::consts::PI * 600.0 * i as f64 / fs).sin()
                })
                .collect()
        };
        let x = tone(n + n / 2);
        let half = two_windows(&x, &x, (n, n / 2), fs, lines);
        let mesh = half.value(Feature::MeshX);
        assert!((mesh - 2f64.sqrt()).abs() < 0.02 * 2f64.sqrt(), "{mesh}");
        let spread = half.spread_of(Feature::MeshX);
        assert!((spread - 2f64.ln() / 2f64.sqrt()).abs() < 0.03, "{spread}");
        let x = tone(2 * n);
        let consecutive = two_windows(&x, &x, (n, n), fs, lines).value(Feature::MeshX);
        assert!(
            (consecutive - 3f64.sqrt()).abs() < 0.02 * 3f64.sqrt(),
            "{consecutive}"
        );
    }

    #[test]
    fn the_measuring_grid_should_keep_the_nominal_speed_and_the_ranges_in_twelve_points() {
        let full = MapSpec::default_for(300.0, 2, true);
        let m = full.for_measuring();
        assert_eq!(m.points(), 12);
        assert_eq!(full.points(), 805);
        assert_eq!(m.nominal_rpm(), full.nominal_rpm());
        let ends = |v: &[f64]| (v[0], v[v.len() - 1]);
        assert_eq!(ends(&m.speed_rpm), ends(&full.speed_rpm));
        assert_eq!(ends(&m.clearance_um), ends(&full.clearance_um));
        assert_eq!(ends(&m.eccentricity_m), ends(&full.eccentricity_m));
        // Everything else, the sensor and the runs, is the full map's.
        let same = MapSpec {
            speed_rpm: full.speed_rpm.clone(),
            clearance_um: full.clearance_um.clone(),
            eccentricity_m: full.eccentricity_m.clone(),
            ..m.clone()
        };
        assert_eq!(same, full);
        // A grid already that small is kept.
        assert_eq!(m.for_measuring(), m);
    }

    /// A small map whose x mesh line is exp(a speed + b clearance) (smooth,
    /// linear in log) and whose y mesh line alternates between two values
    /// along clearance (rough).
    fn small_map() -> SensitivityMap {
        let mut spec = MapSpec::default_for(300.0, 2, true);
        spec.speed_rpm = vec![295.0, 300.0, 305.0];
        spec.clearance_um = vec![0.0, 10.0, 20.0, 30.0];
        spec.eccentricity_m = vec![0.1, 0.101];
        let points = (0..spec.points())
            .map(|i| {
                let (speed, p) = spec.point(i);
                let mut values = [1e-3; N];
                values[Feature::MeshX.index()] = (0.01 * speed + 0.05 * p.clearance_m * 1e6).exp() * 1e-3;
                let ic = (p.clearance_m * 1e6 / 10.0).round() as usize;
                values[Feature::MeshY.index()] = if ic.is_multiple_of(2) { 1e-3 } else { 2e-3 };
                Features {
                    values,
                    ..Default::default()
                }
            })
            .collect();
        SensitivityMap::assemble("k".into(), spec, points)
    }

    #[test]
    fn roughness_should_be_zero_for_a_feature_linear_in_log_and_the_scatter_for_an_alternating_one() {
        let m = small_map();
        let p = Params {
            clearance_m: 15e-6,
            eccentricity_m: 0.1,
        };
        let f = m.predict(300.0, p);
        // Linear in log: interpolation is exact, no roughness.
        let exact = (0.01 * 300.0 + 0.05 * 15.0f64).exp() * 1e-3;
        assert!((f.value(Feature::MeshX) / exact - 1.0).abs() < 1e-9);
        assert!(
            f.spread_of(Feature::MeshX) < 1e-9,
            "{}",
            f.spread_of(Feature::MeshX)
        );
        // Alternating by ln 2 along clearance: each interior node is ln 2 off
        // its neighbours' interpolation, so the spread is of that order.
        let rough = f.spread_of(Feature::MeshY);
        assert!(rough > 0.3 && rough < 0.7, "{rough}");
    }

    #[test]
    fn a_map_read_back_from_its_cache_should_predict_as_the_map_written() {
        let m = small_map();
        let bytes = serde_json::to_vec(&m).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(!text.contains("roughness"), "the derived roughness is not stored");
        let back: SensitivityMap = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(
            (&back.spec, &back.key, back.points.len()),
            (&m.spec, &m.key, m.points.len())
        );
        // JSON keeps floats to the last bit or so; predictions, spread and
        // all, agree to far better than any tolerance downstream.
        for (speed, c) in [(297.0, 5e-6), (300.0, 15e-6), (304.0, 27e-6)] {
            let p = Params {
                clearance_m: c,
                eccentricity_m: 0.1004,
            };
            let (a, b) = (m.predict(speed, p), back.predict(speed, p));
            for k in 0..N {
                assert!((a.values[k] / b.values[k] - 1.0).abs() < 1e-12);
                assert!((a.spread[k] - b.spread[k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_damaged_cache_file_should_be_refused_not_indexed() {
        let m = small_map();
        let mut v = serde_json::to_value(&m).unwrap();
        v["points"].as_array_mut().unwrap().pop();
        let e = serde_json::from_value::<SensitivityMap>(v).unwrap_err();
        assert!(e.to_string().contains("points for a grid of"), "{e}");
        let mut v = serde_json::to_value(&m).unwrap();
        v["spec"]["clearance_um"] = serde_json::json!([0.0, 20.0, 10.0, 30.0]);
        assert!(serde_json::from_value::<SensitivityMap>(v).is_err());
    }
}
