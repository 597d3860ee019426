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
    fn a_fixed_stopwatch_should_measure_nothing_and_a_monotonic_one_should_not_go_back() {
        let f = Stopwatch::fixed();
        assert_eq!(f.now_ns(), f.now_ns());
        let m = Stopwatch::monotonic();
        let a = m.now_ns();
        std::thread::sleep(std::time::Duration::from_millis(2));
        assert!(m.now_ns() >= a + 1_000_000);
    }
}
