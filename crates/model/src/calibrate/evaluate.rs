//! The model side of the fit: the targets' values at a parameter vector.
//! Each run builds the machine file with its overrides and the parameters
//! (as `--set` would), then computes the analyses its targets need, once:
//! the statics, the modes, a time response. The runs go in parallel.
//!
//! Lines and modes are *tracked*: a line is searched around its frequency at
//! the current parameters, a mode is the one whose shape matches the mode at
//! the current parameters best (MAC), not the one at a fixed index.

use super::check::{Place, Problem, Run, Target};
use super::spec::{Axis, IntegratorSpec, Quantity, StartSpec, WhirlSpec};
use super::CalibrateError;
use crate::analysis::{amplitude_spectrum, stats, Window};
use crate::machine::{parse_str, Override};
use crate::model::{Rotor, DOF_X, DOF_Y};
use crate::solve::modal::{ModalOptions, Mode, Whirl};
use crate::solve::newmark::Start;
use crate::solve::{response::first_index, Integrator, TimeOptions, TimeResponse};
use nalgebra::Complex;
use rayon::prelude::*;
use std::path::Path;

type C64 = Complex<f64>;

/// A run's targets: (target index, value, what it tracked).
type RunValues = Vec<(usize, f64, Tracked)>;

/// A mode must match the tracked one at least this well (MAC).
pub const MIN_MAC: f64 = 0.5;

/// What a target follows from one parameter vector to the next.
#[derive(Debug, Clone, PartialEq)]
pub enum Tracked {
    /// Nothing to follow (a static or time-domain value).
    None,
    /// A spectral line, searched around this frequency.
    Line { frequency_hz: f64 },
    /// A mode: its shape at the current parameters (empty before the first
    /// evaluation: then the mode nearest `frequency_hz` of the right whirl).
    Mode {
        shape: Vec<(C64, C64)>,
        frequency_hz: f64,
        mac: f64,
    },
}

/// The targets' values (SI) and what each tracked there.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub values: Vec<f64>,
    pub track: Vec<Tracked>,
}

/// The model evaluator of a checked problem over a machine file's text.
pub struct Engine<'a> {
    pub problem: &'a Problem,
    pub machine_text: &'a str,
    pub machine_path: &'a Path,
}

impl Engine<'_> {
    /// The tracking state before the first evaluation (from `near_hz`).
    pub fn initial_track(&self) -> Vec<Tracked> {
        self.problem
            .targets
            .iter()
            .map(|t| match t.quantity {
                q if q.is_line() => Tracked::Line {
                    frequency_hz: t.near_hz,
                },
                q if q.is_modal() => Tracked::Mode {
                    shape: vec![],
                    frequency_hz: t.near_hz,
                    mac: 1.0,
                },
                _ => Tracked::None,
            })
            .collect()
    }

    /// Every target's value at the physical parameters `x`.
    pub fn evaluate(&self, x: &[f64], track: &[Tracked]) -> Result<Evaluation, CalibrateError> {
        let per_run: Vec<Result<RunValues, CalibrateError>> = self
            .problem
            .runs
            .par_iter()
            .enumerate()
            .map(|(ri, run)| self.run(ri, run, x, track))
            .collect();
        let n = self.problem.targets.len();
        let mut values = vec![f64::NAN; n];
        let mut out = track.to_vec();
        for r in per_run {
            for (ti, v, t) in r? {
                values[ti] = v;
                out[ti] = t;
            }
        }
        Ok(Evaluation { values, track: out })
    }

    /// The machine file of run `run` at `x`.
    fn machine(&self, run: &Run, x: &[f64]) -> Result<crate::machine::MachineFile, CalibrateError> {
        let mut o = run.overrides.clone();
        for (p, &v) in self.problem.parameters.iter().zip(x) {
            o.push(Override {
                key: p.key.clone(),
                value: toml::Value::Float(v),
            });
        }
        parse_str(self.machine_text, self.machine_path, &o).map_err(|source| CalibrateError::Machine {
            run: run.name.clone(),
            source,
        })
    }

    /// The values of the targets of run `ri`.
    fn run(&self, ri: usize, run: &Run, x: &[f64], track: &[Tracked]) -> Result<RunValues, CalibrateError> {
        let targets: Vec<(usize, &Target)> = self
            .problem
            .targets
            .iter()
            .enumerate()
            .filter(|(_, t)| t.run == ri)
            .collect();
        if targets.is_empty() {
            return Ok(vec![]);
        }
        let file = self.machine(run, x)?;
        let rotor = Rotor::from_machine(&file);
        let speed_rpm = run.speed_rpm.unwrap_or(file.speed_rpm);
        let solve = |source| CalibrateError::Solve {
            run: run.name.clone(),
            source,
        };
        let any = |f: fn(Quantity) -> bool| targets.iter().any(|(_, t)| f(t.quantity));
        let places = probe_places(&targets);
        // The three analyses are independent: the time response (the longest)
        // runs beside the statics and the modes.
        let ((statics, modal), resp) = rayon::join(
            || {
                let statics = any(|q| q == Quantity::StaticOffset)
                    .then(|| rotor.run_static())
                    .transpose();
                let opts = ModalOptions {
                    count: run.modes,
                    ..Default::default()
                };
                let modal = any(Quantity::is_modal)
                    .then(|| rotor.run_modal(speed_rpm, opts))
                    .transpose();
                (statics, modal)
            },
            || {
                any(Quantity::needs_time_response)
                    .then(|| self.time_response(&rotor, run, speed_rpm, &places))
                    .transpose()
            },
        );
        let (statics, modal, resp) = (
            statics.map_err(solve)?,
            modal.map_err(solve)?,
            resp.map_err(solve)?,
        );
        let mut out = Vec::with_capacity(targets.len());
        for (ti, t) in targets {
            let (v, tr) = match t.quantity {
                Quantity::StaticOffset => {
                    let u = &statics.as_ref().expect("computed above").u;
                    (u[dof(&rotor, t.place, t.axis)], Tracked::None)
                }
                q if q.is_modal() => {
                    pick_mode(t, &modal.as_ref().expect("computed above").modes, &track[ti])?
                }
                _ => {
                    let resp = resp.as_ref().expect("computed above");
                    let k = places.iter().position(|p| Some(*p) == t.place).expect("probed");
                    time_value(t, run, resp, k, &track[ti])?
                }
            };
            out.push((ti, v, tr));
        }
        Ok(out)
    }

    fn time_response(
        &self,
        rotor: &Rotor,
        run: &Run,
        speed_rpm: f64,
        places: &[Place],
    ) -> Result<TimeResponse, crate::solve::SolveError> {
        let t = run
            .time
            .as_ref()
            .expect("checked: time targets have a time response");
        let probes = places
            .iter()
            .filter_map(|p| match p {
                Place::Node(n) => Some(*n),
                Place::Pedestal { .. } => None,
            })
            .collect();
        let pedestals = places
            .iter()
            .filter_map(|p| match p {
                Place::Pedestal { index, .. } => Some(*index),
                Place::Node(_) => None,
            })
            .collect();
        rotor.run_time_response(&TimeOptions {
            start: match t.start {
                StartSpec::Equilibrium => Start::Equilibrium,
                StartSpec::Rest => Start::Rest,
            },
            ramp_s: t.ramp_s,
            output_every: t.output_every,
            probes,
            pedestals,
            integrator: match t.integrator {
                // Finite differences need a model that is smooth in its
                // parameters: with the default 1e-8 m stop, a perturbed run
                // may take 1 Newton iteration a step where the nominal took 2,
                // which puts a step into the difference (seen: a parameter
                // then came out unidentifiable). Converged to 1e-12 m the
                // fast integrator is still faster than the reference.
                IntegratorSpec::Fast => Integrator::Fast(crate::solve::fast::FastOptions {
                    max_modes: t.max_modes,
                    tol_increment_m: 1e-12,
                    ..Default::default()
                }),
                IntegratorSpec::Reference => Integrator::Reference,
            },
            ..TimeOptions::new(speed_rpm, t.duration_s, t.dt_s)
        })
    }
}

/// The places a run's time-domain targets need, nodes first then pedestals
/// (the order `run_time_response` records them in).
fn probe_places(targets: &[(usize, &Target)]) -> Vec<Place> {
    let mut nodes: Vec<Place> = Vec::new();
    let mut peds: Vec<Place> = Vec::new();
    for (_, t) in targets.iter().filter(|(_, t)| t.quantity.needs_time_response()) {
        let Some(p) = t.place else { continue };
        let list = if matches!(p, Place::Node(_)) {
            &mut nodes
        } else {
            &mut peds
        };
        if !list.contains(&p) {
            list.push(p);
        }
    }
    nodes.extend(peds);
    nodes
}

fn dof(rotor: &Rotor, place: Option<Place>, axis: Axis) -> usize {
    let d = if axis == Axis::X { DOF_X } else { DOF_Y };
    match place.expect("checked: displacement targets have a place") {
        Place::Node(n) => rotor.dofs.node(n, d),
        Place::Pedestal { index, .. } => rotor
            .dofs
            .pedestal(index, d)
            .expect("checked: the run has pedestals"),
    }
}

/// A time-domain value of probe `k` after the run's discard.
fn time_value(
    t: &Target,
    run: &Run,
    resp: &TimeResponse,
    k: usize,
    track: &Tracked,
) -> Result<(f64, Tracked), CalibrateError> {
    let i0 = first_index(resp, run.time.as_ref().map_or(0.0, |t| t.discard_s));
    let p = &resp.probes[k];
    let x = if t.axis == Axis::X {
        &p.x_m[i0..]
    } else {
        &p.y_m[i0..]
    };
    let s = stats(x);
    match t.quantity {
        Quantity::Mean => Ok((s.mean, Tracked::None)),
        Quantity::MaxAbs => Ok((s.max_abs, Tracked::None)),
        Quantity::PeakToPeak => Ok((s.peak_to_peak, Tracked::None)),
        _ => {
            let centre = match track {
                Tracked::Line { frequency_hz } => *frequency_hz,
                _ => t.near_hz,
            };
            let (f, a) =
                line(x, 1.0 / resp.sample_dt_s, centre, t.band_hz).ok_or_else(|| CalibrateError::Lost {
                    target: t.name.clone(),
                    message: format!(
                        "no spectral peak within {centre:.3} +- {} Hz above {LINE_MIN_REL} of the spectrum's largest",
                        t.band_hz
                    ),
                })?;
            let v = if t.quantity == Quantity::LineFrequency {
                f
            } else {
                a
            };
            Ok((v, Tracked::Line { frequency_hz: f }))
        }
    }
}

/// A line must stand above this fraction of the spectrum's largest amplitude
/// (the rule of the simulate summary's peaks), so that a window of numerical
/// noise is an error and not a line.
pub const LINE_MIN_REL: f64 = 1e-3;

/// The largest local maximum of the Hann amplitude spectrum of `x` within
/// `centre +- band` [Hz] and above [`LINE_MIN_REL`] of the largest amplitude,
/// refined between bins: (frequency, amplitude).
pub fn line(x: &[f64], fs_hz: f64, centre: f64, band: f64) -> Option<(f64, f64)> {
    let s = amplitude_spectrum(x, fs_hz, Window::Hann);
    let a = &s.amplitude;
    if a.len() < 3 || s.resolution_hz <= 0.0 {
        return None;
    }
    let floor = LINE_MIN_REL * a.iter().skip(1).fold(0.0f64, |m, v| m.max(*v));
    let lo = (((centre - band) / s.resolution_hz).ceil().max(1.0)) as usize;
    let hi = (((centre + band) / s.resolution_hz).floor() as usize).min(a.len() - 2);
    let k = (lo..=hi)
        .filter(|&k| a[k] > a[k - 1] && a[k] >= a[k + 1] && a[k] > floor)
        .max_by(|&i, &j| a[i].total_cmp(&a[j]))?;
    let p = s.refine_at(k);
    Some((p.frequency_hz, p.amplitude))
}

/// The modal assurance criterion of two complex shapes, in [0, 1].
pub fn mac(a: &[(C64, C64)], b: &[(C64, C64)]) -> f64 {
    let dot = |u: &[(C64, C64)], v: &[(C64, C64)]| -> C64 {
        u.iter()
            .zip(v)
            .map(|((ux, uy), (vx, vy))| ux.conj() * vx + uy.conj() * vy)
            .sum()
    };
    let ab = dot(a, b).norm_sqr();
    let aa = dot(a, a).re;
    let bb = dot(b, b).re;
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb)
    } else {
        0.0
    }
}

fn whirl_matches(w: Option<WhirlSpec>, m: &Mode) -> bool {
    match w {
        None => true,
        Some(WhirlSpec::Forward) => m.whirl == Whirl::Forward,
        Some(WhirlSpec::Backward) => m.whirl == Whirl::Backward,
        Some(WhirlSpec::Planar) => m.whirl == Whirl::Planar,
    }
}

/// The tracked mode among `modes`: by MAC against the tracked shape, or, at
/// the first evaluation, the one nearest `near_hz` of the right whirl.
pub(crate) fn pick_mode(
    t: &Target,
    modes: &[Mode],
    track: &Tracked,
) -> Result<(f64, Tracked), CalibrateError> {
    let lost = |message: String| CalibrateError::Lost {
        target: t.name.clone(),
        message,
    };
    let (shape, f0) = match track {
        Tracked::Mode {
            shape, frequency_hz, ..
        } => (shape.as_slice(), *frequency_hz),
        _ => (&[][..], t.near_hz),
    };
    let (m, score) = if shape.is_empty() {
        let m = modes
            .iter()
            .filter(|m| whirl_matches(t.whirl, m))
            .min_by(|a, b| {
                (a.frequency_hz - f0)
                    .abs()
                    .total_cmp(&(b.frequency_hz - f0).abs())
            })
            .ok_or_else(|| {
                lost(format!(
                    "no mode of the requested whirl among the {} computed",
                    modes.len()
                ))
            })?;
        (m, 1.0)
    } else {
        modes
            .iter()
            .map(|m| (m, mac(shape, &m.shape)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| lost("no mode computed".into()))?
    };
    if score < MIN_MAC {
        return Err(lost(format!(
            "the best match of the mode tracked at {f0:.3} Hz has MAC {score:.3} (below {MIN_MAC})"
        )));
    }
    let v = if t.quantity == Quantity::ModalFrequency {
        m.frequency_hz
    } else {
        m.damping_ratio
    };
    Ok((
        v,
        Tracked::Mode {
            shape: m.shape.clone(),
            frequency_hz: m.frequency_hz,
            mac: score,
        },
    ))
}
