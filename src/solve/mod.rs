//! Analyses on the assembled model: static equilibrium (linear and with the
//! Hertz contacts), complex modal analysis and Campbell diagrams.
//! Pure code: values in, results out.

pub mod campbell;
pub mod modal;
pub mod newmark;
pub mod statics;

use crate::model::BandError;
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum SolveError {
    #[error("{what} did not converge after {iterations} iterations (residual {residual:.3e}); {hint}")]
    NotConverged {
        what: &'static str,
        iterations: usize,
        residual: f64,
        hint: &'static str,
    },
    #[error("linear solve failed: {0}")]
    Band(#[from] BandError),
    #[error("{what}: {detail}")]
    Numerical { what: &'static str, detail: String },
}

use crate::model::{Matrices, NodeIndex, Rotor, DOF_X, DOF_Y};
use modal::{LinearSystem, ModalOptions, ModalResult};
use statics::{NewtonOptions, StaticSolution};

/// The analyses as methods of the rotor, in the manner of ROSS's
/// `run_static`, `run_modal` and `run_campbell`.
impl Rotor {
    /// Cage angles at t = 0 (ball 1 of each bearing on +x).
    pub fn initial_cage_angles(&self) -> Vec<f64> {
        vec![0.0; self.bearings.len()]
    }

    /// Static equilibrium under all steady loads: gravity, the Hertz contacts
    /// (series model), the mean gear mesh stiffness with backlash and the die
    /// extrusion force (applied in 10 % load steps). Linear when none of the
    /// nonlinear parts is present.
    pub fn run_static(&self) -> Result<StaticSolution, SolveError> {
        let mats = self.assemble();
        statics::equilibrium_with_loads(
            self,
            &mats.k,
            &self.gravity_load(),
            &self.initial_cage_angles(),
            NewtonOptions::default(),
            &statics::Loads::steady(),
        )
    }

    /// True when the static state depends on the displacement (contacts, mesh, die).
    pub fn has_nonlinear_statics(&self) -> bool {
        self.has_pedestals() || self.gear.is_some() || self.die.is_some()
    }

    /// Linearises the model at `speed_rpm` about the state `u0`: the Hertz
    /// contacts, the mean mesh stiffness and the die force contribute their
    /// tangent stiffness there (the die's is not symmetric: its friction is a
    /// circulatory force), and the mesh damper its damping.
    pub fn linearize(&self, mats: &Matrices, speed_rpm: f64, u0: Option<&[f64]>) -> LinearSystem {
        let omega = speed_rpm * std::f64::consts::PI / 30.0;
        let mut k = mats.k.clone();
        if let Some(u0) = u0 {
            let mut scratch = vec![0.0; self.dofs.n()];
            self.add_contact(u0, &self.initial_cage_angles(), &mut scratch, Some(&mut k));
            self.add_steady_loads(u0, 1.0, &mut scratch, Some(&mut k));
        }
        let mut d = mats.c.clone();
        d.axpy(omega, &mats.g);
        if let Some(g) = &self.gear {
            let iy = self.dofs.node(g.node, DOF_Y);
            d.add(iy, iy, g.mesh_damping_ns_per_m).expect("diagonal");
        }
        let node_xy = (0..self.node_count())
            .map(|i| {
                let n = NodeIndex::from_index(i);
                (self.dofs.node(n, DOF_X), self.dofs.node(n, DOF_Y))
            })
            .collect();
        LinearSystem {
            m: mats.m.to_dense(),
            d: d.to_dense(),
            k: k.to_dense(),
            node_xy,
        }
    }

    /// Modal analysis at `speed_rpm`, linearised about the static equilibrium.
    pub fn run_modal(&self, speed_rpm: f64, opts: ModalOptions) -> Result<ModalResult, SolveError> {
        let mats = self.assemble();
        let st = if self.has_nonlinear_statics() {
            Some(self.run_static()?)
        } else {
            None
        };
        let sys = self.linearize(&mats, speed_rpm, st.as_ref().map(|s| s.u.as_slice()));
        modal::modal(&sys, speed_rpm, opts)
    }

    /// Campbell diagram over `speeds_rpm`; `progress(k)` is called after each speed.
    pub fn run_campbell(
        &self,
        speeds_rpm: &[f64],
        opts: ModalOptions,
        progress: impl FnMut(usize),
    ) -> Result<campbell::CampbellResult, SolveError> {
        let mats = self.assemble();
        let st = if self.has_nonlinear_statics() {
            Some(self.run_static()?)
        } else {
            None
        };
        campbell::campbell(
            speeds_rpm,
            |s| {
                let sys = self.linearize(&mats, s, st.as_ref().map(|s| s.u.as_slice()));
                modal::modal(&sys, s, opts)
            },
            progress,
        )
    }
}

#[cfg(test)]
mod tests;
