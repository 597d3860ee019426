//! The nonlinear forces of the model, seen by the time integrators through
//! [`NonlinearForces`]: a fixed list of DOFs and the forces on them with
//! their tangents.
//!
//! Each nonlinear element kind (the Hertz contact of a bearing, the gear
//! mesh, the die extrusion) implements [`NonlinearElement`]: it owns a block
//! of consecutive DOFs in the list and adds its force and tangent into that
//! block. [`RotorForces`] walks its [`NonlinearPart`]s in a fixed order, with
//! a `match` per element (no virtual call, no allocation per evaluation).

use super::die::DieTable;
use super::gear::MeshGeometry;
use super::{Bearing, Die, DofMap, GearMesh, Rotor, Unbalance, DOF_X, DOF_Y};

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

/// The operating conditions every nonlinear element sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceContext {
    /// Spin speed [rad/s].
    pub omega: f64,
    /// Time now and at the start of the step [s].
    pub t: f64,
    pub t_prev: f64,
    /// Factor on the process (die) load, for a load ramp.
    pub load_scale: f64,
}

/// One element's block of the condensed force vector and tangents: DOFs
/// `off..off + n` of the `ns` nonlinear DOFs.
pub struct ForceBlock<'a, 'b, 'c> {
    s: &'a ForceState<'a>,
    /// Global index of each of the `ns` nonlinear DOFs.
    dofs: &'a [usize],
    off: usize,
    ns: usize,
    f: &'a mut [f64],
    kt: &'a mut Option<&'b mut [f64]>,
    ct: &'a mut Option<&'c mut [f64]>,
}

impl ForceBlock<'_, '_, '_> {
    /// Global DOF of local DOF `i` of the block.
    #[inline]
    pub fn dof(&self, i: usize) -> usize {
        self.dofs[self.off + i]
    }
    /// Displacement and velocity at local DOF `i`.
    #[inline]
    pub fn u(&self, i: usize) -> f64 {
        self.s.u[self.dof(i)]
    }
    #[inline]
    pub fn v(&self, i: usize) -> f64 {
        self.s.v[self.dof(i)]
    }
    /// Adds `value` to the force on local DOF `i`.
    #[inline]
    pub fn add_f(&mut self, i: usize, value: f64) {
        self.f[self.off + i] += value;
    }
    /// Subtracts `value` from the force on local DOF `i`.
    #[inline]
    pub fn sub_f(&mut self, i: usize, value: f64) {
        self.f[self.off + i] -= value;
    }
    /// Adds `scale * m` to K_t on local rows `rows`, columns `cols` (if K_t is wanted).
    #[inline]
    pub fn add_k(&mut self, rows: [usize; 2], cols: [usize; 2], m: &[[f64; 2]; 2], scale: f64) {
        add_block(self.kt, self.off, self.ns, rows, cols, m, scale);
    }
    /// Adds `scale * m` to C_t likewise.
    #[inline]
    pub fn add_c(&mut self, rows: [usize; 2], cols: [usize; 2], m: &[[f64; 2]; 2], scale: f64) {
        add_block(self.ct, self.off, self.ns, rows, cols, m, scale);
    }
}

#[inline]
fn add_block(
    t: &mut Option<&mut [f64]>,
    off: usize,
    ns: usize,
    rows: [usize; 2],
    cols: [usize; 2],
    m: &[[f64; 2]; 2],
    scale: f64,
) {
    if let Some(k) = t.as_deref_mut() {
        for (a, &ri) in rows.iter().enumerate() {
            for (b, &ci) in cols.iter().enumerate() {
                k[(off + ri) * ns + off + ci] += scale * m[a][b];
            }
        }
    }
}

/// A nonlinear element: the DOFs it acts on and its force and tangent there.
pub trait NonlinearElement {
    /// Its global DOFs in block order, or None when it does not act in this
    /// model (a bearing on a linear support). `index` is its position among
    /// the elements of its kind.
    fn force_dofs(&self, map: &DofMap, index: usize) -> Option<Vec<usize>>;
    /// Adds its force, `K_t` and `C_t` into its block.
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock);
}

/// Hertz contact between the shaft node and the pedestal of a bearing:
/// block `[x, y, pedestal x, pedestal y]`, the cage turning at its own speed.
impl NonlinearElement for Bearing {
    fn force_dofs(&self, map: &DofMap, index: usize) -> Option<Vec<usize>> {
        let (px, py) = (map.pedestal(index, 0)?, map.pedestal(index, 1)?);
        Some(vec![
            map.node(self.node, DOF_X),
            map.node(self.node, DOF_Y),
            px,
            py,
        ])
    }

    #[inline]
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock) {
        let (sx, sy, px, py) = (out.u(0), out.u(1), out.u(2), out.u(3));
        let cage = self.cage_angle(ctx.omega, ctx.t);
        let cf = self.contact.force(sx - px, sy - py, cage);
        out.add_f(0, cf.fx);
        out.add_f(1, cf.fy);
        out.sub_f(2, cf.fx);
        out.sub_f(3, cf.fy);
        let kk = [[cf.kxx, cf.kxy], [cf.kxy, cf.kyy]];
        let (sh, pe) = ([0, 1], [2, 3]);
        out.add_k(sh, sh, &kk, 1.0);
        out.add_k(pe, pe, &kk, 1.0);
        out.add_k(sh, pe, &kk, -1.0);
        out.add_k(pe, sh, &kk, -1.0);
    }
}

/// The full gear mesh on the gear node's `[x, y]`: time-varying stiffness,
/// transmission error, backlash, friction averaged over the step, unbalance.
impl NonlinearElement for GearMesh {
    fn force_dofs(&self, map: &DofMap, _: usize) -> Option<Vec<usize>> {
        Some(vec![map.node(self.node, DOF_X), map.node(self.node, DOF_Y)])
    }

    #[inline]
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock) {
        let lambda =
            GearMesh::friction_sign_average(self.phase(ctx.omega, ctx.t_prev), self.phase(ctx.omega, ctx.t));
        let mf = self.force(
            out.u(0),
            out.u(1),
            out.v(0),
            out.v(1),
            ctx.t,
            ctx.omega,
            lambda,
            true,
        );
        out.add_f(0, mf.fx);
        out.add_f(1, mf.fy);
        out.add_k([0, 1], [0, 1], &mf.k, 1.0);
        out.add_c([0, 1], [0, 1], &mf.c, 1.0);
    }
}

/// The unbalance alone on its node's `[x, y]`: a force of time, no tangent.
impl NonlinearElement for Unbalance {
    fn force_dofs(&self, map: &DofMap, _: usize) -> Option<Vec<usize>> {
        Some(vec![map.node(self.node, DOF_X), map.node(self.node, DOF_Y)])
    }

    #[inline]
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock) {
        let (fx, fy) = self.force(ctx.omega, ctx.t);
        out.add_f(0, fx);
        out.add_f(1, fy);
    }
}

/// The die extrusion on the die node's `[x, y]`, its local resultant read
/// from a table where it has one, times the load scale.
#[derive(Debug, Clone)]
pub struct Extrusion<'a> {
    pub die: &'a Die,
    pub table: Option<DieTable>,
    /// The rollers' directions (sin, cos), computed once.
    pub directions: Vec<(f64, f64)>,
}

impl<'a> Extrusion<'a> {
    /// The die with its resultant tabulated over +-5 mm of eccentricity (1 um
    /// steps). The die sags toward the rollers by 1.8 mm at 10 um clearance
    /// and 2.0 mm at 120 um, so +-2 mm was left at the largest clearances
    /// (every step then fell back to the quadrature, a third of the twin's
    /// map time); the nodes are computed on first use, so the width is free.
    pub fn tabulated(die: &'a Die) -> Extrusion<'a> {
        let table = DieTable::new(die, die.eccentricity_m - 5e-3, die.eccentricity_m + 5e-3, 1e-6);
        Extrusion {
            die,
            table: Some(table),
            directions: die.roller_directions(),
        }
    }
}

impl NonlinearElement for Extrusion<'_> {
    fn force_dofs(&self, map: &DofMap, _: usize) -> Option<Vec<usize>> {
        Some(vec![
            map.node(self.die.node, DOF_X),
            map.node(self.die.node, DOF_Y),
        ])
    }

    #[inline]
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock) {
        let d = self.die;
        let scale = ctx.load_scale;
        let df = d.force_with(out.u(0), out.u(1), |e| {
            self.table
                .as_ref()
                .and_then(|t| t.get(e))
                .unwrap_or_else(|| d.local_force(e))
        });
        out.add_f(0, scale * df.fx);
        out.add_f(1, scale * df.fy);
        out.add_k([0, 1], [0, 1], &df.k, scale);
    }
}

/// One nonlinear element of the rotor, by kind, with the size of its block.
#[derive(Debug, Clone)]
pub enum NonlinearPart<'a> {
    Contact(&'a Bearing),
    Mesh(&'a GearMesh),
    Unbalance(&'a Unbalance),
    Extrusion(Extrusion<'a>),
}

impl NonlinearPart<'_> {
    #[inline]
    fn add_force(&self, ctx: &ForceContext, out: &mut ForceBlock) {
        match self {
            NonlinearPart::Contact(b) => b.add_force(ctx, out),
            NonlinearPart::Mesh(g) => g.add_force(ctx, out),
            NonlinearPart::Unbalance(u) => u.add_force(ctx, out),
            NonlinearPart::Extrusion(d) => d.add_force(ctx, out),
        }
    }
}

/// What a part's force needs that does not change during a run.
#[derive(Debug, Clone, Copy)]
struct PartConsts {
    /// A bearing's ball pitch (sin, cos).
    pitch: (f64, f64),
    /// The gear mesh's fixed trigonometry.
    mesh: Option<MeshGeometry>,
}

/// The rotor's nonlinear forces over its nonlinear DOFs: bearing contacts
/// (with the cage turning), the full gear mesh (time-varying stiffness,
/// transmission error, backlash, step-averaged friction, unbalance) or the
/// unbalance alone (`gear.model = "unbalance"`), and the
/// die extrusion force (times a load ramp), in that order.
pub struct RotorForces<'a> {
    dofs: Vec<usize>,
    /// The elements with the offset of each one's block in `dofs`.
    parts: Vec<(usize, NonlinearPart<'a>)>,
    /// Per part, computed once: a bearing's ball pitch, the gear mesh's
    /// fixed trigonometry.
    consts: Vec<PartConsts>,
    pub omega: f64,
    /// Die force ramp: full load after this time [s] (0 = no ramp).
    pub ramp_s: f64,
}

impl<'a> RotorForces<'a> {
    pub fn new(rotor: &'a Rotor, omega: f64, ramp_s: f64) -> Self {
        let mut dofs = Vec::new();
        let mut parts = Vec::new();
        let mut push = |part: NonlinearPart<'a>, d: Option<Vec<usize>>| {
            if let Some(d) = d {
                parts.push((dofs.len(), part));
                dofs.extend(d);
            }
        };
        for (bi, b) in rotor.bearings.iter().enumerate() {
            push(NonlinearPart::Contact(b), b.force_dofs(&rotor.dofs, bi));
        }
        if let Some(g) = &rotor.gear {
            push(NonlinearPart::Mesh(g), g.force_dofs(&rotor.dofs, 0));
        }
        if let Some(u) = &rotor.unbalance {
            push(NonlinearPart::Unbalance(u), u.force_dofs(&rotor.dofs, 0));
        }
        if let Some(d) = &rotor.die {
            let ex = Extrusion::tabulated(d);
            let dd = ex.force_dofs(&rotor.dofs, 0);
            push(NonlinearPart::Extrusion(ex), dd);
        }
        let consts = parts
            .iter()
            .map(|(_, p)| match p {
                NonlinearPart::Contact(b) => PartConsts {
                    pitch: b.contact.pitch_sin_cos(),
                    mesh: None,
                },
                NonlinearPart::Mesh(g) => PartConsts {
                    pitch: (0.0, 1.0),
                    mesh: Some(g.geometry()),
                },
                _ => PartConsts {
                    pitch: (0.0, 1.0),
                    mesh: None,
                },
            })
            .collect();
        RotorForces {
            dofs,
            parts,
            consts,
            omega,
            ramp_s,
        }
    }

    /// The elements in block order, with the offset of each one's block.
    pub fn parts(&self) -> &[(usize, NonlinearPart<'a>)] {
        &self.parts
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
        let ctx = ForceContext {
            omega: self.omega,
            t: s.t,
            t_prev: s.t_prev,
            load_scale: self.ramp(s.t),
        };
        let ns = self.dofs.len();
        for (off, part) in &self.parts {
            let mut out = ForceBlock {
                s,
                dofs: &self.dofs,
                off: *off,
                ns,
                f,
                kt: &mut kt,
                ct: &mut ct,
            };
            part.add_force(&ctx, &mut out);
        }
    }
}

/// One two-component block of the nonlinear forces in *pair coordinates*
/// (see [`PairForces`]): the force `f`, `K = -df/dp` and `C = -df/dp'`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairForce {
    pub f: [f64; 2],
    pub k: [[f64; 2]; 2],
    pub c: [[f64; 2]; 2],
}

/// Where a pair's two coordinates sit among the nonlinear DOFs: `p = u[plus]
/// - u[minus]` (or `u[plus]` when there is no `minus`), component by component.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairDofs {
    pub plus: [usize; 2],
    pub minus: Option<[usize; 2]>,
}

/// Nonlinear forces that depend on the DOFs only through 2-component pairs:
/// a bearing's Hertz force on the ring-to-pedestal displacement (acting +f on
/// the shaft, -f on the pedestal), the gear mesh and the die on their node's
/// (x, y). The fast integrator condenses its Newton onto these coordinates,
/// whose tangent is block diagonal with 2 x 2 blocks (8 unknowns for the
/// bundled machine instead of 12).
pub trait PairForces: NonlinearForces {
    /// The pairs, by position in [`NonlinearForces::dofs`].
    fn pairs(&self) -> Vec<PairDofs>;
    /// Forces and tangents at the pair coordinates `p` with rates `pv`
    /// (2 entries per pair), at time `t` of the step from `t_prev`.
    fn eval_pairs(&self, t: f64, t_prev: f64, p: &[f64], pv: &[f64], out: &mut [PairForce]);
}

impl PairForces for RotorForces<'_> {
    fn pairs(&self) -> Vec<PairDofs> {
        self.parts
            .iter()
            .map(|(off, part)| PairDofs {
                plus: [*off, off + 1],
                minus: matches!(part, NonlinearPart::Contact(_)).then_some([off + 2, off + 3]),
            })
            .collect()
    }

    #[inline]
    fn eval_pairs(&self, t: f64, t_prev: f64, p: &[f64], pv: &[f64], out: &mut [PairForce]) {
        let omega = self.omega;
        for (k, (((_, part), o), consts)) in self
            .parts
            .iter()
            .zip(out.iter_mut())
            .zip(&self.consts)
            .enumerate()
        {
            let (x, y) = (p[2 * k], p[2 * k + 1]);
            *o = match part {
                NonlinearPart::Contact(b) => {
                    let cage = b.cage_angle(omega, t);
                    let cf = b.contact.force_with_pitch(x, y, cage, consts.pitch);
                    let kk = [[cf.kxx, cf.kxy], [cf.kxy, cf.kyy]];
                    PairForce {
                        f: [cf.fx, cf.fy],
                        k: kk,
                        c: [[0.0; 2]; 2],
                    }
                }
                NonlinearPart::Mesh(g) => {
                    let lambda = GearMesh::friction_sign_average(g.phase(omega, t_prev), g.phase(omega, t));
                    let geo = consts.mesh.unwrap_or_else(|| g.geometry());
                    let mf = g.force_in(&geo, [x, y, pv[2 * k], pv[2 * k + 1]], t, omega, lambda, true);
                    PairForce {
                        f: [mf.fx, mf.fy],
                        k: mf.k,
                        c: mf.c,
                    }
                }
                NonlinearPart::Unbalance(u) => {
                    let (fx, fy) = u.force(omega, t);
                    PairForce {
                        f: [fx, fy],
                        ..Default::default()
                    }
                }
                NonlinearPart::Extrusion(ex) => {
                    let d = ex.die;
                    let scale = self.ramp(t);
                    let df = d.force_in(ex.directions.iter().copied(), x, y, |e| {
                        ex.table
                            .as_ref()
                            .and_then(|tb| tb.get(e))
                            .unwrap_or_else(|| d.local_force(e))
                    });
                    let s = |m: [[f64; 2]; 2]| m.map(|r| r.map(|v| v * scale));
                    PairForce {
                        f: [scale * df.fx, scale * df.fy],
                        k: s(df.k),
                        c: [[0.0; 2]; 2],
                    }
                }
            };
        }
    }
}
