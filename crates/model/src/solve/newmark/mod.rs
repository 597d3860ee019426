//! Newmark-beta time integration of the nonlinear rotor,
//! `M a + (C + Omega G) v + K u = F(t) + f_nl(u, v, t)`.
//!
//! # Structure
//! At constant speed the effective matrix `K_eff = K + a0 M + a1 (C + Omega G)`
//! (`a0 = 1/(beta dt^2)`, `a1 = gamma/(beta dt)`) is constant; only the few
//! DOFs where nonlinear forces act (bearing rings and pedestals, the gear node,
//! the die node: 12 DOFs here) change. So `K_eff` is factored once (band LU)
//! and the columns `Z = K_eff^-1 E` for those DOFs are precomputed. A step then
//! costs one band solve for the predictor `w = K_eff^-1 r`, and Newton runs on
//! the condensed unknowns only: `u_s = w_s + Z_s f_s(u_s, v_s(u_s))`, whose
//! Jacobian `I + Z_s (K_t + a1 C_t)` is n_s x n_s. The full state follows as
//! `u = w + Z f_s`. This is exact (no reduction): it is the Woodbury identity
//! applied to the Newton system.
//!
//! # Convergence and errors
//! Newton stops when the condensed residual is below `tol_residual_m` (in
//! displacement units: a force error times the compliance) and the increment
//! below `tol_increment_m`. Failure to converge, or any non-finite value, is an
//! error that names the time step and the reason, never a silent NaN.

use super::SolveError;
use crate::model::{BandLu, BandMatrix, Rotor, DOF_X, DOF_Y};

/// Where the integration starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// From the static equilibrium under the steady loads, at rest.
    Equilibrium,
    /// From u = 0, v = 0.
    Rest,
}

/// What the nonlinear force callback sees at one Newton iterate.
pub struct ForceState<'a> {
    pub t: f64,
    /// Start of the step (for step-averaged quantities).
    pub t_prev: f64,
    pub u: &'a [f64],
    pub v: &'a [f64],
}

/// Nonlinear forces on a fixed set of DOFs. `eval` adds the force on each of
/// `dofs()` into `f` and, if asked, `K_t = -df/du` and `C_t = -df/dv` as dense
/// n_s x n_s matrices (row-major) over those DOFs. It may read `u` and `v` only
/// at its own DOFs: the integrator keeps the other entries stale during Newton.
pub trait NonlinearForces {
    fn dofs(&self) -> &[usize];
    fn eval(&self, s: &ForceState, f: &mut [f64], kt: Option<&mut [f64]>, ct: Option<&mut [f64]>);
}

/// No nonlinear force at all (a linear system).
pub struct NoForces;
impl NonlinearForces for NoForces {
    fn dofs(&self) -> &[usize] {
        &[]
    }
    fn eval(&self, _: &ForceState, _: &mut [f64], _: Option<&mut [f64]>, _: Option<&mut [f64]>) {}
}

#[derive(Debug, Clone, Copy)]
pub struct NewmarkOptions {
    pub dt_s: f64,
    /// 1/2 (average acceleration, unconditionally stable, no numerical damping).
    pub gamma: f64,
    /// 1/4 (average acceleration).
    pub beta: f64,
    pub max_newton: usize,
    pub tol_residual_m: f64,
    pub tol_increment_m: f64,
}

impl Default for NewmarkOptions {
    fn default() -> Self {
        NewmarkOptions {
            dt_s: 1e-4,
            gamma: 0.5,
            beta: 0.25,
            max_newton: 30,
            tol_residual_m: 1e-13,
            tol_increment_m: 1e-13,
        }
    }
}

/// The integrator state: displacement, velocity and acceleration.
#[derive(Debug, Clone)]
pub struct State {
    pub t: f64,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
}

/// Statistics of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    pub steps: usize,
    pub newton_iterations: usize,
    pub max_newton_iterations: usize,
}

/// A prepared Newmark integrator for a fixed dt and speed.
pub struct Newmark<'a, F: NonlinearForces> {
    m: &'a BandMatrix,
    d: BandMatrix,
    k: &'a BandMatrix,
    lu: BandLu,
    forces: F,
    /// Z = K_eff^-1 E, column j for nonlinear DOF j (n x n_s, column-major).
    z: Vec<f64>,
    opts: NewmarkOptions,
    a0: f64,
    a1: f64,
    pub stats: Stats,
    work: Work,
}

/// Buffers reused by every step, so a step allocates nothing.
struct Work {
    pm: Vec<f64>,
    pd: Vec<f64>,
    w: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    /// Boundary gathers of w, u, v and a of the previous step.
    bw: Vec<f64>,
    bu: Vec<f64>,
    bv: Vec<f64>,
    ba: Vec<f64>,
    /// Z_s and Z_s^-1 row-major: the Newton system (I + Z_s S) d = g is solved
    /// as (Z_s^-1 + S) d = Z_s^-1 g, which needs no matrix product per iteration.
    zs: Vec<f64>,
    zs_inv: Vec<f64>,
    bnd: BoundaryWork,
}

impl<'a, F: NonlinearForces> Newmark<'a, F> {
    /// Prepares the integrator: `d = C + Omega G` is the damping-plus-gyroscopic matrix.
    pub fn new(
        m: &'a BandMatrix,
        d: BandMatrix,
        k: &'a BandMatrix,
        forces: F,
        opts: NewmarkOptions,
    ) -> Result<Self, SolveError> {
        if !(opts.dt_s > 0.0 && opts.dt_s.is_finite()) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: format!("dt = {} s must be positive", opts.dt_s),
            });
        }
        if !(opts.beta > 0.0 && opts.gamma >= 0.5) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: "need beta > 0 and gamma >= 1/2".into(),
            });
        }
        let dt = opts.dt_s;
        let a0 = 1.0 / (opts.beta * dt * dt);
        let a1 = opts.gamma / (opts.beta * dt);
        let mut keff = k.clone();
        keff.axpy(a0, m);
        keff.axpy(a1, &d);
        let lu = keff.lu()?;
        let n = m.n();
        let dofs = forces.dofs().to_vec();
        let ns = dofs.len();
        let mut z = vec![0.0; n * ns];
        for (j, &dj) in dofs.iter().enumerate() {
            let col = &mut z[j * n..(j + 1) * n];
            col[dj] = 1.0;
            lu.solve_in_place(col)?;
        }
        let zs_rm: Vec<f64> = (0..ns * ns).map(|k| z[(k % ns) * n + dofs[k / ns]]).collect();
        let zs_inv = invert_small(&zs_rm, ns).ok_or_else(|| SolveError::Numerical {
            what: "Newmark",
            detail: "the condensed compliance of the nonlinear DOFs is singular".into(),
        })?;
        let work = Work {
            pm: vec![0.0; n],
            pd: vec![0.0; n],
            w: vec![0.0; n],
            u: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
            bw: vec![0.0; ns],
            bu: vec![0.0; ns],
            bv: vec![0.0; ns],
            ba: vec![0.0; ns],
            zs: zs_rm,
            zs_inv,
            bnd: BoundaryWork::new(ns),
        };
        Ok(Newmark {
            m,
            d,
            k,
            lu,
            forces,
            z,
            opts,
            a0,
            a1,
            stats: Stats::default(),
            work,
        })
    }

    pub fn forces(&self) -> &F {
        &self.forces
    }

    /// Consistent initial acceleration: M a = F - D v - K u + f_nl.
    pub fn initial_state(&self, t: f64, u: Vec<f64>, v: Vec<f64>, load: &[f64]) -> Result<State, SolveError> {
        let n = u.len();
        let mut r = load.to_vec();
        let mut tmp = vec![0.0; n];
        self.k.mul_vec(&u, &mut tmp);
        r.iter_mut().zip(&tmp).for_each(|(a, b)| *a -= b);
        self.d.mul_vec(&v, &mut tmp);
        r.iter_mut().zip(&tmp).for_each(|(a, b)| *a -= b);
        let dofs = self.forces.dofs();
        let mut fs = vec![0.0; dofs.len()];
        self.forces.eval(
            &ForceState {
                t,
                t_prev: t,
                u: &u,
                v: &v,
            },
            &mut fs,
            None,
            None,
        );
        for (j, &dj) in dofs.iter().enumerate() {
            r[dj] += fs[j];
        }
        self.m.lu()?.solve_in_place(&mut r)?;
        Ok(State { t, u, v, a: r })
    }

    /// Advances `s` by one step under the linear load `load` at the new time.
    pub fn step(&mut self, s: &mut State, load: &[f64]) -> Result<(), SolveError> {
        let n = s.u.len();
        let dt = self.opts.dt_s;
        let (beta, gamma) = (self.opts.beta, self.opts.gamma);
        let (a0, a1) = (self.a0, self.a1);
        let t_new = s.t + dt;
        // a_{n+1} = a0 (u - u_n) - a2 v_n - a3 a_n,  v_{n+1} = a1 (u - u_n) + b2 v_n + b3 a_n.
        let a2 = 1.0 / (beta * dt);
        let a3 = 1.0 / (2.0 * beta) - 1.0;
        let b2 = 1.0 - gamma / beta;
        let b3 = dt * (1.0 - gamma / (2.0 * beta));
        let wk = &mut self.work;
        // Predictor: w = K_eff^-1 (F + M (a0 u_n + a2 v_n + a3 a_n) + D (a1 u_n - b2 v_n - b3 a_n)).
        for i in 0..n {
            wk.pm[i] = a0 * s.u[i] + a2 * s.v[i] + a3 * s.a[i];
            wk.pd[i] = a1 * s.u[i] - b2 * s.v[i] - b3 * s.a[i];
        }
        wk.w.copy_from_slice(load);
        self.m.mul_vec_add(&wk.pm, &mut wk.w);
        self.d.mul_vec_add(&wk.pd, &mut wk.w);
        self.lu.solve_in_place(&mut wk.w)?;
        let dofs = self.forces.dofs();
        let ns = dofs.len();
        wk.u.copy_from_slice(&wk.w);
        if ns > 0 {
            for (j, &dj) in dofs.iter().enumerate() {
                wk.bw[j] = wk.w[dj];
                wk.bu[j] = s.u[dj];
                wk.bv[j] = s.v[dj];
                wk.ba[j] = s.a[dj];
            }
            let bs = BoundaryStep {
                zs: &wk.zs,
                zs_inv: &wk.zs_inv,
                w: &wk.bw,
                u: &wk.bu,
                v: &wk.bv,
                a: &wk.ba,
                a1,
                b2,
                b3,
                dt,
                t_prev: s.t,
                t_new,
                opts: &self.opts,
            };
            boundary_newton(
                &self.forces,
                dofs,
                &mut wk.u,
                &mut wk.v,
                &bs,
                &mut wk.bnd,
                &mut self.stats,
            )?;
            // Full state u = w + Z f_s.
            wk.u.copy_from_slice(&wk.w);
            for j in 0..ns {
                let f = wk.bnd.f_final[j];
                if f != 0.0 {
                    let col = &self.z[j * n..(j + 1) * n];
                    for i in 0..n {
                        wk.u[i] += col[i] * f;
                    }
                }
            }
        }
        for i in 0..n {
            let du = wk.u[i] - s.u[i];
            wk.v[i] = a1 * du + b2 * s.v[i] + b3 * s.a[i];
            wk.a[i] = a0 * du - a2 * s.v[i] - a3 * s.a[i];
        }
        if !wk.u.iter().all(|x| x.is_finite()) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: format!("non-finite displacement at t = {t_new:.6} s"),
            });
        }
        s.t = t_new;
        std::mem::swap(&mut s.u, &mut wk.u);
        std::mem::swap(&mut s.v, &mut wk.v);
        std::mem::swap(&mut s.a, &mut wk.a);
        self.stats.steps += 1;
        Ok(())
    }
}

/// Scratch space of the condensed Newton.
pub(crate) struct BoundaryWork {
    us: Vec<f64>,
    fs: Vec<f64>,
    g: Vec<f64>,
    rhs: Vec<f64>,
    /// Forces at the converged boundary state (first order from the last iterate).
    pub(crate) f_final: Vec<f64>,
    kt: Vec<f64>,
    ct: Vec<f64>,
    jac: Vec<f64>,
}

impl BoundaryWork {
    pub(crate) fn new(nb: usize) -> Self {
        BoundaryWork {
            us: vec![0.0; nb],
            fs: vec![0.0; nb],
            g: vec![0.0; nb],
            rhs: vec![0.0; nb],
            f_final: vec![0.0; nb],
            kt: vec![0.0; nb * nb],
            ct: vec![0.0; nb * nb],
            jac: vec![0.0; nb * nb],
        }
    }
}

/// One step's data for the condensed Newton on the boundary (nonlinear) DOFs.
pub(crate) struct BoundaryStep<'a> {
    /// Z_s and its inverse, row-major nb x nb.
    pub zs: &'a [f64],
    pub zs_inv: &'a [f64],
    /// The linear predictor and the previous state at the boundary.
    pub w: &'a [f64],
    pub u: &'a [f64],
    pub v: &'a [f64],
    pub a: &'a [f64],
    pub a1: f64,
    pub b2: f64,
    pub b3: f64,
    pub dt: f64,
    pub t_prev: f64,
    pub t_new: f64,
    pub opts: &'a NewmarkOptions,
}

/// Newton on `G(u_s) = u_s - w_s - Z_s f_s(u_s, v_s(u_s)) = 0`, shared by the
/// band and the reduced integrator. `ug`, `vg` are global scratch vectors the
/// force callback reads at `dofs`. On success `wk.f_final` holds the forces.
pub(crate) fn boundary_newton<F: NonlinearForces>(
    forces: &F,
    dofs: &[usize],
    ug: &mut [f64],
    vg: &mut [f64],
    st: &BoundaryStep,
    wk: &mut BoundaryWork,
    stats: &mut Stats,
) -> Result<(), SolveError> {
    let nb = dofs.len();
    let t_new = st.t_new;
    for j in 0..nb {
        wk.us[j] = st.u[j] + st.dt * st.v[j];
    }
    let mut last = (f64::INFINITY, f64::INFINITY);
    for it in 1..=st.opts.max_newton {
        for (j, &dj) in dofs.iter().enumerate() {
            ug[dj] = wk.us[j];
            vg[dj] = st.a1 * (wk.us[j] - st.u[j]) + st.b2 * st.v[j] + st.b3 * st.a[j];
        }
        wk.kt.iter_mut().for_each(|v| *v = 0.0);
        wk.ct.iter_mut().for_each(|v| *v = 0.0);
        wk.fs.iter_mut().for_each(|v| *v = 0.0);
        forces.eval(
            &ForceState {
                t: t_new,
                t_prev: st.t_prev,
                u: ug,
                v: vg,
            },
            &mut wk.fs,
            Some(&mut wk.kt),
            Some(&mut wk.ct),
        );
        // S = K_t + a1 C_t (kept in kt); solve (Z_s^-1 + S) d = Z_s^-1 g.
        for k in 0..nb * nb {
            wk.kt[k] += st.a1 * wk.ct[k];
        }
        let mut gn = 0.0f64;
        for r in 0..nb {
            let zr = &st.zs[r * nb..(r + 1) * nb];
            let zf: f64 = zr.iter().zip(&wk.fs).map(|(z, f)| z * f).sum();
            wk.g[r] = wk.us[r] - st.w[r] - zf;
            gn = gn.max(wk.g[r].abs());
        }
        for r in 0..nb {
            let zi = &st.zs_inv[r * nb..(r + 1) * nb];
            wk.rhs[r] = zi.iter().zip(&wk.g).map(|(a, b)| a * b).sum();
            for c in 0..nb {
                wk.jac[r * nb + c] = zi[c] + wk.kt[r * nb + c];
            }
        }
        if !solve_small(&mut wk.jac, &mut wk.rhs, nb) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: format!("singular Newton matrix at t = {t_new:.6} s"),
            });
        }
        let dn = wk.rhs.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for i in 0..nb {
            wk.us[i] -= wk.rhs[i];
        }
        last = (gn, dn);
        stats.newton_iterations += 1;
        stats.max_newton_iterations = stats.max_newton_iterations.max(it);
        if !(gn.is_finite() && dn.is_finite()) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: format!(
                    "non-finite state at t = {t_new:.6} s (iteration {it}); the response diverged: check the force models' options and dt"
                ),
            });
        }
        if gn <= st.opts.tol_residual_m && dn <= st.opts.tol_increment_m {
            // Forces at the final iterate to first order: f(u - d) = f + S d.
            for r in 0..nb {
                let sd: f64 = (0..nb).map(|c| wk.kt[r * nb + c] * wk.rhs[c]).sum();
                wk.f_final[r] = wk.fs[r] + sd;
            }
            return Ok(());
        }
    }
    Err(SolveError::Numerical {
        what: "Newmark",
        detail: format!(
            "Newton did not converge at t = {t_new:.6} s after {} iterations (residual {:.2e} m, increment {:.2e} m); try a smaller dt",
            st.opts.max_newton, last.0, last.1
        ),
    })
}

/// Inverse of a small dense row-major n x n matrix, column by column with
/// [`solve_small`]; None if singular.
pub(crate) fn invert_small(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let mut m = a.to_vec();
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        if !solve_small(&mut m, &mut e, n) {
            return None;
        }
        for r in 0..n {
            inv[r * n + c] = e[r];
        }
    }
    Some(inv)
}

/// Solves the small dense system `a x = b` in place (Gaussian elimination with
/// partial pivoting; `a` row-major n x n, overwritten). False if singular.
pub(crate) fn solve_small(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    let b = &mut b[..n];
    for k in 0..n {
        let mut p = k;
        let mut best = a[k * n + k].abs();
        for r in k + 1..n {
            let v = a[r * n + k].abs();
            if v > best {
                best = v;
                p = r;
            }
        }
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        if p != k {
            let (top, bottom) = a.split_at_mut(p * n);
            top[k * n..k * n + n].swap_with_slice(&mut bottom[..n]);
            b.swap(k, p);
        }
        let (upper, lower) = a.split_at_mut((k + 1) * n);
        let pivot_row = &upper[k * n + k..k * n + n];
        let piv = pivot_row[0];
        let bk = b[k];
        for (ri, row) in lower.chunks_exact_mut(n).enumerate() {
            let f = row[k] / piv;
            if f != 0.0 {
                for (x, y) in row[k..].iter_mut().zip(pivot_row) {
                    *x -= f * y;
                }
                b[k + 1 + ri] -= f * bk;
            }
        }
    }
    for k in (0..n).rev() {
        let row = &a[k * n..k * n + n];
        let acc: f64 = row[k + 1..].iter().zip(&b[k + 1..]).map(|(x, y)| x * y).sum();
        b[k] = (b[k] - acc) / row[k];
    }
    true
}

#[cfg(test)]
mod small_tests {
    #[test]
    fn small_solver_should_match_nalgebra_on_a_matrix_that_needs_pivoting() {
        let n = 12;
        let mut st = 11u64;
        let mut rnd = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((st >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a: Vec<f64> = (0..n * n)
            .map(|k| if k % (n + 1) == 0 { 1e-6 * rnd() } else { rnd() })
            .collect();
        let b: Vec<f64> = (0..n).map(|_| rnd()).collect();
        let (mut a2, mut x) = (a.clone(), b.clone());
        assert!(super::solve_small(&mut a2, &mut x, n));
        let am = nalgebra::DMatrix::from_row_slice(n, n, &a);
        let xr = am.lu().solve(&nalgebra::DVector::from_vec(b)).unwrap();
        for i in 0..n {
            assert!((x[i] - xr[i]).abs() < 1e-9 * xr.amax(), "{i}");
        }
    }
}

/// The rotor's nonlinear forces over its nonlinear DOFs: bearing contacts
/// (with the cage turning), the full gear mesh (time-varying stiffness,
/// transmission error, backlash, step-averaged friction, unbalance) and the
/// die extrusion force (times a load ramp).
pub struct RotorForces<'a> {
    rotor: &'a Rotor,
    dofs: Vec<usize>,
    pub omega: f64,
    /// Die force ramp: full load after this time [s] (0 = no ramp).
    pub ramp_s: f64,
    /// The die's resultant tabulated over +-2 mm of eccentricity (1 um steps).
    die_table: Option<crate::model::die::DieTable>,
}

impl<'a> RotorForces<'a> {
    pub fn new(rotor: &'a Rotor, omega: f64, ramp_s: f64) -> Self {
        let mut dofs = Vec::new();
        for (bi, b) in rotor.bearings.iter().enumerate() {
            if let (Some(px), Some(py)) = (rotor.dofs.pedestal(bi, 0), rotor.dofs.pedestal(bi, 1)) {
                dofs.extend([
                    rotor.dofs.node(b.node, DOF_X),
                    rotor.dofs.node(b.node, DOF_Y),
                    px,
                    py,
                ]);
            }
        }
        if let Some(g) = &rotor.gear {
            dofs.extend([rotor.dofs.node(g.node, DOF_X), rotor.dofs.node(g.node, DOF_Y)]);
        }
        if let Some(d) = &rotor.die {
            dofs.extend([rotor.dofs.node(d.node, DOF_X), rotor.dofs.node(d.node, DOF_Y)]);
        }
        let die_table = rotor.die.as_ref().map(|d| {
            crate::model::die::DieTable::new(d, d.eccentricity_m - 2e-3, d.eccentricity_m + 2e-3, 1e-6)
        });
        RotorForces {
            rotor,
            dofs,
            omega,
            ramp_s,
            die_table,
        }
    }

    fn ramp(&self, t: f64) -> f64 {
        if self.ramp_s > 0.0 && t < self.ramp_s {
            let x = t / self.ramp_s;
            x * x * (3.0 - 2.0 * x)
        } else {
            1.0
        }
    }
}

impl NonlinearForces for RotorForces<'_> {
    fn dofs(&self) -> &[usize] {
        &self.dofs
    }

    fn eval(&self, s: &ForceState, f: &mut [f64], mut kt: Option<&mut [f64]>, mut ct: Option<&mut [f64]>) {
        let r = self.rotor;
        let ns = self.dofs.len();
        let mut off = 0;
        let add_k =
            |kt: &mut Option<&mut [f64]>, rows: &[usize], cols: &[usize], m: &[[f64; 2]; 2], scale: f64| {
                if let Some(k) = kt.as_deref_mut() {
                    for (a, &ri) in rows.iter().enumerate() {
                        for (b, &ci) in cols.iter().enumerate() {
                            k[ri * ns + ci] += scale * m[a][b];
                        }
                    }
                }
            };
        for (bi, b) in r.bearings.iter().enumerate() {
            if r.dofs.pedestal(bi, 0).is_none() {
                continue;
            }
            let (sx, sy, px, py) = (
                s.u[self.dofs[off]],
                s.u[self.dofs[off + 1]],
                s.u[self.dofs[off + 2]],
                s.u[self.dofs[off + 3]],
            );
            let cage = b.contact.cage_speed(self.omega) * s.t;
            let cf = b.contact.force(sx - px, sy - py, cage);
            f[off] += cf.fx;
            f[off + 1] += cf.fy;
            f[off + 2] -= cf.fx;
            f[off + 3] -= cf.fy;
            let kk = [[cf.kxx, cf.kxy], [cf.kxy, cf.kyy]];
            let (sh, pe) = ([off, off + 1], [off + 2, off + 3]);
            add_k(&mut kt, &sh, &sh, &kk, 1.0);
            add_k(&mut kt, &pe, &pe, &kk, 1.0);
            add_k(&mut kt, &sh, &pe, &kk, -1.0);
            add_k(&mut kt, &pe, &sh, &kk, -1.0);
            off += 4;
        }
        if let Some(g) = &r.gear {
            let (ix, iy) = (self.dofs[off], self.dofs[off + 1]);
            let lambda = super::super::model::GearMesh::friction_sign_average(
                g.phase(self.omega, s.t_prev),
                g.phase(self.omega, s.t),
            );
            let mf = g.force(s.u[ix], s.u[iy], s.v[ix], s.v[iy], s.t, self.omega, lambda, true);
            f[off] += mf.fx;
            f[off + 1] += mf.fy;
            let idx = [off, off + 1];
            add_k(&mut kt, &idx, &idx, &mf.k, 1.0);
            add_k(&mut ct, &idx, &idx, &mf.c, 1.0);
            off += 2;
        }
        if let Some(d) = &r.die {
            let (ix, iy) = (self.dofs[off], self.dofs[off + 1]);
            let scale = self.ramp(s.t);
            let df = d.force_with(s.u[ix], s.u[iy], |e| {
                self.die_table
                    .as_ref()
                    .and_then(|t| t.get(e))
                    .unwrap_or_else(|| d.local_force(e))
            });
            f[off] += scale * df.fx;
            f[off + 1] += scale * df.fy;
            let idx = [off, off + 1];
            add_k(&mut kt, &idx, &idx, &df.k, scale);
        }
    }
}

#[cfg(test)]
mod tests;
