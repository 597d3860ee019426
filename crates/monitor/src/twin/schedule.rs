//! A sensor's capture schedule: how often its windows come, configured or
//! learnt from the windows' arrival times, and whether it is late or
//! silent. Pure: times come in as values (UTC ns on the receiving clock).
//!
//! A BS951 gateway on a schedule sends one capture every few hours, and a
//! continuous stream a window every hop; the same rule has to serve both
//! (docs/twin.md, "Plant time"):
//!
//! - It is fed every arrival of the sensor's data: each block (the daemon's
//!   core), each window (the twin), and learnt on the data's own time, so
//!   a backlog delivered in a burst still shows its schedule; silence is
//!   judged on the receiving clock. Data that starts less than one and a
//!   half window lengths after the previous ended is of the same stretch
//!   (a capture's blocks, a continuous stream, a long capture cut into
//!   overlapping windows); its step is a **hop**. Data after a longer gap
//!   starts a new capture, and the **period** from the previous capture's
//!   start is learnt. A capture whose blocks came but made no window (a
//!   lost block) is no silence.
//! - The **interval** is the configured `capture_interval_s`, else the
//!   median of the last [`LEARN`] capture periods, else (a continuous stream:
//!   no capture gap yet, and a stretch of more than [`STREAM_WINDOWS`]
//!   windows) the median of the last hops; unknown after a first capture
//!   until the second comes. The median keeps a missed capture (a gap of
//!   two intervals) from moving it.
//! - The sensor is **late** when its silence passes 1.5 times the longest
//!   of the recent capture gaps that were not missed captures (a capture
//!   did not come), and **silent** when it passes `overdue_factor`
//!   intervals, and never before `no_data_s` (the floor, which keeps a
//!   continuous stream's rule at its old 60 s). With the interval unknown,
//!   silent after `max_interval_s`.
//! - On a **regular** schedule (the recent capture gaps within 25 % of each
//!   other), a capture gap of k intervals (k >= 1.5) counts k - 1 missed
//!   captures, rounded: a data-quality figure, reported, not an alarm. On
//!   an irregular one (a jittered schedule, a gateway that sends on
//!   events) a missed capture cannot be told from a long gap and none is
//!   counted.

use serde::{Deserialize, Serialize};

/// Capture gaps (or hops) the learnt interval is the median of.
pub const LEARN: usize = 8;

/// A gap past this many intervals is a missed capture, and a silence past
/// this many of the longest normal gaps is late: halfway between a capture
/// on time and the next one.
pub const LATE_FACTOR: f64 = 1.5;

/// A schedule is regular when its recent capture gaps are within this
/// ratio of each other.
pub const REGULAR_SPREAD: f64 = 1.25;

/// A stretch of data longer than this many windows, before any capture gap,
/// is a continuous stream (its hops give the interval); a shorter one is a
/// capture, whose interval is unknown until the next comes. The A302's
/// capture is one window (4 096 samples) and the longest a BS951 takes
/// four.
pub const STREAM_WINDOWS: f64 = 4.0;

/// A sensor's schedule keys (`[[asset.sensor]]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleConfig {
    /// The gateway's interval between the starts of two captures [s]; None
    /// learns it from the captures.
    pub capture_interval_s: Option<f64>,
    /// Silent after this many intervals without a window.
    pub overdue_factor: f64,
    /// Silent after this long without a window while the interval is
    /// unknown (after the first window, before the second) [s].
    pub max_interval_s: f64,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        ScheduleConfig {
            capture_interval_s: None,
            // Two captures missed in a row: one can be a radio fade or a
            // gateway restart (counted as missed), two in a row is a
            // sensor or gateway that stopped.
            overdue_factor: 3.0,
            // A week: the longest schedule the plant-time acceptance runs
            // (a capture every 3.5 days) twice over. A shorter schedule
            // alarms promptly from its second window on; configure
            // `capture_interval_s` to alarm promptly from the first.
            max_interval_s: 7.0 * 86_400.0,
        }
    }
}

impl ScheduleConfig {
    /// Problems with the keys, as (key, problem, fix).
    pub fn problems(&self) -> Vec<(&'static str, &'static str, &'static str)> {
        let mut p = Vec::new();
        if let Some(i) = self.capture_interval_s {
            if !(i.is_finite() && i > 0.0) {
                p.push((
                    "capture_interval_s",
                    "not a positive number",
                    "the gateway's interval in seconds, e.g. 21600 for 6 h, or leave it out to learn it",
                ));
            }
        }
        if !(self.overdue_factor.is_finite() && self.overdue_factor >= LATE_FACTOR) {
            p.push((
                "overdue_factor",
                "below 1.5",
                "use e.g. 3 (silent after three intervals)",
            ));
        }
        if !(self.max_interval_s.is_finite() && self.max_interval_s > 0.0) {
            p.push(("max_interval_s", "not positive", "use e.g. 604800 (a week)"));
        }
        p
    }
}

/// Where the interval comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IntervalSource {
    Configured,
    Learnt,
    Unknown,
}

/// The schedule's state, as the health JSON reports it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScheduleReport {
    /// The interval between captures [s] (None: unknown).
    pub interval_s: Option<f64>,
    pub interval_source: IntervalSource,
    /// The silence after which the sensor is silent [s].
    pub silent_after_s: f64,
    /// Captures that did not come, since the twin started (counted on a
    /// regular schedule only).
    pub missed_captures: u64,
    /// Whether the schedule is regular (configured, or the recent gaps
    /// within 25 % of each other).
    pub regular: bool,
}

/// How a sensor stands at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standing {
    /// No window yet.
    NoData,
    OnTime,
    /// Past 1.5 intervals: a capture did not come.
    Late,
    /// Past the overdue limit.
    Silent,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    #[serde(skip)]
    cfg: ScheduleConfig,
    /// The least silence that is alarmed [s] (`no_data_s`).
    #[serde(skip)]
    floor_s: f64,
    /// The last periods between captures' starts and the last hops [s]
    /// (data time), newest last.
    capture_periods_s: Vec<f64>,
    hops_s: Vec<f64>,
    /// When the last data arrived [ns] (the receiving clock: silence is
    /// judged on it).
    pub last_ns: Option<i64>,
    pub missed: u64,
    /// Data time [ns] of the current stretch's start, and of the last
    /// data's start and end.
    #[serde(default)]
    stretch_t0_ns: Option<i64>,
    #[serde(default)]
    last_t0_ns: Option<i64>,
    #[serde(default)]
    last_end_ns: Option<i64>,
    /// A window's length, as last given [s].
    #[serde(default)]
    window_s: f64,
}

impl Schedule {
    pub fn new(cfg: ScheduleConfig, floor_s: f64) -> Self {
        Schedule {
            cfg,
            floor_s,
            capture_periods_s: Vec::new(),
            hops_s: Vec::new(),
            last_ns: None,
            missed: 0,
            stretch_t0_ns: None,
            last_t0_ns: None,
            last_end_ns: None,
            window_s: 0.0,
        }
    }

    /// Data (a block, or a window) of the sensor's time `t0_ns..end_ns`
    /// arrived at `recv_ns`. The schedule is learnt on the data's own time
    /// (a backlog delivered in a burst still shows its captures' schedule);
    /// silence is judged on the receiving clock. Data that starts more than
    /// 1.5 `window_s` (a window's length) after the previous ended begins a
    /// new capture; the period from the previous capture's start is learnt
    /// and the captures missed in it counted (returned). Data older than
    /// the last is only a sign of life.
    pub fn on_data(&mut self, recv_ns: i64, t0_ns: i64, end_ns: i64, window_s: f64) -> u64 {
        let mut missed = 0;
        self.last_ns = Some(self.last_ns.map_or(recv_ns, |l| l.max(recv_ns)));
        self.window_s = window_s;
        let (Some(last_t0), Some(last_end)) = (self.last_t0_ns, self.last_end_ns) else {
            (self.stretch_t0_ns, self.last_t0_ns, self.last_end_ns) =
                (Some(t0_ns), Some(t0_ns), Some(end_ns));
            return 0;
        };
        if t0_ns <= last_t0 {
            return 0;
        }
        let gap = (t0_ns - last_end) as f64 * 1e-9;
        if gap > LATE_FACTOR * window_s {
            let start = self.stretch_t0_ns.unwrap_or(last_t0);
            let period = (t0_ns - start) as f64 * 1e-9;
            // Against the captures' own interval: a first period after a
            // capture's hops is no missed capture.
            let captures = self
                .cfg
                .capture_interval_s
                .or_else(|| median(&self.capture_periods_s));
            if let (Some(i), true) = (captures, self.regular()) {
                if period >= LATE_FACTOR * i {
                    missed = ((period / i).round() as u64).saturating_sub(1);
                }
            }
            push(&mut self.capture_periods_s, period);
            self.stretch_t0_ns = Some(t0_ns);
        } else {
            push(&mut self.hops_s, (t0_ns - last_t0) as f64 * 1e-9);
        }
        self.last_t0_ns = Some(t0_ns);
        self.last_end_ns = Some(end_ns.max(last_end));
        self.missed += missed;
        missed
    }

    /// When the current stretch of data (a capture, or a continuous
    /// stream) started, data time [ns].
    pub fn stretch_t0_ns(&self) -> Option<i64> {
        self.stretch_t0_ns
    }

    /// Whether the data is a continuous stream: no capture gap yet, and a
    /// stretch longer than [`STREAM_WINDOWS`] windows (data time).
    fn streaming(&self) -> bool {
        let long = match (self.stretch_t0_ns, self.last_end_ns) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9 >= STREAM_WINDOWS * self.window_s,
            _ => false,
        };
        self.capture_periods_s.is_empty() && long
    }

    /// The periods the interval is learnt from: the captures', or a
    /// continuous stream's hops; none after a first capture.
    fn gaps(&self) -> &[f64] {
        if !self.capture_periods_s.is_empty() {
            &self.capture_periods_s
        } else if self.streaming() {
            &self.hops_s
        } else {
            &[]
        }
    }

    /// The recent gaps of the captures that came on schedule: those below
    /// 1.5 times their median.
    fn normal_gaps(&self) -> Vec<f64> {
        let gaps = self.gaps();
        match median(gaps) {
            Some(m) => gaps.iter().copied().filter(|g| *g < LATE_FACTOR * m).collect(),
            None => Vec::new(),
        }
    }

    /// Whether the recent capture gaps are within [`REGULAR_SPREAD`] of
    /// each other (at least two of them), or an interval is configured.
    pub fn regular(&self) -> bool {
        if self.cfg.capture_interval_s.is_some() {
            return true;
        }
        if self.capture_periods_s.is_empty() {
            return false;
        }
        let g = self.normal_gaps();
        let (lo, hi) = g
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), x| (l.min(*x), h.max(*x)));
        g.len() >= 2 && hi <= REGULAR_SPREAD * lo
    }

    /// The longest gap the schedule keeps (the configured interval, or the
    /// longest of the normal gaps).
    fn longest_s(&self) -> Option<f64> {
        if let Some(i) = self.cfg.capture_interval_s {
            return Some(i);
        }
        self.normal_gaps().into_iter().reduce(f64::max)
    }

    /// The interval and where it comes from.
    pub fn interval(&self) -> (Option<f64>, IntervalSource) {
        if let Some(i) = self.cfg.capture_interval_s {
            return (Some(i), IntervalSource::Configured);
        }
        match median(self.gaps()) {
            Some(i) => (Some(i), IntervalSource::Learnt),
            None => (None, IntervalSource::Unknown),
        }
    }

    pub fn interval_s(&self) -> Option<f64> {
        self.interval().0
    }

    /// The silence after which the sensor is silent [s].
    pub fn silent_after_s(&self) -> f64 {
        match self.interval_s() {
            Some(i) => (self.cfg.overdue_factor * i).max(self.floor_s),
            None => self.cfg.max_interval_s.max(self.floor_s),
        }
    }

    /// How the sensor stands at `now_ns`.
    pub fn standing(&self, now_ns: i64) -> Standing {
        let Some(last) = self.last_ns else {
            return Standing::NoData;
        };
        let silence = now_ns.saturating_sub(last) as f64 * 1e-9;
        if silence > self.silent_after_s() {
            Standing::Silent
        } else if self.longest_s().is_some_and(|i| silence > LATE_FACTOR * i) {
            Standing::Late
        } else {
            Standing::OnTime
        }
    }

    pub fn report(&self) -> ScheduleReport {
        let (interval_s, interval_source) = self.interval();
        ScheduleReport {
            interval_s,
            interval_source,
            silent_after_s: self.silent_after_s(),
            missed_captures: self.missed,
            regular: self.regular(),
        }
    }

    /// The same schedule under other keys (a restored state's learnt gaps
    /// with the config's keys).
    pub fn with_config(mut self, cfg: ScheduleConfig, floor_s: f64) -> Self {
        self.cfg = cfg;
        self.floor_s = floor_s;
        self
    }

    /// Its keys.
    pub fn config(&self) -> ScheduleConfig {
        self.cfg
    }

    /// The daemon's clock stepped by `delta_ns`.
    pub fn shift_clock(&mut self, delta_ns: i64) {
        if let Some(t) = self.last_ns.as_mut() {
            *t = t.saturating_add(delta_ns);
        }
    }
}

fn push(v: &mut Vec<f64>, x: f64) {
    if v.len() == LEARN {
        v.remove(0);
    }
    v.push(x);
}

fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;
    const H: i64 = 3600 * S;

    fn learnt() -> Schedule {
        Schedule::new(ScheduleConfig::default(), 60.0)
    }

    /// A 1.6 s window received as it ends, the sensor's clock the
    /// receiver's.
    fn feed(s: &mut Schedule, recv_ns: i64) -> u64 {
        s.on_data(recv_ns, recv_ns - 1_600_000_000, recv_ns, 1.6)
    }

    /// A gateway sending a 1.6 s capture every 6 h: learnt from the second
    /// capture on, late after 9 h, silent after 18 h, never before.
    #[test]
    fn a_capture_every_six_hours_should_be_on_time_late_after_nine_and_silent_after_eighteen() {
        let mut s = learnt();
        assert_eq!(s.standing(0), Standing::NoData);
        feed(&mut s, 0);
        assert_eq!(s.interval(), (None, IntervalSource::Unknown));
        // Unknown: silent only after max_interval_s (a week).
        assert_eq!(s.standing(6 * 24 * H), Standing::OnTime);
        assert_eq!(s.standing(8 * 24 * H), Standing::Silent);
        feed(&mut s, 6 * H);
        assert_eq!(s.interval(), (Some(21_600.0), IntervalSource::Learnt));
        for (t, want) in [
            (6 * H + 8 * H, Standing::OnTime),
            (6 * H + 10 * H, Standing::Late),
            (6 * H + 17 * H, Standing::Late),
            (6 * H + 19 * H, Standing::Silent),
        ] {
            assert_eq!(s.standing(t), want, "{} h", t / H);
        }
    }

    /// A missed capture is counted and does not move the learnt interval
    /// (the median); the windows of one capture, or a continuous stream's,
    /// are hops, not captures, and a continuous stream keeps the 60 s floor.
    #[test]
    fn a_missed_capture_should_be_counted_without_moving_the_interval() {
        let mut s = learnt();
        let mut t = 0;
        for k in 0..6 {
            // Captures of 3 overlapping windows 0.8 s apart, every 12 h, the
            // fourth one missing.
            if k != 3 {
                for w in 0..3 {
                    feed(&mut s, t + w * 800_000_000);
                }
            }
            t += 12 * H;
        }
        assert_eq!(s.missed, 1);
        // From a capture's start to the next's (data time).
        assert!(
            (s.interval_s().unwrap() - 43_200.0).abs() < 1e-6,
            "{:?}",
            s.report()
        );
        assert!(s.regular());
        assert!((s.silent_after_s() - 3.0 * 43_200.0).abs() < 1e-6);
        let mut c = learnt();
        for w in 0..100 {
            feed(&mut c, w * 800_000_000);
        }
        assert_eq!(c.interval_s(), Some(0.8));
        assert_eq!(c.silent_after_s(), 60.0, "the floor");
        assert_eq!(c.missed, 0);
    }

    /// A configured interval holds from the first window; a jittered
    /// schedule (12 h +- 50 %) is irregular: none of its long gaps is
    /// counted as a missed capture, and none within its jitter is late.
    #[test]
    fn a_configured_interval_should_hold_from_the_first_window_and_jitter_should_not_be_late() {
        let cfg = ScheduleConfig {
            capture_interval_s: Some(43_200.0),
            ..ScheduleConfig::default()
        };
        let mut s = Schedule::new(cfg, 60.0);
        feed(&mut s, 0);
        assert_eq!(s.standing(37 * H), Standing::Silent);
        let mut j = learnt();
        let mut rng = crate::synth::Rng::new(4);
        let (mut t, mut last) = (0i64, 0i64);
        for _ in 0..40 {
            feed(&mut j, t);
            last = t;
            t += ((6.0 + 12.0 * rng.uniform()) * H as f64) as i64;
        }
        assert_eq!(j.missed, 0, "{:?}", j.report());
        assert!(!j.regular());
        assert_eq!(
            j.standing(last + 18 * H - S),
            Standing::OnTime,
            "{:?}",
            j.report()
        );
        let i = j.interval_s().unwrap();
        assert!((6.0 * 3600.0..18.0 * 3600.0).contains(&i), "{i}");
        assert!(j.silent_after_s() >= 18.0 * 3600.0);
    }

    #[test]
    fn keys_out_of_range_should_be_named_with_a_fix() {
        let bad = ScheduleConfig {
            capture_interval_s: Some(-1.0),
            overdue_factor: 1.0,
            max_interval_s: f64::NAN,
        };
        let keys: Vec<&str> = bad.problems().iter().map(|p| p.0).collect();
        assert_eq!(keys, ["capture_interval_s", "overdue_factor", "max_interval_s"]);
        assert!(ScheduleConfig::default().problems().is_empty());
    }
}
