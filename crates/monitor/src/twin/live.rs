//! Live prediction: the model run in step with the data. The rotor is
//! integrated continuously, window after window: each window advances it by
//! the time since the previous window started (the hop, for a continuous
//! stream; at most a window's length, so after a gap in the data, such as
//! between separate captures, the whole window is run afresh) at the
//! window's speed (rounded to `live_speed_step_rpm`) and the current drift
//! estimates, continued from the state the previous run ended in. The
//! model's sensor signal is anti-alias filtered and decimated as one stream,
//! and the prediction is the features of its latest window-length stretch,
//! extracted as a measured window's are. Only the first window (or the first
//! after a failed run) starts from the static equilibrium and settles first,
//! as the map's runs do.
//!
//! Like the measured window, the predicted one spans the last window length
//! of running: after a change of speed or estimates, its older part is
//! still the model at the previous ones.
//!
//! What is carried from window to window is the vibration about the static
//! equilibrium. When the estimates change, the equilibrium moves with them
//! (the die sags by about 1.8 um per um of clearance) and the state is
//! moved by the same amount: carried as it is, a change of 0.5 um would put
//! the rotor a micrometre off its new equilibrium and ring its support
//! modes at the amplitude of the vibration itself. Estimates are rounded to
//! 0.1 um and 1 um (far below their sigmas) so that a new equilibrium is
//! solved only when they move.
//!
//! The model's angles (the gear's mesh phase, the cages, the unbalance)
//! are all its speed times its time. On a change of speed the time is
//! rescaled by the ratio of the speeds, so every angle goes on from where
//! it was; carried unchanged, the mesh phase would jump by (change of
//! speed) x (time run so far), a kick to the rotor at every change.
//!
//! Pure: the machine file, the parameters and the speed come in as values;
//! the compute time is measured by the caller.

use super::features::{features, Features, Lines};
use super::model::{anti_alias, equilibrium, raw_accel, Params, Probe, RunSpec};
use rotortwin_model::machine::MachineFile;
use rotortwin_model::solve::{EndState, SolveError};
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::Arc;

/// What the live predictor has done, for the health JSON and the metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LiveStats {
    /// Windows predicted.
    pub windows: u64,
    /// Runs that started from the static equilibrium (the first, and any
    /// after a failure).
    pub cold_starts: u64,
    /// Runs that failed (the twin fell back to the map for those windows).
    pub failures: u64,
    /// Compute time of the runs, in total and the longest [s] (measured by
    /// the twin's injected clock; 0 without one).
    pub compute_s_total: f64,
    pub compute_s_max: f64,
}

/// The model's sensor signal as one filtered, decimated stream.
#[derive(Debug, Clone)]
struct Stream {
    h: Vec<f64>,
    /// The taps reversed: an output is their dot product with its samples.
    h_rev: Vec<f64>,
    k: usize,
    /// Model-rate samples (x, y) not yet consumed, with the history the
    /// filter needs.
    raw: [Vec<f64>; 2],
    /// Index in `raw` of the next output's centre.
    next: usize,
    /// The latest outputs, at most a window's length.
    window: [VecDeque<f64>; 2],
    len: usize,
}

impl Stream {
    fn new(k: usize, len: usize) -> Self {
        let h = anti_alias(k);
        Stream {
            next: (h.len() - 1) / 2,
            h_rev: h.iter().rev().copied().collect(),
            h,
            k: k.max(1),
            raw: [Vec::new(), Vec::new()],
            window: [VecDeque::new(), VecDeque::new()],
            len,
        }
    }

    /// Half the filter's length, in model-rate samples.
    fn half(&self) -> usize {
        (self.h.len() - 1) / 2
    }

    /// Appends model-rate samples and emits every output whose filter
    /// support is complete.
    fn push(&mut self, x: &[f64], y: &[f64]) {
        let d = self.half();
        for (c, new) in [x, y].into_iter().enumerate() {
            self.raw[c].extend_from_slice(new);
            let mut next = self.next;
            while next + d < self.raw[c].len() {
                let v = rotortwin_model::simd::dot(&self.h_rev, &self.raw[c][next - d..=next + d]);
                let w = &mut self.window[c];
                w.push_back(v);
                if w.len() > self.len {
                    w.pop_front();
                }
                next += self.k;
            }
            if c == 1 {
                self.next = next;
            }
        }
        // Keep only the history the next output needs.
        let drop = self.next - d;
        for r in &mut self.raw {
            r.drain(..drop.min(r.len()));
        }
        self.next -= drop;
    }

    fn full(&self) -> bool {
        self.window.iter().all(|w| w.len() == self.len)
    }
}

/// The model run window by window for one sensor.
#[derive(Debug, Clone)]
pub struct LivePredictor {
    machine: Arc<MachineFile>,
    probe: Probe,
    run: RunSpec,
    speed_step_rpm: f64,
    /// When the previous window started (sensor clock) [ns].
    last_t0_ns: Option<i64>,
    state: Option<EndState>,
    /// The speed the state was reached at [r/min].
    state_rpm: f64,
    /// The parameters the state runs at and their static equilibrium.
    eq: Option<(Params, Vec<f64>)>,
    stream: Stream,
    pub stats: LiveStats,
}

/// The grid the gyroscopic term is assembled on [r/min]. The measured speed
/// wanders (the bundled sessions visit 28 model speeds in 51 windows), and
/// every new speed would cost a modal basis (an eigendecomposition, about a
/// third of a window's prediction); the gyroscopic term changes the
/// twin's features by about 0.1 % at most for half a step (test below;
/// with no gyroscopic term at all the mesh line moves by 10 %), so the
/// basis is shared over 2 r/min while the forces turn at the model speed.
pub const GYROSCOPIC_STEP_RPM: f64 = 2.0;

/// The rounding of the estimates the model runs at [m]: clearance 0.1 um,
/// eccentricity 1 um.
const PARAM_STEP_M: [f64; 2] = [1e-7, 1e-6];

fn rounded(p: Params) -> Params {
    Params {
        clearance_m: (p.clearance_m / PARAM_STEP_M[0]).round() * PARAM_STEP_M[0],
        eccentricity_m: (p.eccentricity_m / PARAM_STEP_M[1]).round() * PARAM_STEP_M[1],
    }
}

/// One live prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct Live {
    pub features: Features,
    /// The speed the model ran at [r/min] (the measured one, rounded).
    pub speed_rpm: f64,
    /// Whether this run started from the static equilibrium.
    pub cold: bool,
}

impl LivePredictor {
    /// `run`: the window's sample rate and length, the oversampling, and the
    /// settling time of a cold start.
    pub fn new(machine: Arc<MachineFile>, probe: Probe, run: RunSpec, speed_step_rpm: f64) -> Self {
        LivePredictor {
            stream: Stream::new(run.oversample, run.samples),
            machine,
            probe,
            run,
            speed_step_rpm,
            last_t0_ns: None,
            state: None,
            state_rpm: 0.0,
            eq: None,
            stats: LiveStats::default(),
        }
    }

    /// The speed the model runs at for a measured one [r/min].
    pub fn model_rpm(&self, speed_rpm: f64) -> f64 {
        if self.speed_step_rpm > 0.0 {
            (speed_rpm / self.speed_step_rpm).round() * self.speed_step_rpm
        } else {
            speed_rpm
        }
    }

    /// Predicts the window that starts at `t0_ns` (sensor clock) at
    /// `speed_rpm` and parameters `p`; `lines_at` gives the lines of a speed
    /// (called with the model's speed). On an error the next window starts
    /// cold.
    pub fn predict(
        &mut self,
        t0_ns: i64,
        speed_rpm: f64,
        p: Params,
        lines_at: impl Fn(f64) -> Lines,
    ) -> Result<Live, SolveError> {
        if !(speed_rpm.is_finite() && speed_rpm > 0.0) {
            self.stats.failures += 1;
            return Err(SolveError::Numerical {
                what: "live prediction",
                detail: format!("the window's speed {speed_rpm} r/min is not a positive number"),
            });
        }
        // Hysteresis: the model keeps its speed while the measured one stays
        // within 0.75 steps of it, so a speed that hovers at a rounding
        // boundary does not flip the model between two speeds every window.
        let speed = match self.state {
            Some(_) if (speed_rpm - self.state_rpm).abs() <= 0.75 * self.speed_step_rpm => self.state_rpm,
            _ => self.model_rpm(speed_rpm),
        };
        let p = rounded(p);
        let cold = self.state.is_none();
        let k = self.run.oversample.max(1);
        let steps = if cold {
            self.stream = Stream::new(k, self.run.samples);
            let settle = (self.run.settle_s / self.run.dt_s()).ceil() as usize;
            settle + self.run.samples * k + 2 * self.stream.half()
        } else {
            self.advance(t0_ns) * k
        };
        self.last_t0_ns = Some(t0_ns);
        self.stats.windows += 1;
        if cold {
            self.stats.cold_starts += 1;
        }
        let run = self.start(p, speed).and_then(|from| {
            raw_accel(
                &self.machine,
                p,
                (
                    speed,
                    Some((speed / GYROSCOPIC_STEP_RPM).round() * GYROSCOPIC_STEP_RPM),
                ),
                self.probe,
                &self.run,
                (0, steps),
                from.as_ref(),
            )
        });
        let run = match run {
            Ok(r) => r,
            Err(e) => {
                self.stats.failures += 1;
                self.state = None;
                return Err(e);
            }
        };
        // A continued run's first sample is the previous run's last.
        let skip = usize::from(!cold).min(run.ax.len());
        self.stream.push(&run.ax[skip..], &run.ay[skip..]);
        if !self.stream.full() {
            self.stats.failures += 1;
            return Err(SolveError::Numerical {
                what: "live prediction",
                detail: format!("the run did not fill a window of {} samples", self.run.samples),
            });
        }
        self.state = run.end;
        self.state_rpm = speed;
        let (x, y) = self.window();
        Ok(Live {
            features: features(&x, &y, self.run.fs_hz, lines_at(speed)),
            speed_rpm: speed,
            cold,
        })
    }

    /// Samples to advance the model by for a window starting at `t0_ns`:
    /// the time since the previous window started, at least one sample and
    /// at most a window (a gap, or a clock that went back).
    fn advance(&self, t0_ns: i64) -> usize {
        let n = self.run.samples.max(1);
        match self.last_t0_ns {
            Some(last) if t0_ns > last => {
                let samples = ((t0_ns - last) as f64 * 1e-9 * self.run.fs_hz).round();
                (samples as usize).clamp(1, n)
            }
            _ => n,
        }
    }

    /// Where the run for parameters `p` at `speed_rpm` starts: the previous
    /// run's end, moved with the equilibrium when `p` changed and its time
    /// rescaled when the speed did, or (cold) the equilibrium at rest.
    fn start(&mut self, p: Params, speed_rpm: f64) -> Result<Option<EndState>, SolveError> {
        let Some(mut s) = self.state.take() else {
            // Cold: the run starts from the equilibrium itself; it is kept
            // for the next change of the estimates.
            self.eq = Some((p, equilibrium(&self.machine, p, None)?));
            return Ok(None);
        };
        if speed_rpm != self.state_rpm && speed_rpm > 0.0 {
            s.t_s *= self.state_rpm / speed_rpm;
        }
        match &self.eq {
            Some((q, _)) if *q == p => {}
            Some((_, old)) => {
                let new = equilibrium(&self.machine, p, Some(old))?;
                for ((u, o), n) in s.u.iter_mut().zip(old).zip(&new) {
                    *u += n - o;
                }
                self.eq = Some((p, new));
            }
            None => self.eq = Some((p, equilibrium(&self.machine, p, None)?)),
        }
        Ok(Some(s))
    }

    /// Counts a run's compute time [s] (the caller measures it).
    pub fn record_compute(&mut self, seconds: f64) {
        self.stats.compute_s_total += seconds;
        self.stats.compute_s_max = self.stats.compute_s_max.max(seconds);
    }

    /// The latest predicted window (x, y) [m/s^2].
    pub fn window(&self) -> (Vec<f64>, Vec<f64>) {
        let [x, y] = &self.stream.window;
        (x.iter().copied().collect(), y.iter().copied().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::twin::features::Feature;
    use crate::twin::map::lines_at;
    use crate::twin::model::{decimate, nominal, sensor_accel};

    fn machine() -> MachineFile {
        rotortwin_model::machine::bundled(&[]).expect("bundled machine file")
    }

    fn run(samples: usize) -> RunSpec {
        RunSpec {
            fs_hz: 2560.0,
            samples,
            settle_s: 0.6,
            oversample: 4,
            fast_integrator: true,
        }
    }

    const HOUSING_1: Probe = Probe {
        node: 2,
        pedestal: true,
    };

    /// Fed in chunks of any size, the stream's window is the batch
    /// filter's output at the same sample times (the same sums, in the same
    /// order: equal to rounding).
    #[test]
    fn the_stream_should_decimate_as_the_batch_filter_does_whatever_the_chunks() {
        let x: Vec<f64> = (0..5000)
            .map(|i| ((i * 7919 % 1009) as f64 - 504.0) * 1e-3)
            .collect();
        let y: Vec<f64> = x.iter().map(|v| 0.5 - v).collect();
        let len = 300;
        for chunk in [1, 7, 128, 5000] {
            let mut st = Stream::new(4, len);
            for (cx, cy) in x.chunks(chunk).zip(y.chunks(chunk)) {
                st.push(cx, cy);
            }
            assert!(st.full());
            // Centres 128, 132, ... up to the last with a full support (4868).
            let last = (x.len() - 1 - st.half() - st.half()) / 4 * 4 + st.half();
            assert_eq!(last, 4868);
            let batch = decimate(&x, &st.h, 4);
            let want = &batch[last / 4 + 1 - len..=last / 4];
            for (a, b) in st.window[0].iter().zip(want) {
                assert!((a - b).abs() < 1e-14, "chunk {chunk}: {a} vs {b}");
            }
            assert!(st.raw[0].len() < 2 * st.half() + 4 + chunk);
        }
    }

    /// A warm-started window is the same stretch of one uninterrupted run
    /// from equilibrium: the second window of a live predictor (cold start,
    /// then one hop) against a single run of the same total length through
    /// the same stream. Bound 1e-3 of the signal's peak: the fast
    /// integrator's continuation differs from an uninterrupted run by up to
    /// 7e-5 of peak-to-peak (`solve::tests`).
    #[test]
    fn a_warm_started_window_should_be_that_stretch_of_one_long_run() {
        let f = machine();
        let p = nominal(&f);
        let (n, hop) = (1024, 512);
        let lines = |rpm: f64| lines_at(&f, 2, rpm);
        let mut live = LivePredictor::new(Arc::new(f.clone()), HOUSING_1, run(n), 0.25);
        let first = live.predict(0, 300.1, p, lines).unwrap();
        assert!(first.cold && first.speed_rpm == 300.0);
        // The next window of a continuous stream starts one hop later.
        let second = live
            .predict(hop as i64 * 1_000_000_000 / 2560, 300.0, p, lines)
            .unwrap();
        assert!(!second.cold);
        assert_eq!(
            live.stats,
            LiveStats {
                windows: 2,
                cold_starts: 1,
                failures: 0,
                ..Default::default()
            }
        );
        let spec = run(n);
        let mut st = Stream::new(4, n);
        let settle = (spec.settle_s / spec.dt_s()).ceil() as usize;
        let steps = settle + n * 4 + 2 * st.half() + hop * 4;
        let one = raw_accel(&f, p, (300.0, None), HOUSING_1, &spec, (0, steps), None).unwrap();
        st.push(&one.ax, &one.ay);
        let (x, y) = live.window();
        for (got, want) in [(&x, &st.window[0]), (&y, &st.window[1])] {
            let peak = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = got
                .iter()
                .zip(want)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            println!("worst {:.2e} of the peak {peak:.3e}", worst / peak);
            assert!(worst < 1e-3 * peak, "{worst} of {peak}");
        }
        // And it predicts what the map computes for a window (a cold run
        // of its own, another stretch of time). The response is modulated
        // by 2-3 % with a period of 2.8 s (seen on 0.4 s windows), so the
        // live window must lie within the range of eight consecutive
        // map-style windows (3.2 s), widened by 0.5 %.
        let (mx, my) = sensor_accel(&f, p, 300.0, HOUSING_1, &run(8 * n)).unwrap();
        let windows: Vec<Features> = (0..8)
            .map(|w| {
                features(
                    &mx[w * n..(w + 1) * n],
                    &my[w * n..(w + 1) * n],
                    2560.0,
                    lines(300.0),
                )
            })
            .collect();
        for feat in [Feature::MeshX, Feature::MeshY, Feature::RmsX, Feature::RmsY] {
            let (lo, hi) = windows
                .iter()
                .map(|w| w.value(feat))
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
            let v = second.features.value(feat);
            println!("{feat:?}: live {v:.4e}, map-style windows {lo:.4e} to {hi:.4e}");
            assert!(
                v > 0.995 * lo && v < 1.005 * hi,
                "{feat:?}: {v} outside {lo} to {hi}"
            );
        }
    }

    #[test]
    fn the_model_speed_should_be_the_measured_one_rounded_to_the_step() {
        let live = LivePredictor::new(Arc::new(machine()), HOUSING_1, run(1024), 0.25);
        assert_eq!(live.model_rpm(300.12), 300.0);
        assert_eq!(live.model_rpm(300.13), 300.25);
        assert_eq!(live.model_rpm(296.2), 296.25);
    }

    /// A run that fails (here: a probe node the rotor does not have) is
    /// counted, and the next window starts cold again.
    #[test]
    fn a_failed_run_should_be_counted_and_the_next_window_start_cold() {
        let f = machine();
        let p = nominal(&f);
        let bad = Probe {
            node: 99,
            pedestal: false,
        };
        let mut live = LivePredictor::new(Arc::new(f.clone()), bad, run(256), 0.25);
        let lines = |rpm: f64| lines_at(&f, 2, rpm);
        assert!(live.predict(0, 300.0, p, lines).is_err());
        assert!(live.predict(50_000_000, 300.0, p, lines).is_err());
        // A speed that is not a positive number is refused before any run.
        let mut ok = LivePredictor::new(Arc::new(f.clone()), HOUSING_1, run(256), 0.25);
        for v in [f64::NAN, 0.0, -300.0, f64::INFINITY] {
            assert!(ok.predict(0, v, p, lines).is_err(), "{v}");
        }
        assert_eq!((ok.stats.failures, ok.stats.cold_starts), (4, 0));
        assert_eq!(
            live.stats,
            LiveStats {
                windows: 2,
                cold_starts: 2,
                failures: 2,
                ..Default::default()
            }
        );
    }

    /// The model advances by the data's time since the previous window:
    /// one hop for a continuous stream, a whole window after a gap (separate
    /// captures) or when the clock went back.
    #[test]
    fn the_model_should_advance_by_the_time_since_the_previous_window() {
        let mut live = LivePredictor::new(Arc::new(machine()), HOUSING_1, run(4096), 0.25);
        assert_eq!(live.advance(0), 4096);
        live.last_t0_ns = Some(1_000_000_000);
        assert_eq!(live.advance(1_800_000_000), 2048);
        assert_eq!(live.advance(11_000_000_000), 4096);
        assert_eq!(live.advance(1_000_000_000), 4096);
        assert_eq!(live.advance(1_000_000_001), 1);
    }

    /// A speed change is carried on without a kick: alternating the speed
    /// by 0.6 r/min between windows leaves the RMS of the window within 1 %
    /// of a steady run's. (Before the time was rescaled, the mesh phase
    /// jumped at every change and the RMS rose by up to 90 %.)
    #[test]
    fn a_change_of_speed_should_not_kick_the_rotor() {
        let f = machine();
        let p = nominal(&f);
        let lines = |rpm: f64| lines_at(&f, 2, rpm);
        let rms = |ds: f64| -> Vec<f64> {
            let mut live = LivePredictor::new(Arc::new(f.clone()), HOUSING_1, run(2048), 0.25);
            (0..5)
                .map(|w| {
                    let sign = if w % 2 == 0 { 1.0 } else { -1.0 };
                    let l = live
                        .predict(w * 400_000_000, 301.5 + sign * ds, p, lines)
                        .unwrap();
                    l.features.value(Feature::RmsY)
                })
                .collect()
        };
        let (steady, changing) = (rms(0.0), rms(0.3));
        for (a, b) in steady.iter().zip(&changing) {
            assert!((b / a - 1.0).abs() < 0.01, "{b} against {a}");
        }
    }
}

#[cfg(test)]
mod gyroscopic_tests {
    use super::*;
    use crate::twin::map::lines_at;
    use crate::twin::model::{anti_alias, decimate, nominal};

    /// The live prediction assembles the gyroscopic term at the speed rounded
    /// to [`GYROSCOPIC_STEP_RPM`]; the forces turn at the model speed. The
    /// worst case, half a step off (301 r/min, gyroscopic term at 300): the
    /// twin's features of a 4096-sample window at the housing of bearing 1
    /// within 0.5 % of the exact run (a tenth of the 5 % feature floor of
    /// docs/twin.md), the support-mode peak in the same bin.
    #[test]
    fn the_coarse_gyroscopic_speed_should_leave_the_twins_features_unchanged() {
        let f = rotortwin_model::machine::bundled(&[]).unwrap();
        let spec = RunSpec {
            fs_hz: 2560.0,
            samples: 4096,
            settle_s: 0.6,
            oversample: 4,
            fast_integrator: true,
        };
        let probe = Probe {
            node: 2,
            pedestal: true,
        };
        let steps = (0.6 * 10240.0) as usize + (4096 + 64) * 4;
        let feats = |gyro: Option<f64>| {
            let r = raw_accel(&f, nominal(&f), (301.0, gyro), probe, &spec, (0, steps), None).unwrap();
            let h = anti_alias(4);
            let tail = |a: &[f64]| {
                let d = decimate(a, &h, 4);
                d[d.len() - 4096 - 32..d.len() - 32].to_vec()
            };
            features(&tail(&r.ax), &tail(&r.ay), 2560.0, lines_at(&f, 2, 301.0))
        };
        let (exact, coarse) = (feats(None), feats(Some(301.0 - GYROSCOPIC_STEP_RPM / 2.0)));
        for (i, name) in crate::twin::features::NAMES.iter().enumerate() {
            let rel = coarse.values[i] / exact.values[i] - 1.0;
            println!("{name}: {:.4} %", 100.0 * rel);
            assert!(rel.abs() < 5e-3, "{name}: {rel}");
        }
        println!("mode peak {:?} vs {:?} Hz", coarse.mode_hz, exact.mode_hz);
        assert_eq!(coarse.mode_hz, exact.mode_hz);
    }
}
