//! Events of the daemon's host duties: the wall clock's steps, and the
//! Sparkplug B devices and edge nodes it reads.

use super::InternalEvent;
use crate::daemon::metrics::{Counter, Gauge, Labels, Metrics};
use crate::labels;

/// The daemon's wall clock stepped against its monotonic clock.
pub struct ClockStepped {
    pub delta_ns: i64,
}

impl InternalEvent for ClockStepped {
    fn emit(self, m: &mut Metrics) {
        tracing::warn!(
            step_s = self.delta_ns as f64 * 1e-9,
            "the wall clock stepped; the no-data checks and shelves move with it"
        );
        m.inc(Counter::ClockStepsTotal, Labels::new(), 1.0);
    }
}

/// A Sparkplug B sensor was born or died (or its node was).
pub struct SparkplugDevice<'a> {
    pub asset: &'a str,
    pub sensor: &'a str,
    pub node: usize,
    pub online: bool,
    pub cause: rotortwin_codec::Control,
}

impl InternalEvent for SparkplugDevice<'_> {
    fn emit(self, m: &mut Metrics) {
        tracing::info!(
            asset = self.asset,
            sensor = self.sensor,
            node = self.node,
            online = self.online,
            cause = ?self.cause,
            "Sparkplug device state"
        );
        m.set(
            Gauge::SparkplugDeviceOnline,
            labels!["asset" => self.asset, "sensor" => self.sensor, "node" => self.node],
            if self.online { 1.0 } else { 0.0 },
        );
    }
}

/// A rebirth was asked of a Sparkplug B edge node.
pub struct RebirthRequested<'a> {
    /// The NCMD topic (it names the group and edge node).
    pub topic: &'a str,
    pub reason: &'static str,
}

impl InternalEvent for RebirthRequested<'_> {
    fn emit(self, m: &mut Metrics) {
        tracing::info!(
            topic = self.topic,
            reason = self.reason,
            "asking a Sparkplug edge node for a rebirth"
        );
        m.inc(
            Counter::SparkplugRebirthRequestsTotal,
            labels!["topic" => self.topic, "reason" => self.reason],
            1.0,
        );
    }
}

/// What became of the alarm events since the last look: journaled, handed
/// to the MQTT client, confirmed (back from the broker), published again,
/// dropped from a full backlog; and how many wait for their confirmation.
pub struct EventsDelivered {
    pub tally: crate::daemon::outbox::Tally,
    pub unconfirmed: usize,
}

impl InternalEvent for EventsDelivered {
    fn emit(self, m: &mut Metrics) {
        let t = self.tally;
        for (outcome, n) in [
            ("journaled", t.journaled),
            ("handed", t.handed),
            ("confirmed", t.confirmed),
            ("republished", t.republished),
            ("dropped", t.dropped),
        ] {
            if n > 0 {
                m.inc(Counter::AlarmEventsTotal, labels!["outcome" => outcome], n as f64);
            }
        }
        if t.republished > 0 {
            tracing::info!(
                events = t.republished,
                "alarm events the broker had not confirmed go out again"
            );
        }
        m.set(
            Gauge::AlarmEventsUnconfirmed,
            Labels::new(),
            self.unconfirmed as f64,
        );
    }
}
