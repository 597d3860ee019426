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
use nalgebra::{DMatrix, DVector};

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

/// Nonlinear forces on a fixed set of DOFs. `eval` writes the force on each of
/// `dofs()` into `f` and, if asked, `K_t = -df/du` and `C_t = -df/dv` as dense
/// n_s x n_s matrices (row-major) over those DOFs.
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
    /// Z_s = E^T Z (n_s x n_s, row-major).
    zs: DMatrix<f64>,
    opts: NewmarkOptions,
    a0: f64,
    a1: f64,
    pub stats: Stats,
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
        let zs = DMatrix::from_fn(ns, ns, |i, j| z[j * n + dofs[i]]);
        Ok(Newmark {
            m,
            d,
            k,
            lu,
            forces,
            z,
            zs,
            opts,
            a0,
            a1,
            stats: Stats::default(),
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
        // Predictor terms: a_{n+1} = a0 (u - u_n) - a2 v_n - a3 a_n,
        // v_{n+1} = a1 (u - u_n) + b2 v_n + b3 a_n.
        let a2 = 1.0 / (beta * dt);
        let a3 = 1.0 / (2.0 * beta) - 1.0;
        let b2 = 1.0 - gamma / beta;
        let b3 = dt * (1.0 - gamma / (2.0 * beta));
        // r = F + M (a0 u_n + a2 v_n + a3 a_n) + D (a1 u_n - b2 v_n - b3 a_n).
        let mut pm = vec![0.0; n];
        let mut pd = vec![0.0; n];
        for i in 0..n {
            pm[i] = a0 * s.u[i] + a2 * s.v[i] + a3 * s.a[i];
            pd[i] = a1 * s.u[i] - b2 * s.v[i] - b3 * s.a[i];
        }
        let mut w = vec![0.0; n];
        let mut tmp = vec![0.0; n];
        self.m.mul_vec(&pm, &mut w);
        self.d.mul_vec(&pd, &mut tmp);
        for i in 0..n {
            w[i] += tmp[i] + load[i];
        }
        self.lu.solve_in_place(&mut w)?;
        // Newton on the condensed DOFs.
        let dofs = self.forces.dofs().to_vec();
        let ns = dofs.len();
        let mut fs = vec![0.0; ns];
        let mut u_new = w.clone();
        let mut v_new = vec![0.0; n];
        let velocity = |u_new: &[f64], v_new: &mut [f64]| {
            for i in 0..n {
                v_new[i] = a1 * (u_new[i] - s.u[i]) + b2 * s.v[i] + b3 * s.a[i];
            }
        };
        if ns > 0 {
            let mut us: Vec<f64> = dofs.iter().map(|&d| s.u[d] + dt * s.v[d]).collect();
            // Start from the explicit predictor on the nonlinear DOFs, rest from w.
            let mut kt = vec![0.0; ns * ns];
            let mut ct = vec![0.0; ns * ns];
            let mut converged = false;
            let mut last = (f64::INFINITY, f64::INFINITY);
            for it in 1..=self.opts.max_newton {
                for (j, &dj) in dofs.iter().enumerate() {
                    u_new[dj] = us[j];
                }
                velocity(&u_new, &mut v_new);
                kt.iter_mut().for_each(|v| *v = 0.0);
                ct.iter_mut().for_each(|v| *v = 0.0);
                fs.iter_mut().for_each(|v| *v = 0.0);
                self.forces.eval(
                    &ForceState {
                        t: t_new,
                        t_prev: s.t,
                        u: &u_new,
                        v: &v_new,
                    },
                    &mut fs,
                    Some(&mut kt),
                    Some(&mut ct),
                );
                // G(u_s) = u_s - w_s - Z_s f_s.
                let zf = &self.zs * DVector::from_column_slice(&fs);
                let g: Vec<f64> = (0..ns).map(|i| us[i] - w[dofs[i]] - zf[i]).collect();
                // J = I + Z_s (K_t + a1 C_t).
                let s_mat = DMatrix::from_fn(ns, ns, |i, j| kt[i * ns + j] + a1 * ct[i * ns + j]);
                let jac = DMatrix::<f64>::identity(ns, ns) + &self.zs * s_mat;
                let delta =
                    jac.lu()
                        .solve(&DVector::from_vec(g.clone()))
                        .ok_or_else(|| SolveError::Numerical {
                            what: "Newmark",
                            detail: format!("singular Newton matrix at t = {t_new:.6} s"),
                        })?;
                let gn = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let dn = delta.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                for i in 0..ns {
                    us[i] -= delta[i];
                }
                last = (gn, dn);
                self.stats.newton_iterations += 1;
                self.stats.max_newton_iterations = self.stats.max_newton_iterations.max(it);
                if !(gn.is_finite() && dn.is_finite()) {
                    return Err(SolveError::Numerical {
                        what: "Newmark",
                        detail: format!("non-finite state at t = {t_new:.6} s (iteration {it}); the response diverged: check the force models' options and dt"),
                    });
                }
                if gn <= self.opts.tol_residual_m && dn <= self.opts.tol_increment_m {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(SolveError::Numerical {
                    what: "Newmark",
                    detail: format!(
                        "Newton did not converge at t = {t_new:.6} s after {} iterations (residual {:.2e} m, increment {:.2e} m); try a smaller dt",
                        self.opts.max_newton, last.0, last.1
                    ),
                });
            }
            // Final forces at the converged point, and the full state u = w + Z f_s.
            for (j, &dj) in dofs.iter().enumerate() {
                u_new[dj] = us[j];
            }
            velocity(&u_new, &mut v_new);
            fs.iter_mut().for_each(|v| *v = 0.0);
            self.forces.eval(
                &ForceState {
                    t: t_new,
                    t_prev: s.t,
                    u: &u_new,
                    v: &v_new,
                },
                &mut fs,
                None,
                None,
            );
            u_new.copy_from_slice(&w);
            for (j, f) in fs.iter().enumerate() {
                if *f != 0.0 {
                    let col = &self.z[j * n..(j + 1) * n];
                    for i in 0..n {
                        u_new[i] += col[i] * f;
                    }
                }
            }
        }
        velocity(&u_new, &mut v_new);
        let mut a_new = vec![0.0; n];
        for i in 0..n {
            a_new[i] = a0 * (u_new[i] - s.u[i]) - a2 * s.v[i] - a3 * s.a[i];
        }
        if !u_new.iter().all(|x| x.is_finite()) {
            return Err(SolveError::Numerical {
                what: "Newmark",
                detail: format!("non-finite displacement at t = {t_new:.6} s"),
            });
        }
        s.t = t_new;
        s.u = u_new;
        s.v = v_new;
        s.a = a_new;
        self.stats.steps += 1;
        Ok(())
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
        RotorForces {
            rotor,
            dofs,
            omega,
            ramp_s,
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
            let df = d.force(s.u[ix], s.u[iy]);
            f[off] += scale * df.fx;
            f[off + 1] += scale * df.fy;
            let idx = [off, off + 1];
            add_k(&mut kt, &idx, &idx, &df.k, scale);
        }
    }
}

#[cfg(test)]
mod tests;
