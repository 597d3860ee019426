//! The clocks the shell owns and injects: the wall clock for receive times
//! and a monotonic stopwatch for compute-time gauges. The core reads neither
//! on its own; it is handed a [`Stopwatch`] (a fixed one in tests, so their
//! results do not depend on the machine's speed).

use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// UTC nanoseconds since the epoch, from the wall clock (0 if the clock is
/// before 1970).
pub fn wall_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Monotonic nanoseconds since the process first asked (never 0), for
/// durations that a step of the wall clock must not stretch (the watchdog's
/// "busy since").
pub fn mono_now_ns() -> i64 {
    static ORIGIN: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    ORIGIN.get_or_init(Instant::now).elapsed().as_nanos() as i64 + 1
}

/// Tells a step of the wall clock (NTP stepping it, an operator's `date`)
/// from time passing: at each reading of both clocks, the wall clock
/// should have moved as the monotonic one did. It also puts a monotonic
/// instant (a message's receipt) on the wall clock as it reads now, so
/// every time handed to the core is on one clock, and the core is told of
/// a step before any time on the new clock reaches it.
#[derive(Debug, Clone, Default)]
pub struct StepDetector {
    last: Option<(i64, Instant)>,
}

/// The least difference between the two clocks' advances that is a step
/// [ns]: NTP slews at most 0.5 ms/s and steps only beyond 128 ms, and the
/// readings of the two clocks are microseconds apart.
pub const STEP_THRESHOLD_NS: i64 = 1_000_000_000;

impl StepDetector {
    /// Takes a reading; the step since the last one, if it is one.
    pub fn observe(&mut self, wall_ns: i64, mono: Instant) -> Option<i64> {
        let step = self.last.and_then(|(w, m)| {
            let advanced = mono.saturating_duration_since(m).as_nanos() as i64;
            let d = wall_ns.saturating_sub(w.saturating_add(advanced));
            (d.abs() > STEP_THRESHOLD_NS).then_some(d)
        });
        self.last = Some((wall_ns, mono));
        step
    }

    /// The wall time of `at` on the clock as last read (`at` may be before
    /// or after that reading); None before the first reading.
    pub fn wall_of(&self, at: Instant) -> Option<i64> {
        let (w, m) = self.last?;
        Some(if at >= m {
            w.saturating_add(at.duration_since(m).as_nanos() as i64)
        } else {
            w.saturating_sub(m.duration_since(at).as_nanos() as i64)
        })
    }
}

/// A monotonic time source in nanoseconds from an arbitrary origin.
#[derive(Clone)]
pub struct Stopwatch(Arc<dyn Fn() -> u64 + Send + Sync>);

impl Stopwatch {
    /// The process' monotonic clock.
    pub fn monotonic() -> Self {
        let origin = Instant::now();
        Stopwatch(Arc::new(move || origin.elapsed().as_nanos() as u64))
    }

    /// A clock that never moves: every measured duration is 0.
    pub fn fixed() -> Self {
        Stopwatch(Arc::new(|| 0))
    }

    pub fn now_ns(&self) -> u64 {
        (self.0)()
    }

    /// The same clock as a plain function (for the twin's live prediction).
    pub fn clock(&self) -> Arc<dyn Fn() -> u64 + Send + Sync> {
        self.0.clone()
    }
}

impl std::fmt::Debug for Stopwatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Stopwatch")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_clock_that_jumps_against_the_monotonic_one_should_be_a_step_and_slew_should_not() {
        let mut d = StepDetector::default();
        let m0 = Instant::now();
        let s = |ms| m0 + std::time::Duration::from_millis(ms);
        assert_eq!(d.observe(1_000_000_000_000, m0), None);
        // 10 s later by both clocks, and 0.9 s of slew: no step.
        assert_eq!(d.observe(1_000_000_000_000 + 10_900_000_000, s(10_000)), None);
        // One hour forward, then back.
        assert_eq!(
            d.observe(1_000_000_000_000 + 3_611_900_000_000, s(11_000)),
            Some(3_600_000_000_000)
        );
        assert_eq!(
            d.observe(1_000_000_000_000 + 12_900_000_000, s(12_000)),
            Some(-3_600_000_000_000)
        );
        // A receipt 0.5 s before the last reading, on the clock as it reads now.
        assert_eq!(d.wall_of(s(11_500)), Some(1_000_000_000_000 + 12_400_000_000));
    }

    #[test]
    fn a_fixed_stopwatch_should_measure_nothing_and_a_monotonic_one_should_not_go_back() {
        let f = Stopwatch::fixed();
        assert_eq!(f.now_ns(), f.now_ns());
        let m = Stopwatch::monotonic();
        let a = m.now_ns();
        std::thread::sleep(std::time::Duration::from_millis(2));
        assert!(m.now_ns() >= a + 1_000_000);
    }
}
