//! The sensor path: decode a block, push it through the sensor's pipeline,
//! analyse each window it completes, and step the asset's twin with it.

use super::{Action, AxisReport, Core, Incoming, WindowReport};
use crate::daemon::events::{
    Block, BlockEvent, BlockReceived, InternalEvent, MessageOutcome, PayloadKind, SpeedAccepted, TwinStepped,
    WindowAnalysed,
};
use crate::ingest::{AccelBlock, Decoded};
use rotortwin_model::analysis::Spectrum;
use rotortwin_monitor::monitor::defects::from_contact;
use rotortwin_monitor::monitor::indicators::indicators_and_spectrum;
use rotortwin_monitor::monitor::mounting::{AxisMap, Direction};
use rotortwin_monitor::monitor::pipeline::{Event, Window};
use rotortwin_monitor::twin::{AlarmEvent, Axis, TwinStep, TwinWindow};

/// A window's samples of each mapped rotor direction, sign applied, in the
/// order of the sensor's axis map.
pub(super) fn mapped_axes(w: &Window, axes: &[AxisMap]) -> Vec<(Direction, Vec<f64>)> {
    axes.iter()
        .filter_map(|map| {
            let x = w.axes[map.sensor_axis].as_ref()?;
            Some((map.direction, x.iter().map(|v| v * map.sign).collect()))
        })
        .collect()
}

/// One analysed window: the report, and per mapped direction its samples
/// and spectrum (the twin reads its features from the same spectra).
struct Analysed {
    report: WindowReport,
    accel: Vec<(Direction, Vec<f64>)>,
    spectra: Vec<Spectrum>,
}

impl Analysed {
    /// The samples, spectrum and RMS of a rotor direction.
    fn axis(&self, d: Direction) -> Option<Axis<'_>> {
        let i = self.accel.iter().position(|(dd, _)| *dd == d)?;
        Some(Axis {
            samples: self.accel[i].1.as_slice(),
            spectrum: &self.spectra[i],
            rms_m_per_s2: self.report.axes[i].indicators.acceleration_rms_m_per_s2,
        })
    }
}

/// How far a block's first sample may be ahead of its receipt [ns]: 10 min,
/// far more than an NTP-less gateway's clock drifts in a day (and a block
/// behind it is always taken: a replay's and a reconnect's are).
pub const MAX_T0_AHEAD_NS: i64 = 600_000_000_000;

impl Core {
    pub(super) fn handle_speed(&mut self, ai: usize, m: Incoming<'_>, out: &mut Vec<Action>) {
        let decoded = self.assets[ai].speed_decoder.decode(m.topic, m.payload);
        match decoded {
            Ok(Decoded::Speed(s)) => {
                let a = &mut self.assets[ai];
                a.speed = Some(s);
                SpeedAccepted {
                    asset: &a.cfg.name,
                    speed_rpm: s.speed_rpm,
                }
                .emit(&mut self.metrics);
            }
            Ok(Decoded::Control(_)) => self.emit(MessageOutcome { outcome: "control" }),
            Ok(Decoded::Accel(_)) => self.reject(ai, m.topic, PayloadKind::Speed, "not_speed", None),
            Err(e) => {
                self.rebirth_if_needed(m, &e, out);
                self.reject(ai, m.topic, PayloadKind::Speed, e.reason(), Some(&e))
            }
        }
    }

    /// Decodes a sensor message; None when it carries no block for this
    /// sensor (counted).
    fn decode_block(
        &mut self,
        ai: usize,
        si: usize,
        m: Incoming<'_>,
        out: &mut Vec<Action>,
    ) -> Option<AccelBlock> {
        let decoded = self.assets[ai].sensors[si].decoder.decode(m.topic, m.payload);
        let block = match decoded {
            Ok(Decoded::Accel(b)) => b,
            Ok(Decoded::Control(c)) => {
                self.emit(MessageOutcome { outcome: "control" });
                self.device_control(ai, si, c);
                return None;
            }
            Ok(Decoded::Speed(_)) => {
                self.reject(ai, m.topic, PayloadKind::Sensor, "not_accel", None);
                return None;
            }
            Err(e) => {
                self.rebirth_if_needed(m, &e, out);
                self.reject(ai, m.topic, PayloadKind::Sensor, e.reason(), Some(&e));
                return None;
            }
        };
        if block.sensor != self.assets[ai].sensors[si].cfg.id {
            // A block from another sensor on this topic: never mix streams.
            self.emit(MessageOutcome {
                outcome: "sensor_mismatch",
            });
            return None;
        }
        let stream_end = self.assets[ai].sensors[si]
            .pipeline
            .resume_point()
            .map(|r| r.last_end_ns);
        let continues = stream_end.is_some_and(|end| block.t0_ns.abs_diff(end) <= MAX_T0_AHEAD_NS as u64);
        if block.t0_ns.saturating_sub(m.recv_ns) > MAX_T0_AHEAD_NS && !continues {
            // Further ahead of its receipt than a gateway's clock drifts, and
            // not where its stream goes on: a forged or corrupt block. Taken,
            // it would move the stream to its numbering and time, and every
            // real block after it would read as a duplicate. (A stream that
            // goes on where it was is taken: the daemon's own clock may have
            // stepped back.)
            self.reject(ai, m.topic, PayloadKind::Sensor, "t0_ahead", None);
            return None;
        }
        Some(block)
    }

    pub(super) fn handle_sensor(
        &mut self,
        ai: usize,
        si: usize,
        m: Incoming<'_>,
        out: &mut Vec<Action>,
    ) -> Vec<AlarmEvent> {
        let Some(block) = self.decode_block(ai, si, m, out) else {
            return Vec::new();
        };
        let n = block.len();
        let end_ns = block.end_ns();
        let a = &mut self.assets[ai];
        // A window's length: what tells a capture's blocks (a stretch) from
        // the gap between captures, for the schedule of the sensor's data.
        let window_s = a.cfg.pipeline.window_samples as f64 / block.fs_hz.max(f64::MIN_POSITIVE);
        if Some(si) == a.cfg.twin_sensor {
            if let Some(t) = a.twin.as_mut() {
                t.on_data(m.recv_ns, block.t0_ns, end_ns, window_s);
            }
        }
        let s = &mut a.sensors[si];
        s.last_recv_ns = Some(m.recv_ns);
        s.last_sample_ns = Some(end_ns);
        s.schedule.on_data(m.recv_ns, block.t0_ns, end_ns, window_s);
        let node = s.cfg.node;
        BlockReceived {
            asset: &a.cfg.name,
            node,
            lag_s: m.recv_ns.saturating_sub(end_ns) as f64 * 1e-9,
        }
        .emit(&mut self.metrics);
        let events = s.pipeline.push(block);
        let mut accepted = true;
        let mut alarms = Vec::new();
        for e in events {
            let event = match e {
                Event::Duplicate { .. } => {
                    accepted = false;
                    BlockEvent::Duplicate
                }
                Event::Reordered { .. } => BlockEvent::Reordered,
                Event::Gap { missing } => BlockEvent::Lost { missing },
                Event::Discontinuity { seq, jump_ns } => BlockEvent::Discontinuity { seq, jump_ns },
                Event::Window(w) => {
                    alarms.extend(self.on_window(ai, si, &w, m.recv_ns, out));
                    continue;
                }
            };
            self.block_event(ai, node, event);
        }
        if accepted {
            self.block_event(ai, node, BlockEvent::Accepted { samples: n });
        }
        alarms
    }

    fn block_event(&mut self, ai: usize, node: usize, event: BlockEvent) {
        Block {
            asset: &self.assets[ai].cfg.name,
            node,
            event,
        }
        .emit(&mut self.metrics);
    }

    /// The indicators of a window, per mapped rotor direction.
    fn analyse(&self, ai: usize, si: usize, w: &Window) -> Analysed {
        let a = &self.assets[ai];
        let s = &a.sensors[si];
        let (speed_rpm, source) = a.speed(w.t0_ns);
        let shaft_hz = speed_rpm / 60.0;
        let defects = from_contact(&s.bearing, shaft_hz);
        let accel = mapped_axes(w, &s.cfg.axes);
        let (axes, spectra) = accel
            .iter()
            .map(|(direction, x)| {
                let (indicators, spec) =
                    indicators_and_spectrum(x, w.fs_hz, shaft_hz, &defects, &a.indicator);
                (
                    AxisReport {
                        direction: *direction,
                        indicators,
                    },
                    spec,
                )
            })
            .unzip();
        let report = WindowReport {
            asset: a.cfg.name.clone(),
            sensor: s.cfg.id.clone(),
            node: s.cfg.node,
            t0_ns: w.t0_ns,
            fs_hz: w.fs_hz,
            samples: w.axes.iter().flatten().map(Vec::len).next().unwrap_or(0),
            speed_rpm,
            speed_source: source,
            axes,
        };
        Analysed {
            report,
            accel,
            spectra,
        }
    }

    /// A completed window: its indicators, then the twin's step when this
    /// sensor is the one the asset's twin follows. Returns the twin's alarm
    /// transitions.
    fn on_window(
        &mut self,
        ai: usize,
        si: usize,
        w: &Window,
        recv_ns: i64,
        out: &mut Vec<Action>,
    ) -> Vec<AlarmEvent> {
        let started = self.stopwatch.now_ns();
        let analysed = self.analyse(ai, si, w);
        let cpu_s = self.stopwatch.now_ns().saturating_sub(started) as f64 * 1e-9;
        WindowAnalysed {
            report: &analysed.report,
            cpu_s,
        }
        .emit(&mut self.metrics);
        self.assets[ai].sensors[si].last_window = Some(analysed.report.clone());
        let mut events = Vec::new();
        if let Some(step) = self.step_twin(ai, si, w, &analysed, recv_ns) {
            events = step.events.clone();
            out.push(Action::Twin(Box::new(step)));
        }
        out.push(Action::Window(Box::new(analysed.report)));
        events
    }

    /// Steps the asset's twin with a window of the sensor it follows (None
    /// for other sensors, or a window without both x and y). A window of
    /// the sensor at the other bearing (with a sensor at each) goes to the
    /// twin's two-bearing fit, and also gives None.
    fn step_twin(
        &mut self,
        ai: usize,
        si: usize,
        w: &Window,
        an: &Analysed,
        recv_ns: i64,
    ) -> Option<TwinStep> {
        let a = &mut self.assets[ai];
        let own = a.cfg.twin_sensor == Some(si);
        let partner = !own && a.cfg.split_sensors.is_some_and(|p| p.contains(&si));
        if !(own || partner) || a.twin.is_none() {
            return None;
        }
        let s = &mut a.sensors[si];
        let c = s.pipeline.counters;
        let (m0, b0) = s.at_last_window;
        s.at_last_window = (c.missing_blocks, c.blocks);
        let (x, y) = (an.axis(Direction::X)?, an.axis(Direction::Y)?);
        let vmax = an
            .report
            .axes
            .iter()
            .map(|a| a.indicators.velocity_rms_m_per_s)
            .fold(0.0, f64::max);
        let started = self.stopwatch.now_ns();
        let twin = self.assets[ai].twin.as_mut()?;
        let tw = TwinWindow {
            t0_ns: w.t0_ns,
            x,
            y,
            fs_hz: w.fs_hz,
            speed_rpm: an.report.speed_rpm,
            velocity_rms_m_per_s: vmax,
            lost_blocks: c.missing_blocks - m0,
            received_blocks: c.blocks - b0,
            recv_ns,
        };
        if partner {
            if let Some(fault) = twin.on_partner_window(tw) {
                tracing::debug!(asset = %twin.asset, sensor = si + 1, fault, "the other bearing's window is not used");
            }
            return None;
        }
        let step = twin.on_window(tw);
        let lag_s = self.stopwatch.now_ns().saturating_sub(started) as f64 * 1e-9;
        TwinStepped { step: &step, lag_s }.emit(&mut self.metrics);
        self.twin_gauges(ai);
        Some(step)
    }
}
