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
/// The force interface lives with the model; the integrators consume it.
pub use crate::model::forces::{ForceState, NoForces, NonlinearForces, RotorForces};
use crate::model::{BandLu, BandMatrix};

mod dense;
pub(crate) use dense::{invert_small, solve_fixed, solve_small};

/// Where the integration starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// From the static equilibrium under the steady loads, at rest.
    Equilibrium,
    /// From u = 0, v = 0.
    Rest,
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

/// The Newmark coefficients of one dt, shared by the band and the reduced
/// integrator: `a_{n+1} = a0 (u - u_n) - a2 v_n - a3 a_n` and
/// `v_{n+1} = a1 (u - u_n) + b2 v_n + b3 a_n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Coefficients {
    pub dt: f64,
    pub a0: f64,
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub b2: f64,
    pub b3: f64,
}

impl Coefficients {
    pub(crate) fn new(opts: &NewmarkOptions) -> Coefficients {
        let dt = opts.dt_s;
        let (beta, gamma) = (opts.beta, opts.gamma);
        Coefficients {
            dt,
            a0: 1.0 / (beta * dt * dt),
            a1: gamma / (beta * dt),
            a2: 1.0 / (beta * dt),
            a3: 1.0 / (2.0 * beta) - 1.0,
            b2: 1.0 - gamma / beta,
            b3: dt * (1.0 - gamma / (2.0 * beta)),
        }
    }

    /// The predictor's parts at one DOF: `pm = a0 u + a2 v + a3 a` (times M)
    /// and `pd = a1 u - b2 v - b3 a` (times D).
    #[inline]
    pub(crate) fn predictor(&self, u: f64, v: f64, a: f64) -> (f64, f64) {
        (
            self.a0 * u + self.a2 * v + self.a3 * a,
            self.a1 * u - self.b2 * v - self.b3 * a,
        )
    }

    /// Velocity and acceleration at the new time from the displacement increment.
    #[inline]
    pub(crate) fn update(&self, du: f64, v: f64, a: f64) -> (f64, f64) {
        (
            self.a1 * du + self.b2 * v + self.b3 * a,
            self.a0 * du - self.a2 * v - self.a3 * a,
        )
    }

    /// The condensed Newton's data for the step from `t_prev`.
    #[inline]
    pub(crate) fn boundary_step<'a>(
        &'a self,
        zs: &'a [f64],
        zs_inv: &'a [f64],
        w: &'a [f64],
        prev: [&'a [f64]; 3],
        t_prev: f64,
        opts: &'a NewmarkOptions,
    ) -> BoundaryStep<'a> {
        BoundaryStep {
            zs,
            zs_inv,
            w,
            u: prev[0],
            v: prev[1],
            a: prev[2],
            c: self,
            t_prev,
            t_new: t_prev + self.dt,
            opts,
        }
    }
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
    coef: Coefficients,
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
        let coef = Coefficients::new(&opts);
        let mut keff = k.clone();
        keff.axpy(coef.a0, m);
        keff.axpy(coef.a1, &d);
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
            coef,
            stats: Stats::default(),
            work,
        })
    }

    pub fn forces(&self) -> &F {
        &self.forces
    }

    /// Consistent initial acceleration: M a = F - D v - K u + f_nl.
    pub fn initial_state(&self, t: f64, u: Vec<f64>, v: Vec<f64>, load: &[f64]) -> Result<State, SolveError> {
        self.continued_state(t, t, u, v, load)
    }

    /// [`Newmark::initial_state`] for a state a run reached at `t` with a
    /// step from `t_prev`: the forces that average over the step (the gear's
    /// friction sign) are those the run had, not their value at the instant
    /// `t` (a continuation that took the instant's value would kick the
    /// rotor whenever it falls on a step with a friction-sign change).
    pub fn continued_state(
        &self,
        t: f64,
        t_prev: f64,
        u: Vec<f64>,
        v: Vec<f64>,
        load: &[f64],
    ) -> Result<State, SolveError> {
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
                t_prev,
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
        let c = self.coef;
        let t_new = s.t + c.dt;
        let wk = &mut self.work;
        // Predictor: w = K_eff^-1 (F + M (a0 u_n + a2 v_n + a3 a_n) + D (a1 u_n - b2 v_n - b3 a_n)).
        for i in 0..n {
            (wk.pm[i], wk.pd[i]) = c.predictor(s.u[i], s.v[i], s.a[i]);
        }
        wk.w.copy_from_slice(load);
        self.m.mul_vec_add(&wk.pm, &mut wk.w);
        self.d.mul_vec_add(&wk.pd, &mut wk.w);
        self.lu.solve_in_place(&mut wk.w)?;
        let dofs = self.forces.dofs();
        wk.u.copy_from_slice(&wk.w);
        if !dofs.is_empty() {
            wk.gather_boundary(dofs, s);
            let bs = c.boundary_step(
                &wk.zs,
                &wk.zs_inv,
                &wk.bw,
                [&wk.bu, &wk.bv, &wk.ba],
                s.t,
                &self.opts,
            );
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
            add_columns(&mut wk.u, &self.z, &wk.bnd.f_final);
        }
        for i in 0..n {
            (wk.v[i], wk.a[i]) = c.update(wk.u[i] - s.u[i], s.v[i], s.a[i]);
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

impl Work {
    /// Gathers the predictor and the previous state at the boundary DOFs.
    #[inline]
    fn gather_boundary(&mut self, dofs: &[usize], s: &State) {
        for (j, &dj) in dofs.iter().enumerate() {
            self.bw[j] = self.w[dj];
            self.bu[j] = s.u[dj];
            self.bv[j] = s.v[dj];
            self.ba[j] = s.a[dj];
        }
    }
}

/// `x += sum_j f_j z_j` over the columns `z_j` (column-major, `x.len()` long)
/// whose force is not zero.
#[inline]
pub(crate) fn add_columns(x: &mut [f64], z: &[f64], f: &[f64]) {
    let n = x.len();
    for (j, &fj) in f.iter().enumerate() {
        if fj != 0.0 {
            let col = &z[j * n..(j + 1) * n];
            for i in 0..n {
                x[i] += col[i] * fj;
            }
        }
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
    pub c: &'a Coefficients,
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
        wk.us[j] = st.u[j] + st.c.dt * st.v[j];
    }
    let mut last = (f64::INFINITY, f64::INFINITY);
    for it in 1..=st.opts.max_newton {
        wk.eval_forces(forces, dofs, ug, vg, st);
        let gn = wk.newton_system(st);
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
            wk.final_forces();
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

impl BoundaryWork {
    /// Scatters the iterate `us` (and its Newmark velocity) into the global
    /// scratch vectors and evaluates the forces and tangents there.
    #[inline]
    fn eval_forces<F: NonlinearForces>(
        &mut self,
        forces: &F,
        dofs: &[usize],
        ug: &mut [f64],
        vg: &mut [f64],
        st: &BoundaryStep,
    ) {
        let c = st.c;
        for (j, &dj) in dofs.iter().enumerate() {
            ug[dj] = self.us[j];
            vg[dj] = c.a1 * (self.us[j] - st.u[j]) + c.b2 * st.v[j] + c.b3 * st.a[j];
        }
        self.kt.iter_mut().for_each(|v| *v = 0.0);
        self.ct.iter_mut().for_each(|v| *v = 0.0);
        self.fs.iter_mut().for_each(|v| *v = 0.0);
        forces.eval(
            &ForceState {
                t: st.t_new,
                t_prev: st.t_prev,
                u: ug,
                v: vg,
            },
            &mut self.fs,
            Some(&mut self.kt),
            Some(&mut self.ct),
        );
    }

    /// The residual `g = u_s - w_s - Z_s f_s` and the system
    /// `(Z_s^-1 + S) d = Z_s^-1 g` with `S = K_t + a1 C_t` (kept in `kt`);
    /// returns max |g|.
    #[inline]
    fn newton_system(&mut self, st: &BoundaryStep) -> f64 {
        let nb = self.us.len();
        for k in 0..nb * nb {
            self.kt[k] += st.c.a1 * self.ct[k];
        }
        let mut gn = 0.0f64;
        for r in 0..nb {
            let zr = &st.zs[r * nb..(r + 1) * nb];
            let zf: f64 = zr.iter().zip(&self.fs).map(|(z, f)| z * f).sum();
            self.g[r] = self.us[r] - st.w[r] - zf;
            gn = gn.max(self.g[r].abs());
        }
        for r in 0..nb {
            let zi = &st.zs_inv[r * nb..(r + 1) * nb];
            self.rhs[r] = zi.iter().zip(&self.g).map(|(a, b)| a * b).sum();
            for c in 0..nb {
                self.jac[r * nb + c] = zi[c] + self.kt[r * nb + c];
            }
        }
        gn
    }

    /// Forces at the final iterate to first order: f(u - d) = f + S d.
    #[inline]
    fn final_forces(&mut self) {
        let nb = self.us.len();
        for r in 0..nb {
            let sd: f64 = (0..nb).map(|c| self.kt[r * nb + c] * self.rhs[c]).sum();
            self.f_final[r] = self.fs[r] + sd;
        }
    }
}

#[cfg(test)]
mod tests;
