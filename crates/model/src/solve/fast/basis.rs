//! The load-independent part of the fast integrator: the modal
//! decomposition of the Newmark step, and its process-wide cache.

use super::{err, C64};
use crate::model::{BandMatrix, PairDofs};
use crate::solve::SolveError;
use nalgebra::{DMatrix, DVector};

/// What the fast integrator derives from the linear model alone, for one
/// `(M, D, K, dt)` and one set of pair and output DOFs: the eigenvalues of
/// the step, the modal inputs of the pair forces and the modal output rows.
/// It does not depend on the load, the reference state or the nonlinear
/// parameters, so a sweep over clearance or eccentricity, the twin's map
/// (seven speeds) and a calibration reuse it through [`ModalBasis::cached`].
pub struct ModalBasis {
    pub(super) n: usize,
    pub(super) h: f64,
    pub(super) keff: crate::model::BandLu,
    /// LU of the balanced eigenvector matrix, and the balancing D (V = D Vb).
    pub(super) vb_lu: nalgebra::LU<C64, nalgebra::Dyn, nalgebra::Dyn>,
    pub(super) scale: Vec<f64>,
    /// The eigenvectors V (state-space, unbalanced): the way back from modal
    /// coordinates to a physical state (`FastNewmark::physical_state`).
    pub(super) v: DMatrix<C64>,
    pub(super) rho: Vec<C64>,
    /// V^-1 S E P^T: nn x np.
    pub(super) w: DMatrix<C64>,
    /// The pair coordinates' rows of V: np x nn.
    pub(super) pair_rows: Vec<Vec<C64>>,
    /// Per output DOF: the rows of u, v and a over the modes, and M^-1's row.
    pub(super) output_rows: Vec<[Vec<C64>; 3]>,
    pub(super) minv_rows: Vec<Vec<f64>>,
    /// Modes carried (one of each conjugate pair, and the real ones) with
    /// their factor (2 for a pair, 1 for a real mode).
    pub(super) candidates: Vec<usize>,
    pub(super) factor: Vec<f64>,
}

/// How many modal bases the process keeps (least recently used dropped).
const CACHE_CAPACITY: usize = 16;

type CacheEntry = (u64, std::sync::Arc<ModalBasis>);
static CACHE: std::sync::Mutex<Vec<CacheEntry>> = std::sync::Mutex::new(Vec::new());

impl ModalBasis {
    /// The basis from the process-wide cache, or built and cached. The key
    /// hashes every stored value of M, D and K, dt and the DOF lists, so a
    /// hit is exactly the same linear model.
    pub fn cached(
        m: &BandMatrix,
        d: &BandMatrix,
        k: &BandMatrix,
        dt: f64,
        dofs: &[usize],
        pairs: &[PairDofs],
        outputs: &[usize],
    ) -> Result<std::sync::Arc<ModalBasis>, SolveError> {
        use std::hash::{Hash, Hasher};
        let mut hs = std::collections::hash_map::DefaultHasher::new();
        m.hash_into(&mut hs);
        d.hash_into(&mut hs);
        k.hash_into(&mut hs);
        dt.to_bits().hash(&mut hs);
        dofs.hash(&mut hs);
        for p in pairs {
            (p.plus, p.minus).hash(&mut hs);
        }
        outputs.hash(&mut hs);
        let key = hs.finish();
        if let Ok(mut c) = CACHE.lock() {
            if let Some(i) = c.iter().position(|(kk, _)| *kk == key) {
                let e = c.remove(i);
                let b = e.1.clone();
                c.push(e);
                return Ok(b);
            }
        }
        let b = std::sync::Arc::new(ModalBasis::build(m, d, k, dt, dofs, pairs, outputs)?);
        if let Ok(mut c) = CACHE.lock() {
            if c.len() >= CACHE_CAPACITY {
                c.remove(0);
            }
            c.push((key, b.clone()));
        }
        Ok(b)
    }

    /// Builds the basis (about 20 ms for the bundled machine's 176 states).
    pub fn build(
        m: &BandMatrix,
        d: &BandMatrix,
        k: &BandMatrix,
        dt: f64,
        dofs: &[usize],
        pairs: &[PairDofs],
        outputs: &[usize],
    ) -> Result<ModalBasis, SolveError> {
        let n = m.n();
        let nn = 2 * n;
        let np = 2 * pairs.len();
        let h = 0.5 * dt;
        let mut keff = k.clone();
        keff.axpy(1.0 / (h * h), m);
        keff.axpy(1.0 / h, d);
        let keff = keff.lu()?;
        let mlu = m.lu()?;
        let (kd, dd) = (k.to_dense(), d.to_dense());
        let (vb, rho, scale) = system_eigen(&mlu, &kd, &dd, h)?;
        let v = DMatrix::<C64>::from_fn(nn, nn, |i, j| vb[(i, j)] * scale[i]);
        let vb_lu = vb.lu();
        let (candidates, factor) = conjugate_representatives(&rho);
        let mut basis = ModalBasis {
            n,
            h,
            keff,
            vb_lu,
            scale,
            v: DMatrix::zeros(0, 0),
            rho,
            w: DMatrix::zeros(nn, np),
            pair_rows: vec![],
            output_rows: vec![],
            minv_rows: vec![],
            candidates,
            factor,
        };
        // Inputs of the pair forces.
        for (kk, pr) in pairs.iter().enumerate() {
            for c in 0..2 {
                let mut g = vec![0.0; n];
                g[dofs[pr.plus[c]]] += 1.0;
                if let Some(mi) = pr.minus {
                    g[dofs[mi[c]]] -= 1.0;
                }
                let w = basis.modal(&basis.input(&g)?)?;
                basis.w.set_column(2 * kk + c, &w);
            }
        }
        basis.pair_rows = (0..np)
            .map(|i| {
                let pr = &pairs[i / 2];
                (0..nn)
                    .map(|j| {
                        let mut x = v[(dofs[pr.plus[i % 2]], j)];
                        if let Some(mi) = pr.minus {
                            x -= v[(dofs[mi[i % 2]], j)];
                        }
                        x
                    })
                    .collect()
            })
            .collect();
        // Output rows: u and v from V; a = -M^-1 (K V_u + D V_v) y + M^-1 (F + E f).
        for &g in outputs {
            let (rows, z) = output_rows(&mlu, &kd, &dd, &v, g)?;
            basis.output_rows.push(rows);
            basis.minv_rows.push(z);
        }
        basis.v = v;
        Ok(basis)
    }

    /// The state-space input of a load vector: `S g = [K_eff^-1 g; K_eff^-1 g / h]`.
    pub(super) fn input(&self, g: &[f64]) -> Result<DVector<C64>, SolveError> {
        let mut x = g.to_vec();
        self.keff.solve_in_place(&mut x)?;
        let n = self.n;
        Ok(DVector::from_fn(2 * n, |i, _| {
            C64::new(if i < n { x[i] } else { x[i - n] / self.h }, 0.0)
        }))
    }

    /// Modal coordinates of a state-space vector: `V^-1 x = Vb^-1 D^-1 x`.
    pub(super) fn modal(&self, x: &DVector<C64>) -> Result<DVector<C64>, SolveError> {
        let xs = DVector::from_fn(x.len(), |i, _| x[i] / self.scale[i]);
        self.vb_lu
            .solve(&xs)
            .ok_or_else(|| err("the modal matrix of the step is singular (a defective mode)"))
    }
}

/// Balanced eigenvectors, step eigenvalues and the balancing diagonal.
type SystemEigen = (DMatrix<C64>, Vec<C64>, Vec<f64>);

/// The balanced eigendecomposition of `A = [[0, I], [-M^-1 K, -M^-1 D]]`:
/// the balanced eigenvectors Vb, the step's eigenvalues
/// `rho = (1 + lambda h) / (1 - lambda h)` and the balancing D (V = D Vb).
/// The eigenvectors of the step matrix `T = (I - hA)^-1 (I + hA)` are those
/// of A; A's eigenvalues are well separated where T's crowd at -1 (the stiff
/// modes), so its eigenvectors come out far more accurately. A is balanced
/// first (powers of two): it mixes metres and metres a second, translations
/// and rotations.
fn system_eigen(
    mlu: &crate::model::BandLu,
    kd: &DMatrix<f64>,
    dd: &DMatrix<f64>,
    h: f64,
) -> Result<SystemEigen, SolveError> {
    let n = kd.nrows();
    let nn = 2 * n;
    let mut ab = DMatrix::<f64>::zeros(nn, nn);
    let mut col = vec![0.0; n];
    for j in 0..n {
        ab[(j, n + j)] = 1.0;
        for (src, off) in [(kd, 0), (dd, n)] {
            col.iter_mut().enumerate().for_each(|(i, c)| *c = src[(i, j)]);
            mlu.solve_in_place(&mut col)?;
            for i in 0..n {
                ab[(n + i, off + j)] = -col[i];
            }
        }
    }
    let scale = crate::solve::modal::balance(&mut ab);
    let eig = faer::Mat::<f64>::from_fn(nn, nn, |i, j| ab[(i, j)])
        .eigen()
        .map_err(|e| {
            err(format!(
                "the eigendecomposition of the system matrix failed: {e:?}"
            ))
        })?;
    let (fu, fs) = (eig.U(), eig.S());
    let vb = DMatrix::<C64>::from_fn(nn, nn, |i, j| {
        let c = fu[(i, j)];
        C64::new(c.re, c.im)
    });
    let one = C64::new(1.0, 0.0);
    let rho: Vec<C64> = (0..nn)
        .map(|j| {
            let l = C64::new(fs[j].re, fs[j].im) * h;
            (one + l) / (one - l)
        })
        .collect();
    Ok((vb, rho, scale))
}

/// The u, v and a rows over the modes of output DOF `g`, and M^-1's row g.
fn output_rows(
    mlu: &crate::model::BandLu,
    kd: &DMatrix<f64>,
    dd: &DMatrix<f64>,
    v: &DMatrix<C64>,
    g: usize,
) -> Result<([Vec<C64>; 3], Vec<f64>), SolveError> {
    let n = kd.nrows();
    let nn = 2 * n;
    let mut z = vec![0.0; n];
    z[g] = 1.0;
    mlu.solve_in_place(&mut z)?; // M symmetric: the row of M^-1
    let zk: Vec<f64> = (0..n).map(|i| (0..n).map(|r| z[r] * kd[(r, i)]).sum()).collect();
    let zd: Vec<f64> = (0..n).map(|i| (0..n).map(|r| z[r] * dd[(r, i)]).sum()).collect();
    let ra: Vec<C64> = (0..nn)
        .map(|j| {
            let mut acc = C64::new(0.0, 0.0);
            for i in 0..n {
                acc -= v[(i, j)] * zk[i] + v[(n + i, j)] * zd[i];
            }
            acc
        })
        .collect();
    let ru: Vec<C64> = (0..nn).map(|j| v[(g, j)]).collect();
    let rv: Vec<C64> = (0..nn).map(|j| v[(n + g, j)]).collect();
    Ok(([ru, rv, ra], z))
}

/// The modes carried: one of each conjugate pair (Im > 0, factor 2) and the
/// real ones (factor 1); every mode with factor 1 if the pairs do not match.
fn conjugate_representatives(rho: &[C64]) -> (Vec<usize>, Vec<f64>) {
    let nn = rho.len();
    let tol_im = 1e-12;
    let pos = rho.iter().filter(|r| r.im > tol_im * r.norm()).count();
    let neg = rho.iter().filter(|r| r.im < -tol_im * r.norm()).count();
    if pos == neg {
        (0..nn)
            .filter(|&j| rho[j].im >= -tol_im * rho[j].norm())
            .map(|j| {
                (
                    j,
                    if rho[j].im > tol_im * rho[j].norm() {
                        2.0
                    } else {
                        1.0
                    },
                )
            })
            .unzip()
    } else {
        ((0..nn).collect(), vec![1.0; nn])
    }
}
