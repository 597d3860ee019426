//! Which windows are independent evidence (docs/twin.md, "Plant time").
//!
//! Windows that share their model-form error are not independent: the
//! overlapping windows of one capture, or a continuous stretch at one
//! operating point, see the same machine at the same load, feed and die
//! temperature, and the model misses it by the same amount in each. A
//! window is counted as an **independent capture** when
//!
//! - it is the first window, or
//! - a capture gap lies between it and the last counted window (the
//!   sensor's schedule began a new stretch of data after it), or
//! - it starts `independence_s` (data time) or more after the last
//!   counted window started.
//!
//! Alarm persistence counts independent captures ([`crate::alarm::Alarm`]),
//! so its raise count is a count of captures on a schedule and, in a
//! continuous stream, a duration: (count - 1) x `independence_s` for the
//! model-based alarms (conformance, clearance, eccentricity). A measured
//! quantity's alarm (the sensor's faults, the ISO 20816 velocity) shares no
//! model-form error: its evidence is data that does not overlap, so its
//! `independence_s` is a window's length.
//!
//! The drift filters weigh a window's likelihood by [`weight`]: a power
//! posterior, p(x | z) proportional to p(z | x)^w p(x), w in (0, 1]. A
//! window of a new capture is full evidence (w = 1); one of the same
//! stretch as the last fitted window carries the share of
//! `independence_s` that passed since it, so an hour of a continuous
//! stream weighs as one capture, whatever its hop, and the overlapping
//! windows of one long capture as one.
//! Pure: times come in as values.

/// The least weight a window carries: a window of the same start as the
/// last (a second sensor's of one capture) adds nothing, but a weight of 0
/// would turn the likelihood off entirely, which the floor of a wild
/// window relies on not happening; 1e-6 of a capture is nothing.
pub const MIN_WEIGHT: f64 = 1e-6;

/// The weight of the window that starts at `t0_ns`, the drift filters'
/// last window having started at `last_fit_t0_ns` and the current stretch
/// of data at `stretch_t0_ns` (data time): 1 after a capture gap (or for
/// the first window), else the share of `independence_s` since the last
/// fitted window, in [`MIN_WEIGHT`], 1.
pub fn weight(
    last_fit_t0_ns: Option<i64>,
    t0_ns: i64,
    stretch_t0_ns: Option<i64>,
    independence_s: f64,
) -> f64 {
    let Some(last) = last_fit_t0_ns else {
        return 1.0;
    };
    if gap_between(last, t0_ns, stretch_t0_ns) {
        return 1.0;
    }
    let dt_s = (t0_ns - last) as f64 * 1e-9;
    (dt_s / independence_s.max(f64::MIN_POSITIVE)).clamp(MIN_WEIGHT, 1.0)
}

use serde::{Deserialize, Serialize};

/// Whether a capture gap lies between a window that started at `last_ns`
/// and one that starts at `t0_ns`: the current stretch of data (which
/// started at `stretch_t0_ns`) began after the first and by the second.
fn gap_between(last_ns: i64, t0_ns: i64, stretch_t0_ns: Option<i64>) -> bool {
    stretch_t0_ns.is_some_and(|s| s > last_ns && s <= t0_ns)
}

/// The last counted window, data time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Evidence {
    /// The start of the last window counted as an independent capture [ns].
    pub counted_t0_ns: Option<i64>,
}

impl Evidence {
    /// Judges the window that starts at `t0_ns`, of the stretch of data
    /// that started at `stretch_t0_ns` (the schedule's), and counts it when
    /// it is independent of the last counted one (returns whether it is).
    /// A window older than the last counted one is dependent.
    pub fn count(&mut self, t0_ns: i64, stretch_t0_ns: Option<i64>, independence_s: f64) -> bool {
        let independent = match self.counted_t0_ns {
            None => true,
            Some(c) if t0_ns <= c => false,
            Some(c) => {
                // 1 us of slack: a window one window length after the last
                // counted one does not overlap it, whatever the rounding.
                gap_between(c, t0_ns, stretch_t0_ns) || (t0_ns - c) as f64 * 1e-9 + 1e-6 >= independence_s
            }
        };
        if independent {
            self.counted_t0_ns = Some(t0_ns);
        }
        independent
    }

    /// Whether the window that starts at `t0_ns` is the last counted one.
    pub fn counted(&self, t0_ns: i64) -> bool {
        self.counted_t0_ns == Some(t0_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;
    const HOUR_S: f64 = 3600.0;

    #[test]
    fn captures_after_a_gap_should_each_count_however_close() {
        let mut e = Evidence::default();
        // Captures 10 s apart, each its own stretch.
        let counted = (0..5)
            .filter(|k| e.count(k * 10 * S, Some(k * 10 * S), HOUR_S))
            .count();
        assert_eq!(counted, 5);
    }

    #[test]
    fn a_continuous_stream_should_count_one_capture_per_independence_time() {
        let mut e = Evidence::default();
        // A window every 0.8 s for 3 h, one stretch from t = 0.
        let hop = 800_000_000i64;
        let n = (3.0 * HOUR_S / 0.8) as i64;
        let counted = (0..n).filter(|k| e.count(k * hop, Some(0), HOUR_S)).count();
        // t = 0, 1 h, 2 h (and 3 h is past the end).
        assert_eq!(counted, 3);
    }

    #[test]
    fn the_overlapping_windows_of_one_long_capture_should_count_once() {
        let mut e = Evidence::default();
        let hop = 800_000_000i64;
        // Two captures of 4 windows each, 6 h apart.
        let mut counted = 0;
        for c in 0..2i64 {
            let start = c * 6 * 3600 * S;
            for k in 0..4 {
                counted += usize::from(e.count(start + k * hop, Some(start), HOUR_S));
            }
        }
        assert_eq!(counted, 2);
    }

    #[test]
    fn an_hour_of_a_continuous_stream_should_weigh_as_one_capture() {
        let hop = 800_000_000i64;
        let n = (HOUR_S / 0.8) as i64;
        let mut last = None;
        let mut total = 0.0;
        for k in 0..n {
            total += weight(last, k * hop, Some(0), HOUR_S);
            last = Some(k * hop);
        }
        // The first window (1) and an hour's hops (1 less one hop).
        assert!((total - 2.0).abs() < 1e-3, "{total}");
        // Captures after a gap each weigh one, however close.
        assert_eq!(weight(Some(0), 10 * S, Some(10 * S), HOUR_S), 1.0);
        // The second sensor's window of the same capture adds nothing.
        assert_eq!(weight(Some(10 * S), 10 * S, Some(10 * S), HOUR_S), MIN_WEIGHT);
    }

    #[test]
    fn a_window_older_than_the_last_counted_should_not_count() {
        let mut e = Evidence::default();
        assert!(e.count(100 * S, Some(100 * S), HOUR_S));
        assert!(!e.count(50 * S, Some(100 * S), HOUR_S));
    }
}
