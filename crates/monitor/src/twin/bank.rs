//! The twin's alarms as one bank: every (kind, severity) alarm, evaluated,
//! suppressed, acknowledged, shelved and restored the same way, each
//! transition reported as an [`AlarmEvent`].

use super::vocabulary::{AlarmEvent, Kind, Severity};
use crate::alarm::{Alarm, AlarmConfig, Transition};

/// One step on an alarm, returning the transitions it made.
type Step<'a> = &'a dyn Fn(&mut Alarm) -> Vec<Transition>;

#[derive(Debug, Clone, PartialEq)]
pub struct AlarmBank {
    asset: String,
    alarms: Vec<(Kind, Severity, Alarm)>,
}

impl AlarmBank {
    /// See [`crate::alarm::Alarm::shift_clock`].
    pub fn shift_clock(&mut self, delta_ns: i64) {
        for (_, _, a) in &mut self.alarms {
            a.shift_clock(delta_ns);
        }
    }

    pub fn new(asset: &str, configs: Vec<(Kind, Severity, AlarmConfig)>) -> Self {
        AlarmBank {
            asset: asset.to_string(),
            alarms: configs
                .into_iter()
                .map(|(k, s, c)| (k, s, Alarm::new(c)))
                .collect(),
        }
    }

    pub fn alarms(&self) -> &[(Kind, Severity, Alarm)] {
        &self.alarms
    }

    /// Runs `steps` in order on each alarm `select` picks, alarm by alarm,
    /// with an event per transition that has the alarm's state just after
    /// the step that made it.
    fn apply(
        &mut self,
        select: impl Fn(Kind, Severity) -> bool,
        now: i64,
        steps: &[Step<'_>],
    ) -> Vec<AlarmEvent> {
        let mut out = Vec::new();
        for (k, s, a) in self.alarms.iter_mut() {
            if !select(*k, *s) {
                continue;
            }
            for step in steps {
                for t in step(a) {
                    out.push(AlarmEvent {
                        asset: self.asset.clone(),
                        kind: *k,
                        severity: *s,
                        transition: t,
                        state: a.state,
                        time_ns: now,
                        value: a.value,
                        limit: a.cfg.limit,
                    });
                }
            }
        }
        out
    }

    /// Evaluates the alarms of `kind` with an SI value (converted to their
    /// unit, [`Kind::alarm_unit_per_si`]).
    pub fn evaluate(&mut self, kind: Kind, value_si: f64, now: i64) -> Vec<AlarmEvent> {
        let v = value_si * kind.alarm_unit_per_si();
        self.apply(|k, _| k == kind, now, &[&|a| a.evaluate(v, now)])
    }

    /// As [`evaluate`](Self::evaluate), for a value that shares its
    /// evidence with the last counted one ([`Alarm::evaluate_dependent`]).
    pub fn evaluate_dependent(&mut self, kind: Kind, value_si: f64, now: i64) -> Vec<AlarmEvent> {
        let v = value_si * kind.alarm_unit_per_si();
        self.apply(|k, _| k == kind, now, &[&|a| a.evaluate_dependent(v, now)])
    }

    /// Evaluates independent evidence or not, as `independent` says.
    pub fn evaluate_as(&mut self, kind: Kind, value_si: f64, now: i64, independent: bool) -> Vec<AlarmEvent> {
        match independent {
            true => self.evaluate(kind, value_si, now),
            false => self.evaluate_dependent(kind, value_si, now),
        }
    }

    /// As [`evaluate`](Self::evaluate), for a value whose persistence is
    /// established already ([`Alarm::evaluate_persisted`]).
    pub fn evaluate_persisted(&mut self, kind: Kind, value_si: f64, now: i64) -> Vec<AlarmEvent> {
        let v = value_si * kind.alarm_unit_per_si();
        self.apply(|k, _| k == kind, now, &[&|a| a.evaluate_persisted(v, now)])
    }

    /// Suppresses (or releases) every machine alarm.
    pub fn suppress_machine(&mut self, on: bool, now: i64) -> Vec<AlarmEvent> {
        self.apply(|k, _| k.is_machine(), now, &[&|a| a.set_suppressed(on, now)])
    }

    /// Whether any alarm of `kind` has its condition.
    pub fn condition(&self, kind: Kind) -> bool {
        self.alarms.iter().any(|(k, _, a)| *k == kind && a.condition)
    }

    /// Acknowledges (and resets, when latched and clear) the alarms that
    /// `select` picks.
    pub fn acknowledge(
        &mut self,
        select: impl Fn(Kind, Severity) -> bool,
        by: &str,
        comment: &str,
        now: i64,
    ) -> Vec<AlarmEvent> {
        let ack = |a: &mut Alarm| a.acknowledge(now, by, comment).into_iter().collect();
        let reset = |a: &mut Alarm| a.reset().into_iter().collect();
        self.apply(select, now, &[&ack, &reset])
    }

    /// Shelves one alarm until `until_ns`.
    pub fn shelve(&mut self, kind: Kind, severity: Severity, until_ns: i64, now: i64) -> Vec<AlarmEvent> {
        let select = |k, s| k == kind && s == severity;
        self.apply(select, now, &[&|a| vec![a.shelve(until_ns)]])
    }

    /// Takes the saved state of the alarms that are in the bank, keeping
    /// the configured limits; alarms not in `saved` keep their state.
    pub fn restore(&mut self, saved: Vec<(Kind, Severity, Alarm)>) {
        for (k, sv, a) in saved {
            if let Some(slot) = self.alarms.iter_mut().find(|(k2, s2, _)| *k2 == k && *s2 == sv) {
                let cfg = slot.2.cfg;
                slot.2 = a;
                slot.2.cfg = cfg;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alarm::{State, Trip};

    fn bank(latch: bool) -> AlarmBank {
        let cfg = |limit| AlarmConfig {
            limit,
            deadband: 1.0,
            trip: Trip::Above,
            raise_count: 1,
            clear_count: 1,
            latch,
        };
        AlarmBank::new(
            "a",
            vec![
                (Kind::Clearance, Severity::Alert, cfg(40.0)),
                (Kind::Clearance, Severity::Danger, cfg(70.0)),
                (Kind::Sensor, Severity::Alert, cfg(0.5)),
            ],
        )
    }

    #[test]
    fn an_si_value_should_be_evaluated_in_the_alarms_unit() {
        let mut b = bank(false);
        let ev = b.evaluate(Kind::Clearance, 50e-6, 7);
        assert_eq!(ev.len(), 1);
        assert_eq!(
            (ev[0].severity, ev[0].transition),
            (Severity::Alert, Transition::Raised)
        );
        assert_eq!(
            (ev[0].value, ev[0].limit, ev[0].time_ns),
            (Some(50e-6 * 1e6), 40.0, 7)
        );
        assert!(b.condition(Kind::Clearance) && !b.condition(Kind::Sensor));
    }

    #[test]
    fn an_acknowledgement_of_a_latched_clear_alarm_should_report_each_step_with_its_state() {
        let mut b = bank(true);
        b.evaluate(Kind::Clearance, 50e-6, 1);
        b.evaluate(Kind::Clearance, 10e-6, 2);
        let ev = b.acknowledge(|_, _| true, "op", "", 3);
        let got: Vec<_> = ev.iter().map(|e| (e.severity, e.transition, e.state)).collect();
        assert_eq!(
            got,
            vec![
                (Severity::Alert, Transition::Acknowledged, State::Acknowledged),
                (Severity::Alert, Transition::Reset, State::Normal),
            ]
        );
    }

    #[test]
    fn suppression_should_touch_machine_alarms_only_and_a_shelve_one_alarm() {
        let mut b = bank(false);
        let ev = b.suppress_machine(true, 1);
        assert_eq!(ev.len(), 2);
        assert!(ev.iter().all(|e| e.kind == Kind::Clearance));
        let ev = b.shelve(Kind::Sensor, Severity::Alert, 100, 2);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].transition, Transition::Shelved);
    }

    #[test]
    fn a_restore_should_take_the_state_and_keep_the_configured_limits() {
        let mut b = bank(false);
        let mut saved = bank(false);
        saved.evaluate(Kind::Clearance, 50e-6, 1);
        let mut old = saved.alarms.clone();
        old[0].2.cfg.limit = 1.0;
        b.restore(old);
        assert_eq!(b.alarms[0].2.state, State::Unacknowledged);
        assert_eq!(b.alarms[0].2.cfg.limit, 40.0);
    }
}
