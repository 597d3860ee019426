//! Alarms in the ISA-18.2 / IEC 62682 style, as a pure state machine with
//! time passed in.
//!
//! ```text
//!               condition active                      acknowledge
//!   Normal ─────────────────────────▶ Unacknowledged ────────────▶ Acknowledged
//!     ▲  ▲                               │    ▲                          │
//!     │  │ acknowledge   condition clear │    │ condition active         │ condition clear
//!     │  └──────────── ReturnedUnack ◀───┘    └───── ReturnedUnack       │ (or reset, latched)
//!     └──────────────────────────────────────────────────────────────────┘
//! ```
//! - A condition becomes active after `raise_count` consecutive evaluations
//!   beyond the limit, and inactive after `clear_count` consecutive ones back
//!   inside the limit minus the deadband (hysteresis). The counts are of
//!   independent evidence: an evaluation that shares its evidence with the
//!   last counted one ([`Alarm::evaluate_dependent`], e.g. a window of a
//!   continuous stream within the twin's independence time of it) can
//!   break a run but never builds one, so the persistence is a count of
//!   independent captures whatever the windows' rate.
//! - A latched alarm stays active after its condition clears until it is
//!   acknowledged and reset.
//! - Shelving (by an operator, until a time) and suppression (by logic, e.g.
//!   a faulty sensor) hide the alarm: it returns to Normal, its condition is
//!   not evaluated, and when it comes back it starts from fresh counts.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum State {
    Normal,
    Unacknowledged,
    Acknowledged,
    ReturnedUnacknowledged,
}

/// Which side of the limit is abnormal: the alarm trips above or below it.
/// (Not a rotor direction; serialised as the alarm config's `direction`.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trip {
    Above,
    Below,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlarmConfig {
    pub limit: f64,
    /// Clear only inside `limit - deadband` (Above) or `limit + deadband` (Below).
    pub deadband: f64,
    /// Stored under its former name, so state files keep their form.
    #[serde(rename = "direction")]
    pub trip: Trip,
    /// Consecutive violations to raise (>= 1).
    pub raise_count: u32,
    /// Consecutive clears to clear (>= 1).
    pub clear_count: u32,
    pub latch: bool,
}

/// How an evaluation counts towards persistence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Evidence {
    /// Independent of the last counted evaluation: counts one.
    Independent,
    /// Shares its evidence with the last counted one: counts none.
    Dependent,
    /// Persistence established already: counts all that is needed.
    Persisted,
}

/// What happened, for events, logs and metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transition {
    /// The condition became active (the alarm sounds).
    Raised,
    /// The condition cleared.
    Cleared,
    Acknowledged,
    /// A latched alarm was reset.
    Reset,
    Shelved,
    Unshelved,
    Suppressed,
    Unsuppressed,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Acknowledgement {
    pub time_ns: i64,
    pub by: String,
    pub comment: String,
}

/// One alarm's full state; serialisable, so a restart keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alarm {
    pub cfg: AlarmConfig,
    pub state: State,
    /// The condition after persistence (not the latch).
    pub condition: bool,
    over: u32,
    under: u32,
    pub shelved_until_ns: Option<i64>,
    pub suppressed: bool,
    /// When the current (or last) activation was raised and cleared.
    pub raised_ns: Option<i64>,
    pub cleared_ns: Option<i64>,
    pub last_ack: Option<Acknowledgement>,
    /// The value at the last evaluation.
    pub value: Option<f64>,
}

impl Alarm {
    pub fn new(cfg: AlarmConfig) -> Self {
        Alarm {
            cfg,
            state: State::Normal,
            condition: false,
            over: 0,
            under: 0,
            shelved_until_ns: None,
            suppressed: false,
            raised_ns: None,
            cleared_ns: None,
            last_ack: None,
            value: None,
        }
    }

    /// Active: sounding or standing (Unacknowledged or Acknowledged).
    pub fn active(&self) -> bool {
        matches!(self.state, State::Unacknowledged | State::Acknowledged)
    }

    pub fn unacknowledged(&self) -> bool {
        matches!(self.state, State::Unacknowledged | State::ReturnedUnacknowledged)
    }

    fn hidden(&self, now_ns: i64) -> bool {
        self.suppressed || self.shelved_until_ns.is_some_and(|t| now_ns < t)
    }

    fn violates(&self, v: f64) -> bool {
        match self.cfg.trip {
            Trip::Above => v >= self.cfg.limit,
            Trip::Below => v <= self.cfg.limit,
        }
    }

    fn inside(&self, v: f64) -> bool {
        match self.cfg.trip {
            Trip::Above => v < self.cfg.limit - self.cfg.deadband,
            Trip::Below => v > self.cfg.limit + self.cfg.deadband,
        }
    }

    fn go_normal(&mut self) {
        self.state = State::Normal;
        self.condition = false;
        self.over = 0;
        self.under = 0;
    }

    /// Evaluates one new value at `now_ns`, independent evidence (it
    /// counts towards the raise and clear counts). A NaN value is no
    /// evidence either way and changes nothing.
    pub fn evaluate(&mut self, value: f64, now_ns: i64) -> Vec<Transition> {
        self.evaluate_counted(value, now_ns, Evidence::Independent)
    }

    /// Evaluates a value that shares its evidence with the last counted
    /// one: a violation (or a clear) breaks a run of the other side's
    /// count but adds nothing to its own, so it can hold an alarm back and
    /// never raise or clear it.
    pub fn evaluate_dependent(&mut self, value: f64, now_ns: i64) -> Vec<Transition> {
        self.evaluate_counted(value, now_ns, Evidence::Dependent)
    }

    /// Evaluates a value whose persistence is already established another
    /// way (a timeout measured in time, not in windows): it raises or
    /// clears at once, whatever the raise and clear counts.
    pub fn evaluate_persisted(&mut self, value: f64, now_ns: i64) -> Vec<Transition> {
        self.evaluate_counted(value, now_ns, Evidence::Persisted)
    }

    fn evaluate_counted(&mut self, value: f64, now_ns: i64, evidence: Evidence) -> Vec<Transition> {
        let mut t = Vec::new();
        if let Some(until) = self.shelved_until_ns {
            if now_ns >= until {
                self.shelved_until_ns = None;
                t.push(Transition::Unshelved);
            }
        }
        if self.hidden(now_ns) || value.is_nan() {
            return t;
        }
        self.value = Some(value);
        let count = |n: u32, needed: u32| match evidence {
            Evidence::Independent => n.saturating_add(1),
            Evidence::Dependent => n,
            Evidence::Persisted => n.max(needed),
        };
        if self.violates(value) {
            self.over = count(self.over, self.cfg.raise_count);
            self.under = 0;
        } else if self.inside(value) {
            self.under = count(self.under, self.cfg.clear_count);
            self.over = 0;
        } else {
            // In the deadband: neither raises nor clears.
            self.over = 0;
            self.under = 0;
        }
        if !self.condition && self.over >= self.cfg.raise_count.max(1) {
            self.condition = true;
            self.raised_ns = Some(now_ns);
            self.cleared_ns = None;
            self.state = match self.state {
                State::Acknowledged => State::Acknowledged,
                _ => State::Unacknowledged,
            };
            t.push(Transition::Raised);
        } else if self.condition && self.under >= self.cfg.clear_count.max(1) {
            self.condition = false;
            self.cleared_ns = Some(now_ns);
            t.push(Transition::Cleared);
            if !self.cfg.latch {
                self.state = match self.state {
                    State::Unacknowledged => State::ReturnedUnacknowledged,
                    State::Acknowledged => State::Normal,
                    s => s,
                };
            }
        }
        t
    }

    /// Operator acknowledgement.
    pub fn acknowledge(&mut self, now_ns: i64, by: &str, comment: &str) -> Option<Transition> {
        let next = match self.state {
            State::Unacknowledged => State::Acknowledged,
            State::ReturnedUnacknowledged => State::Normal,
            _ => return None,
        };
        self.state = next;
        self.last_ack = Some(Acknowledgement {
            time_ns: now_ns,
            by: by.chars().take(64).collect(),
            comment: comment.chars().take(256).collect(),
        });
        Some(Transition::Acknowledged)
    }

    /// Resets a latched, acknowledged alarm whose condition has cleared.
    pub fn reset(&mut self) -> Option<Transition> {
        (self.cfg.latch && self.state == State::Acknowledged && !self.condition).then(|| {
            self.go_normal();
            Transition::Reset
        })
    }

    /// The clock the times are read on stepped by `delta_ns`: a shelve
    /// still ends when it would have (its deadline moves with the clock);
    /// the times of what already happened are history and stay.
    pub fn shift_clock(&mut self, delta_ns: i64) {
        if let Some(t) = &mut self.shelved_until_ns {
            *t = t.saturating_add(delta_ns);
        }
    }

    /// Shelves until `until_ns`: hidden, back to Normal.
    pub fn shelve(&mut self, until_ns: i64) -> Transition {
        self.shelved_until_ns = Some(until_ns);
        self.go_normal();
        Transition::Shelved
    }

    pub fn unshelve(&mut self) -> Option<Transition> {
        self.shelved_until_ns.take().map(|_| Transition::Unshelved)
    }

    /// Suppression by logic (a faulty sensor makes the value meaningless).
    pub fn set_suppressed(&mut self, on: bool, now_ns: i64) -> Vec<Transition> {
        let mut t = Vec::new();
        if on == self.suppressed {
            return t;
        }
        self.suppressed = on;
        if on {
            if self.condition {
                self.cleared_ns = Some(now_ns);
                t.push(Transition::Cleared);
            }
            self.go_normal();
            t.push(Transition::Suppressed);
        } else {
            t.push(Transition::Unsuppressed);
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Transition::*;

    fn cfg(latch: bool) -> AlarmConfig {
        AlarmConfig {
            limit: 40.0,
            deadband: 5.0,
            trip: Trip::Above,
            raise_count: 3,
            clear_count: 2,
            latch,
        }
    }

    /// Feeds values one per second; returns every transition with its time.
    fn run(a: &mut Alarm, start_s: i64, values: &[f64]) -> Vec<(i64, Transition)> {
        let mut out = Vec::new();
        for (i, v) in values.iter().enumerate() {
            let t = (start_s + i as i64) * 1_000_000_000;
            out.extend(a.evaluate(*v, t).into_iter().map(|x| (t / 1_000_000_000, x)));
        }
        out
    }

    #[test]
    fn a_violation_should_raise_only_after_the_persistence_count() {
        let mut a = Alarm::new(cfg(false));
        assert_eq!(run(&mut a, 0, &[50.0, 50.0, 10.0, 50.0, 50.0]), vec![]);
        assert_eq!(a.state, State::Normal);
        assert_eq!(run(&mut a, 5, &[50.0]), vec![(5, Raised)]);
        assert_eq!(a.state, State::Unacknowledged);
        assert_eq!(a.raised_ns, Some(5_000_000_000));
    }

    #[test]
    fn a_persisted_violation_should_raise_and_clear_at_once_whatever_the_counts() {
        let mut a = Alarm::new(cfg(false));
        assert_eq!(a.evaluate_persisted(50.0, 7), vec![Raised]);
        assert_eq!((a.state, a.raised_ns), (State::Unacknowledged, Some(7)));
        // Once raised, more of the same changes nothing.
        assert_eq!(a.evaluate_persisted(50.0, 8), vec![]);
        assert_eq!(a.evaluate_persisted(10.0, 9), vec![Cleared]);
        // A NaN is still no evidence.
        let mut b = Alarm::new(cfg(false));
        assert_eq!(b.evaluate_persisted(f64::NAN, 1), vec![]);
        assert_eq!(b.state, State::Normal);
    }

    #[test]
    fn dependent_evaluations_should_break_a_run_and_never_build_one() {
        // raise_count 3, clear_count 2.
        let mut a = Alarm::new(cfg(false));
        a.evaluate(50.0, 1);
        // Any number of dependent violations add nothing...
        for t in 2..100 {
            assert_eq!(a.evaluate_dependent(50.0, t), vec![]);
        }
        // ...the second and third independent ones raise.
        assert_eq!(a.evaluate(50.0, 100), vec![]);
        assert_eq!(a.evaluate(50.0, 101), vec![Raised]);
        // A dependent clear breaks the count of violations...
        let mut b = Alarm::new(cfg(false));
        b.evaluate(50.0, 1);
        b.evaluate(50.0, 2);
        b.evaluate_dependent(10.0, 3);
        assert_eq!(b.evaluate(50.0, 4), vec![]);
        assert_eq!(b.evaluate(50.0, 5), vec![]);
        assert_eq!(b.evaluate(50.0, 6), vec![Raised]);
        // ...and a dependent violation that of the clears.
        b.evaluate(10.0, 7);
        b.evaluate_dependent(50.0, 8);
        assert_eq!(b.evaluate_dependent(10.0, 9), vec![]);
        assert_eq!(b.evaluate(10.0, 10), vec![]);
        assert_eq!(b.evaluate(10.0, 11), vec![Cleared]);
    }

    #[test]
    fn clearing_before_acknowledgement_should_return_unacknowledged_then_normal_on_ack() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0; 3]);
        assert_eq!(run(&mut a, 3, &[30.0, 30.0]), vec![(4, Cleared)]);
        assert_eq!(a.state, State::ReturnedUnacknowledged);
        assert!(!a.active() && a.unacknowledged());
        assert_eq!(a.acknowledge(5, "op", "seen"), Some(Acknowledged));
        assert_eq!(a.state, State::Normal);
    }

    #[test]
    fn acknowledged_then_cleared_should_go_normal() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0; 3]);
        assert_eq!(a.acknowledge(3, "op", ""), Some(Acknowledged));
        assert_eq!(a.state, State::Acknowledged);
        assert_eq!(a.last_ack.as_ref().unwrap().by, "op");
        run(&mut a, 4, &[30.0, 30.0]);
        assert_eq!(a.state, State::Normal);
        assert_eq!(a.cleared_ns, Some(5_000_000_000));
    }

    #[test]
    fn a_reraise_while_returned_unacknowledged_should_sound_again() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0, 50.0, 50.0, 30.0, 30.0]);
        assert_eq!(a.state, State::ReturnedUnacknowledged);
        assert_eq!(run(&mut a, 5, &[50.0; 3]), vec![(7, Raised)]);
        assert_eq!(a.state, State::Unacknowledged);
    }

    #[test]
    fn the_deadband_should_hold_the_alarm_between_limit_and_limit_minus_deadband() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0; 3]);
        // 37 is below the limit (40) but above limit - deadband (35).
        assert_eq!(run(&mut a, 3, &[37.0; 10]), vec![]);
        assert!(a.condition);
        assert_eq!(run(&mut a, 13, &[34.0, 34.0]), vec![(14, Cleared)]);
    }

    #[test]
    fn a_latched_alarm_should_stay_until_acknowledged_and_reset() {
        let mut a = Alarm::new(cfg(true));
        run(&mut a, 0, &[50.0; 3]);
        assert_eq!(run(&mut a, 3, &[10.0, 10.0]), vec![(4, Cleared)]);
        assert_eq!(a.state, State::Unacknowledged, "latched: still sounding");
        assert_eq!(a.reset(), None, "cannot reset before acknowledgement");
        a.acknowledge(5, "op", "");
        assert_eq!(a.state, State::Acknowledged);
        assert_eq!(a.reset(), Some(Reset));
        assert_eq!(a.state, State::Normal);
    }

    #[test]
    fn a_latched_alarm_should_not_reset_while_its_condition_holds() {
        let mut a = Alarm::new(cfg(true));
        run(&mut a, 0, &[50.0; 3]);
        a.acknowledge(3, "op", "");
        assert_eq!(a.reset(), None);
        assert_eq!(a.state, State::Acknowledged);
    }

    #[test]
    fn shelving_should_hide_the_alarm_until_its_time() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0; 3]);
        assert_eq!(a.shelve(10_000_000_000), Shelved);
        assert_eq!(a.state, State::Normal);
        assert_eq!(run(&mut a, 3, &[50.0; 7]), vec![]);
        // At t = 10 s the shelf expires; fresh counts: raised at 12 s.
        assert_eq!(run(&mut a, 10, &[50.0; 3]), vec![(10, Unshelved), (12, Raised)]);
    }

    #[test]
    fn suppression_should_clear_an_active_alarm_and_block_new_ones() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0; 3]);
        assert_eq!(a.set_suppressed(true, 3), vec![Cleared, Suppressed]);
        assert_eq!(a.state, State::Normal);
        assert_eq!(run(&mut a, 4, &[50.0; 5]), vec![]);
        assert_eq!(a.set_suppressed(false, 9), vec![Unsuppressed]);
        assert_eq!(run(&mut a, 9, &[50.0; 3]), vec![(11, Raised)]);
    }

    #[test]
    fn a_below_alarm_should_mirror_the_above_one() {
        let mut a = Alarm::new(AlarmConfig {
            limit: 0.5,
            deadband: 0.1,
            trip: Trip::Below,
            raise_count: 1,
            clear_count: 1,
            latch: false,
        });
        assert_eq!(
            run(&mut a, 0, &[0.4, 0.55, 0.61]),
            vec![(0, Raised), (2, Cleared)]
        );
    }

    #[test]
    fn nan_should_change_nothing_and_acknowledging_normal_should_do_nothing() {
        let mut a = Alarm::new(cfg(false));
        run(&mut a, 0, &[50.0, 50.0]);
        assert_eq!(run(&mut a, 2, &[f64::NAN]), vec![]);
        assert_eq!(
            run(&mut a, 3, &[50.0]),
            vec![(3, Raised)],
            "NaN neither counts nor resets the count"
        );
        let mut b = Alarm::new(cfg(false));
        assert_eq!(b.acknowledge(0, "op", ""), None);
    }

    #[test]
    fn the_state_should_survive_a_json_round_trip() {
        let mut a = Alarm::new(cfg(true));
        run(&mut a, 0, &[50.0; 3]);
        a.acknowledge(3, "op", "bearing noise");
        let back: Alarm = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(back, a);
    }

    #[test]
    fn the_trip_side_should_keep_its_serialised_name_and_values() {
        let v = serde_json::to_value(cfg(false)).unwrap();
        assert_eq!(v["direction"], "above");
        assert!(v.get("trip").is_none());
        let mut below = cfg(false);
        below.trip = Trip::Below;
        let back: AlarmConfig = serde_json::from_value(serde_json::to_value(below).unwrap()).unwrap();
        assert_eq!(back, below);
        assert_eq!(serde_json::to_value(below).unwrap()["direction"], "below");
    }
}
