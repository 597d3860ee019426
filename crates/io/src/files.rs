//! Reading the files the model crate parses: it is pure, so the bytes come
//! from here.

use rotortwin_model::machine::{self, Machine, MachineError, Override};
use std::path::Path;

/// Reads, overrides and validates a machine file.
pub fn load_machine(path: &Path, overrides: &[Override]) -> Result<Machine, MachineError> {
    let bytes = std::fs::read(path).map_err(|source| MachineError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    machine::from_bytes(bytes, path, overrides)
}
