//! The machine file: typed schema, whole-file validation with every error
//! named by its key, and `--set` overrides.
//!
//! Loading is three passes over the file:
//! 1. TOML syntax into a tree, where `--set` overrides are applied;
//! 2. the strict typed schema (`deny_unknown_fields`); its errors are collected
//!    one by one, removing each offending key and trying again, so a file with
//!    several misspellings reports all of them at once;
//! 3. semantic checks (ranges, node numbers, cross-references).

mod overrides;
pub mod schema;
mod validate;

pub use overrides::Override;
pub use schema::*;

use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;
use toml::Value;

/// One problem in a machine file: the dotted key (1-based array numbers), what
/// is wrong, and how to fix it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    pub key: String,
    pub message: String,
    pub fix: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} (fix: {})", self.key, self.message, self.fix)
    }
}

#[derive(Debug, Error)]
pub enum MachineError {
    #[error("cannot read machine file {path}: {source} (check the path and permissions)")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("machine file {path} is not valid TOML: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("--set {key}: {message} (fix: {fix})")]
    Override {
        key: String,
        message: String,
        fix: String,
    },
    #[error("machine file {path} has {} error(s):\n{}", issues.len(), format_issues(issues))]
    Invalid { path: PathBuf, issues: Vec<Issue> },
}

fn format_issues(issues: &[Issue]) -> String {
    issues
        .iter()
        .map(|i| format!("  - {i}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A loaded, validated machine file together with where it came from.
#[derive(Debug, Clone)]
pub struct Machine {
    pub file: MachineFile,
    pub path: PathBuf,
    /// SHA-256 of the file bytes as read (before overrides), hex.
    pub source_sha256: String,
    /// The overrides that were applied, in order.
    pub overrides: Vec<Override>,
}

impl Machine {
    /// Resolved Rayleigh coefficients (alpha0 [1/s], beta0 [s]).
    pub fn rayleigh(&self) -> (f64, f64) {
        self.file.damping.resolved()
    }
}

impl Damping {
    /// Resolved Rayleigh coefficients: an explicit `alpha0`/`beta0` wins over the profile preset.
    pub fn resolved(&self) -> (f64, f64) {
        let (pa, pb) = self.profile.preset().unwrap_or((0.0, 0.0));
        (self.alpha0.unwrap_or(pa), self.beta0.unwrap_or(pb))
    }
}

/// Reads, overrides and validates a machine file.
pub fn load(path: &Path, overrides: &[Override]) -> Result<Machine, MachineError> {
    let bytes = std::fs::read(path).map_err(|source| MachineError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let text = String::from_utf8_lossy(&bytes);
    let file = parse_str(&text, path, overrides)?;
    use sha2::Digest;
    let digest = sha2::Sha256::digest(&bytes);
    Ok(Machine {
        file,
        path: path.to_path_buf(),
        source_sha256: digest.iter().map(|b| format!("{b:02x}")).collect(),
        overrides: overrides.to_vec(),
    })
}

/// Parses and validates machine-file text (`path` is used in messages only).
pub fn parse_str(text: &str, path: &Path, overrides: &[Override]) -> Result<MachineFile, MachineError> {
    let mut tree: Value = toml::from_str::<toml::Table>(text)
        .map(Value::Table)
        .map_err(|e| MachineError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    overrides::apply(&mut tree, overrides)?;
    let (file, mut issues) = deserialize_collecting(tree);
    if let Some(file) = &file {
        issues.extend(validate::validate(file));
    }
    match file {
        Some(file) if issues.is_empty() => Ok(file),
        _ => Err(MachineError::Invalid {
            path: path.to_path_buf(),
            issues,
        }),
    }
}

/// Strict deserialisation that collects as many schema errors as it can.
fn deserialize_collecting(mut tree: Value) -> (Option<MachineFile>, Vec<Issue>) {
    let mut issues: Vec<Issue> = Vec::new();
    for _ in 0..64 {
        let attempt: Result<MachineFile, _> = serde_path_to_error::deserialize(tree.clone());
        match attempt {
            Ok(f) => return (if issues.is_empty() { Some(f) } else { None }, issues),
            Err(e) => {
                let segments = path_segments(e.path());
                let inner = e.into_inner().to_string();
                let (key, message, fix, removable) = describe(&segments, &inner);
                let already = issues.iter().any(|i| i.key == key);
                if !already {
                    issues.push(Issue {
                        key: key.clone(),
                        message,
                        fix,
                    });
                }
                // Remove the offending key and try again to find the next error;
                // a missing field cannot be repaired, so stop there.
                if !removable || already || !remove_path(&mut tree, &segments, &inner) {
                    break;
                }
            }
        }
    }
    (None, issues)
}

#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

fn path_segments(p: &serde_path_to_error::Path) -> Vec<Seg> {
    use serde_path_to_error::Segment;
    p.iter()
        .filter_map(|s| match s {
            Segment::Seq { index } => Some(Seg::Index(*index)),
            Segment::Map { key } => Some(Seg::Key(key.clone())),
            Segment::Enum { variant } => Some(Seg::Key(variant.clone())),
            Segment::Unknown => None,
        })
        .collect()
}

fn dotted(segs: &[Seg]) -> String {
    segs.iter()
        .map(|s| match s {
            Seg::Key(k) => k.clone(),
            Seg::Index(i) => (i + 1).to_string(),
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// Turns a serde error into (key, message, fix, removable).
fn describe(segs: &[Seg], inner: &str) -> (String, String, String, bool) {
    let base = dotted(segs);
    let join = |k: &str| {
        if base.is_empty() {
            k.to_string()
        } else {
            format!("{base}.{k}")
        }
    };
    if let Some(field) = backticked_after(inner, "unknown field ") {
        let expected = inner
            .split_once("expected ")
            .map(|(_, e)| e.trim_end_matches('.').to_string())
            .unwrap_or_default();
        // serde_path_to_error already includes the unknown key in the path for structs.
        let key = if base.ends_with(&field) {
            base.clone()
        } else {
            join(&field)
        };
        let fix = if expected.is_empty() {
            "remove it or correct its spelling".to_string()
        } else {
            format!("remove it or correct its spelling; expected {expected}")
        };
        return (key, format!("unknown key `{field}`"), fix, true);
    }
    if let Some(field) = backticked_after(inner, "missing field ") {
        return (
            join(&field),
            "required key is missing".into(),
            format!("add `{field} = ...` (see configs/szlh420.toml for an example)"),
            false,
        );
    }
    if let Some(variant) = backticked_after(inner, "unknown variant ") {
        let expected = inner
            .split_once("expected ")
            .map(|(_, e)| e.to_string())
            .unwrap_or_default();
        return (
            base,
            format!("`{variant}` is not an allowed value"),
            format!("use {expected}"),
            true,
        );
    }
    (
        base,
        inner.to_string(),
        "correct the value's type or format".into(),
        true,
    )
}

fn backticked_after(s: &str, marker: &str) -> Option<String> {
    let rest = s.split_once(marker)?.1;
    let rest = rest.strip_prefix('`')?;
    Some(rest.split_once('`')?.0.to_string())
}

/// Removes the value at `segs` (or, for an unknown field, the field under it).
fn remove_path(tree: &mut Value, segs: &[Seg], inner: &str) -> bool {
    let mut segs = segs.to_vec();
    if let Some(field) = backticked_after(inner, "unknown field ") {
        if !matches!(segs.last(), Some(Seg::Key(k)) if *k == field) {
            segs.push(Seg::Key(field));
        }
    }
    let Some((last, parents)) = segs.split_last() else {
        return false;
    };
    let mut cur = tree;
    for s in parents {
        cur = match (s, cur) {
            (Seg::Key(k), Value::Table(t)) => match t.get_mut(k) {
                Some(v) => v,
                None => return false,
            },
            (Seg::Index(i), Value::Array(a)) => match a.get_mut(*i) {
                Some(v) => v,
                None => return false,
            },
            _ => return false,
        };
    }
    match (last, cur) {
        (Seg::Key(k), Value::Table(t)) => {
            // A wrong-typed required key: replace it with nothing and let the
            // next pass report "missing" for it, which we suppress as `already`.
            t.remove(k).is_some()
        }
        (Seg::Index(i), Value::Array(a)) if *i < a.len() => {
            a.remove(*i);
            true
        }
        _ => false,
    }
}
