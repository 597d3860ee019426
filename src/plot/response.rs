//! The paper's four-panel response figure (Figs 9, 11, 13, 15) for one node and
//! axis: time response, FFT, phase diagram and Poincare section.

use super::{both_formats, PlotError};
use plotters::coord::types::RangedCoordf64;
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

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

const BLUE: RGBColor = RGBColor(30, 70, 200);

fn render<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &ResponseFigure) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.titled(&f.title, ("sans-serif", 24))?;
    let panels = body.split_evenly((2, 2));
    time_panel(&panels[0], f)?;
    fft_panel(&panels[1], f)?;
    phase_panels(&panels[2], &panels[3], f)
}

/// One panel's chart with its caption, axis ranges and axis descriptions.
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: (f64, f64),
    y: (f64, f64),
    desc: (&str, &str),
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut c = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    c.configure_mesh()
        .x_desc(desc.0)
        .y_desc(desc.1)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    Ok(c)
}

/// (a) time response [mm].
fn time_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, f: &ResponseFigure) -> DrawResult<DB> {
    let t: Vec<f64> = decimate(f.t_s, 4000);
    let x: Vec<f64> = decimate(f.x_m, 4000).iter().map(|v| v * 1e3).collect();
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0).max(1e-9),
    );
    let y = range(x.iter().copied());
    let mut c = panel(area, "time response", (t0, t1), y, ("t [s]", "displacement [mm]"))?;
    c.draw_series(LineSeries::new(
        t.iter().copied().zip(x.iter().copied()),
        BLUE.stroke_width(1),
    ))?;
    Ok(())
}

/// (b) FFT [um].
fn fft_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, f: &ResponseFigure) -> DrawResult<DB> {
    let pts: Vec<(f64, f64)> = f
        .spectrum_hz
        .iter()
        .zip(f.spectrum_m)
        .filter(|(fr, _)| **fr <= f.f_max_hz)
        .map(|(fr, a)| (*fr, a * 1e6))
        .collect();
    let amax = pts.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-12) * 1.1;
    let mut c = panel(
        area,
        "FFT (Hann, amplitude)",
        (0.0, f.f_max_hz),
        (0.0, amax),
        ("f [Hz]", "amplitude [um]"),
    )?;
    c.draw_series(LineSeries::new(pts, BLUE.stroke_width(1)))?;
    Ok(())
}

/// (c) phase diagram [mm, mm/s] and (d) the Poincare section on the same axes.
fn phase_panels<DB: DrawingBackend>(
    phase: &DrawingArea<DB, Shift>,
    poincare: &DrawingArea<DB, Shift>,
    f: &ResponseFigure,
) -> DrawResult<DB> {
    let xv: Vec<(f64, f64)> = decimate(
        &f.x_m
            .iter()
            .zip(f.v_m_per_s)
            .map(|(a, b)| (a * 1e3, b * 1e3))
            .collect::<Vec<_>>(),
        6000,
    );
    let a = range(xv.iter().map(|p| p.0));
    let b = range(xv.iter().map(|p| p.1));
    let desc = ("displacement [mm]", "velocity [mm/s]");
    let mut c = panel(phase, "phase diagram", a, b, desc)?;
    c.draw_series(LineSeries::new(xv, BLUE.mix(0.6).stroke_width(1)))?;
    let caption = format!(
        "Poincare section, once per revolution ({} points)",
        f.poincare.len()
    );
    let mut c = panel(poincare, &caption, a, b, desc)?;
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
