//! # rotortwin-model
//!
//! The rotor model of rotortwin, pure computation: no async runtime, network
//! or clock (the crate does not depend on tokio, and `tests/it/layering.rs` at
//! the workspace root checks it).
//! - [`machine`]: the machine file, its schema, validation and `--set` overrides;
//! - [`model`]: finite elements (Timoshenko shaft, rigid disk, bearings, gear
//!   mesh, ring die) and the assembly of band matrices;
//! - [`analysis`]: spectra, Poincare sections and motion classification;
//! - [`solve`]: static equilibrium, complex modal analysis, Campbell diagrams,
//!   Newmark-beta time integration and response summaries (it uses `analysis`,
//!   never the other way round);
//! - [`calibrate`]: model updating, the fit of machine-file parameters to
//!   measured targets (it uses `solve`);
//! - [`simd`]: a runtime-dispatched AVX2 dot product for the twin's filters.

// Numerical kernels index small matrices by (row, column) on purpose.
#![allow(clippy::needless_range_loop)]

/// Revision of the model's physics: bumped whenever the same machine file
/// gives other results (a fixed sign, a new term), so that caches keyed on
/// it (the twin's map) are never reused across such a change.
/// 2: one rotation sense for every term (issue 11); the die friction now
/// opposes the die surface.
/// 3: the twin's map and the default time response use the fast
/// integrator (discrete modal coordinates, linearised Newton; issue 12),
/// and the die table is filled lazily (same values).
/// 4: the fast integrator's Newton solves with a fixed-size elimination and
/// the phase angles' sin/cos come from `model::trig` (differences at the
/// rounding level; the map's summary is unchanged to its printed digits).
pub const MODEL_REVISION: u32 = 4;

pub mod analysis;
pub mod calibrate;
pub mod machine;
pub mod model;
pub mod progress;
mod rng;
pub mod simd;
pub mod solve;
