//! Complex modal analysis of the damped gyroscopic system
//! `M q'' + (C + Omega G) q' + K q = 0`.
//!
//! # Method
//! 1. DOF scaling `S = diag(M)^-1/2` (translations and rotations differ by
//!    orders of magnitude), then Fan-Lin-Van Dooren scaling of the quadratic
//!    pencil (`lambda = gamma mu`), which matters with the paper's
//!    beta0 = 0.05: |lambda| then spans about 20 to 1.5e11 1/s.
//! 2. Companion linearisation (the inverse form `[[-K^-1 D, -K^-1 M], [I, 0]]`
//!    when K is regular, whose largest eigenvalues 1/lambda are the low modes),
//!    Parlett-Reinsch balancing, and all eigenvalues from the real Schur form
//!    (faer's multishift QR).
//! 3. Each candidate with Im(lambda) > 0 is refined on the quadratic pencil
//!    itself: inverse iteration for the eigenvector, and a Rayleigh-quotient
//!    update of lambda (the root of `a l^2 + b l + c = 0` nearest to it).
//! 4. A root is a **vibration mode** only if it is oscillatory and not
//!    near-critically damped (Im(lambda) > 1e-6 |lambda| and damping ratio
//!    below `max_damping_ratio`, 0.99: real roots, and pairs of nearly equal
//!    real roots that the linearisation returns as complex with a tiny
//!    imaginary part, are counted as overdamped) and its
//!    normwise backward error on the pencil,
//!    `||P(l) v|| / ((|l|^2 ||M|| + |l| ||D|| + ||K||) ||v||)`,
//!    is below `max_backward_error` (1e-8). Roots that fail the second test
//!    are spurious artefacts of the ill-conditioned linearisation.
//!
//! # Whirl
//! From the eigenvector's translations at the shaft nodes,
//! `w = sum 2 Im(X conj Y) / sum (|X|^2 + |Y|^2)` lies in [-1, 1]: +1 is a
//! circular orbit turning from +x toward +y; multiplied by the spin sign
//! (`LinearSystem::spin`), +1 is an orbit turning with the shaft (forward),
//! -1 against it (backward), |w| < 1e-3 planar. A degenerate pair (equal eigenvalues, as
//! for an isotropic rotor at rest) is split into its forward and backward
//! circular combinations, the limit of the pair as the speed tends to zero.

use super::SolveError;
use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

type C64 = Complex<f64>;

/// Whirl direction of a mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Whirl {
    Forward,
    Backward,
    Planar,
}

/// One vibration mode.
#[derive(Debug, Clone, Serialize)]
pub struct Mode {
    /// Damped natural frequency Im(lambda) / 2 pi [Hz].
    pub frequency_hz: f64,
    /// Undamped natural frequency |lambda| / 2 pi [Hz].
    pub undamped_frequency_hz: f64,
    /// -Re(lambda) / |lambda|; negative means the mode grows (unstable).
    pub damping_ratio: f64,
    /// 2 pi (-Re lambda) / Im lambda.
    pub log_decrement: f64,
    pub whirl: Whirl,
    /// Whirl measure in [-1, 1] (see module docs).
    pub whirl_ratio: f64,
    pub eigenvalue_re: f64,
    pub eigenvalue_im: f64,
    pub backward_error: f64,
    /// Translational mode shape at the shaft nodes: (x, y) complex amplitudes,
    /// normalised to a largest translation of 1.
    #[serde(skip)]
    pub shape: Vec<(C64, C64)>,
}

/// Result of one modal analysis.
#[derive(Debug, Clone, Serialize)]
pub struct ModalResult {
    pub speed_rpm: f64,
    pub modes: Vec<Mode>,
    /// Real (overdamped) roots that were not reported.
    pub overdamped_roots: usize,
    /// Oscillatory roots rejected by the backward-error test.
    pub spurious_roots: usize,
    /// Smallest damping ratio among the reported modes (negative: unstable).
    pub min_damping_ratio: f64,
    /// Number of reported modes with a negative damping ratio.
    pub unstable_modes: usize,
}

#[derive(Debug, Clone, Copy)]
pub struct ModalOptions {
    /// Number of modes to report (lowest damped frequency first).
    pub count: usize,
    pub max_backward_error: f64,
    /// Roots with a damping ratio at or above this are counted as overdamped,
    /// not reported as vibration modes.
    pub max_damping_ratio: f64,
}

impl Default for ModalOptions {
    fn default() -> Self {
        ModalOptions {
            count: 12,
            max_backward_error: 1e-8,
            max_damping_ratio: 0.99,
        }
    }
}

/// The linearised system at an operating point, dense.
#[derive(Debug, Clone)]
pub struct LinearSystem {
    /// Sense of the spin: +1 about +z (ccw), -1 about -z (cw). It decides
    /// which orbit sense is forward whirl.
    pub spin: f64,
    pub m: DMatrix<f64>,
    /// C + Omega G.
    pub d: DMatrix<f64>,
    pub k: DMatrix<f64>,
    /// Global indices of (x, y) for each shaft node, for the whirl measure.
    pub node_xy: Vec<(usize, usize)>,
}

/// Complex modal analysis (see module docs).
pub fn modal(sys: &LinearSystem, speed_rpm: f64, opts: ModalOptions) -> Result<ModalResult, SolveError> {
    let n = sys.m.nrows();
    let s = dof_scaling(&sys.m);
    let scale = |a: &DMatrix<f64>| DMatrix::from_fn(n, n, |i, j| a[(i, j)] * s[i] * s[j]);
    let (ms, ds, ks) = (scale(&sys.m), scale(&sys.d), scale(&sys.k));
    let (nm, nd, nk) = (ms.norm(), ds.norm(), ks.norm());
    if !(nm > 0.0 && nk > 0.0 && nm.is_finite() && nk.is_finite() && nd.is_finite()) {
        return Err(SolveError::Numerical {
            what: "modal analysis",
            detail: "mass or stiffness matrix is zero or non-finite".into(),
        });
    }
    let gamma = (nk / nm).sqrt();
    let delta = 2.0 / (nk + gamma * nd);
    let m2 = &ms * (gamma * gamma * delta);
    let d2 = &ds * (gamma * delta);
    let k2 = &ks * delta;
    let mu = companion_eigenvalues(&m2, &d2, &k2)?;
    let (overdamped, candidates) = oscillatory_roots(mu.iter().map(|m| m * gamma), opts);
    let pencil = Pencil {
        m: &ms,
        d: &ds,
        k: &ks,
        nm,
        nd,
        nk,
    };
    let (mut accepted, spurious) = pencil.refine_all(&candidates, &s, &sys.node_xy, opts);
    accepted.sort_by(|a, b| a.0.im.partial_cmp(&b.0.im).unwrap_or(std::cmp::Ordering::Equal));
    let modes: Vec<Mode> = accepted
        .into_iter()
        .take(opts.count)
        .map(|(l, v, eta)| make_mode(l, &v, eta, &s, sys))
        .collect();
    let min_damping_ratio = modes
        .iter()
        .map(|m| m.damping_ratio)
        .fold(f64::INFINITY, f64::min);
    let unstable_modes = modes.iter().filter(|m| m.damping_ratio < 0.0).count();
    Ok(ModalResult {
        speed_rpm,
        modes,
        overdamped_roots: overdamped,
        spurious_roots: spurious,
        min_damping_ratio,
        unstable_modes,
    })
}

/// DOF scaling S = diag(M)^-1/2 (1 where the mass is not positive).
fn dof_scaling(m: &DMatrix<f64>) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| {
            let mii = m[(i, i)];
            if mii > 0.0 {
                1.0 / mii.sqrt()
            } else {
                1.0
            }
        })
        .collect()
}

/// Counts the overdamped roots (real, or damped at or above the limit) and
/// returns them with the oscillatory roots of positive imaginary part in
/// ascending frequency.
fn oscillatory_roots(roots: impl Iterator<Item = C64>, opts: ModalOptions) -> (usize, Vec<C64>) {
    let mut overdamped = 0;
    let mut candidates: Vec<C64> = Vec::new();
    for l in roots {
        let zeta = -l.re / l.norm();
        if l.im.abs() <= 1e-6 * l.norm() || zeta >= opts.max_damping_ratio {
            overdamped += 1;
        } else if l.im > 0.0 {
            candidates.push(l);
        }
    }
    candidates.sort_by(|a, b| a.im.partial_cmp(&b.im).unwrap_or(std::cmp::Ordering::Equal));
    (overdamped, candidates)
}

impl Pencil<'_> {
    /// Refines the candidates in ascending frequency until enough modes are
    /// accepted, grouping near-equal roots so a degenerate pair gets a
    /// two-dimensional eigenspace. Returns the accepted (lambda, vector,
    /// backward error) and the number of spurious roots.
    #[allow(clippy::type_complexity)]
    fn refine_all(
        &self,
        candidates: &[C64],
        s: &[f64],
        node_xy: &[(usize, usize)],
        opts: ModalOptions,
    ) -> (Vec<(C64, DVector<C64>, f64)>, usize) {
        let mut accepted: Vec<(C64, DVector<C64>, f64)> = Vec::new();
        let mut spurious = 0;
        let mut i = 0;
        while i < candidates.len() && accepted.len() < opts.count + 2 {
            let mut j = i + 1;
            while j < candidates.len()
                && (candidates[j] - candidates[i]).norm() <= 1e-6 * candidates[i].norm()
            {
                j += 1;
            }
            let cluster = &candidates[i..j];
            let mean = cluster.iter().sum::<C64>() / cluster.len() as f64;
            if cluster.len() >= 2 {
                match self.refine_pair(mean, s, node_xy) {
                    Some(pairs) => {
                        for (l, v, eta) in pairs {
                            if eta <= opts.max_backward_error {
                                accepted.push((l, v, eta));
                            } else {
                                spurious += 1;
                            }
                        }
                        spurious += cluster.len().saturating_sub(2);
                    }
                    None => spurious += cluster.len(),
                }
            } else {
                match self.refine(mean) {
                    Some((l, v, eta)) if eta <= opts.max_backward_error && l.im > 1e-6 * l.norm() => {
                        accepted.push((l, v, eta))
                    }
                    _ => spurious += 1,
                }
            }
            i = j;
        }
        (accepted, spurious)
    }
}

fn make_mode(l: C64, v: &DVector<C64>, eta: f64, s: &[f64], sys: &LinearSystem) -> Mode {
    let node_xy = &sys.node_xy;
    let w = sys.spin * whirl_ratio(v, s, node_xy);
    let whirl = if w > 1e-3 {
        Whirl::Forward
    } else if w < -1e-3 {
        Whirl::Backward
    } else {
        Whirl::Planar
    };
    let mut shape: Vec<(C64, C64)> = node_xy.iter().map(|&(x, y)| (v[x] * s[x], v[y] * s[y])).collect();
    let big = shape
        .iter()
        .fold(0.0f64, |a, (x, y)| a.max(x.norm()).max(y.norm()));
    if big > 0.0 {
        // Normalise to a largest translation of 1 with that entry real.
        let (x, y) = shape
            .iter()
            .copied()
            .max_by(|a, b| {
                a.0.norm()
                    .max(a.1.norm())
                    .partial_cmp(&b.0.norm().max(b.1.norm()))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or((C64::new(1.0, 0.0), C64::new(0.0, 0.0)));
        let pivot = if x.norm() >= y.norm() { x } else { y };
        let f = pivot.conj() / (pivot.norm() * pivot.norm());
        for p in shape.iter_mut() {
            p.0 *= f;
            p.1 *= f;
        }
    }
    let wn = l.norm();
    Mode {
        frequency_hz: l.im / (2.0 * std::f64::consts::PI),
        undamped_frequency_hz: wn / (2.0 * std::f64::consts::PI),
        damping_ratio: -l.re / wn,
        log_decrement: 2.0 * std::f64::consts::PI * (-l.re) / l.im,
        whirl,
        whirl_ratio: w,
        eigenvalue_re: l.re,
        eigenvalue_im: l.im,
        backward_error: eta,
        shape,
    }
}

/// Whirl measure of an eigenvector in DOF-scaled coordinates.
fn whirl_ratio(v: &DVector<C64>, s: &[f64], node_xy: &[(usize, usize)]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for &(x, y) in node_xy {
        let (a, b) = (v[x] * s[x], v[y] * s[y]);
        num += 2.0 * (a * b.conj()).im;
        den += a.norm_sqr() + b.norm_sqr();
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

struct Pencil<'a> {
    m: &'a DMatrix<f64>,
    d: &'a DMatrix<f64>,
    k: &'a DMatrix<f64>,
    nm: f64,
    nd: f64,
    nk: f64,
}

impl Pencil<'_> {
    fn at(&self, l: C64) -> DMatrix<C64> {
        let n = self.m.nrows();
        let l2 = l * l;
        DMatrix::from_fn(n, n, |i, j| {
            l2 * self.m[(i, j)] + l * self.d[(i, j)] + C64::new(self.k[(i, j)], 0.0)
        })
    }

    fn backward_error(&self, l: C64, v: &DVector<C64>) -> f64 {
        let r = self.at(l) * v;
        let ln = l.norm();
        r.norm() / ((ln * ln * self.nm + ln * self.nd + self.nk) * v.norm())
    }

    /// Root of v^H P(l) v = 0 nearest to `l0`.
    fn rayleigh(&self, l0: C64, v: &DVector<C64>) -> C64 {
        let quad = |a: &DMatrix<f64>| {
            let av = a.map(|x| C64::new(x, 0.0)) * v;
            v.dotc(&av)
        };
        let (a, b, c) = (quad(self.m), quad(self.d), quad(self.k));
        let disc = (b * b - a * c * 4.0).sqrt();
        let r1 = (-b + disc) / (a * 2.0);
        let r2 = (-b - disc) / (a * 2.0);
        if (r1 - l0).norm() <= (r2 - l0).norm() {
            r1
        } else {
            r2
        }
    }

    fn start_vector(n: usize, seed: u64) -> DVector<C64> {
        let mut st = seed.wrapping_mul(0x9E3779B97F4A7C15).wrapping_add(1);
        DVector::from_fn(n, |_, _| {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            C64::new(((st >> 11) as f64) / (1u64 << 53) as f64 + 0.5, 0.0)
        })
    }

    /// Inverse iteration and Rayleigh refinement of a simple root.
    fn refine(&self, l0: C64) -> Option<(C64, DVector<C64>, f64)> {
        let n = self.m.nrows();
        let mut l = l0;
        let mut v = Self::start_vector(n, 1);
        for round in 0..3 {
            // A tiny shift keeps the factorisation regular at an exact eigenvalue.
            let shift = l * C64::new(1.0 + 1e-12, 1e-12);
            let lu = self.at(shift).lu();
            for _ in 0..if round == 0 { 3 } else { 1 } {
                v = lu.solve(&v)?;
                let nv = v.norm();
                if !(nv.is_finite() && nv > 0.0) {
                    return None;
                }
                v /= C64::new(nv, 0.0);
            }
            l = self.rayleigh(l, &v);
        }
        let eta = self.backward_error(l, &v);
        Some((l, v, eta))
    }

    /// Block inverse iteration on a (near-)degenerate pair; the 2-D eigenspace is
    /// split into the combinations of extreme whirl (forward and backward).
    fn refine_pair(
        &self,
        l0: C64,
        s: &[f64],
        node_xy: &[(usize, usize)],
    ) -> Option<Vec<(C64, DVector<C64>, f64)>> {
        let n = self.m.nrows();
        let mut v1 = Self::start_vector(n, 1);
        let mut v2 = Self::start_vector(n, 2);
        let shift = l0 * C64::new(1.0 + 1e-12, 1e-12);
        let lu = self.at(shift).lu();
        for _ in 0..4 {
            v1 = lu.solve(&v1)?;
            v2 = lu.solve(&v2)?;
            // Gram-Schmidt.
            let n1 = v1.norm();
            v1 /= C64::new(n1, 0.0);
            let p = v1.dotc(&v2);
            v2 -= &v1 * p;
            let n2 = v2.norm();
            if !(n1.is_finite() && n2.is_finite() && n1 > 0.0) {
                return None;
            }
            if n2 < 1e-300 {
                // Only one direction: not a degenerate pair after all.
                return self.refine(l0).map(|r| vec![r]);
            }
            v2 /= C64::new(n2, 0.0);
        }
        // Whirl form H_ab = sum 2 Im-part as a Hermitian 2x2 form in the basis (v1, v2).
        let basis = [&v1, &v2];
        let mut h = [[C64::new(0.0, 0.0); 2]; 2];
        for (a, va) in basis.iter().enumerate() {
            for (b, vb) in basis.iter().enumerate() {
                let mut acc = C64::new(0.0, 0.0);
                for &(x, y) in node_xy {
                    let (xa, ya) = (va[x] * s[x], va[y] * s[y]);
                    let (xb, yb) = (vb[x] * s[x], vb[y] * s[y]);
                    // 2 Im(X conj Y) = -i (X conj Y - conj X Y) as a sesquilinear form.
                    acc += C64::new(0.0, -1.0) * (xa.conj() * yb - ya.conj() * xb);
                }
                h[a][b] = acc;
            }
        }
        let hm = nalgebra::Matrix2::new(h[0][0], h[0][1], h[1][0], h[1][1]);
        let eig = hm.symmetric_eigen();
        let mut out = Vec::new();
        for c in 0..2 {
            let coef = eig.eigenvectors.column(c);
            let mut v = &v1 * coef[0] + &v2 * coef[1];
            let nv = v.norm();
            v /= C64::new(nv, 0.0);
            let l = self.rayleigh(l0, &v);
            let eta = self.backward_error(l, &v);
            out.push((l, v, eta));
        }
        Some(out)
    }
}

/// All eigenvalues of the scaled pencil `mu^2 M + mu D + K`.
///
/// When K is regular the inverse companion form is used: its eigenvalues are
/// 1/mu, so the low modes that matter are the largest ones and come with full
/// relative accuracy, while the huge overdamped roots collapse towards zero.
/// The direct companion form is the fallback (singular K, or no convergence).
fn companion_eigenvalues(
    m: &DMatrix<f64>,
    d: &DMatrix<f64>,
    k: &DMatrix<f64>,
) -> Result<Vec<C64>, SolveError> {
    let n = m.nrows();
    // nalgebra's Schur iteration stalls on these pencils with the paper's
    // beta0 (seen: no convergence in 20000 n sweeps); faer's LAPACK-style
    // multishift QR converges, so it computes the eigenvalues.
    let schur = |mut a: DMatrix<f64>| -> Option<Vec<C64>> {
        balance(&mut a);
        let fa = faer::Mat::<f64>::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
        fa.eigenvalues()
            .ok()
            .map(|v| v.into_iter().map(|c| C64::new(c.re, c.im)).collect())
    };
    let klu = k.clone().lu();
    if let (Some(kd), Some(km)) = (klu.solve(d), klu.solve(m)) {
        if kd.iter().chain(km.iter()).all(|v| v.is_finite()) {
            // x = [q; q'] with q = mu q': A_inv = [[-K^-1 D, -K^-1 M], [I, 0]].
            let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
            for i in 0..n {
                a[(n + i, i)] = 1.0;
                for j in 0..n {
                    a[(i, j)] = -kd[(i, j)];
                    a[(i, n + j)] = -km[(i, j)];
                }
            }
            if let Some(nu) = schur(a) {
                let big = nu.iter().fold(0.0f64, |acc, v| acc.max(v.norm()));
                return Ok(nu
                    .iter()
                    .filter(|v| v.norm() > 1e-14 * big)
                    .map(|v| C64::new(1.0, 0.0) / v)
                    .collect());
            }
        }
    }
    let lu = m.clone().lu();
    let err = || SolveError::Numerical {
        what: "modal analysis",
        detail: "mass matrix is singular".into(),
    };
    let minv_k = lu.solve(k).ok_or_else(err)?;
    let minv_d = lu.solve(d).ok_or_else(err)?;
    let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
        for j in 0..n {
            a[(n + i, j)] = -minv_k[(i, j)];
            a[(n + i, n + j)] = -minv_d[(i, j)];
        }
    }
    schur(a).ok_or_else(|| SolveError::Numerical {
        what: "modal analysis",
        detail: "the QR iteration of the Schur decomposition did not converge".into(),
    })
}

/// Parlett-Reinsch balancing by powers of two (eigenvalues unchanged):
/// `a <- D^-1 a D`; returns the diagonal of D.
pub(crate) fn balance(a: &mut DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0; n];
    let radix = 2.0f64;
    let mut done = false;
    let mut sweeps = 0;
    while !done && sweeps < 100 {
        done = true;
        sweeps += 1;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut g = r / radix;
            let mut f = 1.0;
            let s = c + r;
            let mut c2 = c;
            while c2 < g {
                f *= radix;
                c2 *= radix * radix;
            }
            g = r * radix;
            while c2 > g {
                f /= radix;
                c2 /= radix * radix;
            }
            if (c2 + r) / f < 0.95 * s {
                done = false;
                for j in 0..n {
                    a[(i, j)] /= f;
                }
                for j in 0..n {
                    a[(j, i)] *= f;
                }
                d[i] *= f;
            }
        }
    }
    d
}
