//! Calibration residuals: each target's (model - measured) / sigma before
//! and after the fit, as horizontal bars in two panels (each with its own
//! scale: before is often tens of sigmas, after about one), with the +-1 and
//! +-2 sigma bands shaded.

use super::{both_formats, PlotError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub struct ResidualFigure<'a> {
    pub title: String,
    /// Target names, top to bottom.
    pub names: &'a [String],
    pub before: &'a [f64],
    pub after: &'a [f64],
}

/// Writes `<stem>.svg` and `<stem>.png` into `dir`.
pub fn draw(fig: &ResidualFigure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let h = 150 + 34 * fig.names.len() as u32;
    both_formats!(dir, stem, (1400, h.max(360)), |root: &DrawingArea<_, Shift>| {
        render(root, fig)
    })
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn render<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &ResidualFigure) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(44);
    title.titled(&f.title, ("sans-serif", 22))?;
    // The left panel also carries the target names.
    let names_px = 20 + 8 * f.names.iter().map(|n| n.chars().count()).max().unwrap_or(10) as u32;
    let (w, _) = body.dim_in_pixel();
    let (left, right) = body.split_horizontally(names_px + (w.saturating_sub(names_px)) / 2);
    panel(&left, f, f.before, "before calibration", names_px)?;
    panel(&right, f, f.after, "after calibration", 20)?;
    Ok(())
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    f: &ResidualFigure,
    r: &[f64],
    caption: &str,
    label_px: u32,
) -> DrawResult<DB> {
    let n = f.names.len() as i32;
    let top = r.iter().map(|v| v.abs()).fold(2.5f64, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(label_px)
        .build_cartesian_2d(-top..top, (0..(n - 1).max(0)).into_segmented())?;
    let names = f.names;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc("(model - measured) / sigma")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .y_labels(names.len().max(1))
        .y_label_formatter(&|v| match v {
            // Row 0 is drawn at the bottom: the first target goes on top.
            SegmentValue::CenterOf(i) if label_px > 20 && (0..n).contains(i) => {
                names.get((n - 1 - *i) as usize).cloned().unwrap_or_default()
            }
            _ => String::new(),
        })
        .draw()?;
    for (lim, shade) in [(2.0, RGBColor(250, 236, 200)), (1.0, RGBColor(214, 236, 214))] {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(-lim, SegmentValue::Exact(0)), (lim, SegmentValue::Exact(n))],
            shade.filled(),
        )))?;
    }
    chart.draw_series(r.iter().enumerate().map(|(k, &v)| {
        let row = n - 1 - k as i32;
        let colour = if v.abs() <= 2.0 {
            RGBColor(40, 120, 60)
        } else {
            RGBColor(200, 40, 40)
        };
        let mut bar = Rectangle::new(
            [(0.0, SegmentValue::Exact(row)), (v, SegmentValue::Exact(row + 1))],
            colour.filled(),
        );
        bar.set_margin(6, 6, 0, 0);
        bar
    }))?;
    // A dot at each bar's end, so that a residual near zero still shows.
    chart.draw_series(
        r.iter()
            .enumerate()
            .map(|(k, &v)| Circle::new((v, SegmentValue::CenterOf(n - 1 - k as i32)), 4, BLACK.filled())),
    )?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(0.0, SegmentValue::Exact(0)), (0.0, SegmentValue::Exact(n))],
        BLACK.stroke_width(1),
    )))?;
    Ok(())
}
