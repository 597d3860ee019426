//! The two-sensor map: the model's features at a housing sensor on each
//! bearing over a grid of (speed, clearance of bearing 1, clearance of
//! bearing 2, eccentricity). One model run gives both sensors, as on the
//! machine. Values are interpolated in log, as in the one-sensor map.

use crate::twin::features::{Features, N};
pub(crate) use crate::twin::map::bracket;
use crate::twin::map::{lines_at, loo, two_windows};
use crate::twin::model::{sensor_accels_of, Probe, RunSpec};
use rayon::prelude::*;
use rotortwin_model::machine::MachineFile;
use rotortwin_model::solve::SolveError;
use serde::{Deserialize, Serialize};

/// The parameters of the two-bearing twin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitParams {
    /// Radial clearance of bearing 1 and bearing 2 (the machine file's
    /// order) [m].
    pub clearance_m: [f64; 2],
    /// Roller eccentricity [m].
    pub eccentricity_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitSpec {
    pub speed_rpm: Vec<f64>,
    /// The grid of each bearing's clearance [um].
    pub clearance_um: Vec<f64>,
    pub eccentricity_m: Vec<f64>,
    pub fs_hz: f64,
    pub samples: usize,
    pub settle_s: f64,
    pub oversample: usize,
    pub fast_integrator: bool,
    /// The paper's nodes of the two sensors: bearing 1's, then bearing 2's.
    pub nodes: [usize; 2],
    pub pedestal: bool,
}

impl SplitSpec {
    /// The default grid: 5 speeds over the one-sensor map's range (+-3.75 %
    /// in steps of 1.875 %, where the one-sensor map has 7 in steps of
    /// 1.25 %), its 5 eccentricities, and 14 clearances a bearing (every
    /// 5 um to 20 um, then every 10 um to 100 um, and 120 um): 5 x 14 x 14
    /// x 5 = 4 900 runs, the cost of two sensors' coupling (the one-sensor
    /// map's 2 um steps below 20 um would be 23 x 23). Five speeds, not
    /// seven: every pedestal hypothesis has a map of this grid too
    /// ([`super::hypothesis::map_spec`]), and three maps of 4 900 runs keep
    /// a two-sensor commissioning within 5 minutes on 2 cores, where three
    /// of 6 860 would not (docs/performance.md). Steps of 15 um above 40 um let a bearing-1 wear
    /// that stopped at 75 um run on to 90 um: the interpolation there was
    /// too coarse to hold it.
    ///
    /// Each run settles 0.3 s and records two windows half a window apart:
    /// 2.7 s of model time against the one-sensor map's 3.8 s (0.6 s and
    /// two disjoint windows). On 200 nodes of this grid
    /// (`docs/twin.md`, "The two-sensor map's runs") that moved the nodes'
    /// features by a median of 1e-4 and at most 0.034 in log against the
    /// longer runs, inside the 0.05 model floor the fit adds to every
    /// feature; at 0.2 s the settling's transient starts to show in the
    /// windows' spread.
    pub fn default_for(speed_rpm: f64, nodes: [usize; 2], pedestal: bool) -> Self {
        SplitSpec {
            speed_rpm: (-2..=2).map(|k| speed_rpm * (1.0 + 0.01875 * k as f64)).collect(),
            clearance_um: vec![
                0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 120.0,
            ],
            eccentricity_m: vec![0.0995, 0.1000, 0.1005, 0.1010, 0.1015],
            fs_hz: 2560.0,
            samples: 4096,
            settle_s: 0.3,
            oversample: 4,
            fast_integrator: true,
            nodes,
            pedestal,
        }
    }

    pub fn nominal_rpm(&self) -> f64 {
        self.speed_rpm[self.speed_rpm.len() / 2]
    }

    /// Samples from the first window's start to the second's (each node's
    /// run records two windows: their mean is the node's value, their
    /// difference its window-to-window spread): half a window, so they
    /// overlap by half, as the pipeline's consecutive windows do by default
    /// (`overlap = 0.5`).
    pub fn hop(&self) -> usize {
        self.samples.div_ceil(2)
    }

    pub fn points(&self) -> usize {
        let nc = self.clearance_um.len();
        self.speed_rpm.len() * nc * nc * self.eccentricity_m.len()
    }

    /// The flat index of grid node (speed, c1, c2, e).
    pub fn index(&self, s: usize, c1: usize, c2: usize, e: usize) -> usize {
        let (nc, ne) = (self.clearance_um.len(), self.eccentricity_m.len());
        ((s * nc + c1) * nc + c2) * ne + e
    }

    fn point(&self, i: usize) -> (f64, SplitParams) {
        let (nc, ne) = (self.clearance_um.len(), self.eccentricity_m.len());
        let (rest, ie) = (i / ne, i % ne);
        let (rest, i2) = (rest / nc, rest % nc);
        let (is, i1) = (rest / nc, rest % nc);
        (
            self.speed_rpm[is],
            SplitParams {
                clearance_m: [self.clearance_um[i1] * 1e-6, self.clearance_um[i2] * 1e-6],
                eccentricity_m: self.eccentricity_m[ie],
            },
        )
    }

    fn is_valid(&self) -> bool {
        [&self.speed_rpm, &self.clearance_um, &self.eccentricity_m]
            .iter()
            .all(|g| !g.is_empty() && g.iter().all(|v| v.is_finite()) && g.windows(2).all(|w| w[1] > w[0]))
    }
}

/// The model's features at both sensors at every grid node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SplitMapFile")]
pub struct SplitMap {
    pub spec: SplitSpec,
    /// The cache key (SHA-256 of the machine file and the spec).
    pub key: String,
    /// Features of (bearing 1's sensor, bearing 2's), grid order of
    /// [`SplitSpec::index`].
    pub points: Vec<[Features; 2]>,
    /// The interpolation's own error per node, sensor and feature (log):
    /// derived, not stored (see [`roughness`]).
    #[serde(skip_serializing)]
    pub roughness: Vec<[[f64; N]; 2]>,
}

#[derive(Deserialize)]
struct SplitMapFile {
    spec: SplitSpec,
    key: String,
    points: Vec<[Features; 2]>,
}

impl TryFrom<SplitMapFile> for SplitMap {
    type Error = String;

    fn try_from(f: SplitMapFile) -> Result<Self, String> {
        if !f.spec.is_valid() {
            return Err("split map grid empty, not finite or not ascending".into());
        }
        if f.points.len() != f.spec.points() {
            return Err(format!(
                "split map has {} points for a grid of {}",
                f.points.len(),
                f.spec.points()
            ));
        }
        Ok(SplitMap::assemble(f.key, f.spec, f.points))
    }
}

/// The cache key of a two-sensor map.
pub fn key(machine_sha256: &str, spec: &SplitSpec) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    h.update(machine_sha256.as_bytes());
    h.update(serde_json::to_vec(spec).unwrap_or_default());
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(b"rotortwin-split-map-format-2");
    h.update(rotortwin_model::MODEL_REVISION.to_le_bytes());
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The leave-one-out residual of each node against its neighbours' linear
/// interpolation along speed and along each clearance, RMS over the node's
/// neighbours in the two clearances (the one-sensor map's measure,
/// `map::roughness`, with a second clearance axis).
pub fn roughness(spec: &SplitSpec, points: &[[Features; 2]]) -> Vec<[[f64; N]; 2]> {
    let (ns, nc, ne) = (
        spec.speed_rpm.len(),
        spec.clearance_um.len(),
        spec.eccentricity_m.len(),
    );
    let lv = |i: usize, p: usize, k: usize| points[i][p].values[k].max(1e-12).ln();
    let mut r2 = vec![[[0.0; N]; 2]; points.len()];
    for s in 0..ns {
        for a in 0..nc {
            for b in 0..nc {
                for e in 0..ne {
                    let i = spec.index(s, a, b, e);
                    for p in 0..2 {
                        for k in 0..N {
                            r2[i][p][k] = loo(&spec.speed_rpm, s, &|j| lv(spec.index(j, a, b, e), p, k))
                                + loo(&spec.clearance_um, a, &|j| lv(spec.index(s, j, b, e), p, k))
                                + loo(&spec.clearance_um, b, &|j| lv(spec.index(s, a, j, e), p, k));
                        }
                    }
                }
            }
        }
    }
    let mut out = vec![[[0.0; N]; 2]; points.len()];
    for s in 0..ns {
        for a in 0..nc {
            for b in 0..nc {
                for e in 0..ne {
                    let mut acc = [[0.0; N]; 2];
                    let mut n = 0.0;
                    for da in a.saturating_sub(1)..=(a + 1).min(nc - 1) {
                        for db in b.saturating_sub(1)..=(b + 1).min(nc - 1) {
                            let j = spec.index(s, da, db, e);
                            for p in 0..2 {
                                for k in 0..N {
                                    acc[p][k] += r2[j][p][k];
                                }
                            }
                            n += 1.0;
                        }
                    }
                    let i = spec.index(s, a, b, e);
                    for p in 0..2 {
                        for k in 0..N {
                            out[i][p][k] = (acc[p][k] / n).sqrt();
                        }
                    }
                }
            }
        }
    }
    out
}

/// The machine file at two-bearing parameters: the first two bearings in
/// their numbers' order take their own clearance.
pub fn with_split(f: &MachineFile, p: SplitParams) -> MachineFile {
    let mut m = f.clone();
    let keys: Vec<String> = f.bearings.ordered().iter().map(|(n, _)| n.to_string()).collect();
    for (k, key) in keys.iter().enumerate().take(2) {
        if let Some(b) = m.bearings.units.get_mut(key) {
            b.clearance_um = p.clearance_m[k] * 1e6;
        }
    }
    m.die.eccentricity_m = p.eccentricity_m;
    m
}

impl SplitMap {
    /// Runs the model at every grid node, both sensors from one run (in
    /// parallel); `progress` is called once a node is done.
    pub fn compute(
        f: &MachineFile,
        machine_sha256: &str,
        spec: SplitSpec,
        progress: &(dyn Fn() + Sync),
    ) -> Result<Self, SolveError> {
        let run = RunSpec {
            fs_hz: spec.fs_hz,
            samples: spec.hop() + spec.samples,
            settle_s: spec.settle_s,
            oversample: spec.oversample,
            fast_integrator: spec.fast_integrator,
        };
        let probes = spec.nodes.map(|node| Probe {
            node,
            pedestal: spec.pedestal,
        });
        let points = (0..spec.points())
            .into_par_iter()
            .map(|i| {
                let (speed, p) = spec.point(i);
                let runs = sensor_accels_of(&with_split(f, p), speed, &probes, &run)?;
                progress();
                let mut out = [Features::default(); 2];
                for (s, (x, y)) in runs.iter().enumerate().take(2) {
                    let lines = lines_at(f, spec.nodes[s], speed);
                    out[s] = two_windows(x, y, (spec.samples, spec.hop()), spec.fs_hz, lines);
                }
                Ok(out)
            })
            .collect::<Result<Vec<_>, SolveError>>()?;
        Ok(SplitMap::assemble(key(machine_sha256, &spec), spec, points))
    }

    pub(crate) fn assemble(key: String, spec: SplitSpec, points: Vec<[Features; 2]>) -> Self {
        SplitMap {
            roughness: roughness(&spec, &points),
            key,
            spec,
            points,
        }
    }

    /// The clearance range of each bearing [m] and the eccentricity's [m].
    pub fn range(&self) -> ((f64, f64), (f64, f64)) {
        let (c, e) = (&self.spec.clearance_um, &self.spec.eccentricity_m);
        ((c[0] * 1e-6, c[c.len() - 1] * 1e-6), (e[0], e[e.len() - 1]))
    }

    /// The nodes of the cell that holds a point, with their weights (up to
    /// 16, one at a node).
    fn corners(&self, speed_rpm: f64, p: SplitParams) -> Vec<(usize, f64)> {
        let s = &self.spec;
        let bs = bracket(&s.speed_rpm, speed_rpm);
        let b1 = bracket(&s.clearance_um, p.clearance_m[0] * 1e6);
        let b2 = bracket(&s.clearance_um, p.clearance_m[1] * 1e6);
        let be = bracket(&s.eccentricity_m, p.eccentricity_m);
        let pairs = |b: (usize, usize, f64)| [(b.0, 1.0 - b.2), (b.1, b.2)];
        let mut out = Vec::with_capacity(16);
        for (a, wa) in pairs(bs) {
            for (c1, w1) in pairs(b1) {
                for (c2, w2) in pairs(b2) {
                    for (e, we) in pairs(be) {
                        let w = wa * w1 * w2 * we;
                        if w > 0.0 {
                            out.push((s.index(a, c1, c2, e), w));
                        }
                    }
                }
            }
        }
        out
    }

    /// The nodes of the cell holding a point, for sensor `sensor`.
    pub fn bracketing(&self, speed_rpm: f64, p: SplitParams, sensor: usize) -> Vec<&Features> {
        self.corners(speed_rpm, p)
            .into_iter()
            .map(|(i, _)| &self.points[i][sensor])
            .collect()
    }

    /// Predicted features of both sensors: values multilinear in log,
    /// frequencies linear, spread the model's with the roughness added
    /// (the largest of the cell's nodes).
    pub fn predict(&self, speed_rpm: f64, p: SplitParams) -> [Features; 2] {
        let mut out = [Features::default(); 2];
        let mut logv = [[0.0; N]; 2];
        let mut var = [[0.0f64; N]; 2];
        for (i, w) in self.corners(speed_rpm, p) {
            for s in 0..2 {
                let (f, r) = (&self.points[i][s], &self.roughness[i][s]);
                for k in 0..N {
                    logv[s][k] += w * f.values[k].max(1e-12).ln();
                    out[s].spread[k] += w * f.spread[k];
                    var[s][k] = var[s][k].max(r[k] * r[k]);
                }
                for d in 0..2 {
                    out[s].mesh_hz[d] += w * f.mesh_hz[d];
                    out[s].mode_hz[d] += w * f.mode_hz[d];
                }
            }
        }
        for s in 0..2 {
            for k in 0..N {
                out[s].values[k] = logv[s][k].exp();
                out[s].spread[k] = (out[s].spread[k].powi(2) + var[s][k]).sqrt();
            }
        }
        out
    }

    /// The map at one speed, in log, for the fit: per node of (c1, c2, e)
    /// and sensor, each feature's log value and its spread squared.
    pub fn slice(&self, speed_rpm: f64) -> Slice {
        let s = &self.spec;
        let (nc, ne) = (s.clearance_um.len(), s.eccentricity_m.len());
        let (s0, s1, w) = bracket(&s.speed_rpm, speed_rpm);
        let mut nodes = Vec::with_capacity(nc * nc * ne);
        for a in 0..nc {
            for b in 0..nc {
                for e in 0..ne {
                    let (i0, i1) = (s.index(s0, a, b, e), s.index(s1, a, b, e));
                    let mut n = SliceNode::default();
                    for p in 0..2 {
                        for k in 0..N {
                            let l = |i: usize| self.points[i][p].values[k].max(1e-12).ln();
                            let sp = |i: usize| {
                                self.points[i][p].spread[k].powi(2) + self.roughness[i][p][k].powi(2)
                            };
                            n.log[p][k] = (1.0 - w) * l(i0) + w * l(i1);
                            n.var[p][k] = (1.0 - w) * sp(i0) + w * sp(i1);
                        }
                    }
                    nodes.push(n);
                }
            }
        }
        Slice {
            clearance_um: s.clearance_um.clone(),
            eccentricity_m: s.eccentricity_m.clone(),
            nodes,
        }
    }
}

/// One node of a [`Slice`].
#[derive(Debug, Clone, Copy, Default)]
pub struct SliceNode {
    pub log: [[f64; N]; 2],
    pub var: [[f64; N]; 2],
}

/// The map at one speed (see [`SplitMap::slice`]).
pub struct Slice {
    pub clearance_um: Vec<f64>,
    pub eccentricity_m: Vec<f64>,
    pub nodes: Vec<SliceNode>,
}

impl Slice {
    /// Log values and spreads squared at a point, trilinear over (c1, c2, e).
    pub fn at(&self, c_um: [f64; 2], e_m: f64) -> SliceNode {
        let (nc, ne) = (self.clearance_um.len(), self.eccentricity_m.len());
        let b1 = bracket(&self.clearance_um, c_um[0]);
        let b2 = bracket(&self.clearance_um, c_um[1]);
        let be = bracket(&self.eccentricity_m, e_m);
        let pairs = |b: (usize, usize, f64)| [(b.0, 1.0 - b.2), (b.1, b.2)];
        let mut out = SliceNode::default();
        for (a, wa) in pairs(b1) {
            for (b, wb) in pairs(b2) {
                for (e, we) in pairs(be) {
                    let w = wa * wb * we;
                    if w == 0.0 {
                        continue;
                    }
                    let n = &self.nodes[(a * nc + b) * ne + e];
                    for p in 0..2 {
                        for k in 0..N {
                            out.log[p][k] += w * n.log[p][k];
                            out.var[p][k] += w * n.var[p][k];
                        }
                    }
                }
            }
        }
        out
    }
}
