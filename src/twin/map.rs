//! The sensitivity map: the model's features over a grid of (speed,
//! clearance, eccentricity), computed once and interpolated per window.
//! Values are interpolated in log (they span decades), frequencies and
//! amplitudes linearly.

use super::features::{features, Features, Lines, N};
use super::model::{sensor_accel, Params, Probe, RunSpec};
use crate::machine::MachineFile;
use crate::model::Rotor;
use crate::monitor::defects::from_contact;
use crate::solve::SolveError;
use rayon::prelude::*;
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
    pub reduction_cutoff_hz: Option<f64>,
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
                60.0, 70.0, 80.0, 90.0, 100.0,
            ],
            eccentricity_m: vec![0.0995, 0.1000, 0.1005, 0.1010, 0.1015],
            fs_hz: 2560.0,
            samples: 4096,
            settle_s: 0.6,
            oversample: 4,
            reduction_cutoff_hz: Some(2000.0),
            node,
            pedestal,
        }
    }

    fn len(&self) -> usize {
        self.speed_rpm.len() * self.clearance_um.len() * self.eccentricity_m.len()
    }

    fn point(&self, i: usize) -> (f64, Params) {
        let ne = self.eccentricity_m.len();
        let nc = self.clearance_um.len();
        let (is, rest) = (i / (nc * ne), i % (nc * ne));
        let (ic, ie) = (rest / ne, rest % ne);
        (
            self.speed_rpm[is],
            Params {
                clearance_m: self.clearance_um[ic] * 1e-6,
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
        .bearings
        .iter()
        .find(|b| b.node.paper() == node)
        .or(rotor.bearings.first())
        .map(|b| from_contact(&b.contact, shaft_hz));
    Lines {
        mesh_hz: f.gear.gear_teeth as f64 * shaft_hz,
        vc_hz: b.map(|d| d.bpfo_hz).unwrap_or(0.0),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensitivityMap {
    pub spec: MapSpec,
    /// SHA-256 of the machine file and the spec: the cache key.
    pub key: String,
    /// Features at each grid point (speed-major, then clearance, then eccentricity).
    pub points: Vec<Features>,
    /// The map's own interpolation error at each grid point, per feature
    /// (log units): see [`roughness`].
    pub roughness: Vec<[f64; N]>,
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
    let loo = |g: &[f64], at: usize, f: &dyn Fn(usize) -> f64| -> f64 {
        if at == 0 || at + 1 >= g.len() {
            return 0.0;
        }
        let (x0, x1, x2) = (g[at - 1], g[at], g[at + 1]);
        let interp = (f(at - 1) * (x2 - x1) + f(at + 1) * (x1 - x0)) / (x2 - x0);
        (f(at) - interp).powi(2)
    };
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
            reduction_cutoff_hz: spec.reduction_cutoff_hz,
        };
        let probe = Probe {
            node: spec.node,
            pedestal: spec.pedestal,
        };
        let points = (0..spec.len())
            .into_par_iter()
            .map(|i| {
                let (speed, p) = spec.point(i);
                let (x, y) = sensor_accel(f, p, speed, probe, &run)?;
                progress();
                let lines = lines_at(f, spec.node, speed);
                let n = spec.samples;
                let a = features(&x[..n], &y[..n], spec.fs_hz, lines);
                let b = features(&x[n..2 * n], &y[n..2 * n], spec.fs_hz, lines);
                let mut m = a;
                for k in 0..N {
                    let (la, lb) = (a.values[k].max(1e-12).ln(), b.values[k].max(1e-12).ln());
                    m.values[k] = ((la + lb) / 2.0).exp();
                    m.spread[k] = (la - lb).abs() / std::f64::consts::SQRT_2;
                }
                for d in 0..2 {
                    m.amplitude[d] = (a.amplitude[d] + b.amplitude[d]) / 2.0;
                }
                Ok(m)
            })
            .collect::<Result<Vec<_>, SolveError>>()?;
        Ok(SensitivityMap {
            key: key(machine_sha256, &spec),
            roughness: roughness(&spec, &points),
            spec,
            points,
        })
    }

    /// Bracketing index and weight of `v` on an ascending grid (clamped).
    fn bracket(g: &[f64], v: f64) -> (usize, usize, f64) {
        if g.len() == 1 || v <= g[0] {
            return (0, 0, 0.0);
        }
        let last = g.len() - 1;
        if v >= g[last] {
            return (last, last, 0.0);
        }
        let i = g.partition_point(|x| *x <= v).saturating_sub(1).min(last - 1);
        let w = (v - g[i]) / (g[i + 1] - g[i]);
        (i, i + 1, w)
    }

    /// The grid's parameter range: ((c_min, c_max) [m], (e_min, e_max) [m]).
    pub fn range(&self) -> ((f64, f64), (f64, f64)) {
        let c = &self.spec.clearance_um;
        let e = &self.spec.eccentricity_m;
        ((c[0] * 1e-6, c[c.len() - 1] * 1e-6), (e[0], e[e.len() - 1]))
    }

    /// The grid points whose cell holds a speed and parameter point (up to
    /// eight; one at a node).
    pub fn bracketing(&self, speed_rpm: f64, p: Params) -> Vec<&Features> {
        let s = &self.spec;
        let (s0, s1, ws) = Self::bracket(&s.speed_rpm, speed_rpm);
        let (c0, c1, wc) = Self::bracket(&s.clearance_um, p.clearance_m * 1e6);
        let (e0, e1, we) = Self::bracket(&s.eccentricity_m, p.eccentricity_m);
        let (nc, ne) = (s.clearance_um.len(), s.eccentricity_m.len());
        let mut out = Vec::with_capacity(8);
        for (a, wa) in [(s0, 1.0 - ws), (s1, ws)] {
            for (b, wb) in [(c0, 1.0 - wc), (c1, wc)] {
                for (c, wcc) in [(e0, 1.0 - we), (e1, we)] {
                    if wa * wb * wcc > 0.0 {
                        out.push(&self.points[a * nc * ne + b * ne + c]);
                    }
                }
            }
        }
        out
    }

    /// Predicted features at a speed and parameter point (trilinear).
    pub fn predict(&self, speed_rpm: f64, p: Params) -> Features {
        let s = &self.spec;
        let (s0, s1, ws) = Self::bracket(&s.speed_rpm, speed_rpm);
        let (c0, c1, wc) = Self::bracket(&s.clearance_um, p.clearance_m * 1e6);
        let (e0, e1, we) = Self::bracket(&s.eccentricity_m, p.eccentricity_m);
        let (nc, ne) = (s.clearance_um.len(), s.eccentricity_m.len());
        let idx = |a: usize, b: usize, c: usize| a * nc * ne + b * ne + c;
        let mut logv = [0.0; N];
        let mut out = Features {
            values: [0.0; N],
            noise: [0.0; N],
            mesh_hz: [0.0; 2],
            mode_hz: [0.0; 2],
            amplitude: [0.0; 2],
            spread: [0.0; N],
        };
        for (a, wa) in [(s0, 1.0 - ws), (s1, ws)] {
            for (b, wb) in [(c0, 1.0 - wc), (c1, wc)] {
                for (c, wcc) in [(e0, 1.0 - we), (e1, we)] {
                    let w = wa * wb * wcc;
                    if w == 0.0 {
                        continue;
                    }
                    let f = &self.points[idx(a, b, c)];
                    for k in 0..N {
                        logv[k] += w * f.values[k].max(1e-12).ln();
                        out.spread[k] += w * f.spread[k];
                    }
                    for d in 0..2 {
                        out.mesh_hz[d] += w * f.mesh_hz[d];
                        out.mode_hz[d] += w * f.mode_hz[d];
                        out.amplitude[d] += w * f.amplitude[d];
                    }
                }
            }
        }
        // Interpolation uncertainty: the map's roughness around the
        // bracketing nodes (largest of them), added to the model's own
        // window-to-window spread.
        let mut var = [0.0f64; N];
        for (a, wa) in [(s0, 1.0 - ws), (s1, ws)] {
            for (b, wb) in [(c0, 1.0 - wc), (c1, wc)] {
                for (c, wcc) in [(e0, 1.0 - we), (e1, we)] {
                    if wa * wb * wcc == 0.0 {
                        continue;
                    }
                    let r = &self.roughness[idx(a, b, c)];
                    for k in 0..N {
                        var[k] = var[k].max(r[k] * r[k]);
                    }
                }
            }
        }
        for k in 0..N {
            out.values[k] = logv[k].exp();
            out.spread[k] = (out.spread[k].powi(2) + var[k]).sqrt();
        }
        out
    }
}
