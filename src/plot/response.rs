//! The paper's four-panel response figure (Figs 9, 11, 13, 15) for one node and
//! axis: time response, FFT, phase diagram and Poincare section.

use super::{both_formats, PlotError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Data of one figure, in SI units (plotted in mm, um and mm/s).
pub struct ResponseFigure<'a> {
    pub title: String,
    pub t_s: &'a [f64],
    pub x_m: &'a [f64],
    pub v_m_per_s: &'a [f64],
    pub spectrum_hz: &'a [f64],
    pub spectrum_m: &'a [f64],
    pub poincare: &'a [(f64, f64)],
    /// Upper frequency of the FFT panel [Hz].
    pub f_max_hz: f64,
}

/// Writes `<stem>.svg` and `<stem>.png` into `dir`.
pub fn draw(fig: &ResponseFigure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    both_formats!(dir, stem, (1400, 1000), |root: &DrawingArea<_, Shift>| render(
        root, fig
    ))
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v {
        if x.is_finite() {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(hi.abs().max(lo.abs()) * 1e-9).max(1e-15);
    (lo - pad, hi + pad)
}

/// Keeps at most `max` points, evenly strided, for drawing.
fn decimate<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    let step = (v.len() / max.max(1)).max(1);
    v.iter().step_by(step).copied().collect()
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    f: &ResponseFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.titled(&f.title, ("sans-serif", 24))?;
    let panels = body.split_evenly((2, 2));
    let blue = RGBColor(30, 70, 200);
    let label = ("sans-serif", 15);
    let desc = ("sans-serif", 17);

    // (a) time response [mm].
    let t: Vec<f64> = decimate(f.t_s, 4000);
    let x: Vec<f64> = decimate(f.x_m, 4000).iter().map(|v| v * 1e3).collect();
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0).max(1e-9),
    );
    let (y0, y1) = range(x.iter().copied());
    let mut c = ChartBuilder::on(&panels[0])
        .caption("time response", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, y0..y1)?;
    c.configure_mesh()
        .x_desc("t [s]")
        .y_desc("displacement [mm]")
        .label_style(label)
        .axis_desc_style(desc)
        .draw()?;
    c.draw_series(LineSeries::new(
        t.iter().copied().zip(x.iter().copied()),
        blue.stroke_width(1),
    ))?;

    // (b) FFT [um].
    let pts: Vec<(f64, f64)> = f
        .spectrum_hz
        .iter()
        .zip(f.spectrum_m)
        .filter(|(fr, _)| **fr <= f.f_max_hz)
        .map(|(fr, a)| (*fr, a * 1e6))
        .collect();
    let amax = pts.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-12) * 1.1;
    let mut c = ChartBuilder::on(&panels[1])
        .caption("FFT (Hann, amplitude)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..f.f_max_hz, 0.0..amax)?;
    c.configure_mesh()
        .x_desc("f [Hz]")
        .y_desc("amplitude [um]")
        .label_style(label)
        .axis_desc_style(desc)
        .draw()?;
    c.draw_series(LineSeries::new(pts, blue.stroke_width(1)))?;

    // (c) phase diagram [mm, mm/s].
    let xv: Vec<(f64, f64)> = decimate(
        &f.x_m
            .iter()
            .zip(f.v_m_per_s)
            .map(|(a, b)| (a * 1e3, b * 1e3))
            .collect::<Vec<_>>(),
        6000,
    );
    let (a0, a1) = range(xv.iter().map(|p| p.0));
    let (b0, b1) = range(xv.iter().map(|p| p.1));
    let mut c = ChartBuilder::on(&panels[2])
        .caption("phase diagram", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(a0..a1, b0..b1)?;
    c.configure_mesh()
        .x_desc("displacement [mm]")
        .y_desc("velocity [mm/s]")
        .label_style(label)
        .axis_desc_style(desc)
        .draw()?;
    c.draw_series(LineSeries::new(xv, blue.mix(0.6).stroke_width(1)))?;

    // (d) Poincare section, same axes as the phase diagram.
    let mut c = ChartBuilder::on(&panels[3])
        .caption(
            format!(
                "Poincare section, once per revolution ({} points)",
                f.poincare.len()
            ),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(a0..a1, b0..b1)?;
    c.configure_mesh()
        .x_desc("displacement [mm]")
        .y_desc("velocity [mm/s]")
        .label_style(label)
        .axis_desc_style(desc)
        .draw()?;
    c.draw_series(
        f.poincare
            .iter()
            .map(|(a, b)| Circle::new((a * 1e3, b * 1e3), 3, RGBColor(200, 30, 30).filled())),
    )?;
    Ok(())
}

/// Orbit (y against x, about the mean, in um) of one node.
pub fn draw_orbit(
    title: &str,
    x_m: &[f64],
    y_m: &[f64],
    dir: &Path,
    stem: &str,
) -> Result<Vec<PathBuf>, PlotError> {
    both_formats!(
        dir,
        stem,
        (800, 800),
        |root: &DrawingArea<_, Shift>| render_orbit(root, title, x_m, y_m)
    )
}

fn render_orbit<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_m: &[f64],
    y_m: &[f64],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let n = x_m.len().min(y_m.len()).max(1);
    let (mx, my) = (
        x_m.iter().sum::<f64>() / n as f64,
        y_m.iter().sum::<f64>() / n as f64,
    );
    let pts: Vec<(f64, f64)> = decimate(
        &x_m.iter()
            .zip(y_m)
            .map(|(x, y)| ((x - mx) * 1e6, (y - my) * 1e6))
            .collect::<Vec<_>>(),
        8000,
    );
    let r = pts.iter().fold(1e-9f64, |a, p| a.max(p.0.abs()).max(p.1.abs())) * 1.1;
    let mut c = ChartBuilder::on(root)
        .caption(
            format!("{title} (mean x {:.4} mm, y {:.4} mm)", mx * 1e3, my * 1e3),
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(-r..r, -r..r)?;
    c.configure_mesh()
        .x_desc("x - mean [um]")
        .y_desc("y - mean [um]")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    c.draw_series(LineSeries::new(
        pts,
        RGBColor(30, 70, 200).mix(0.6).stroke_width(1),
    ))?;
    Ok(())
}
