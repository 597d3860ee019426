//! The twin's sensitivity map: each feature against bearing clearance at the
//! nominal speed, one curve per roller eccentricity (log scale).

use super::{both_formats, PlotError};
use crate::twin::features::NAMES;
use crate::twin::map::SensitivityMap;
use crate::twin::model::Params;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub fn draw(map: &SensitivityMap, speed_rpm: f64, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    both_formats!(dir, stem, (1400, 1600), |root: &DrawingArea<_, Shift>| render(
        root, map, speed_rpm
    ))
}

fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    map: &SensitivityMap,
    speed: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.titled(
        &format!("Twin features vs bearing clearance at {speed:.0} r/min (model, fast integrator)"),
        ("sans-serif", 22),
    )?;
    let panels = body.split_evenly((4, 2));
    let cs = &map.spec.clearance_um;
    let es = &map.spec.eccentricity_m;
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(20, 20, 20),
        RGBColor(255, 127, 14),
        RGBColor(214, 39, 40),
    ];
    for (k, name) in NAMES.iter().enumerate() {
        let mut lo = f64::INFINITY;
        let mut hi: f64 = 0.0;
        let curves: Vec<Vec<(f64, f64)>> = es
            .iter()
            .map(|e| {
                cs.iter()
                    .map(|c| {
                        let v = map
                            .predict(
                                speed,
                                Params {
                                    clearance_m: c * 1e-6,
                                    eccentricity_m: *e,
                                },
                            )
                            .values[k]
                            .max(1e-7);
                        lo = lo.min(v);
                        hi = hi.max(v);
                        (*c, v)
                    })
                    .collect()
            })
            .collect();
        let mut ch = ChartBuilder::on(&panels[k])
            .margin(12)
            .caption(*name, ("sans-serif", 18))
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..cs[cs.len() - 1], (lo * 0.7..hi * 1.4).log_scale())?;
        ch.configure_mesh()
            .x_desc("clearance [um]")
            .y_desc("m/s2")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        for (i, (curve, e)) in curves.into_iter().zip(es).enumerate() {
            let col = colours[i % colours.len()];
            ch.draw_series(LineSeries::new(curve, col.stroke_width(2)))?
                .label(format!("e = {e:.4} m"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2)));
        }
        if k == 0 {
            ch.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()?;
        }
    }
    Ok(())
}
