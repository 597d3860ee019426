//! # rotortwin
//!
//! A condition-monitoring digital twin of a ring-die pellet-mill rotor.
//!
//! The pure rooms, which take time and data as values and touch no network,
//! file or clock:
//! - [`machine`]: the machine file, its schema, validation and `--set` overrides;
//! - [`model`]: finite elements (Timoshenko shaft, rigid disk, bearings) and
//!   the assembly of band matrices;
//! - [`solve`]: static equilibrium, complex modal analysis, Campbell diagrams.
//!
//! The edges: [`plot`] draws results, [`cli`] is the command line.

// Numerical kernels index small matrices by (row, column) on purpose.
#![allow(clippy::needless_range_loop)]

pub mod alarm;
pub mod analysis;
pub mod cli;
pub mod daemon;
pub mod ingest;
pub mod machine;
pub mod model;
pub mod monitor;
pub mod plot;
pub mod solve;
pub mod synth;
pub mod twin;
