//! Summary of a time response per node: extremes, mean (the static offset),
//! peak-to-peak (the vibration), spectral peaks and the motion class.

use super::{ProbeSeries, TimeResponse};
use crate::analysis::{
    amplitude_spectrum, classify, poincare_section, stats, Classification, MotionOptions, Window,
};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PeakOut {
    pub frequency_hz: f64,
    pub amplitude_m: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct NodeSummary {
    pub node: usize,
    /// Set when this is the pedestal (housing) of that bearing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pedestal: Option<usize>,
    pub max_abs_x_m: f64,
    pub max_abs_y_m: f64,
    pub mean_x_m: f64,
    pub mean_y_m: f64,
    pub pp_x_m: f64,
    pub pp_y_m: f64,
    pub peaks_x: Vec<PeakOut>,
    pub peaks_y: Vec<PeakOut>,
    pub motion: crate::analysis::Motion,
    pub motion_y: crate::analysis::Motion,
    pub classification_x: Classification,
    pub classification_y: Classification,
    /// Poincare points (x, x') and (y, y') once per revolution, after the discard.
    #[serde(skip)]
    pub poincare_x: Vec<(f64, f64)>,
    #[serde(skip)]
    pub poincare_y: Vec<(f64, f64)>,
}

/// Index of the first sample at or after `discard_s`.
pub fn first_index(resp: &TimeResponse, discard_s: f64) -> usize {
    resp.t_s
        .iter()
        .position(|&t| t >= discard_s - 1e-12)
        .unwrap_or(resp.t_s.len())
}

/// Summarises every probe after `discard_s`, with `peaks` spectral peaks each.
pub fn summarize(resp: &TimeResponse, discard_s: f64, peaks: usize) -> Vec<NodeSummary> {
    let i0 = first_index(resp, discard_s);
    let fs = 1.0 / resp.sample_dt_s;
    let period = if resp.speed_rpm > 0.0 {
        60.0 / resp.speed_rpm
    } else {
        f64::INFINITY
    };
    let t_start = resp.t_s.get(i0).copied().unwrap_or(0.0);
    resp.probes
        .iter()
        .map(|p| summarize_probe(p, i0, t_start, resp.sample_dt_s, fs, period, peaks))
        .collect()
}

fn summarize_probe(
    p: &ProbeSeries,
    i0: usize,
    t_start: f64,
    dt: f64,
    fs: f64,
    period: f64,
    npk: usize,
) -> NodeSummary {
    let (x, y) = (&p.x_m[i0..], &p.y_m[i0..]);
    let (vx, vy) = (&p.vx_m_per_s[i0..], &p.vy_m_per_s[i0..]);
    let (sx, sy) = (stats(x), stats(y));
    let pk = |s: &[f64]| -> Vec<PeakOut> {
        amplitude_spectrum(s, fs, Window::Hann)
            .peaks(npk, 1e-3)
            .into_iter()
            .map(|q| PeakOut {
                frequency_hz: q.frequency_hz,
                amplitude_m: q.amplitude,
            })
            .collect()
    };
    let (px, py) = if period.is_finite() {
        (
            poincare_section(t_start, dt, x, vx, 0.0, period),
            poincare_section(t_start, dt, y, vy, 0.0, period),
        )
    } else {
        (vec![], vec![])
    };
    let cx = classify(&px, sx.peak_to_peak, MotionOptions::default());
    let cy = classify(&py, sy.peak_to_peak, MotionOptions::default());
    NodeSummary {
        node: p.node,
        pedestal: p.pedestal,
        max_abs_x_m: sx.max_abs,
        max_abs_y_m: sy.max_abs,
        mean_x_m: sx.mean,
        mean_y_m: sy.mean,
        pp_x_m: sx.peak_to_peak,
        pp_y_m: sy.peak_to_peak,
        peaks_x: pk(x),
        peaks_y: pk(y),
        motion: cx.motion,
        motion_y: cy.motion,
        classification_x: cx,
        classification_y: cy,
        poincare_x: px,
        poincare_y: py,
    }
}
