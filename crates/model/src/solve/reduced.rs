//! Craig-Bampton reduction of the linear part for fast time integration.
//!
//! The DOFs where nonlinear forces act (bearing rings, pedestals, gear, die:
//! the *boundary*) stay physical; the other DOFs are represented by
//! - the constraint modes `Psi = -K_ii^-1 K_ib` (static shapes of a unit
//!   boundary displacement),
//! - the fixed-interface normal modes of `(K_ii, M_ii)` below a cut-off
//!   frequency, and
//! - one load-dependent Ritz vector, the interior's static response to the
//!   constant load with the boundary held, `K_ii^-1 F_i`, so that the static
//!   equilibrium (the usual starting point) is represented exactly.
//!
//! The reduced matrices `T^T M T`, `T^T (C + Omega G) T`, `T^T K T` are dense
//! and small (12 + modes + 1). Newmark then runs on them with the same
//! condensed Newton as the band integrator (`super::newmark`), with the
//! predictor as two dense products by precomputed matrices. The reduction is
//! an approximation: its error against the full model is measured in the
//! tests and reported in docs/performance.md.

use super::newmark::{
    add_columns, boundary_newton, invert_small, BoundaryWork, Coefficients, ForceState, NewmarkOptions,
    NonlinearForces, Stats,
};
use super::SolveError;
use crate::model::BandMatrix;
use nalgebra::{DMatrix, DVector};

/// A reduced linear model.
#[derive(Debug, Clone)]
pub struct Reduced {
    /// n x r basis; columns: boundary DOFs (identity there), then modes, then the Ritz vector.
    pub t: DMatrix<f64>,
    pub m: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub k: DMatrix<f64>,
    /// Reduced constant load T^T F.
    pub f: DVector<f64>,
    /// Global indices of the boundary DOFs (the first coordinates of q).
    pub boundary: Vec<usize>,
    /// Number of fixed-interface modes kept, and the highest one's frequency [Hz].
    pub modes: usize,
    pub highest_mode_hz: f64,
}

/// Builds the Craig-Bampton basis with fixed-interface modes up to `cutoff_hz`.
pub fn craig_bampton(
    m: &BandMatrix,
    d: &BandMatrix,
    k: &BandMatrix,
    load: &[f64],
    boundary: &[usize],
    cutoff_hz: f64,
) -> Result<Reduced, SolveError> {
    let n = m.n();
    let (md, kd, dd) = (m.to_dense(), k.to_dense(), d.to_dense());
    let interior: Vec<usize> = (0..n).filter(|i| !boundary.contains(i)).collect();
    let (nb, ni) = (boundary.len(), interior.len());
    let sub = |a: &DMatrix<f64>, r: &[usize], c: &[usize]| {
        DMatrix::from_fn(r.len(), c.len(), |i, j| a[(r[i], c[j])])
    };
    let kii = sub(&kd, &interior, &interior);
    let kib = sub(&kd, &interior, boundary);
    let mii = sub(&md, &interior, &interior);
    let klu = kii.clone().lu();
    let psi = -klu.solve(&kib).ok_or_else(|| {
        cb_error("the interior stiffness is singular: is the shaft held at the boundary DOFs?")
    })?;
    let fi = DVector::from_iterator(ni, interior.iter().map(|&i| load[i]));
    let ritz = klu
        .solve(&fi)
        .ok_or_else(|| cb_error("interior static solve failed"))?;
    let modes = fixed_interface_modes(&kii, &mii, cutoff_hz)?;
    let highest_mode_hz = modes.highest_hz;
    let nm = modes.shapes.len();
    let r = nb + nm + usize::from(ritz.norm() > 0.0);
    let mut t = DMatrix::<f64>::zeros(n, r);
    for (j, &b) in boundary.iter().enumerate() {
        t[(b, j)] = 1.0;
        for (ii, &i) in interior.iter().enumerate() {
            t[(i, j)] = psi[(ii, j)];
        }
    }
    for (c, phi) in modes.shapes.iter().enumerate() {
        for (ii, &i) in interior.iter().enumerate() {
            t[(i, nb + c)] = phi[ii];
        }
    }
    if r > nb + nm {
        for (ii, &i) in interior.iter().enumerate() {
            t[(i, r - 1)] = ritz[ii];
        }
    }
    let tt = t.transpose();
    let mr = &tt * &md * &t;
    let kr = &tt * &kd * &t;
    let dr = &tt * &dd * &t;
    let f = &tt * DVector::from_column_slice(load);
    Ok(Reduced {
        t,
        m: mr,
        d: dr,
        k: kr,
        f,
        boundary: boundary.to_vec(),
        modes: nm,
        highest_mode_hz,
    })
}

fn cb_error(d: &str) -> SolveError {
    SolveError::Numerical {
        what: "Craig-Bampton reduction",
        detail: d.to_string(),
    }
}

/// The M-normalised fixed-interface modes below the cut-off, lowest first.
struct FixedInterfaceModes {
    shapes: Vec<DVector<f64>>,
    /// Frequency of the highest one kept [Hz] (0 if none).
    highest_hz: f64,
}

/// Fixed-interface modes of `(K_ii, M_ii)` up to `cutoff_hz`:
/// L^-1 K_ii L^-T y = lambda y with M_ii = L L^T, phi = L^-T y.
fn fixed_interface_modes(
    kii: &DMatrix<f64>,
    mii: &DMatrix<f64>,
    cutoff_hz: f64,
) -> Result<FixedInterfaceModes, SolveError> {
    let ni = kii.nrows();
    let chol = mii
        .clone()
        .cholesky()
        .ok_or_else(|| cb_error("the interior mass matrix is not positive definite"))?;
    let l = chol.l();
    let linv = l
        .clone()
        .try_inverse()
        .ok_or_else(|| cb_error("singular mass factor"))?;
    let a = &linv * kii * linv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..ni).collect();
    order.sort_by(|&p, &q| {
        eig.eigenvalues[p]
            .partial_cmp(&eig.eigenvalues[q])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let wc2 = (2.0 * std::f64::consts::PI * cutoff_hz).powi(2);
    let kept: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&p| eig.eigenvalues[p] <= wc2)
        .collect();
    let highest_hz = kept
        .last()
        .map(|&p| eig.eigenvalues[p].max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
        .unwrap_or(0.0);
    let shapes = kept
        .iter()
        .map(|&p| linv.transpose() * eig.eigenvectors.column(p)) // M-normalised
        .collect();
    Ok(FixedInterfaceModes { shapes, highest_hz })
}

/// State in reduced coordinates.
#[derive(Debug, Clone)]
pub struct ReducedState {
    pub t: f64,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
}

/// Newmark-beta on a reduced model with the condensed Newton on the boundary.
/// The load is the constant `Reduced::f`.
pub struct ReducedNewmark<F: NonlinearForces> {
    red: Reduced,
    forces: F,
    opts: NewmarkOptions,
    coef: Coefficients,
    /// K_eff^-1 M_r, K_eff^-1 D_r (row-major r x r) and K_eff^-1 f.
    p1: Vec<f64>,
    p2: Vec<f64>,
    g0: Vec<f64>,
    /// Columns of K_eff^-1 for the boundary coordinates (r x nb, column-major).
    z: Vec<f64>,
    zs_inv: Vec<f64>,
    zs: Vec<f64>,
    /// Scratch global vectors the force callback reads at its DOFs.
    ug: Vec<f64>,
    vg: Vec<f64>,
    /// Per-step buffers (pm, pd, w) and the Newton's scratch.
    buf_r: [Vec<f64>; 3],
    bnd: BoundaryWork,
    pub stats: Stats,
}

impl<F: NonlinearForces> ReducedNewmark<F> {
    /// `forces.dofs()` must be exactly `red.boundary`, in the same order.
    pub fn new(red: Reduced, forces: F, opts: NewmarkOptions, n_global: usize) -> Result<Self, SolveError> {
        if forces.dofs() != red.boundary.as_slice() {
            return Err(SolveError::Numerical {
                what: "reduced Newmark",
                detail: "force DOFs differ from the boundary".into(),
            });
        }
        let coef = Coefficients::new(&opts);
        let keff = &red.k + &red.m * coef.a0 + &red.d * coef.a1;
        let inv = keff.try_inverse().ok_or_else(|| SolveError::Numerical {
            what: "reduced Newmark",
            detail: "the reduced effective matrix is singular".into(),
        })?;
        let r = red.m.nrows();
        let nb = red.boundary.len();
        let rm = |a: &DMatrix<f64>| (0..r * r).map(|k| a[(k / r, k % r)]).collect::<Vec<f64>>();
        let p1 = rm(&(&inv * &red.m));
        let p2 = rm(&(&inv * &red.d));
        let g0: Vec<f64> = (&inv * &red.f).iter().copied().collect();
        let mut z = vec![0.0; r * nb];
        for j in 0..nb {
            for i in 0..r {
                z[j * r + i] = inv[(i, j)];
            }
        }
        let zs: Vec<f64> = (0..nb * nb).map(|k| inv[(k / nb, k % nb)]).collect();
        let zs_inv = invert_small(&zs, nb).ok_or_else(|| SolveError::Numerical {
            what: "reduced Newmark",
            detail: "singular boundary compliance".into(),
        })?;
        Ok(ReducedNewmark {
            red,
            forces,
            opts,
            coef,
            p1,
            p2,
            g0,
            z,
            zs_inv,
            zs,
            ug: vec![0.0; n_global],
            vg: vec![0.0; n_global],
            buf_r: [vec![0.0; r], vec![0.0; r], vec![0.0; r]],
            bnd: BoundaryWork::new(nb),
            stats: Stats::default(),
        })
    }

    pub fn reduced(&self) -> &Reduced {
        &self.red
    }

    /// Reduced coordinates of a global state that lies in the basis' span
    /// (the static equilibrium does): least squares.
    pub fn project(&self, u: &[f64]) -> Vec<f64> {
        // Least squares in the Euclidean metric: (T^T T) q = T^T u.
        let tt = self.red.t.transpose();
        let a = &tt * &self.red.t;
        let b = &tt * DVector::from_column_slice(u);
        a.lu()
            .solve(&b)
            .map(|x| x.iter().copied().collect())
            .unwrap_or_else(|| vec![0.0; self.red.m.nrows()])
    }

    /// Consistent initial acceleration: M_r a = f - D_r v - K_r q + T^T E f_s.
    pub fn initial_state(&mut self, t: f64, q: Vec<f64>, v: Vec<f64>) -> Result<ReducedState, SolveError> {
        let r = q.len();
        let qv = DVector::from_column_slice(&q);
        let vv = DVector::from_column_slice(&v);
        let mut rhs = &self.red.f - &self.red.k * &qv - &self.red.d * &vv;
        let nb = self.red.boundary.len();
        let mut fs = vec![0.0; nb];
        for (j, &g) in self.red.boundary.iter().enumerate() {
            self.ug[g] = q[j];
            self.vg[g] = v[j];
        }
        self.forces.eval(
            &ForceState {
                t,
                t_prev: t,
                u: &self.ug,
                v: &self.vg,
            },
            &mut fs,
            None,
            None,
        );
        for j in 0..nb {
            rhs[j] += fs[j];
        }
        let a = self
            .red
            .m
            .clone()
            .lu()
            .solve(&rhs)
            .ok_or_else(|| SolveError::Numerical {
                what: "reduced Newmark",
                detail: "singular reduced mass".into(),
            })?;
        let _ = r;
        Ok(ReducedState {
            t,
            q,
            v,
            a: a.iter().copied().collect(),
        })
    }

    /// One step (see `super::newmark::Newmark::step`, of which this is the dense twin).
    pub fn step(&mut self, s: &mut ReducedState) -> Result<(), SolveError> {
        let r = s.q.len();
        let nb = self.red.boundary.len();
        let c = self.coef;
        let [pm, pd, w] = &mut self.buf_r;
        for i in 0..r {
            (pm[i], pd[i]) = c.predictor(s.q[i], s.v[i], s.a[i]);
        }
        w.copy_from_slice(&self.g0);
        for i in 0..r {
            let (r1, r2) = (&self.p1[i * r..(i + 1) * r], &self.p2[i * r..(i + 1) * r]);
            w[i] += r1.iter().zip(pm.iter()).map(|(a, b)| a * b).sum::<f64>()
                + r2.iter().zip(pd.iter()).map(|(a, b)| a * b).sum::<f64>();
        }
        if nb > 0 {
            let prev = [&s.q[..nb], &s.v[..nb], &s.a[..nb]];
            let bs = c.boundary_step(&self.zs, &self.zs_inv, &w[..nb], prev, s.t, &self.opts);
            boundary_newton(
                &self.forces,
                &self.red.boundary,
                &mut self.ug,
                &mut self.vg,
                &bs,
                &mut self.bnd,
                &mut self.stats,
            )?;
        }
        add_columns(w, &self.z, &self.bnd.f_final);
        for i in 0..r {
            (s.v[i], s.a[i]) = c.update(w[i] - s.q[i], s.v[i], s.a[i]);
            s.q[i] = w[i];
        }
        s.t += c.dt;
        self.stats.steps += 1;
        Ok(())
    }

    /// Global value of DOF `i` from reduced coordinates.
    pub fn global(&self, i: usize, q: &[f64]) -> f64 {
        let row = self.red.t.row(i);
        row.iter().zip(q).map(|(a, b)| a * b).sum()
    }
}
