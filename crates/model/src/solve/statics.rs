//! Static deflection: linear (`K u = F`) and, with Hertz contacts, Newton's
//! method with a homotopy on a regularising spring and a backtracking line
//! search, so that the shaft can settle into its clearance from rest.

use super::SolveError;
use crate::model::{BandMatrix, ContactForce, Rotor, DOF_X, DOF_Y};

/// Force that a bearing exerts on the shaft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reaction {
    /// The paper's bearing number.
    pub bearing: usize,
    pub fx_n: f64,
    pub fy_n: f64,
}

#[derive(Debug, Clone)]
pub struct StaticSolution {
    /// Global displacement vector [m, rad].
    pub u: Vec<f64>,
    pub reactions: Vec<Reaction>,
    /// Contact state of each bearing (empty for linear supports).
    pub contacts: Vec<ContactForce>,
    /// Newton iterations over all stages (0 for a linear solve).
    pub iterations: usize,
    /// Final residual norm (max abs) [N].
    pub residual_n: f64,
    pub nonlinear: bool,
}

/// Newton settings for the equilibrium with contacts.
#[derive(Debug, Clone, Copy)]
pub struct NewtonOptions {
    pub max_iterations_per_stage: usize,
    /// Converged when max |R| <= rel_residual * max |F| and max |du| <= abs_increment_m.
    pub rel_residual: f64,
    pub abs_increment_m: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            max_iterations_per_stage: 200,
            rel_residual: 1e-10,
            abs_increment_m: 1e-13,
        }
    }
}

/// Linear static deflection under `load` with the linear stiffness only.
pub fn linear(rotor: &Rotor, k: &BandMatrix, load: &[f64]) -> Result<StaticSolution, SolveError> {
    let mut u = load.to_vec();
    k.lu()?.solve_in_place(&mut u)?;
    let reactions = reactions(rotor, &u, &[]);
    Ok(StaticSolution {
        u,
        reactions,
        contacts: vec![],
        iterations: 0,
        residual_n: 0.0,
        nonlinear: false,
    })
}

/// Static equilibrium of the rotor under `load` (gravity, for example): linear
/// for linear supports, Newton with the Hertz contacts for the series model.
/// The cage angles fix where the balls sit (0 puts ball 1 on +x).
pub fn equilibrium(
    rotor: &Rotor,
    k: &BandMatrix,
    load: &[f64],
    cage_angles: &[f64],
    opts: NewtonOptions,
) -> Result<StaticSolution, SolveError> {
    equilibrium_with_loads(rotor, k, load, cage_angles, opts, &Loads::GravityOnly)
}

/// Which steady loads act besides the given load vector.
#[derive(Debug, Clone, PartialEq)]
pub enum Loads {
    /// Only the load vector (and the bearing contacts).
    GravityOnly,
    /// Also the mean gear mesh stiffness and the die extrusion force, the
    /// latter applied in the given load steps (fractions ending at 1).
    Steady { die_steps: Vec<f64> },
}

impl Loads {
    /// All steady loads with the die force stepped in 10 % increments.
    pub fn steady() -> Loads {
        Loads::Steady {
            die_steps: (1..=10).map(|i| i as f64 / 10.0).collect(),
        }
    }
}

/// Static equilibrium with the steady process loads: gravity first (with the
/// contact homotopy), then the die force in load steps, each converged by Newton.
pub fn equilibrium_with_loads(
    rotor: &Rotor,
    k: &BandMatrix,
    load: &[f64],
    cage_angles: &[f64],
    opts: NewtonOptions,
    loads: &Loads,
) -> Result<StaticSolution, SolveError> {
    let (mesh, die_steps): (bool, &[f64]) = match loads {
        Loads::GravityOnly => (false, &[]),
        Loads::Steady { die_steps } => (true, die_steps.as_slice()),
    };
    if !rotor.has_pedestals() && !mesh {
        return linear(rotor, k, load);
    }
    let n = rotor.dofs.n();
    let p = Problem::new(rotor, k, load, cage_angles, opts, mesh);
    let mut u = vec![0.0; n];
    let mut total_iter = 0;
    let mut last_res = f64::INFINITY;
    let stages = load_stages(rotor, die_steps);
    let last_stage = stages.len() - 1;
    for (si, &(frac, die_scale)) in stages.iter().enumerate() {
        let converged = p.newton_stage(&mut u, frac, die_scale, &mut total_iter, &mut last_res)?;
        if !converged && (frac == 0.0 && die_scale == 0.0 && die_steps.is_empty() || si == last_stage) {
            return Err(SolveError::NotConverged {
                what: "static equilibrium with bearing contacts and process loads",
                iterations: total_iter,
                residual: last_res,
                hint: "check bearing clearance and contact stiffness, or try bearings.support = \"linear\"",
            });
        }
    }
    Ok(p.solution(u, total_iter, last_res))
}

/// [`equilibrium_with_loads`] with the steady loads, by Newton at full load
/// from `u0` (an equilibrium of nearby parameters: the twin's live model
/// when its estimates move); without convergence from there, by the full
/// load stepping from zero.
pub fn equilibrium_from(
    rotor: &Rotor,
    k: &BandMatrix,
    load: &[f64],
    cage_angles: &[f64],
    opts: NewtonOptions,
    u0: &[f64],
) -> Result<StaticSolution, SolveError> {
    let n = rotor.dofs.n();
    let steady = Loads::steady();
    if u0.len() != n || !rotor.has_pedestals() {
        return equilibrium_with_loads(rotor, k, load, cage_angles, opts, &steady);
    }
    let p = Problem::new(rotor, k, load, cage_angles, opts, true);
    let mut u = u0.to_vec();
    let (mut iterations, mut residual) = (0, f64::INFINITY);
    if !p.newton_stage(&mut u, 0.0, 1.0, &mut iterations, &mut residual)? {
        return equilibrium_with_loads(rotor, k, load, cage_angles, opts, &steady);
    }
    Ok(p.solution(u, iterations, residual))
}

/// max |F| of the load and, with the steady loads, of their value at u = 0 (at least 1 N).
fn largest_load(rotor: &Rotor, load: &[f64], mesh: bool) -> f64 {
    let n = rotor.dofs.n();
    let mut fmax = load.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1.0);
    if mesh {
        let mut fd = vec![0.0; n];
        rotor.add_steady_loads(&vec![0.0; n], 1.0, &mut fd, None);
        fmax = fd.iter().fold(fmax, |a, v| a.max(v.abs()));
    }
    fmax
}

/// The stages (regularising spring as a fraction of the stiffest support, die
/// load scale): the homotopy spring in parallel with each contact keeps the
/// tangent regular while the shaft crosses the clearance and is relaxed to
/// zero; then the die load steps.
fn load_stages(rotor: &Rotor, die_steps: &[f64]) -> Vec<(f64, f64)> {
    let contact_stages: &[f64] = if rotor.has_pedestals() {
        &[1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0]
    } else {
        &[0.0]
    };
    let mut stages: Vec<(f64, f64)> = contact_stages.iter().map(|&f| (f, 0.0)).collect();
    stages.extend(die_steps.iter().map(|&s| (0.0, s)));
    stages
}

/// The fixed data of one equilibrium solve.
struct Problem<'a> {
    rotor: &'a Rotor,
    k: &'a BandMatrix,
    load: &'a [f64],
    cage_angles: &'a [f64],
    opts: NewtonOptions,
    /// Residual tolerance [N].
    tol_r: f64,
    /// With the steady mesh and die loads.
    mesh: bool,
}

impl<'a> Problem<'a> {
    fn new(
        rotor: &'a Rotor,
        k: &'a BandMatrix,
        load: &'a [f64],
        cage_angles: &'a [f64],
        opts: NewtonOptions,
        mesh: bool,
    ) -> Self {
        Problem {
            rotor,
            k,
            load,
            cage_angles,
            opts,
            tol_r: opts.rel_residual * largest_load(rotor, load, mesh),
            mesh,
        }
    }

    /// The solution at a converged `u`: its contacts and bearing reactions.
    fn solution(&self, u: Vec<f64>, iterations: usize, residual_n: f64) -> StaticSolution {
        let mut f = vec![0.0; self.rotor.dofs.n()];
        let contacts = self.rotor.add_contact(&u, self.cage_angles, &mut f, None);
        let reactions = reactions(self.rotor, &u, &contacts);
        StaticSolution {
            u,
            reactions,
            contacts,
            iterations,
            residual_n,
            nonlinear: true,
        }
    }

    /// Newton with a backtracking line search at one stage; true when it converged.
    fn newton_stage(
        &self,
        u: &mut Vec<f64>,
        frac: f64,
        die_scale: f64,
        total_iter: &mut usize,
        last_res: &mut f64,
    ) -> Result<bool, SolveError> {
        let k_ref = self
            .rotor
            .bearings
            .iter()
            .map(|b| b.stiffness_n_per_m)
            .fold(0.0, f64::max);
        let k_reg = frac * k_ref;
        let steady = if self.mesh { Some(die_scale) } else { None };
        for _ in 0..self.opts.max_iterations_per_stage {
            *total_iter += 1;
            let (r, j) = self.residual(u, k_reg, steady, true);
            let j = j.expect("tangent requested");
            let rn = max_abs(&r);
            let mut du = r.clone();
            j.lu()?.solve_in_place(&mut du)?;
            let step = self.line_search(u, &du, rn, k_reg, steady, last_res);
            let dun = max_abs(&du) * step;
            if !u.iter().all(|v| v.is_finite()) {
                return Err(SolveError::Numerical {
                    what: "static equilibrium",
                    detail: "displacement became non-finite; check support stiffness and loads".into(),
                });
            }
            if *last_res <= self.tol_r.max(1e-9) && dun <= self.opts.abs_increment_m.max(1e-12) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Backtracking line search on max |R| along `du`: takes the first step that
    /// lowers it (recording the residual in `last_res`), or else the full step
    /// anyway (the search only guards against divergence). Returns the step length.
    fn line_search(
        &self,
        u: &mut Vec<f64>,
        du: &[f64],
        rn: f64,
        k_reg: f64,
        steady: Option<f64>,
        last_res: &mut f64,
    ) -> f64 {
        let mut step = 1.0;
        for _ in 0..30 {
            let trial: Vec<f64> = u.iter().zip(du).map(|(a, b)| a + step * b).collect();
            let (rt, _) = self.residual(&trial, k_reg, steady, false);
            let rtn = max_abs(&rt);
            if rtn.is_finite() && (rtn < rn || rtn <= self.tol_r) {
                *u = trial;
                *last_res = rtn;
                return step;
            }
            step *= 0.5;
        }
        for (a, b) in u.iter_mut().zip(du) {
            *a += b;
        }
        step
    }

    fn residual(
        &self,
        u: &[f64],
        k_reg: f64,
        steady: Option<f64>,
        want_tangent: bool,
    ) -> (Vec<f64>, Option<BandMatrix>) {
        residual_and_tangent(
            self.rotor,
            self.k,
            self.load,
            self.cage_angles,
            u,
            k_reg,
            steady,
            want_tangent,
        )
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter()
        .fold(0.0f64, |a, x| if x.is_nan() { f64::NAN } else { a.max(x.abs()) })
}

/// R = F + f_contact(u) + f_steady(u) - K u - k_reg (relative), and J = K + K_t + k_reg.
#[allow(clippy::too_many_arguments)]
fn residual_and_tangent(
    rotor: &Rotor,
    k: &BandMatrix,
    load: &[f64],
    cage_angles: &[f64],
    u: &[f64],
    k_reg: f64,
    steady: Option<f64>,
    want_tangent: bool,
) -> (Vec<f64>, Option<BandMatrix>) {
    let n = u.len();
    let mut ku = vec![0.0; n];
    k.mul_vec(u, &mut ku);
    let mut r: Vec<f64> = load.iter().zip(&ku).map(|(f, k)| f - k).collect();
    let mut j = if want_tangent { Some(k.clone()) } else { None };
    rotor.add_contact(u, cage_angles, &mut r, j.as_mut());
    if let Some(die_scale) = steady {
        rotor.add_steady_loads(u, die_scale, &mut r, j.as_mut());
    }
    if k_reg > 0.0 {
        for (bi, br) in rotor.bearings.iter().enumerate() {
            for d in 0..2 {
                let s = rotor.dofs.node(br.node, if d == 0 { DOF_X } else { DOF_Y });
                let p = rotor.dofs.pedestal(bi, d).expect("pedestal");
                let rel = u[s] - u[p];
                r[s] -= k_reg * rel;
                r[p] += k_reg * rel;
                if let Some(j) = j.as_mut() {
                    j.add(s, s, k_reg).expect("band");
                    j.add(p, p, k_reg).expect("band");
                    j.add(s, p, -k_reg).expect("band");
                    j.add(p, s, -k_reg).expect("band");
                }
            }
        }
    }
    (r, j)
}

/// Forces the bearings exert on the shaft in state `u`.
pub fn reactions(rotor: &Rotor, u: &[f64], contacts: &[ContactForce]) -> Vec<Reaction> {
    rotor
        .bearings
        .iter()
        .enumerate()
        .map(|(bi, br)| {
            if let Some(cf) = contacts.get(bi) {
                Reaction {
                    bearing: br.number,
                    fx_n: cf.fx,
                    fy_n: cf.fy,
                }
            } else {
                let x = u[rotor.dofs.node(br.node, DOF_X)];
                let y = u[rotor.dofs.node(br.node, DOF_Y)];
                Reaction {
                    bearing: br.number,
                    fx_n: -br.stiffness_n_per_m * x,
                    fy_n: -br.stiffness_n_per_m * y,
                }
            }
        })
        .collect()
}
