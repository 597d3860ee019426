//! The drift filters' time: plant time in days, from the windows' own
//! timestamps (docs/twin.md, "Plant time").

/// Seconds in a day: the drift filters' unit of time.
pub const DAY_S: f64 = 86_400.0;

/// The share of a belief spread uniformly over `dt_days`, from a share of
/// `per_day` a day: 1 - (1 - per_day)^dt (none over no time).
pub fn spread_over(per_day: f64, dt_days: f64) -> f64 {
    if dt_days > 0.0 {
        1.0 - (1.0 - per_day.clamp(0.0, 1.0)).powf(dt_days)
    } else {
        0.0
    }
}

/// The days from one window's start to the next's (data time; none when
/// there is no earlier window or the later one is not later).
pub fn days_between(earlier_ns: Option<i64>, later_ns: i64) -> f64 {
    earlier_ns.map_or(0.0, |e| {
        (later_ns.saturating_sub(e) as f64 * 1e-9 / DAY_S).max(0.0)
    })
}
