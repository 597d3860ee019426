//! Bifurcation diagram: once-per-revolution Poincare displacements against a
//! machine parameter, x and y panels.

use super::{both_formats, PlotError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub struct BifurcationFigure<'a> {
    pub title: String,
    pub param_label: String,
    /// (parameter value, Poincare x [m], Poincare y [m]) per run, each about
    /// its run's mean displacement (the static offset), so the vibration shows.
    pub runs: &'a [(f64, Vec<f64>, Vec<f64>)],
}

pub fn draw(fig: &BifurcationFigure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    both_formats!(dir, stem, (1200, 1000), |root: &DrawingArea<_, Shift>| render(
        root, fig
    ))
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    f: &BifurcationFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.titled(&f.title, ("sans-serif", 24))?;
    let panels = body.split_evenly((2, 1));
    let (p0, p1) = f
        .runs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.0), b.max(r.0))
        });
    let span = (p1 - p0).abs().max(p0.abs() * 1e-6).max(1e-12);
    let (p0, p1) = (p0 - 0.03 * span, p1 + 0.03 * span);
    for (k, axis) in ["x", "y"].iter().enumerate() {
        let vals = f
            .runs
            .iter()
            .flat_map(|r| if k == 0 { r.1.iter() } else { r.2.iter() })
            .map(|v| v * 1e6);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut c = ChartBuilder::on(&panels[k])
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(90)
            .build_cartesian_2d(p0..p1, (lo - pad)..(hi + pad))?;
        c.configure_mesh()
            .x_desc(f.param_label.as_str())
            .y_desc(format!("Poincare {axis} - mean [um]"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()?;
        for r in f.runs {
            let pts = if k == 0 { &r.1 } else { &r.2 };
            c.draw_series(
                pts.iter()
                    .map(|v| Circle::new((r.0, v * 1e6), 2, RGBColor(20, 20, 20).filled())),
            )?;
        }
    }
    Ok(())
}
