//! Analyses on the assembled model: static equilibrium (linear and with the
//! Hertz contacts), complex modal analysis and Campbell diagrams.
//! Pure code: values in, results out.

pub mod campbell;
pub mod fast;
pub mod modal;
pub mod newmark;
pub mod response;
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
    /// Angle of ball 1 of each bearing at t = 0 ([`crate::model::Bearing::cage_angle`]).
    pub fn initial_cage_angles(&self) -> Vec<f64> {
        self.bearings.iter().map(|b| b.cage_angle(0.0, 0.0)).collect()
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

    /// [`Rotor::run_static`] by Newton from `u0`, an equilibrium of nearby
    /// parameters (falls back to the full load stepping when that does not
    /// converge): the same equilibrium to Newton's tolerance, in a few
    /// iterations instead of the load steps.
    pub fn run_static_from(&self, u0: &[f64]) -> Result<StaticSolution, SolveError> {
        let mats = self.assemble();
        statics::equilibrium_from(
            self,
            &mats.k,
            &self.gravity_load(),
            &self.initial_cage_angles(),
            NewtonOptions::default(),
            u0,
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
            spin: self.rotation().sign(),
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

/// Options of a time response.
#[derive(Debug, Clone)]
pub struct TimeOptions {
    pub speed_rpm: f64,
    pub duration_s: f64,
    pub newmark: newmark::NewmarkOptions,
    pub start: newmark::Start,
    /// Ramp of the die load from zero over this time (0 = none; only sensible from rest).
    pub ramp_s: f64,
    /// Record every k-th step.
    pub output_every: usize,
    /// Nodes to record.
    pub probes: Vec<NodeIndex>,
    /// Pedestals to record, by 0-based bearing index (series support model only).
    pub pedestals: Vec<usize>,
    /// Which integrator: the fast one (default) or the full band reference.
    pub integrator: Integrator,
    /// Which steps and quantities are recorded (default: every quantity
    /// from the start).
    pub record: Recording,
    /// The spin speed of the gyroscopic matrix, if not `speed_rpm` [r/min].
    /// The forces (mesh, unbalance, cages, die) always turn at `speed_rpm`.
    /// The twin's live prediction follows a wandering speed in 0.25 r/min
    /// steps but assembles the gyroscopic term on a coarser grid, so the
    /// modal basis (an eigendecomposition) is shared between nearby speeds;
    /// the error is measured in docs/twin.md. None: `speed_rpm`, exact.
    pub gyroscopic_speed_rpm: Option<f64>,
}

/// What a time response records, beyond `output_every`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Recording {
    /// Record from this step on (0: the start state too); the steps before
    /// are integrated, not recorded (a settling time nobody reads).
    pub from_step: usize,
    /// Record the accelerations only; the displacement and velocity series
    /// stay empty. The fast integrator's output rows then cost a third.
    pub accelerations_only: bool,
}

impl Recording {
    /// Whether step `k` is recorded, with `every` = `output_every`.
    fn records(&self, k: usize, every: usize) -> bool {
        k >= self.from_step && k.is_multiple_of(every)
    }
}

/// The time integrator of a time response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// The full band model, Newton converged to `NewmarkOptions`' tolerances
    /// (1e-13 m): the reference the tests compare against.
    Reference,
    /// The same Newmark recurrence in discrete modal coordinates with a
    /// linearised condensed Newton (`fast::FastNewmark`); its accuracy
    /// against the reference is measured in docs/performance.md.
    Fast(fast::FastOptions),
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator::Fast(fast::FastOptions::default())
    }
}

impl Integrator {
    /// The fast integrator keeping at most `max_modes` modes (None: all).
    pub fn fast(max_modes: Option<usize>) -> Integrator {
        Integrator::Fast(fast::FastOptions {
            max_modes,
            ..fast::FastOptions::default()
        })
    }

    /// Its name as the CLI and the reports spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Integrator::Reference => "reference",
            Integrator::Fast(_) => "fast",
        }
    }
}

/// Where a time response ended (global DOFs, the model's order): the start
/// of a continuation ([`Rotor::run_time_response_from`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EndState {
    pub t_s: f64,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
}

/// Recorded displacement and acceleration of one node.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProbeSeries {
    /// The paper's node number (for a pedestal: its bearing's node).
    pub node: usize,
    /// The paper's bearing number when this is that bearing's pedestal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pedestal: Option<usize>,
    pub x_m: Vec<f64>,
    pub y_m: Vec<f64>,
    pub vx_m_per_s: Vec<f64>,
    pub vy_m_per_s: Vec<f64>,
    pub ax_m_per_s2: Vec<f64>,
    pub ay_m_per_s2: Vec<f64>,
}

/// A time response: sample times and the probes' series.
#[derive(Debug, Clone)]
pub struct TimeResponse {
    pub t_s: Vec<f64>,
    /// Time between recorded samples [s].
    pub sample_dt_s: f64,
    pub probes: Vec<ProbeSeries>,
    pub stats: newmark::Stats,
    pub speed_rpm: f64,
}

impl Rotor {
    /// Integrates the full nonlinear model (bearings, gear mesh, die) at
    /// constant speed with Newmark-beta, from the steady-load equilibrium or
    /// from rest, recording the chosen nodes.
    pub fn run_time_response(&self, o: &TimeOptions) -> Result<TimeResponse, SolveError> {
        self.run_time_response_from(o, None).map(|(r, _)| r)
    }

    /// [`Rotor::run_time_response`] continued from where an earlier run
    /// ended (`from`; None: from `o.start`), returning where this one ends.
    /// The earlier run may have had another speed or other nonlinear
    /// parameters: the state is carried over as it is, and its time goes on
    /// (the gear's and the cage's phases stay continuous). This is how the
    /// twin predicts window after window warm-started. The end state is None
    /// after a fast run with truncated modes (`max_modes`), whose dropped
    /// modes carry no state.
    pub fn run_time_response_from(
        &self,
        o: &TimeOptions,
        from: Option<&EndState>,
    ) -> Result<(TimeResponse, Option<EndState>), SolveError> {
        use newmark::{Newmark, Start};
        let mats = self.assemble();
        let mut d = mats.c.clone();
        let gyro_rpm = o.gyroscopic_speed_rpm.unwrap_or(o.speed_rpm);
        d.axpy(gyro_rpm * std::f64::consts::PI / 30.0, &mats.g);
        let load = self.gravity_load();
        let forces = o.rotor_forces(self);
        let n = self.dofs.n();
        if let Some(p) = o.probes.iter().find(|p| p.index() >= self.dofs.node_count()) {
            return Err(SolveError::Numerical {
                what: "time response",
                detail: format!(
                    "node {} does not exist: the rotor has nodes 1 to {}",
                    p.paper(),
                    self.dofs.node_count()
                ),
            });
        }
        let (t0, u0, v0) = match from {
            Some(e) if e.u.len() == n && e.v.len() == n => (e.t_s, e.u.clone(), e.v.clone()),
            Some(e) => {
                return Err(SolveError::Numerical {
                    what: "time response",
                    detail: format!(
                        "the state to continue from has {} DOFs, the rotor {n}: continue only a run of the same rotor",
                        e.u.len()
                    ),
                })
            }
            None => match o.start {
                Start::Equilibrium => (0.0, self.run_static()?.u, vec![0.0; n]),
                Start::Rest => (0.0, vec![0.0; n], vec![0.0; n]),
            },
        };
        // A continuation's forces are those of the step that reached its
        // state (assumed of this run's dt); a fresh start's, of the instant.
        let t_prev = if from.is_some() { t0 - o.newmark.dt_s } else { t0 };
        let steps = (o.duration_s / o.newmark.dt_s).round() as usize;
        let every = o.output_every.max(1);
        let cap = steps.saturating_sub(o.record.from_step) / every + 1;
        let mut idx: Vec<(usize, usize)> = o
            .probes
            .iter()
            .map(|&p| (self.dofs.node(p, DOF_X), self.dofs.node(p, DOF_Y)))
            .collect();
        let mut labels: Vec<(usize, Option<usize>)> = o.probes.iter().map(|p| (p.paper(), None)).collect();
        for &b in &o.pedestals {
            let (Some(px), Some(py)) = (self.dofs.pedestal(b, 0), self.dofs.pedestal(b, 1)) else {
                return Err(SolveError::Numerical {
                    what: "time response",
                    detail: format!(
                        "bearing {} has no pedestal: use bearings.support = \"hertz-pedestal\"",
                        b + 1
                    ),
                });
            };
            idx.push((px, py));
            labels.push((self.bearings[b].node.paper(), Some(self.bearings[b].number)));
        }
        let cap_uv = if o.record.accelerations_only { 0 } else { cap };
        let mut probes: Vec<ProbeSeries> = labels
            .iter()
            .map(|&(node, pedestal)| ProbeSeries {
                node,
                pedestal,
                x_m: Vec::with_capacity(cap_uv),
                y_m: Vec::with_capacity(cap_uv),
                vx_m_per_s: Vec::with_capacity(cap_uv),
                vy_m_per_s: Vec::with_capacity(cap_uv),
                ax_m_per_s2: Vec::with_capacity(cap),
                ay_m_per_s2: Vec::with_capacity(cap),
            })
            .collect();
        if let Integrator::Fast(fo) = o.integrator {
            let start = EndState {
                t_s: t0,
                u: u0,
                v: v0,
            };
            return self.run_fast(o, fo, &mats, d, load, (start, t_prev), idx, probes, steps, every);
        }
        let mut t_s = Vec::with_capacity(cap);
        let only_a = o.record.accelerations_only;
        let mut record = |s: &newmark::State, t_s: &mut Vec<f64>| {
            t_s.push(s.t);
            for (p, &(ix, iy)) in probes.iter_mut().zip(&idx) {
                if !only_a {
                    p.x_m.push(s.u[ix]);
                    p.y_m.push(s.u[iy]);
                    p.vx_m_per_s.push(s.v[ix]);
                    p.vy_m_per_s.push(s.v[iy]);
                }
                p.ax_m_per_s2.push(s.a[ix]);
                p.ay_m_per_s2.push(s.a[iy]);
            }
        };
        let mut nm = Newmark::new(&mats.m, d, &mats.k, forces, o.newmark)?;
        let mut s = nm.continued_state(t0, t_prev, u0, v0, &load)?;
        drive(
            &mut s,
            steps,
            |k| o.record.records(k, every),
            |s| nm.step(s, &load),
            |s| record(s, &mut t_s),
        )?;
        let end = EndState {
            t_s: s.t,
            u: s.u.clone(),
            v: s.v.clone(),
        };
        Ok((o.response(t_s, every, probes, nm.stats), Some(end)))
    }
}

impl Rotor {
    #[allow(clippy::too_many_arguments)]
    fn run_fast(
        &self,
        o: &TimeOptions,
        fo: fast::FastOptions,
        mats: &Matrices,
        d: crate::model::BandMatrix,
        load: Vec<f64>,
        (start, t_prev): (EndState, f64),
        idx: Vec<(usize, usize)>,
        mut probes: Vec<ProbeSeries>,
        steps: usize,
        every: usize,
    ) -> Result<(TimeResponse, Option<EndState>), SolveError> {
        let forces = o.rotor_forces(self);
        let outs: Vec<usize> = idx.iter().flat_map(|&(ix, iy)| [ix, iy]).collect();
        // The start is the modal coordinates' reference: the static
        // equilibrium, or the state a continued run ended in.
        let u_ref = &start.u;
        let mut nm =
            fast::FastNewmark::new(&mats.m, &d, &mats.k, &load, u_ref, forces, o.newmark, fo, &outs)?;
        let mut s = nm.continued_state(start.t_s, t_prev, &start.u, &start.v)?;
        let mut t_s = Vec::with_capacity(steps.saturating_sub(o.record.from_step) / every + 1);
        let only_a = o.record.accelerations_only;
        let mut record = |nm: &fast::FastNewmark<_>, s: &fast::FastState, t_s: &mut Vec<f64>| {
            t_s.push(s.t);
            for (k, p) in probes.iter_mut().enumerate() {
                if only_a {
                    let [ax, ay] = nm.output_accelerations(k, s);
                    p.ax_m_per_s2.push(ax);
                    p.ay_m_per_s2.push(ay);
                    continue;
                }
                let [x, vx, ax] = nm.output(2 * k, s);
                let [y, vy, ay] = nm.output(2 * k + 1, s);
                p.x_m.push(x);
                p.y_m.push(y);
                p.vx_m_per_s.push(vx);
                p.vy_m_per_s.push(vy);
                p.ax_m_per_s2.push(ax);
                p.ay_m_per_s2.push(ay);
            }
        };
        if o.record.records(0, every) {
            record(&nm, &s, &mut t_s);
        }
        for k in 1..=steps {
            nm.step(&mut s)?;
            if o.record.records(k, every) {
                record(&nm, &s, &mut t_s);
            }
        }
        let end = (!nm.truncated())
            .then(|| nm.physical_state(&s))
            .transpose()?
            .map(|(u, v)| EndState { t_s: s.t, u, v });
        Ok((o.response(t_s, every, probes, nm.stats), end))
    }
}

impl TimeOptions {
    /// `duration_s` at `speed_rpm` with Newmark's average-acceleration rule
    /// at `dt_s`, from the static equilibrium, no load ramp, every step
    /// recorded (every quantity), no probes, the default (fast) integrator,
    /// the gyroscopic term at `speed_rpm`; set the rest by struct update,
    /// `TimeOptions { probes, ..TimeOptions::new(300.0, 1.0, 1e-4) }`.
    pub fn new(speed_rpm: f64, duration_s: f64, dt_s: f64) -> Self {
        TimeOptions {
            speed_rpm,
            duration_s,
            newmark: newmark::NewmarkOptions {
                dt_s,
                ..Default::default()
            },
            start: newmark::Start::Equilibrium,
            ramp_s: 0.0,
            output_every: 1,
            probes: vec![],
            pedestals: vec![],
            integrator: Integrator::default(),
            record: Recording::default(),
            gyroscopic_speed_rpm: None,
        }
    }

    /// Spin speed [rad/s].
    fn omega(&self) -> f64 {
        self.speed_rpm * std::f64::consts::PI / 30.0
    }

    /// The rotor's nonlinear forces at this speed, the die load ramped only from rest.
    fn rotor_forces<'a>(&self, rotor: &'a Rotor) -> newmark::RotorForces<'a> {
        let ramp_s = if self.start == newmark::Start::Rest {
            self.ramp_s
        } else {
            0.0
        };
        newmark::RotorForces::new(rotor, self.omega(), ramp_s)
    }

    /// The response from the recorded samples.
    fn response(
        &self,
        t_s: Vec<f64>,
        every: usize,
        probes: Vec<ProbeSeries>,
        stats: newmark::Stats,
    ) -> TimeResponse {
        TimeResponse {
            t_s,
            sample_dt_s: self.newmark.dt_s * every as f64,
            probes,
            stats,
            speed_rpm: self.speed_rpm,
        }
    }
}

/// Advances `steps` steps, recording the state after step `k` (0: the
/// initial state) where `records(k)`.
fn drive<S>(
    s: &mut S,
    steps: usize,
    records: impl Fn(usize) -> bool,
    mut step: impl FnMut(&mut S) -> Result<(), SolveError>,
    mut record: impl FnMut(&S),
) -> Result<(), SolveError> {
    if records(0) {
        record(s);
    }
    for k in 1..=steps {
        step(s)?;
        if records(k) {
            record(s);
        }
    }
    Ok(())
}

#[cfg(test)]
mod rotation_tests;
