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
    if !rotor.has_pedestals() {
        return linear(rotor, k, load);
    }
    let n = rotor.dofs.n();
    let fmax = load.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1.0);
    let tol_r = opts.rel_residual * fmax;
    let mut u = vec![0.0; n];
    let mut total_iter = 0;
    // Homotopy: a spring in parallel with each contact keeps the tangent
    // regular while the shaft crosses the clearance; it is relaxed to zero.
    let k_ref = rotor
        .bearings
        .iter()
        .map(|b| b.stiffness_n_per_m)
        .fold(0.0, f64::max);
    let stages = [1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0];
    let mut last_res = f64::INFINITY;
    for &frac in &stages {
        let k_reg = frac * k_ref;
        let mut converged = false;
        for _ in 0..opts.max_iterations_per_stage {
            total_iter += 1;
            let (r, j) = residual_and_tangent(rotor, k, load, cage_angles, &u, k_reg, true);
            let j = j.expect("tangent requested");
            let rn = max_abs(&r);
            let mut du = r.clone();
            j.lu()?.solve_in_place(&mut du)?;
            // Backtracking line search on max |R|.
            let mut step = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                let trial: Vec<f64> = u.iter().zip(&du).map(|(a, b)| a + step * b).collect();
                let (rt, _) = residual_and_tangent(rotor, k, load, cage_angles, &trial, k_reg, false);
                let rtn = max_abs(&rt);
                if rtn.is_finite() && (rtn < rn || rtn <= tol_r) {
                    u = trial;
                    last_res = rtn;
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            if !accepted {
                // Take the full step anyway: the line search only guards against divergence.
                for (a, b) in u.iter_mut().zip(&du) {
                    *a += b;
                }
            }
            let dun = max_abs(&du) * step;
            if !u.iter().all(|v| v.is_finite()) {
                return Err(SolveError::Numerical {
                    what: "static equilibrium",
                    detail: "displacement became non-finite; check support stiffness and loads".into(),
                });
            }
            if last_res <= tol_r.max(1e-9) && dun <= opts.abs_increment_m.max(1e-12) {
                converged = true;
                break;
            }
        }
        if !converged && frac == 0.0 {
            return Err(SolveError::NotConverged {
                what: "static equilibrium with bearing contacts",
                iterations: total_iter,
                residual: last_res,
                hint: "check bearing clearance and contact stiffness, or try bearings.support = \"linear\"",
            });
        }
    }
    let mut f = vec![0.0; n];
    let contacts = rotor.add_contact(&u, cage_angles, &mut f, None);
    let reactions = reactions(rotor, &u, &contacts);
    Ok(StaticSolution {
        u,
        reactions,
        contacts,
        iterations: total_iter,
        residual_n: last_res,
        nonlinear: true,
    })
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter()
        .fold(0.0f64, |a, x| if x.is_nan() { f64::NAN } else { a.max(x.abs()) })
}

/// R = F + f_contact(u) - K u - k_reg (relative), and J = K + K_t + k_reg.
fn residual_and_tangent(
    rotor: &Rotor,
    k: &BandMatrix,
    load: &[f64],
    cage_angles: &[f64],
    u: &[f64],
    k_reg: f64,
    want_tangent: bool,
) -> (Vec<f64>, Option<BandMatrix>) {
    let n = u.len();
    let mut ku = vec![0.0; n];
    k.mul_vec(u, &mut ku);
    let mut r: Vec<f64> = load.iter().zip(&ku).map(|(f, k)| f - k).collect();
    let mut j = if want_tangent { Some(k.clone()) } else { None };
    rotor.add_contact(u, cage_angles, &mut r, j.as_mut());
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
