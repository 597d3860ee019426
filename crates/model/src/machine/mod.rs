//! The machine file: typed schema, whole-file validation with every error
//! named by its key, and `--set` overrides.
//!
//! Loading is three passes over the file:
//! 1. TOML syntax into a tree, where `--set` overrides are applied;
//! 2. the strict typed schema (`deny_unknown_fields`); its errors are collected
//!    one by one, removing each offending key and trying again, so a file with
//!    several misspellings reports all of them at once;
//! 3. semantic checks (ranges, node numbers, cross-references).

pub mod checks;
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

/// The issues one a line, as every keyed error of a file lists them.
pub(crate) fn format_issues(issues: &[Issue]) -> String {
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
    /// The file bytes as read: what the hash is of (recordings attach them).
    pub source: Vec<u8>,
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

/// The bundled SZLH420 machine file (`configs/szlh420.toml`), compiled in.
pub const BUNDLED_SZLH420: &str = include_str!("../../../../configs/szlh420.toml");

/// The bundled SZLH420 machine file with `KEY=VALUE` overrides applied, for
/// tests, benchmarks and examples.
pub fn bundled(sets: &[&str]) -> Result<MachineFile, MachineError> {
    let o = sets
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<Vec<_>, _>>()?;
    parse_str(BUNDLED_SZLH420, Path::new("configs/szlh420.toml"), &o)
}

/// Overrides and validates the bytes of a machine file read from `path`
/// (used in messages and kept with the result; the reading itself is the
/// caller's: `rotortwin_io::files::load_machine`).
pub fn from_bytes(bytes: Vec<u8>, path: &Path, overrides: &[Override]) -> Result<Machine, MachineError> {
    let text = String::from_utf8_lossy(&bytes);
    let file = parse_str(&text, path, overrides)?;
    use sha2::Digest;
    let digest = sha2::Sha256::digest(&bytes);
    Ok(Machine {
        file,
        path: path.to_path_buf(),
        source_sha256: digest.iter().map(|b| format!("{b:02x}")).collect(),
        source: bytes,
        overrides: overrides.to_vec(),
    })
}

/// A validated machine file with `KEY=VALUE` overrides applied on top, as
/// `--set` applies them to a file (the same keys, the same validation; `path`
/// is used in messages only). `rotortwin synth`'s `[plant]` table uses it to
/// make the data's machine differ from the twin's.
pub fn with_overrides(
    f: &MachineFile,
    path: &Path,
    overrides: &[Override],
) -> Result<MachineFile, MachineError> {
    let mut tree = Value::try_from(f).map_err(|e| MachineError::Syntax {
        path: path.to_path_buf(),
        message: format!("cannot write the machine file back as TOML: {e}"),
    })?;
    overrides::apply(&mut tree, overrides)?;
    validated(tree, path)
}

/// [`with_overrides`] of `KEY=VALUE` strings, as `--set` takes them (a
/// string that is not one is an error naming it).
pub fn with_sets<S: AsRef<str>>(
    f: &MachineFile,
    path: &Path,
    sets: &[S],
) -> Result<MachineFile, MachineError> {
    let o = sets
        .iter()
        .map(|s| Override::parse(s.as_ref()))
        .collect::<Result<Vec<_>, _>>()?;
    with_overrides(f, path, &o)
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
    validated(tree, path)
}

/// The machine file of a TOML tree: strictly deserialised and validated,
/// every issue reported.
fn validated(tree: Value, path: &Path) -> Result<MachineFile, MachineError> {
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
pub fn deserialize_collecting<T: serde::de::DeserializeOwned>(mut tree: Value) -> (Option<T>, Vec<Issue>) {
    let mut issues: Vec<Issue> = Vec::new();
    for _ in 0..64 {
        let attempt: Result<T, _> = serde_path_to_error::deserialize(tree.clone());
        match attempt {
            // Renamed misspellings still let the semantic checks run on the rest.
            Ok(f) => return (Some(f), issues),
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
        let expected = expected_names(inner);
        // serde_path_to_error already includes the unknown key in the path for structs.
        let key = if base.ends_with(&field) {
            base.clone()
        } else {
            join(&field)
        };
        let fix = match closest(&field, &expected) {
            Some(best) => format!("did you mean `{best}`?"),
            None if expected.is_empty() => "remove it or correct its spelling".to_string(),
            None => format!("remove it or use one of: {}", expected.join(", ")),
        };
        return (key, format!("unknown key `{field}`"), fix, true);
    }
    if let Some(field) = backticked_after(inner, "missing field ") {
        return (
            join(&field),
            "required key is missing".into(),
            format!("add `{field} = ...` (see the bundled examples in configs/)"),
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

/// The backticked names after "expected" in a serde message (first line only).
fn expected_names(inner: &str) -> Vec<String> {
    let first = inner.lines().next().unwrap_or("");
    let Some((_, rest)) = first.split_once("expected ") else {
        return vec![];
    };
    rest.split('`').skip(1).step_by(2).map(str::to_string).collect()
}

/// The expected name nearest to `field` (edit distance at most 2, or 3 for long names).
pub(crate) fn closest(field: &str, expected: &[String]) -> Option<String> {
    let limit = if field.len() > 10 { 3 } else { 2 };
    expected
        .iter()
        .map(|e| (levenshtein(field, e), e))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, e)| e.clone())
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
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
            // A misspelt key with a clear intended name is renamed, so that the
            // scan goes on past it; anything else is removed.
            let rename = backticked_after(inner, "unknown field ")
                .and_then(|_| closest(k, &expected_names(inner)))
                .filter(|best| !t.contains_key(best));
            match (t.remove(k), rename) {
                (Some(v), Some(best)) => {
                    t.insert(best, v);
                    true
                }
                (Some(_), None) => true,
                (None, _) => false,
            }
        }
        (Seg::Index(i), Value::Array(a)) if *i < a.len() => {
            a.remove(*i);
            true
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BUNDLED: &str = include_str!("../../../../configs/szlh420.toml");

    fn parse(text: &str, sets: &[&str]) -> Result<MachineFile, MachineError> {
        let o: Vec<Override> = sets.iter().map(|s| Override::parse(s).unwrap()).collect();
        parse_str(text, Path::new("test.toml"), &o)
    }

    fn issues(e: MachineError) -> Vec<Issue> {
        match e {
            MachineError::Invalid { issues, .. } => issues,
            other => panic!("expected validation issues, got {other}"),
        }
    }

    #[test]
    fn bundled_machine_file_should_be_valid_and_hold_table_1() {
        let f = parse(BUNDLED, &[]).unwrap();
        assert_eq!(f.shaft.elements.len(), 20);
        assert_eq!(f.shaft.elements[6].length_mm, 60.0);
        assert_eq!(f.shaft.elements[13].outer_diameter_mm, 680.0);
        let b = f.bearings.ordered();
        assert_eq!((b[0].1.node, b[1].1.node, f.gear.node, f.die.node), (2, 9, 6, 19));
        assert_eq!(f.damping.resolved(), (1.0, 2e-5));
    }

    #[test]
    fn misspelt_key_should_be_reported_with_its_dotted_path() {
        let text = BUNDLED.replace(
            "clearance_um = 10.0                # Table 2: gamma_0 = 10 um (both",
            "clearence_um = 10.0 # (both",
        );
        let is = issues(parse(&text, &[]).unwrap_err());
        assert!(
            is.iter()
                .any(|i| i.key == "bearings.1.clearence_um" && i.message.contains("unknown")),
            "{is:?}"
        );
        assert!(
            is.iter().any(|i| i.fix.contains("did you mean `clearance_um`")),
            "{is:?}"
        );
    }

    #[test]
    fn several_misspellings_should_all_be_reported_at_once() {
        let text = BUNDLED
            .replacen("length_mm = 45.0", "lenght_mm = 45.0\nlength_mm = 45.0", 1)
            .replace("speed_rpm = 300.0", "speed_rpm = 300.0\nspeed_rmp = 1.0");
        let is = issues(parse(&text, &[]).unwrap_err());
        let keys: Vec<&str> = is.iter().map(|i| i.key.as_str()).collect();
        assert!(
            keys.contains(&"speed_rmp") && keys.contains(&"shaft.elements.1.lenght_mm"),
            "{keys:?}"
        );
    }

    #[test]
    fn negative_length_should_name_the_element_by_its_paper_number() {
        let is = issues(parse(BUNDLED, &["shaft.elements.7.length_mm=-60"]).unwrap_err());
        assert_eq!(is.len(), 1, "{is:?}");
        assert_eq!(is[0].key, "shaft.elements.7.length_mm");
        assert!(is[0].message.contains("> 0"));
    }

    #[test]
    fn missing_element_should_be_caught_by_the_element_count() {
        // Drop element 20 (the last table in the shaft list).
        let start = BUNDLED.find("[[shaft.elements]] # element 20").unwrap();
        let end = start + BUNDLED[start..].find("[bearings]").unwrap();
        let text = format!("{}{}", &BUNDLED[..start], &BUNDLED[end..]);
        let is = issues(parse(&text, &[]).unwrap_err());
        assert!(
            is.iter()
                .any(|i| i.key == "shaft.elements" && i.message.contains("19")),
            "{is:?}"
        );
    }

    #[test]
    fn element_missing_a_key_should_name_it() {
        let text = BUNDLED.replacen(
            "inner_diameter_mm = 80.0\nlength_mm = 45.0",
            "inner_diameter_mm = 80.0",
            1,
        );
        let is = issues(parse(&text, &[]).unwrap_err());
        assert_eq!(is[0].key, "shaft.elements.1.length_mm", "{is:?}");
    }

    #[test]
    fn wrong_enum_value_should_list_the_allowed_ones() {
        let is = issues(parse(BUNDLED, &["bearings.support=hertz"]).unwrap_err());
        assert_eq!(is[0].key, "bearings.support");
        assert!(
            is[0].fix.contains("hertz-pedestal") && is[0].fix.contains("linear"),
            "{is:?}"
        );
    }

    #[test]
    fn semantic_errors_should_all_be_reported_together() {
        let is = issues(
            parse(
                BUNDLED,
                &[
                    "die.node=30",
                    "bearings.2.clearance_um=-1",
                    "gear.mass_kg=0",
                    "die.roller_count=2",
                ],
            )
            .unwrap_err(),
        );
        let keys: Vec<&str> = is.iter().map(|i| i.key.as_str()).collect();
        for k in [
            "die.node",
            "bearings.2.clearance_um",
            "gear.mass_kg",
            "die.roller_angles_deg",
        ] {
            assert!(keys.contains(&k), "{k} missing from {keys:?}");
        }
    }

    #[test]
    fn unknown_override_key_should_be_an_error_naming_it() {
        let is = issues(parse(BUNDLED, &["gear.mass_lb=3"]).unwrap_err());
        assert_eq!(is[0].key, "gear.mass_lb");
        let e = parse(BUNDLED, &["shaft.elements.21.length_mm=3"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("shaft.elements.21.length_mm") && e.contains("1 to 20"),
            "{e}"
        );
    }

    #[test]
    fn explicit_rayleigh_coefficients_should_override_the_profile() {
        let f = parse(BUNDLED, &["damping.alpha0=0", "damping.beta0=0"]).unwrap();
        assert_eq!(f.damping.resolved(), (0.0, 0.0));
        let f = parse(BUNDLED, &["damping.profile=paper"]).unwrap();
        assert_eq!(f.damping.resolved(), (0.05, 0.05));
        let is = issues(parse(BUNDLED, &["damping.profile=custom"]).unwrap_err());
        assert_eq!(is[0].key, "damping.profile");
    }

    #[test]
    fn syntax_error_should_not_panic() {
        assert!(matches!(
            parse("speed_rpm = = 3", &[]),
            Err(MachineError::Syntax { .. })
        ));
        assert!(parse("", &[]).is_err());
        assert!(parse("[bearings]\nsupport = 3\n", &[]).is_err());
    }
}
