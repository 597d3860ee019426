//! Campbell diagram: damped natural frequencies against speed, marked by whirl,
//! with the 1X (and 2X) excitation lines and the 1X critical speeds.

use super::{both_formats, PlotError};
use crate::solve::campbell::CampbellResult;
use crate::solve::modal::Whirl;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Writes `campbell.svg` and `campbell.png` into `dir`.
pub fn draw(result: &CampbellResult, title: &str, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    both_formats!(dir, "campbell", (1100, 750), |root: &DrawingArea<_, Shift>| {
        render(root, result, title)
    })
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A mode's marker colour by its whirl.
fn colour(w: Whirl) -> RGBColor {
    match w {
        Whirl::Forward => RGBColor(200, 30, 30),
        Whirl::Backward => RGBColor(30, 70, 200),
        Whirl::Planar => RGBColor(110, 110, 110),
    }
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &CampbellResult,
    title: &str,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (smin, smax, fmax) = extent(r);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(smin..smax, 0.0..fmax)?;
    chart
        .configure_mesh()
        .x_desc("rotor speed [r/min]")
        .y_desc("damped natural frequency [Hz]")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    draw_modes(&mut chart, r)?;
    draw_orders_and_legend(&mut chart, smin, smax)?;
    for cs in &r.critical_speeds {
        chart.draw_series(std::iter::once(Cross::new(
            (cs.speed_rpm, cs.frequency_hz),
            8,
            BLACK.stroke_width(2),
        )))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()?;
    Ok(())
}

/// The axes' extent: speed range [r/min] and top frequency [Hz], with room
/// above the highest mode and for the 2X line.
fn extent(r: &CampbellResult) -> (f64, f64, f64) {
    let smin = r.points.first().map(|p| p.speed_rpm).unwrap_or(0.0);
    let smax = r
        .points
        .last()
        .map(|p| p.speed_rpm)
        .unwrap_or(1.0)
        .max(smin + 1.0);
    let fmax = r
        .points
        .iter()
        .flat_map(|p| p.modes.iter().map(|m| m.frequency_hz))
        .fold(0.0f64, f64::max)
        * 1.25;
    (smin, smax, fmax.max(2.0 * smax / 60.0).max(1.0))
}

/// Each mode's frequency against speed: a grey line, markers by whirl.
fn draw_modes<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, r: &CampbellResult) -> DrawResult<DB> {
    let nmodes = r.points.iter().map(|p| p.modes.len()).max().unwrap_or(0);
    for i in 0..nmodes {
        let pts: Vec<(f64, f64, Whirl)> = r
            .points
            .iter()
            .filter_map(|p| p.modes.get(i).map(|m| (p.speed_rpm, m.frequency_hz, m.whirl)))
            .collect();
        chart.draw_series(LineSeries::new(
            pts.iter().map(|p| (p.0, p.1)),
            RGBColor(190, 190, 190).stroke_width(1),
        ))?;
        chart.draw_series(
            pts.iter()
                .map(|p| Circle::new((p.0, p.1), 4, colour(p.2).filled())),
        )?;
    }
    Ok(())
}

/// The 1X and 2X excitation lines and the whirl markers' legend entries.
fn draw_orders_and_legend<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    smin: f64,
    smax: f64,
) -> DrawResult<DB> {
    for (order, label, style) in [
        (1.0, "1X", BLACK.stroke_width(2)),
        (2.0, "2X", RGBColor(120, 120, 120).stroke_width(1)),
    ] {
        chart
            .draw_series(LineSeries::new(
                vec![(smin, order * smin / 60.0), (smax, order * smax / 60.0)],
                style,
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    for (w, name) in [
        (Whirl::Forward, "forward whirl"),
        (Whirl::Backward, "backward whirl"),
        (Whirl::Planar, "planar"),
    ] {
        let c = colour(w);
        chart
            .draw_series(std::iter::once(Circle::new((smin - 1e9, 0.0), 0, c.filled())))?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    Ok(())
}
