//! Figures drawn from analysis results (never from raw solver state).
//! Every figure is written as SVG and PNG. Text uses the bundled DejaVu Sans
//! font (`assets/fonts`, Bitstream Vera licence), so no system font library
//! is needed.

pub mod bifurcation;
pub mod calibration;
pub mod campbell;
pub mod response;
pub mod twin;

use std::path::{Path, PathBuf};
use std::sync::Once;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlotError {
    #[error("cannot create output directory {path}: {source}")]
    Dir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("drawing {path} failed: {message}")]
    Draw { path: PathBuf, message: String },
}

static FONT: Once = Once::new();

/// Registers the bundled font with plotters (idempotent).
pub fn ensure_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        // Registration only fails on an unparsable font, which the bundled one is not.
        let _ = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes);
    });
}

pub(crate) fn ensure_dir(dir: &Path) -> Result<(), PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir {
        path: dir.to_path_buf(),
        source,
    })
}

/// Draws one figure twice, as `<stem>.svg` and `<stem>.png`, with `draw`
/// called on each backend's root area.
macro_rules! both_formats {
    ($dir:expr, $stem:expr, $size:expr, $draw:expr) => {{
        $crate::plot::ensure_font();
        $crate::plot::ensure_dir($dir)?;
        let svg = $dir.join(format!("{}.svg", $stem));
        let png = $dir.join(format!("{}.png", $stem));
        {
            let root = plotters::prelude::SVGBackend::new(&svg, $size).into_drawing_area();
            ($draw)(&root).map_err(|e| $crate::plot::PlotError::Draw {
                path: svg.clone(),
                message: e.to_string(),
            })?;
            root.present().map_err(|e| $crate::plot::PlotError::Draw {
                path: svg.clone(),
                message: e.to_string(),
            })?;
        }
        {
            let root = plotters::prelude::BitMapBackend::new(&png, $size).into_drawing_area();
            ($draw)(&root).map_err(|e| $crate::plot::PlotError::Draw {
                path: png.clone(),
                message: e.to_string(),
            })?;
            root.present().map_err(|e| $crate::plot::PlotError::Draw {
                path: png.clone(),
                message: e.to_string(),
            })?;
        }
        Ok::<Vec<std::path::PathBuf>, $crate::plot::PlotError>(vec![svg, png])
    }};
}
pub(crate) use both_formats;
