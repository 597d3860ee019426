//! Synthetic sessions from the model (`rotortwin synth`): what a housing
//! accelerometer would record on the mill while bearing clearance or roller
//! eccentricity drifts as a scenario scripts it, with sensor noise, plant
//! disturbances, speed wander, packet loss and sensor faults.
//!
//! The session is a series of captures (a monitor records a snapshot on a
//! schedule, not a continuous stream): capture k at
//! `start + k * capture_interval_s` (moved by up to `capture_jitter` of the
//! interval, for a schedule that wanders), of `capture_samples` samples, cut into
//! blocks. The interval is plant time: the bundled sessions' captures come
//! every 12 h, as a gateway on a schedule sends them (docs/twin.md, "Plant
//! time"); a test may compress it, and the twin then sees the time it is
//! given.
//! Every capture is a full nonlinear Newmark run of the reference integrator
//! (the full band model) at its own parameters and speed. The twin's map
//! runs the fast integrator, which is the same recurrence in modal
//! coordinates (within 2e-4 of the vibration, docs/model.md): the two no
//! longer differ by an approximation, so these sessions test the twin on
//! its own model. A scenario's `[plant]` table (`plant.rs`) makes the
//! data's plant differ from the twin's: machine-file overrides, sensor
//! gains and a mounting resonance, for the data only.

use crate::twin::model::{sensor_accels_of, with_params, Accelerations, Params, Probe, RunSpec};
use blocks::{capture_blocks, BlockOut};
pub use drift::{Course, DriftSpec};
pub use plant::{PlantSpec, Resonance};
use rayon::prelude::*;
use truth::scripted_truth;

/// How often a synthetic speed reading comes through a long capture [ns]:
/// half the daemon's default staleness (10 s), so a continuous stream's
/// reading never goes stale; a capture shorter than this (the A302's 1.6
/// s) has one reading, at its start.
pub const SPEED_EVERY_NS: i64 = 5_000_000_000;
use rotortwin_model::machine::MachineFile;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub session: SessionSpec,
    pub sensor: SensorSpec,
    /// More housing sensors on the same run (`[[other_sensor]]`): each
    /// with its own node, noise and block numbering, in the first's format.
    #[serde(default)]
    pub other_sensor: Vec<OtherSensor>,
    #[serde(default)]
    pub speed: SpeedSpec,
    #[serde(default)]
    pub noise: NoiseSpec,
    #[serde(default)]
    pub disturbance: DisturbanceSpec,
    #[serde(default)]
    pub loss: LossSpec,
    #[serde(default)]
    pub drift: DriftSpec,
    #[serde(default)]
    pub fault: FaultSpec,
    #[serde(default)]
    pub expect: Expect,
    /// A plant that is not the model (data only; `plant.rs`).
    #[serde(default)]
    pub plant: PlantSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSpec {
    pub start_ns: i64,
    pub captures: usize,
    pub capture_interval_s: f64,
    pub capture_samples: usize,
    pub fs_hz: f64,
    pub block_samples: usize,
    /// Simulated time before each capture, discarded (transient) [s].
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    /// A schedule that wanders: each capture's time moves by up to this
    /// share of `capture_interval_s` either way, uniformly (0 to 0.5; 0.5
    /// is +-50 %), from its own generator of the seed, so a session
    /// without it is unchanged. A capture that would start before the
    /// previous one ends (possible only above 0.25) starts a block after
    /// it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub capture_jitter: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn default_settle() -> f64 {
    0.6
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    pub id: String,
    pub topic: String,
    pub node: usize,
    #[serde(default = "default_fmt")]
    pub format: String,
    pub speed_topic: Option<String>,
}

/// A further sensor of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherSensor {
    pub id: String,
    pub topic: String,
    pub node: usize,
}

impl Scenario {
    /// Every sensor as (id, topic, node): `[sensor]` first.
    pub fn sensors(&self) -> Vec<(&str, &str, usize)> {
        let s = &self.sensor;
        std::iter::once((s.id.as_str(), s.topic.as_str(), s.node))
            .chain(
                self.other_sensor
                    .iter()
                    .map(|o| (o.id.as_str(), o.topic.as_str(), o.node)),
            )
            .collect()
    }
}

fn default_fmt() -> String {
    "json-v1".into()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedSpec {
    pub rpm: f64,
    /// The speed's standard deviation about `rpm` as it follows the load
    /// [r/min], kept within 3 % (`truth::scripted_truth`).
    pub wander_rpm: f64,
    /// The correlation time of the speed's wander [h]: how long the load
    /// holds (feed changes over a shift).
    pub wander_hours: f64,
}

impl Default for SpeedSpec {
    /// 1 % of 300 r/min (an induction motor's slip range between light
    /// and full load, the drive's 2-3 %, less the mill's usual margin)
    /// with a load that holds for about 4 h.
    fn default() -> Self {
        SpeedSpec {
            rpm: 300.0,
            wander_rpm: 3.0,
            wander_hours: 4.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    /// White noise density of the accelerometer [ug/sqrt(Hz)].
    pub density_ug_per_sqrt_hz: f64,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            density_ug_per_sqrt_hz: 25.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceSpec {
    /// The drive motor's running speed line [Hz] and amplitude [m/s^2].
    pub motor_hz: f64,
    pub motor_m_per_s2: f64,
    /// The feeder screw line [Hz] and amplitude [m/s^2].
    pub feeder_hz: f64,
    pub feeder_m_per_s2: f64,
    /// Broadband plant vibration (white, RMS) [m/s^2].
    pub broadband_m_per_s2: f64,
}

impl Default for DisturbanceSpec {
    fn default() -> Self {
        DisturbanceSpec {
            motor_hz: 24.75,
            motor_m_per_s2: 0.01,
            feeder_hz: 3.1,
            feeder_m_per_s2: 0.005,
            broadband_m_per_s2: 0.005,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossSpec {
    /// Probability that a block is lost on the radio link.
    pub packet_loss: f64,
}

impl Default for LossSpec {
    fn default() -> Self {
        LossSpec { packet_loss: 0.01 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// "none", "dead-axis" (the axis reads a constant), "saturation" (clipped
    /// at 16 g with spikes) or "dropout" (no blocks at all).
    pub kind: String,
    pub axis: String,
    pub start: f64,
    pub end: f64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        FaultSpec {
            kind: "none".into(),
            axis: "y".into(),
            start: 1.0,
            end: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// The alarms a replay must raise (kind, severity), and no others.
    #[serde(default)]
    pub alarm: Vec<ExpectedAlarm>,
    /// Largest latency from the truth crossing a threshold to the alarm [captures].
    #[serde(default)]
    pub max_latency_captures: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedAlarm {
    pub kind: String,
    pub severity: String,
}

/// The scripted truth at one capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub t_ns: i64,
    /// The clearance [um]: both bearings', or the largest of
    /// `bearing_clearance_um` when the bearings differ.
    pub clearance_um: f64,
    /// Each bearing's clearance by its number, when a scenario scripts one
    /// apart (`drift.bearing_clearance_um`); empty otherwise.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bearing_clearance_um: BTreeMap<String, f64>,
    pub eccentricity_m: f64,
    pub speed_rpm: f64,
    pub fault: bool,
}

/// A generated message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub topic: String,
    pub log_time_ns: u64,
    pub payload: Vec<u8>,
}

/// SplitMix64 and Box-Muller: reproducible from the seed, no dependency.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

/// Why a scenario is refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Not a scenario's TOML.
    #[error("{0}")]
    Toml(#[from] toml::de::Error),
    /// Read, but with values out of range: every problem found.
    #[error("{}", .0.join("; "))]
    Invalid(Vec<String>),
}

/// Parses and checks a scenario.
pub fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    let s: Scenario = toml::from_str(text)?;
    let ss = &s.session;
    let mut errs = Vec::new();
    if ss.captures < 2 {
        errs.push("session.captures: at least 2".to_string());
    }
    let fs_ok = ss.fs_hz.is_finite() && ss.fs_hz > 0.0;
    if !fs_ok || ss.block_samples == 0 || !ss.capture_samples.is_multiple_of(ss.block_samples) {
        errs.push("session: fs_hz > 0 and capture_samples a multiple of block_samples".into());
    }
    if !(0.0..=0.5).contains(&ss.capture_jitter) {
        errs.push("session.capture_jitter: a share of the interval from 0 to 0.5".into());
    }
    if ss.capture_interval_s * ss.fs_hz <= ss.capture_samples as f64 || ss.capture_interval_s.is_nan() {
        errs.push("session.capture_interval_s: captures must not overlap".into());
    }
    let per_bearing = s
        .drift
        .bearing_clearance_um
        .iter()
        .map(|(b, c)| (format!("drift.bearing_clearance_um.{b}"), c));
    for (k, c) in [
        ("drift.clearance_um".to_string(), &s.drift.clearance_um),
        ("drift.eccentricity_m".to_string(), &s.drift.eccentricity_m),
    ]
    .into_iter()
    .chain(per_bearing)
    {
        if !["constant", "ramp", "step"].contains(&c.kind.as_str()) {
            errs.push(format!("{k}.kind: use constant, ramp or step"));
        }
    }
    if !["none", "dead-axis", "saturation", "dropout"].contains(&s.fault.kind.as_str()) {
        errs.push("fault.kind: use none, dead-axis, saturation or dropout".into());
    }
    if !["x", "y"].contains(&s.fault.axis.as_str()) {
        errs.push("fault.axis: use x or y".into());
    }
    let sp = &s.speed;
    if !(sp.rpm.is_finite()
        && sp.rpm > 0.0
        && sp.wander_rpm.is_finite()
        && sp.wander_rpm >= 0.0
        && sp.wander_hours.is_finite()
        && sp.wander_hours > 0.0)
    {
        errs.push("speed: rpm and wander_hours positive numbers, wander_rpm zero or more".into());
    }
    if !["json-v1", "sparkplug-b"].contains(&s.sensor.format.as_str()) {
        errs.push("sensor.format: use json-v1 or sparkplug-b".into());
    }
    let all = s.sensors();
    for (i, (id, topic, _)) in all.iter().enumerate().skip(1) {
        if all[..i].iter().any(|(a, b, _)| a == id || b == topic) {
            errs.push(format!(
                "other_sensor[{}]: id {id:?} or topic {topic:?} is already used; give every sensor its own",
                i - 1
            ));
        }
    }
    errs.extend(s.plant.check(ss.fs_hz));
    if errs.is_empty() {
        Ok(s)
    } else {
        Err(ScenarioError::Invalid(errs))
    }
}

/// Generates the session: (messages in arrival order, the truth per capture).
/// `progress` is called once a capture is simulated.
pub fn generate(
    machine: &MachineFile,
    sc: &Scenario,
    progress: &(dyn Fn() + Sync),
) -> Result<(Vec<Message>, Vec<Truth>), rotortwin_model::solve::SolveError> {
    let bearings: Vec<String> = machine.bearings.units.keys().cloned().collect();
    if let Some(b) = sc
        .drift
        .bearing_clearance_um
        .keys()
        .find(|b| !bearings.contains(b))
    {
        return Err(rotortwin_model::solve::SolveError::Numerical {
            what: "scenario drift.bearing_clearance_um",
            detail: format!(
                "bearing {b} is not in the machine file (it has {})",
                bearings.join(", ")
            ),
        });
    }
    let truth = scripted_truth(sc, &bearings);
    let signals = simulate(machine, sc, &truth, progress)?;
    let sensors = sc.sensors();
    let mut msgs = Vec::new();
    let mut seq = vec![0u64; sensors.len()];
    for (k, (runs, t)) in signals.into_iter().zip(&truth).enumerate() {
        if let Some(st) = &sc.sensor.speed_topic {
            // A reading at the capture's start and, through a long capture
            // (a continuous stream), every SPEED_EVERY_NS of it, as a
            // tachometer publishes: the daemon takes a reading older than
            // its `stale_after_s` (10 s) as stale.
            let span_ns = (sc.session.capture_samples as f64 / sc.session.fs_hz * 1e9) as i64;
            let mut at = t.t_ns;
            while at < t.t_ns + span_ns.max(1) {
                msgs.push(Message {
                    topic: st.clone(),
                    log_time_ns: at as u64,
                    payload: format!(r#"{{"t_ns":{},"speed_rpm":{:.3}}}"#, at, t.speed_rpm).into_bytes(),
                });
                at += SPEED_EVERY_NS;
            }
        }
        for (si, (x, y)) in runs.into_iter().enumerate() {
            // Each capture's and sensor's own generator: noise, disturbance
            // phases, losses (the first sensor's as with one sensor).
            let stream = (k as u64).wrapping_add((si as u64) << 32);
            let mut crng = Rng::new(sc.seed.wrapping_mul(1_000_003).wrapping_add(stream));
            let (mut ax, mut ay) = measured(sc, &x, &y, &mut crng);
            if t.fault && si == 0 {
                let target = if sc.fault.axis == "x" { &mut ax } else { &mut ay };
                apply_fault(&sc.fault.kind, target);
            }
            let (id, topic, _) = sensors[si];
            let out = BlockOut {
                id,
                topic,
                fault: t.fault && si == 0,
            };
            capture_blocks(sc, t, &out, [&ax, &ay], &mut seq[si], &mut crng, &mut msgs);
        }
    }
    // Arrival order across sensors.
    msgs.sort_by_key(|m| m.log_time_ns);
    Ok((msgs, truth))
}

/// The model's accelerations (x, y) of every sensor of every capture, in
/// parallel (one run a capture).
fn simulate(
    machine: &MachineFile,
    sc: &Scenario,
    truth: &[Truth],
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Vec<Accelerations>>, rotortwin_model::solve::SolveError> {
    let ss = &sc.session;
    // The plant's machine (the twin's with `[plant].set`), and samples ahead
    // of each capture for its mounting resonance to settle.
    let machine = &sc
        .plant
        .machine(machine)
        .map_err(|e| rotortwin_model::solve::SolveError::Numerical {
            what: "scenario [plant]",
            detail: e.to_string(),
        })?;
    // The lead comes out of the settling time, so the run, and the capture's
    // stretch of it, are the model's own.
    let lead = sc
        .plant
        .lead_samples(ss.fs_hz)
        .min((ss.settle_s * ss.fs_hz) as usize);
    let run = RunSpec {
        fs_hz: ss.fs_hz,
        samples: ss.capture_samples + lead,
        settle_s: ss.settle_s - lead as f64 / ss.fs_hz,
        oversample: 4,
        fast_integrator: false,
    };
    let probes: Vec<Probe> = sc
        .sensors()
        .iter()
        .map(|&(_, _, node)| Probe { node, pedestal: true })
        .collect();
    truth
        .par_iter()
        .map(|t| {
            let r = sensor_accels_of(&capture_machine(machine, t), t.speed_rpm, &probes, &run).map(|runs| {
                runs.iter()
                    .map(|(x, y)| sc.plant.sense(ss.fs_hz, lead, x, y))
                    .collect()
            });
            progress();
            r
        })
        .collect()
}

/// The data's machine at one capture: its eccentricity and every bearing's
/// clearance (each its own when the scenario scripts them apart).
fn capture_machine(machine: &MachineFile, t: &Truth) -> MachineFile {
    let mut f = with_params(
        machine,
        Params {
            // The scenario's clearance is in um, the model's in m.
            clearance_m: t.clearance_um * 1e-6,
            eccentricity_m: t.eccentricity_m,
        },
    );
    for (b, c) in &t.bearing_clearance_um {
        if let Some(u) = f.bearings.units.get_mut(b) {
            u.clearance_um = *c;
        }
    }
    f
}

/// What the accelerometer records of the model's accelerations: its white
/// noise and the plant's disturbances (the y direction sees 0.7 of them).
fn measured(sc: &Scenario, x: &[f64], y: &[f64], crng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let fs_hz = sc.session.fs_hz;
    let g = 9.806_65;
    let sigma_noise = sc.noise.density_ug_per_sqrt_hz * 1e-6 * g * (fs_hz / 2.0).sqrt();
    let d = &sc.disturbance;
    let (ph_m, ph_f) = (2.0 * PI * crng.uniform(), 2.0 * PI * crng.uniform());
    let dist = |i: usize, rng: &mut Rng| {
        let tt = i as f64 / fs_hz;
        d.motor_m_per_s2 * (2.0 * PI * d.motor_hz * tt + ph_m).sin()
            + d.feeder_m_per_s2 * (2.0 * PI * d.feeder_hz * tt + ph_f).sin()
            + d.broadband_m_per_s2 * rng.normal()
    };
    let ax: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| v + sigma_noise * crng.normal() + dist(i, crng))
        .collect();
    let ay: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, v)| v + sigma_noise * crng.normal() + 0.7 * dist(i, crng))
        .collect();
    (ax, ay)
}

/// A sensor fault on one axis's samples (a dropout loses blocks instead).
fn apply_fault(kind: &str, target: &mut [f64]) {
    match kind {
        "dead-axis" => target.iter_mut().for_each(|v| *v = 0.0012),
        "saturation" => {
            for (i, v) in target.iter_mut().enumerate() {
                if i % 97 == 0 {
                    *v = 160.0;
                }
                *v = v.clamp(-156.9, 156.9);
            }
        }
        _ => {}
    }
}

mod blocks;
pub mod draw;
mod drift;
mod plant;
#[cfg(test)]
mod tests;
mod truth;
