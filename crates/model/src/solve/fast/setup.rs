//! The per-run part of the fast integrator's set-up: the reference forces,
//! the modes kept, the condensed system and the packed kernel data.

use super::basis::ModalBasis;
use super::kernel::LANES;
use super::{err, Output, C64, MAX_PAIR_COORDS};
use crate::model::{BandMatrix, PairDofs, PairForce, PairForces};
use crate::solve::SolveError;
use nalgebra::{DMatrix, DVector};

type Coords = [f64; MAX_PAIR_COORDS];

/// The pair coordinates and forces at the reference state, and what of the
/// load they and the stiffness there leave over: `r = F + E f_ref - K u_ref`
/// (zero at an exact equilibrium of time-invariant forces).
pub(super) fn reference<F: PairForces>(
    forces: &F,
    pairs: &[PairDofs],
    dofs: &[usize],
    k: &BandMatrix,
    load: &[f64],
    u_ref: &[f64],
) -> (Coords, Coords, Vec<f64>) {
    let np = 2 * pairs.len();
    let (mut p_ref, mut f_ref) = ([0.0; MAX_PAIR_COORDS], [0.0; MAX_PAIR_COORDS]);
    for (kk, pr) in pairs.iter().enumerate() {
        for c in 0..2 {
            p_ref[2 * kk + c] = u_ref[dofs[pr.plus[c]]] - pr.minus.map_or(0.0, |mi| u_ref[dofs[mi[c]]]);
        }
    }
    let mut pf_ref = vec![PairForce::default(); pairs.len()];
    forces.eval_pairs(0.0, 0.0, &p_ref[..np], &[0.0; MAX_PAIR_COORDS][..np], &mut pf_ref);
    for (kk, pf) in pf_ref.iter().enumerate() {
        f_ref[2 * kk] = pf.f[0];
        f_ref[2 * kk + 1] = pf.f[1];
    }
    let mut resid = load.to_vec();
    let mut tmp = vec![0.0; load.len()];
    k.mul_vec(u_ref, &mut tmp);
    resid.iter_mut().zip(&tmp).for_each(|(r, v)| *r -= v);
    for (kk, pr) in pairs.iter().enumerate() {
        for c in 0..2 {
            resid[dofs[pr.plus[c]]] += f_ref[2 * kk + c];
            if let Some(mi) = pr.minus {
                resid[dofs[mi[c]]] -= f_ref[2 * kk + c];
            }
        }
    }
    (p_ref, f_ref, resid)
}

/// Inverse of the row-major np x np condensed compliance.
pub(super) fn invert(
    zp: &[f64; MAX_PAIR_COORDS * MAX_PAIR_COORDS],
    np: usize,
) -> Result<[f64; MAX_PAIR_COORDS * MAX_PAIR_COORDS], SolveError> {
    let mut zp_inv = [0.0; MAX_PAIR_COORDS * MAX_PAIR_COORDS];
    if np > 0 {
        let zi = DMatrix::from_fn(np, np, |i, j| zp[i * np + j])
            .try_inverse()
            .ok_or_else(|| err("singular condensed compliance of the pair coordinates"))?;
        for i in 0..np {
            for j in 0..np {
                zp_inv[i * np + j] = zi[(i, j)];
            }
        }
    }
    Ok(zp_inv)
}

/// The modes kept (with their conjugate factor) and dropped, and what the
/// rest of the set-up needs from the basis.
pub(super) struct Selection<'a> {
    b: &'a ModalBasis,
    g2: &'a DVector<C64>,
    f_ref: Coords,
    np: usize,
    pub(super) kept: Vec<usize>,
    pub(super) factor: Vec<f64>,
    pub(super) dropped: Vec<(usize, f64)>,
}

impl<'a> Selection<'a> {
    /// Keeps the `max_modes` modes of largest gain `|c| |w| / |1 - rho|`
    /// over the pair coordinates (all when None).
    pub(super) fn new(
        b: &'a ModalBasis,
        g2: &'a DVector<C64>,
        f_ref: Coords,
        np: usize,
        max_modes: Option<usize>,
    ) -> Self {
        let one = C64::new(1.0, 0.0);
        let gain = |j: usize| {
            let cn = b.pair_rows.iter().map(|r| r[j].norm()).fold(0.0f64, f64::max);
            let wn = (0..np).map(|c| b.w[(j, c)].norm()).fold(0.0f64, f64::max);
            cn * wn / (one - b.rho[j]).norm().max(1e-300)
        };
        let cand = &b.candidates;
        let mut order: Vec<usize> = (0..cand.len()).collect();
        order.sort_by(|&x, &y| gain(cand[y]).total_cmp(&gain(cand[x])));
        let keep_n = max_modes.unwrap_or(cand.len()).min(cand.len());
        let mut keep = vec![false; cand.len()];
        for &o in &order[..keep_n] {
            keep[o] = true;
        }
        let keep = &keep;
        let pick = |want: bool| (0..cand.len()).filter(move |&o| keep[o] == want);
        Selection {
            b,
            g2,
            f_ref,
            np,
            kept: pick(true).map(|o| cand[o]).collect(),
            factor: pick(true).map(|o| b.factor[o]).collect(),
            dropped: pick(false).map(|o| (cand[o], b.factor[o])).collect(),
        }
    }

    /// Static part of the dropped modes for an output row c, as `d . f + d0`
    /// in the absolute forces: `sum factor Re(c_j (2 w_j (f - f_ref) + 2 g_j) / (1 - rho_j))`.
    fn static_part(&self, row: &dyn Fn(usize) -> C64) -> (Coords, f64) {
        let one = C64::new(1.0, 0.0);
        let mut dvec = [0.0; MAX_PAIR_COORDS];
        let mut d0 = 0.0;
        for &(j, fac) in &self.dropped {
            let s = row(j) / (one - self.b.rho[j]) * fac;
            for c in 0..self.np {
                dvec[c] += (s * self.b.w[(j, c)] * 2.0).re;
            }
            d0 += (s * self.g2[j]).re;
        }
        d0 -= (0..self.np).map(|c| dvec[c] * self.f_ref[c]).sum::<f64>();
        (dvec, d0)
    }

    /// A row over the kept modes, conjugate factor included, split into
    /// real and imaginary parts.
    fn split(&self, row: &dyn Fn(usize) -> C64) -> (Vec<f64>, Vec<f64>) {
        self.kept
            .iter()
            .zip(&self.factor)
            .map(|(&j, &fac)| {
                let x = row(j) * fac;
                (x.re, x.im)
            })
            .unzip()
    }

    /// The condensed system `p = Re(C z) + p_dc + Z_p f`: Z_p (the kept
    /// modes' Re(c w) plus the dropped modes' static compliance), p_dc and
    /// the pair-coordinate rows.
    #[allow(clippy::type_complexity)]
    pub(super) fn pair_system(
        &self,
        p_ref: &Coords,
    ) -> (
        [f64; MAX_PAIR_COORDS * MAX_PAIR_COORDS],
        Coords,
        Vec<Vec<f64>>,
        Vec<Vec<f64>>,
    ) {
        let np = self.np;
        let (mut c_r, mut c_i) = (Vec::new(), Vec::new());
        let mut zp = [0.0; MAX_PAIR_COORDS * MAX_PAIR_COORDS];
        let mut p_dc = [0.0; MAX_PAIR_COORDS];
        for i in 0..np {
            let prow = &self.b.pair_rows[i];
            let row = |j: usize| prow[j];
            let (cr, ci) = self.split(&row);
            let (dvec, d0) = self.static_part(&row);
            for c in 0..np {
                let kept_part: f64 = self
                    .kept
                    .iter()
                    .zip(&self.factor)
                    .map(|(&j, &fac)| (prow[j] * self.b.w[(j, c)] * fac).re)
                    .sum();
                zp[i * np + c] = kept_part + dvec[c];
            }
            // p = p_ref + Re(C z) + Z_p (f - f_ref) + (dropped modes).
            p_dc[i] = d0 + p_ref[i]
                - (0..np)
                    .map(|c| (zp[i * np + c] - dvec[c]) * self.f_ref[c])
                    .sum::<f64>();
            c_r.push(cr);
            c_i.push(ci);
        }
        (zp, p_dc, c_r, c_i)
    }

    /// The output DOFs' u, v and a rows and their direct terms.
    pub(super) fn outputs(
        &self,
        outputs: &[usize],
        pairs: &[PairDofs],
        dofs: &[usize],
        resid: &[f64],
        u_ref: &[f64],
    ) -> Vec<Output> {
        let n = self.b.n;
        let mut outs = Vec::new();
        for (q, &g) in outputs.iter().enumerate() {
            let [ru, rv, ra] = &self.b.output_rows[q];
            let (ru, rv, ra) = (|j: usize| ru[j], |j: usize| rv[j], |j: usize| ra[j]);
            let mut direct = [
                self.static_part(&ru),
                self.static_part(&rv),
                self.static_part(&ra),
            ];
            direct[0].1 += u_ref[g];
            // a += M^-1 (r + E P^T (f - f_ref)).
            let mrow = &self.b.minv_rows[q];
            direct[2].1 += (0..n).map(|i| mrow[i] * resid[i]).sum::<f64>();
            for (kk, pr) in pairs.iter().enumerate() {
                for c in 0..2 {
                    let mut x = mrow[dofs[pr.plus[c]]];
                    if let Some(mi) = pr.minus {
                        x -= mrow[dofs[mi[c]]];
                    }
                    direct[2].0[2 * kk + c] += x;
                    direct[2].1 -= x * self.f_ref[2 * kk + c];
                }
            }
            outs.push(Output {
                rows: pack_output_rows(&[self.split(&ru), self.split(&rv), self.split(&ra)]),
                direct,
            });
        }
        outs
    }

    /// The acceleration rows of outputs 2 k and 2 k + 1 (a probe's x and y)
    /// packed together, for `FastNewmark::output_accelerations`.
    pub(super) fn accel_pairs(&self, outputs: usize) -> Vec<Vec<f64>> {
        let accel = |q: usize| {
            let ra = &self.b.output_rows[q][2];
            self.split(&|j: usize| ra[j])
        };
        (0..outputs)
            .step_by(2)
            .map(|q| pack_output_rows(&(q..(q + 2).min(outputs)).map(accel).collect::<Vec<_>>()))
            .collect()
    }

    /// The kernel's packed blocks (see `FastNewmark::packed`).
    pub(super) fn pack(&self, c_r: &[Vec<f64>], c_i: &[Vec<f64>]) -> Vec<f64> {
        let (np, kept, b, g2) = (self.np, &self.kept, self.b, self.g2);
        let blocks = kept.len().div_ceil(LANES);
        let mut packed = Vec::with_capacity(blocks * (4 * np + 4) * LANES);
        for bl in 0..blocks {
            let lane =
                |l: usize| (bl * LANES + l < kept.len()).then(|| (bl * LANES + l, kept[bl * LANES + l]));
            let mut put = |value: &dyn Fn(usize, usize) -> f64| {
                for l in 0..LANES {
                    packed.push(lane(l).map_or(0.0, |(o, j)| value(o, j)));
                }
            };
            for c in 0..np {
                put(&|_, j| b.w[(j, c)].re);
            }
            for c in 0..np {
                put(&|_, j| b.w[(j, c)].im);
            }
            for c in 0..np {
                put(&|o, _| c_r[c][o]);
            }
            for c in 0..np {
                put(&|o, _| c_i[c][o]);
            }
            put(&|_, j| b.rho[j].re);
            put(&|_, j| b.rho[j].im);
            put(&|_, j| g2[j].re);
            put(&|_, j| g2[j].im);
        }
        packed
    }
}

/// An output's three rows (u, v, a; real and imaginary parts) in the block
/// layout `kernel::output_rows` reads, zero-padded to whole blocks.
fn pack_output_rows(rows: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    let n = rows[0].0.len();
    let blocks = n.div_ceil(LANES);
    let mut packed = Vec::with_capacity(blocks * 2 * rows.len() * LANES);
    for b in 0..blocks {
        for (re, im) in rows {
            for part in [re, im] {
                packed.extend((0..LANES).map(|l| part.get(b * LANES + l).copied().unwrap_or(0.0)));
            }
        }
    }
    packed
}
