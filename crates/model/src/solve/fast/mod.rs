//! The fast integrator: Newmark's average-acceleration rule on the full
//! linear model, run in its *discrete modal coordinates*, with a condensed
//! Newton on the pair coordinates of the nonlinear forces.
//!
//! # Why it is exact in the linear part
//! For a linear system, Newmark with beta = 1/4, gamma = 1/2 is the
//! trapezoidal rule on the first-order form `x' = A x + B g`, `x = [u; v]`:
//! `x_{n+1} = T x_n + S (g_n + g_{n+1})` with `T = (I - hA)^-1 (I + hA)`,
//! `S = h (I - hA)^-1 B`, `h = dt / 2`. Both are built column by column from
//! the band factorisation of `K_eff = K + M / h^2 + D / h` that the
//! reference integrator uses. `T` is diagonalised once, `T = V diag(rho) V^-1`;
//! in the coordinates `y = V^-1 x` every mode advances on its own,
//! `y_{n+1} = rho y_n + w (f_n + f_{n+1}) + 2 g_F`. Keeping every mode
//! reproduces the reference integrator's discrete response to rounding (the
//! test `all_modes_reproduce_the_reference`): it is the same recurrence in
//! other coordinates, not an approximation of the continuous model, so it
//! keeps Newmark's period error and the response of the stiff modes that
//! Newmark maps near the Nyquist frequency.
//!
//! # What makes it fast
//! - A step costs `2 n_p K` complex-by-real products (K modes, n_p pair
//!   coordinates) and one n_p x n_p solve, instead of two band products, a
//!   band substitution and a 12 x 12 solve over 88 DOFs. Conjugate pairs are
//!   carried once (`K` is about half the number of states).
//! - **Newton runs on pair coordinates** ([`PairForces`]): a bearing's Hertz
//!   force depends only on the ring-to-pedestal displacement, so 8 unknowns
//!   instead of 12 for the bundled machine, with a 2 x 2 block-diagonal
//!   tangent.
//! - **One linearised iteration is usually enough**: the iteration stops
//!   when the largest increment is below `tol_increment_m` (1e-8 m; the
//!   reference uses 1e-13 m) and takes the forces at the accepted point to
//!   first order, `f + S d`. What that leaves is second order in the last
//!   increment: for a Hertz ball `f'' d^2 / 2` with `f'' = 0.75 C_b
//!   delta^-1/2`, 1e-4 N at d = 1e-8 m and delta = 10 um, against contact
//!   forces of kN.
//! - **Optionally, fewer modes** (`max_modes`): the modes with the least
//!   input-to-output gain are replaced by their discrete static response,
//!   exact for a constant load. The accuracy of every choice is measured
//!   against the reference in `crates/model/tests/fast_integrator.rs` and
//!   docs/performance.md.

use super::newmark::{NewmarkOptions, Stats};
use super::SolveError;
use crate::model::{BandMatrix, PairDofs, PairForce, PairForces};
use nalgebra::{Complex, DVector};

mod basis;
mod kernel;
mod setup;
pub use basis::ModalBasis;
pub(crate) use kernel::dot;
use kernel::{advance, has_avx2_fma, LANES};

type C64 = Complex<f64>;

/// The most pair coordinates the condensed system supports (8 pairs).
pub const MAX_PAIR_COORDS: usize = 16;

/// Options of the fast integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FastOptions {
    /// Keep at most this many modes (conjugate pairs count once); None keeps
    /// every mode, which makes the linear part exact.
    pub max_modes: Option<usize>,
    /// The linearised Newton stops when the largest increment is below this [m].
    pub tol_increment_m: f64,
    /// Iterations before the step is declared failed.
    pub max_newton: usize,
}

impl Default for FastOptions {
    fn default() -> Self {
        FastOptions {
            max_modes: None,
            tol_increment_m: 1e-8,
            max_newton: 30,
        }
    }
}

/// A recorded output: one DOF's displacement, velocity and acceleration.
#[derive(Debug, Clone)]
pub(super) struct Output {
    /// Coefficient rows over the kept modes (real and imaginary parts, the
    /// conjugate factor included) for u, v and a, packed in blocks of
    /// [`LANES`] modes for `kernel::output_rows` (zero-padded).
    rows: Vec<f64>,
    /// Direct terms: the truncated modes' static part and, for the
    /// acceleration, `M^-1 (F + E f)`: `value += d . f + d0`.
    direct: [([f64; MAX_PAIR_COORDS], f64); 3],
}

/// The integrator state in modal coordinates.
#[derive(Debug, Clone)]
pub struct FastState {
    pub t: f64,
    /// `z = rho y_n + w f_n + 2 g_F`: the part of the next state known at
    /// the start of the step (real and imaginary parts).
    zr: Vec<f64>,
    zi: Vec<f64>,
    /// The state now: y (real, imaginary), the pair coordinates, their
    /// rates and the pair forces.
    yr: Vec<f64>,
    yi: Vec<f64>,
    p: [f64; MAX_PAIR_COORDS],
    pv: [f64; MAX_PAIR_COORDS],
    f: [f64; MAX_PAIR_COORDS],
    /// `Re(C z)`: the linear part of the next step's pair coordinates.
    cz: [f64; MAX_PAIR_COORDS],
}

/// A prepared fast integrator for one dt and speed.
pub struct FastNewmark<F: PairForces> {
    forces: F,
    opts: FastOptions,
    dt: f64,
    pairs: Vec<PairDofs>,
    np: usize,
    /// Kept modes packed in blocks of [`LANES`] (structure of arrays inside a
    /// block, so every product is a vertical SIMD operation), `(4 n_p + 4)
    /// LANES` values a block: Re w, Im w (the inputs of the n_p pair forces),
    /// Re c, Im c (the n_p pair-coordinate outputs, conjugate factor
    /// included), each n_p x LANES, then Re rho, Im rho, Re 2 g_F, Im 2 g_F.
    /// The last block is padded with zero modes. One pass over this array is
    /// a step's linear part.
    packed: Vec<f64>,
    /// p = p_w + Z_p f (Z_p includes the truncated modes' static compliance,
    /// p_dc their static part under the constant load): Z_p^-1 is kept.
    zp_inv: [f64; MAX_PAIR_COORDS * MAX_PAIR_COORDS],
    p_dc: [f64; MAX_PAIR_COORDS],
    outputs: Vec<Output>,
    /// The acceleration rows of outputs 2k and 2k + 1 packed together (a
    /// probe's x and y), so one pass over the state gives both.
    accel_pairs: Vec<Vec<f64>>,
    /// The modal decomposition (shared through the cache), and the reference
    /// state and forces the modal coordinates are deviations from.
    basis: std::sync::Arc<ModalBasis>,
    u_ref: Vec<f64>,
    f_ref: [f64; MAX_PAIR_COORDS],
    kept: Vec<usize>,
    /// Per kept mode: 2 for a conjugate pair carried once, 1 for a real mode.
    kept_factor: Vec<f64>,
    /// Whether modes were dropped (`max_modes`).
    truncated: bool,
    pf: Vec<PairForce>,
    /// Run the mode pass with AVX2 and FMA (detected at construction).
    avx2: bool,
    pub stats: Stats,
}

pub(super) fn err(d: impl Into<String>) -> SolveError {
    SolveError::Numerical {
        what: "fast integrator",
        detail: d.into(),
    }
}

impl<F: PairForces> FastNewmark<F> {
    /// Prepares the integrator for `M a + D v + K u = load + E f(u, v, t)`,
    /// recording the DOFs `outputs`. The modal coordinates carry the
    /// deviation from `u_ref` (the static equilibrium, or zeros), driven by
    /// the deviation of the forces from their value there: rounding in the
    /// modal matrices then scales with the vibration, not with the static
    /// deflection (millimetres at the die against micrometres of vibration).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        m: &BandMatrix,
        d: &BandMatrix,
        k: &BandMatrix,
        load: &[f64],
        u_ref: &[f64],
        forces: F,
        newmark: NewmarkOptions,
        opts: FastOptions,
        outputs: &[usize],
    ) -> Result<Self, SolveError> {
        let dt = newmark.dt_s;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(err(format!("dt = {dt} s must be positive")));
        }
        if (newmark.beta - 0.25).abs() > 1e-12 || (newmark.gamma - 0.5).abs() > 1e-12 {
            return Err(err(
                "needs Newmark's average-acceleration rule (beta = 1/4, gamma = 1/2); use the reference integrator for others",
            ));
        }
        if !(opts.tol_increment_m > 0.0 && opts.max_newton >= 1) {
            return Err(err("need tol_increment_m > 0 and max_newton >= 1"));
        }
        let pairs = forces.pairs();
        let np = 2 * pairs.len();
        if np > MAX_PAIR_COORDS {
            return Err(err(format!(
                "{np} pair coordinates, at most {MAX_PAIR_COORDS} supported"
            )));
        }
        let dofs = forces.dofs().to_vec();
        let basis = ModalBasis::cached(m, d, k, dt, &dofs, &pairs, outputs)?;
        let b = &*basis;
        let (p_ref, f_ref, resid) = setup::reference(&forces, &pairs, &dofs, k, load, u_ref);
        let g2 = b.modal(&b.input(&resid)?)? * C64::new(2.0, 0.0);
        let sel = setup::Selection::new(b, &g2, f_ref, np, opts.max_modes);
        let (zp, p_dc, c_r, c_i) = sel.pair_system(&p_ref);
        let zp_inv = setup::invert(&zp, np)?;
        let outs = sel.outputs(outputs, &pairs, &dofs, &resid, u_ref);
        let packed = sel.pack(&c_r, &c_i);
        let accel_pairs = sel.accel_pairs(outputs.len());
        let truncated = !sel.dropped.is_empty();
        let kept_factor = sel.factor;
        let kept = sel.kept;
        Ok(FastNewmark {
            pf: vec![PairForce::default(); pairs.len()],
            forces,
            opts,
            dt,
            pairs,
            np,
            packed,
            zp_inv,
            p_dc,
            outputs: outs,
            accel_pairs,
            basis: basis.clone(),
            u_ref: u_ref.to_vec(),
            f_ref,
            kept,
            kept_factor,
            truncated,
            avx2: has_avx2_fma(),
            stats: Stats::default(),
        })
    }

    pub fn forces(&self) -> &F {
        &self.forces
    }

    /// The state at `t` from a global displacement and velocity (the static
    /// equilibrium, or rest). The pair forces are evaluated there.
    pub fn initial_state(&mut self, t: f64, u: &[f64], v: &[f64]) -> Result<FastState, SolveError> {
        self.continued_state(t, t, u, v)
    }

    /// [`FastNewmark::initial_state`] for a state a run reached at `t` with
    /// a step from `t_prev` (see `Newmark::continued_state`).
    pub fn continued_state(
        &mut self,
        t: f64,
        t_prev: f64,
        u: &[f64],
        v: &[f64],
    ) -> Result<FastState, SolveError> {
        let n = u.len();
        let x = DVector::<C64>::from_fn(2 * n, |i, _| {
            C64::new(if i < n { u[i] - self.u_ref[i] } else { v[i - n] }, 0.0)
        });
        let y = self.basis.modal(&x)?;
        let kn = self.kept.len();
        let (yr, yi): (Vec<f64>, Vec<f64>) = self.kept.iter().map(|&j| (y[j].re, y[j].im)).unzip();
        let dofs = self.forces.dofs().to_vec();
        let (mut p, mut pv) = ([0.0; MAX_PAIR_COORDS], [0.0; MAX_PAIR_COORDS]);
        for (kk, pr) in self.pairs.iter().enumerate() {
            for c in 0..2 {
                let (mi_u, mi_v) = pr.minus.map_or((0.0, 0.0), |mi| (u[dofs[mi[c]]], v[dofs[mi[c]]]));
                p[2 * kk + c] = u[dofs[pr.plus[c]]] - mi_u;
                pv[2 * kk + c] = v[dofs[pr.plus[c]]] - mi_v;
            }
        }
        let np = self.np;
        self.forces
            .eval_pairs(t, t_prev, &p[..np], &pv[..np], &mut self.pf);
        let mut f = [0.0; MAX_PAIR_COORDS];
        for (kk, pf) in self.pf.iter().enumerate() {
            f[2 * kk] = pf.f[0];
            f[2 * kk + 1] = pf.f[1];
        }
        let padded = kn.div_ceil(LANES) * LANES;
        let (mut yr, mut yi) = (yr, yi);
        yr.resize(padded, 0.0);
        yi.resize(padded, 0.0);
        let mut s = FastState {
            t,
            zr: vec![0.0; padded],
            zi: vec![0.0; padded],
            yr,
            yi,
            p,
            pv,
            f,
            cz: [0.0; MAX_PAIR_COORDS],
        };
        // z = rho y + w (f - f_ref) + 2 g_F, and Re(C z).
        let mut ft = [0.0; MAX_PAIR_COORDS];
        for c in 0..np {
            ft[c] = f[c] - self.f_ref[c];
        }
        let blk = (4 * np + 4) * LANES;
        for (j, (zr, zi)) in s.zr.iter_mut().zip(s.zi.iter_mut()).enumerate() {
            let m = &self.packed[(j / LANES) * blk..(j / LANES + 1) * blk];
            let at = |row: usize| m[row * LANES + j % LANES];
            let (a, b) = (s.yr[j], s.yi[j]);
            let (rr, ri, gr, gi) = (at(4 * np), at(4 * np + 1), at(4 * np + 2), at(4 * np + 3));
            let (mut r, mut i) = (rr * a - ri * b + gr, rr * b + ri * a + gi);
            for c in 0..np {
                r += at(c) * ft[c];
                i += at(np + c) * ft[c];
            }
            *zr = r;
            *zi = i;
            for c in 0..np {
                s.cz[c] += at(2 * np + c) * r - at(3 * np + c) * i;
            }
        }
        Ok(s)
    }

    /// Whether modes were dropped (`max_modes`): such a run has no
    /// [`FastNewmark::physical_state`].
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// The global displacement and velocity of state `s`: the inverse of
    /// [`FastNewmark::initial_state`], so a run can be continued by another
    /// integrator (another speed, other nonlinear parameters). Exact when
    /// every mode is kept; an error with truncated modes (their state is not
    /// carried).
    pub fn physical_state(&self, s: &FastState) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
        if self.truncated {
            return Err(err(
                "the state of a run with truncated modes cannot be continued (keep every mode)",
            ));
        }
        let n = self.basis.n;
        let v = &self.basis.v;
        let mut x = vec![0.0; 2 * n];
        for (o, (&j, &fac)) in self.kept.iter().zip(&self.kept_factor).enumerate() {
            let y = C64::new(s.yr[o], s.yi[o]) * fac;
            for (i, xi) in x.iter_mut().enumerate() {
                *xi += (v[(i, j)] * y).re;
            }
        }
        let vel = x.split_off(n);
        for (xi, r) in x.iter_mut().zip(&self.u_ref) {
            *xi += r;
        }
        Ok((x, vel))
    }

    /// Advances `s` by one step.
    pub fn step(&mut self, s: &mut FastState) -> Result<(), SolveError> {
        const M: usize = MAX_PAIR_COORDS;
        let np = self.np;
        // Predictor of the pair coordinates: p_w = Re(C z) + p_dc.
        let mut pw = [0.0; M];
        for i in 0..np {
            pw[i] = s.cz[i] + self.p_dc[i];
        }
        let mut f = [0.0; M];
        match np {
            0 => {}
            2 => self.condensed_newton::<2>(s, &pw, &mut f)?,
            4 => self.condensed_newton::<4>(s, &pw, &mut f)?,
            6 => self.condensed_newton::<6>(s, &pw, &mut f)?,
            8 => self.condensed_newton::<8>(s, &pw, &mut f)?,
            10 => self.condensed_newton::<10>(s, &pw, &mut f)?,
            12 => self.condensed_newton::<12>(s, &pw, &mut f)?,
            14 => self.condensed_newton::<14>(s, &pw, &mut f)?,
            _ => self.condensed_newton::<16>(s, &pw, &mut f)?,
        }
        let mut ft = [0.0; M];
        for c in 0..np {
            ft[c] = f[c] - self.f_ref[c];
        }
        let finite = match np {
            0 => advance::<0>(&self.packed, s, &ft, self.avx2),
            2 => advance::<2>(&self.packed, s, &ft, self.avx2),
            4 => advance::<4>(&self.packed, s, &ft, self.avx2),
            6 => advance::<6>(&self.packed, s, &ft, self.avx2),
            8 => advance::<8>(&self.packed, s, &ft, self.avx2),
            10 => advance::<10>(&self.packed, s, &ft, self.avx2),
            12 => advance::<12>(&self.packed, s, &ft, self.avx2),
            14 => advance::<14>(&self.packed, s, &ft, self.avx2),
            _ => advance::<16>(&self.packed, s, &ft, self.avx2),
        };
        s.f = f;
        s.t += self.dt;
        self.stats.steps += 1;
        if !finite {
            return Err(err(format!("non-finite state at t = {:.6} s", s.t)));
        }
        Ok(())
    }

    /// Displacement, velocity and acceleration of output `k` (in the order
    /// given to `new`) in state `s`.
    pub fn output(&self, k: usize, s: &FastState) -> [f64; 3] {
        let o = &self.outputs[k];
        let np = self.np;
        let mut out = kernel::output_rows::<3>(&o.rows, &s.yr, &s.yi, self.avx2);
        for (v, (d, d0)) in out.iter_mut().zip(&o.direct) {
            *v += dot(&d[..np], &s.f[..np]) + d0;
        }
        out
    }

    /// The accelerations of outputs `2 k` and `2 k + 1` (a probe's x and y)
    /// in state `s` alone: the third entries of [`FastNewmark::output`] for
    /// both, in one pass over the state (a third of the cost of the two
    /// calls). The last probe of an odd number of outputs gives its one
    /// acceleration and 0.
    pub fn output_accelerations(&self, k: usize, s: &FastState) -> [f64; 2] {
        let np = self.np;
        let packed = &self.accel_pairs[k];
        let mut out = [0.0; 2];
        let mut rows = [0.0; 2];
        match self.outputs.len() - 2 * k {
            1 => rows[0] = kernel::output_rows::<1>(packed, &s.yr, &s.yi, self.avx2)[0],
            _ => rows = kernel::output_rows::<2>(packed, &s.yr, &s.yi, self.avx2),
        }
        for (q, o) in self.outputs[2 * k..].iter().take(2).enumerate() {
            let (d, d0) = &o.direct[2];
            out[q] = rows[q] + dot(&d[..np], &s.f[..np]) + d0;
        }
        out
    }

    /// The linearised Newton on the pair coordinates, `p = p_w + Z_p f(p)`;
    /// leaves the pair forces at the accepted point in `f_out` and updates
    /// the pair coordinates and rates of `s`.
    ///
    /// Monomorphised on the number of pair coordinates `N` (so the small
    /// loops and the 8 x 8 solve unroll); `N` must equal `self.np`.
    #[inline(always)]
    fn condensed_newton<const N: usize>(
        &mut self,
        s: &mut FastState,
        pw: &[f64; MAX_PAIR_COORDS],
        f_out: &mut [f64; MAX_PAIR_COORDS],
    ) -> Result<(), SolveError> {
        const M: usize = MAX_PAIR_COORDS;
        debug_assert_eq!(N, self.np);
        let np = N;
        let dt = self.dt;
        let a1 = 2.0 / dt;
        let t_new = s.t + dt;
        let (pu, pvu) = (s.p, s.pv);
        let mut p = [0.0; M];
        for i in 0..np {
            p[i] = pu[i] + dt * pvu[i];
        }
        let mut vel = [0.0; M];
        let mut last = f64::INFINITY;
        for it in 1..=self.opts.max_newton {
            // Newmark's rate: v_{n+1} = (2/dt)(p - p_n) - v_n.
            for i in 0..np {
                vel[i] = a1 * (p[i] - pu[i]) - pvu[i];
            }
            self.forces
                .eval_pairs(t_new, s.t, &p[..np], &vel[..np], &mut self.pf);
            let mut f = [0.0; M];
            for (k, pf) in self.pf.iter().enumerate() {
                f[2 * k] = pf.f[0];
                f[2 * k + 1] = pf.f[1];
            }
            // g = p - p_w - Z_p f; J = Z_p^-1 + S; rhs = Z_p^-1 g
            // = Z_p^-1 (p - p_w) - f (one product with Z_p^-1, none with Z_p).
            let mut dp = [0.0; N];
            for i in 0..np {
                dp[i] = p[i] - pw[i];
            }
            let mut jac = [[0.0; N]; N];
            let mut rhs = [0.0; N];
            for i in 0..np {
                let zi = &self.zp_inv[i * np..(i + 1) * np];
                rhs[i] = dot(zi, &dp) - f[i];
                jac[i].copy_from_slice(zi);
            }
            for (k, pf) in self.pf.iter().enumerate() {
                for a in 0..2 {
                    for b in 0..2 {
                        jac[2 * k + a][2 * k + b] += pf.k[a][b] + a1 * pf.c[a][b];
                    }
                }
            }
            if !super::newmark::solve_fixed::<N>(&mut jac, &mut rhs) {
                return Err(err(format!("singular Newton matrix at t = {t_new:.6} s")));
            }
            let mut dn = 0.0f64;
            for i in 0..np {
                p[i] -= rhs[i];
                dn = dn.max(rhs[i].abs());
            }
            self.stats.newton_iterations += 1;
            self.stats.max_newton_iterations = self.stats.max_newton_iterations.max(it);
            if !dn.is_finite() {
                return Err(err(format!(
                    "non-finite state at t = {t_new:.6} s (iteration {it}); the response diverged: check the force models' options and dt"
                )));
            }
            last = dn;
            if dn <= self.opts.tol_increment_m {
                // Forces at the accepted point to first order: f(p - d) = f + S d.
                for (k, pf) in self.pf.iter().enumerate() {
                    for a in 0..2 {
                        let mut v = f[2 * k + a];
                        for b in 0..2 {
                            v += (pf.k[a][b] + a1 * pf.c[a][b]) * rhs[2 * k + b];
                        }
                        f_out[2 * k + a] = v;
                    }
                }
                for i in 0..np {
                    s.pv[i] = a1 * (p[i] - pu[i]) - pvu[i];
                }
                s.p = p;
                return Ok(());
            }
        }
        Err(err(format!(
            "Newton did not converge at t = {t_new:.6} s after {} iterations (increment {last:.2e} m); try a smaller dt or --integrator reference",
            self.opts.max_newton
        )))
    }
}
