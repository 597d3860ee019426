//! Campbell diagram: modal analysis over a speed range, and the critical
//! speeds where a mode's damped frequency crosses an excitation order.

use super::modal::{ModalResult, Whirl};
use super::SolveError;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct CriticalSpeed {
    /// Index of the mode (0-based, in ascending frequency at each speed).
    pub mode: usize,
    pub whirl: Whirl,
    /// Excitation order (1 = 1X).
    pub order: f64,
    pub speed_rpm: f64,
    pub frequency_hz: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct CampbellResult {
    pub points: Vec<ModalResult>,
    pub critical_speeds: Vec<CriticalSpeed>,
}

/// Runs `modal_at(speed_rpm)` at each speed and finds crossings of the 1X line.
pub fn campbell<F>(
    speeds_rpm: &[f64],
    mut modal_at: F,
    mut progress: impl FnMut(usize),
) -> Result<CampbellResult, SolveError>
where
    F: FnMut(f64) -> Result<ModalResult, SolveError>,
{
    let mut points = Vec::with_capacity(speeds_rpm.len());
    for (i, &s) in speeds_rpm.iter().enumerate() {
        points.push(modal_at(s)?);
        progress(i + 1);
    }
    let critical_speeds = crossings(&points, 1.0);
    Ok(CampbellResult {
        points,
        critical_speeds,
    })
}

/// Speeds where mode i's frequency equals order x speed, by linear
/// interpolation between neighbouring speeds (modes tracked by index).
pub fn crossings(points: &[ModalResult], order: f64) -> Vec<CriticalSpeed> {
    let mut out = Vec::new();
    for w in points.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        for i in 0..a.modes.len().min(b.modes.len()) {
            let fa = a.modes[i].frequency_hz - order * a.speed_rpm / 60.0;
            let fb = b.modes[i].frequency_hz - order * b.speed_rpm / 60.0;
            if fa == 0.0 || fa.signum() != fb.signum() {
                let t = if fa == fb { 0.0 } else { fa / (fa - fb) };
                let s = a.speed_rpm + t * (b.speed_rpm - a.speed_rpm);
                out.push(CriticalSpeed {
                    mode: i,
                    whirl: a.modes[i].whirl,
                    order,
                    speed_rpm: s,
                    frequency_hz: order * s / 60.0,
                });
            }
        }
    }
    out
}
