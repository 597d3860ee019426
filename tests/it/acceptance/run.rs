//! One plant through the acceptance: its baseline commissions the twin
//! (the library's `commission`, as `rotortwin commission` runs it), then
//! each test session is replayed through the daemon's core, and every
//! window's estimates and every raised alarm are kept for scoring.

use super::{session, Kind, Plant};
use crate::common::cache::generate_cached;
use crate::common::sessions::{config_text, root, two_sensor_text};
use rotortwin::alarm::Transition;
use rotortwin::daemon::commission::commission;
use rotortwin::daemon::config::{self, Commissioning};
use rotortwin::daemon::replay::{replay_with, ReplaySettings};
use rotortwin::daemon::twin::{core_with_twins, Quiet};
use rotortwin::daemon::{Action, Settings};
use rotortwin::synth::Truth;
use std::path::Path;

/// The twin's sensors: configs/rotortwin.toml (node 2) or
/// configs/two-sensors.toml (nodes 2 and 9).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Setup {
    OneSensor,
    TwoSensors,
}

impl Setup {
    pub fn label(self) -> &'static str {
        match self {
            Setup::OneSensor => "one-sensor",
            Setup::TwoSensors => "two-sensors",
        }
    }

    fn settings(self, state_dir: &Path) -> Settings {
        match self {
            Setup::OneSensor => {
                config::from_text(&config_text(state_dir), &root().join("configs/rotortwin.toml"))
            }
            Setup::TwoSensors => config::from_text(
                &two_sensor_text(state_dir),
                &root().join("configs/two-sensors.toml"),
            ),
        }
        .unwrap()
    }
}

/// A value and its sigma.
pub type Reading = (f64, f64);

/// What the twin said after one window.
#[derive(Debug, Clone)]
pub struct Step {
    pub t_ns: i64,
    /// The clearance as the twin reports it: one sensor's combined value,
    /// two sensors' larger bearing's [um].
    pub clearance_um: Reading,
    /// Each bearing's, by number from 1 (two sensors; empty with one).
    pub bearings_um: Vec<Reading>,
    pub eccentricity_m: Reading,
    /// The window was not evaluated (a sensor fault).
    pub faulty: bool,
}

/// One replayed session.
pub struct SessionRun {
    pub kind: Kind,
    pub steps: Vec<Step>,
    /// (kind, severity, time) of every raised alarm.
    pub raised: Vec<(String, String, i64)>,
    pub truth: Vec<Truth>,
    pub start_ns: i64,
    pub interval_s: f64,
    /// The twin's estimates after the session's last message (with two
    /// sensors the last pair is fitted on the partner's window, after the
    /// last window's step was reported).
    pub end: Step,
}

impl SessionRun {
    /// The truth of the capture a window at `t_ns` belongs to: the last
    /// capture that began at or before it.
    pub fn truth_at(&self, t_ns: i64) -> &Truth {
        let i = self.truth.partition_point(|t| t.t_ns <= t_ns);
        &self.truth[i.saturating_sub(1)]
    }

    /// When an alarm of `kind` and `severity` was first raised.
    pub fn raised_ns(&self, kind: &str, severity: &str) -> Option<i64> {
        self.raised
            .iter()
            .find(|(k, s, _)| k == kind && s == severity)
            .map(|r| r.2)
    }
}

/// A plant with one setup: its commissioning, and its sessions when the
/// commissioning was accepted.
pub struct PlantRun {
    pub setup: Setup,
    pub commission_s: f64,
    pub refused: Option<String>,
    pub sessions: Vec<SessionRun>,
}

impl PlantRun {
    /// Every window of every session, with its truth, to
    /// `target/tmp/acceptance/<plant>-<setup>-<session>.csv` (day, truth
    /// of each bearing and eccentricity, the estimates and sigmas).
    pub fn write_csv(&self, plant: &str) {
        use std::fmt::Write;
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("acceptance");
        std::fs::create_dir_all(&dir).unwrap();
        for s in &self.sessions {
            let mut t = String::from(
                "day,truth_b1_um,truth_b2_um,truth_e_mm,clearance_um,sigma_um,b1_um,b1_sigma_um,b2_um,b2_sigma_um,e_mm,e_sigma_mm,faulty\n",
            );
            for w in &s.steps {
                let tr = s.truth_at(w.t_ns);
                let b = |i: usize| super::score::bearing_truth(tr, i);
                let est = |i: usize| w.bearings_um.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
                writeln!(
                    t,
                    "{:.4},{:.2},{:.2},{:.4},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.4},{:.4},{}",
                    (w.t_ns - s.start_ns) as f64 / 86_400e9,
                    b(1),
                    b(2),
                    (tr.eccentricity_m - 0.1) * 1e3,
                    w.clearance_um.0,
                    w.clearance_um.1,
                    est(0).0,
                    est(0).1,
                    est(1).0,
                    est(1).1,
                    (w.eccentricity_m.0 - 0.1) * 1e3,
                    w.eccentricity_m.1 * 1e3,
                    w.faulty
                )
                .unwrap();
            }
            let name = format!("{plant}-{}-{}.csv", self.setup.label(), s.kind.label());
            std::fs::write(dir.join(name), t).unwrap();
        }
    }
}

fn step_of(t_ns: i64, e: &rotortwin::twin::Estimates, faulty: bool) -> Step {
    Step {
        t_ns,
        clearance_um: (e.clearance_um.value, e.clearance_um.sigma),
        bearings_um: e
            .bearings
            .iter()
            .map(|b| (b.clearance_um.value, b.clearance_um.sigma))
            .collect(),
        eccentricity_m: (e.eccentricity_m.value, e.eccentricity_m.sigma),
        faulty,
    }
}

pub fn replay(s: &Settings, kind: Kind, path: &Path) -> SessionRun {
    let core = core_with_twins(s, &Quiet).unwrap();
    let mut steps: Vec<Step> = Vec::new();
    let mut raised = Vec::new();
    let r = replay_with(core, path, &ReplaySettings::default(), |a, _| match a {
        Action::AlarmTransition { event: e, .. } if e.transition == Transition::Raised => {
            raised.push((
                e.kind.label().to_string(),
                e.severity.label().to_string(),
                e.time_ns,
            ));
        }
        Action::Twin(t) => {
            steps.push(step_of(t.t0_ns, &t.estimates, t.sensor_fault.is_some()));
        }
        _ => {}
    })
    .unwrap();
    let truth: Vec<Truth> = serde_json::from_str(&r.header.metadata["rotortwin.session"]["truth"]).unwrap();
    // Read, not validated: a one-capture session (`stream`) is one the
    // synthesiser writes but `synth::parse` would refuse as a scenario.
    let sc: rotortwin::synth::Scenario =
        toml::from_str(&r.header.metadata["rotortwin.session"]["scenario"]).unwrap();
    let end = step_of(
        truth.last().map_or(0, |t| t.t_ns),
        &r.core.twin(0).unwrap().estimates(),
        false,
    );
    SessionRun {
        kind,
        end,
        steps,
        raised,
        start_ns: truth[0].t_ns,
        interval_s: sc.session.capture_interval_s,
        truth,
    }
}

/// `setup`'s settings for plant `p`, commissioned on its baseline (with
/// the state in `dir`), and how long the commissioning took [s]; Err with
/// the refusal.
pub fn commissioned(p: &Plant, setup: Setup, dir: &Path) -> (Result<Settings, String>, f64) {
    let base = setup.settings(&dir.join("state"));
    let baseline = generate_cached(&session(p, Kind::Baseline));
    let t = std::time::Instant::now();
    let c = commission(&base, "mill-1", &baseline, (None, None), &Quiet);
    let took = t.elapsed().as_secs_f64();
    let c = match c {
        Ok(c) if setup == Setup::TwoSensors && c.active.split.is_none() => {
            return (Err("commissioned without two-sensor references".into()), took)
        }
        Ok(c) => c,
        Err(e) => return (Err(e.to_string()), took),
    };
    let mut s = base;
    s.assets[0].commissioning = Commissioning::Active(Box::new(c.active));
    (Ok(s), took)
}

/// Commissions `setup`'s twin on plant `p`'s baseline and replays its test
/// sessions.
pub fn run_plant(p: &Plant, setup: Setup) -> PlantRun {
    let dir = tempfile::tempdir().unwrap();
    let sessions: Vec<_> = Kind::TESTS
        .iter()
        .map(|&k| (k, generate_cached(&session(p, k))))
        .collect();
    let (s, commission_s) = commissioned(p, setup, dir.path());
    match s {
        Ok(s) => PlantRun {
            setup,
            commission_s,
            refused: None,
            sessions: sessions.iter().map(|(k, path)| replay(&s, *k, path)).collect(),
        },
        Err(e) => PlantRun {
            setup,
            commission_s,
            refused: Some(e),
            sessions: Vec::new(),
        },
    }
}
