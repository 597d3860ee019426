//! The twin sensor's silence: its schedule, time passing without windows,
//! and the daemon's clock steps (docs/twin.md, "Plant time").

use super::{AssetTwin, RESUME_GRACE_NS};
use crate::twin::schedule::{ScheduleConfig, ScheduleReport};
use crate::twin::vocabulary::{AlarmEvent, Kind};

impl AssetTwin {
    /// The twin sensor's schedule keys (`[[asset.sensor]]`; by default the
    /// interval is learnt).
    pub fn with_schedule(mut self, cfg: ScheduleConfig) -> Self {
        let floor = self.cfg.no_data_s;
        self.schedule = self.schedule.with_config(cfg, floor);
        self
    }

    /// Data of the twin sensor's time `t0_ns..end_ns` arrived at
    /// `recv_ns` (a block: the daemon calls this for each, so a capture
    /// whose lost block broke its window is still no silence); `window_s`
    /// is a window's length.
    pub fn on_data(&mut self, recv_ns: i64, t0_ns: i64, end_ns: i64, window_s: f64) {
        let missed = self.schedule.on_data(recv_ns, t0_ns, end_ns, window_s);
        if missed > 0 {
            tracing::info!(asset = %self.asset, missed, interval_s = ?self.schedule.interval_s(),
                "captures missed before this one (a data-quality event: no alarm)");
        }
        self.last_window_ns = Some(self.last_window_ns.map_or(recv_ns, |l| l.max(recv_ns)));
    }

    /// The twin sensor's schedule as the health JSON reports it.
    pub fn schedule(&self) -> ScheduleReport {
        self.schedule.report()
    }

    /// The daemon's clock stepped by `delta_ns` (an NTP step, an operator's
    /// `date`): the times the no-data check and the shelves measure from
    /// move with it, so the step itself is no silence (+) and hides none
    /// (-).
    pub fn shift_clock(&mut self, delta_ns: i64) {
        for t in [&mut self.last_window_ns, &mut self.resumed_ns]
            .into_iter()
            .flatten()
        {
            *t = t.saturating_add(delta_ns);
        }
        self.schedule.shift_clock(delta_ns);
        self.alarms.shift_clock(delta_ns);
    }

    /// Time passing without windows: a silence past the sensor's schedule
    /// is a sensor fault.
    pub fn on_time(&mut self, now_ns: i64) -> Vec<AlarmEvent> {
        let mut events = Vec::new();
        if std::mem::take(&mut self.resuming) {
            self.resumed_ns = Some(now_ns);
        }
        if let Some(last) = self.last_window_ns {
            // After a restart the sensor gets RESUME_GRACE_NS to be heard
            // from (a kept session's backlog arrives in that time): a daemon
            // that was away is not a silent sensor. One silent through the
            // restart is alarmed at most that grace after its no_data_s.
            // The silence alarmed: past the schedule's overdue limit
            // (`schedule`), never before no_data_s.
            let limit_ns = self.schedule.silent_after_s() * 1e9;
            let resumed = self.resumed_ns.filter(|&r| r > last);
            let since = match resumed {
                Some(r) => (now_ns.saturating_sub(last) as f64 - limit_ns)
                    .min(now_ns.saturating_sub(r) as f64 - RESUME_GRACE_NS),
                None => now_ns.saturating_sub(last) as f64 - limit_ns,
            };
            if since > 0.0 {
                // The silence has lasted its limit: persisted already,
                // whatever the sensor alarm's count in windows.
                if !self.alarms.condition(Kind::Sensor) {
                    self.silent = true;
                }
                events = self.alarms.evaluate_persisted(Kind::Sensor, 1.0, now_ns);
                events.extend(self.alarms.suppress_machine(true, now_ns));
            }
        }
        events
    }
}
