//! The check that docs/twin.md's table of constants is whole (the
//! plant-time issue, item 4): every `TwinSettings` field and every `const`
//! under `crates/monitor/src/twin` (outside tests) has a row there with its
//! source, and every row names something that exists. (Here, not in the
//! monitor crate: a pure crate reads no file, even in its tests.)

use crate::common::sessions::{root, sorted_entries};
use std::path::{Path, PathBuf};

fn twin_dir() -> PathBuf {
    root().join("crates/monitor/src/twin")
}

/// Every source file under `dir`, recursively, with its path relative to
/// `base`, in order.
fn sources(dir: &Path, base: &Path, out: &mut Vec<(String, String)>) {
    for p in sorted_entries(dir) {
        let rel = p.strip_prefix(base).unwrap().to_string_lossy().replace('\\', "/");
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "tests") {
                sources(&p, base, out);
            }
        } else if rel.ends_with(".rs") && !rel.ends_with("tests.rs") {
            out.push((rel, std::fs::read_to_string(&p).unwrap()));
        }
    }
}

/// `(file, NAME)` of every `const` of a source outside its inline test
/// module (skipped by its braces).
fn consts_of(file: &str, text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    let mut depth: Option<i64> = None;
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        if let Some(d) = depth.as_mut() {
            *d += l.matches('{').count() as i64 - l.matches('}').count() as i64;
            if *d <= 0 {
                depth = None;
            }
            continue;
        }
        if t.starts_with("#[cfg(test)]")
            && lines
                .get(i + 1)
                .is_some_and(|n| n.trim_end().ends_with("mod tests {"))
        {
            depth = Some(0);
            continue;
        }
        let rest = ["pub const ", "pub(crate) const ", "pub(super) const ", "const "]
            .iter()
            .find_map(|p| t.strip_prefix(p));
        if let Some(rest) = rest {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
            {
                out.push((file.to_string(), name));
            }
        }
    }
    out
}

/// The fields of `pub struct TwinSettings`.
fn settings_fields(text: &str) -> Vec<String> {
    let start = text
        .find("pub struct TwinSettings {")
        .expect("TwinSettings in settings.rs");
    let body = &text[start..];
    let body = &body[..body.find("\n}").unwrap()];
    body.lines()
        .filter_map(|l| l.trim().strip_prefix("pub "))
        .filter_map(|l| l.split_once(':').map(|(n, _)| n.trim().to_string()))
        .filter(|n| !n.starts_with("struct"))
        .collect()
}

/// docs/twin.md's section "Constants and their sources".
fn table() -> String {
    let doc = std::fs::read_to_string(root().join("docs/twin.md")).unwrap();
    let start = doc
        .find("\n## Constants and their sources")
        .expect("docs/twin.md has a section \"Constants and their sources\"");
    let rest = &doc[start + 1..];
    let end = rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3);
    rest[..end].to_string()
}

/// The first cell of every table row of the section.
fn row_keys(section: &str) -> Vec<String> {
    section
        .lines()
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| l.split('|').nth(1))
        .map(|c| c.trim().trim_matches('`').to_string())
        .collect()
}

#[test]
fn every_twin_constant_and_setting_should_have_a_row_with_its_source_in_docs_twin_md() {
    let base = twin_dir();
    let mut files = Vec::new();
    sources(&base, &base, &mut files);
    let mut want: Vec<String> = files
        .iter()
        .flat_map(|(f, t)| consts_of(f, t))
        .map(|(f, n)| format!("{f}: {n}"))
        .collect();
    let settings = &files.iter().find(|(f, _)| f == "settings.rs").unwrap().1;
    let fields = settings_fields(settings);
    assert!(
        fields.len() > 20 && fields.contains(&"model_floor".to_string()),
        "{fields:?}"
    );
    want.extend(fields.iter().map(|f| format!("settings.rs: {f}")));
    assert!(want.len() > 60, "the scan found only {}: {want:?}", want.len());
    let have = row_keys(&table());
    let missing: Vec<&String> = want.iter().filter(|w| !have.contains(w)).collect();
    let stale: Vec<&String> = have.iter().filter(|h| !want.contains(h)).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "docs/twin.md, \"Constants and their sources\": add a row (`file: NAME` | value | kind | source) for {missing:?}; remove the rows of {stale:?}, which name nothing"
    );
}

/// The scan itself: a const inside a test module is not counted, one
/// after it is, an associated const is, and a lower-case `const fn` is not.
#[test]
fn the_scan_should_find_module_and_associated_consts_and_skip_tests() {
    let text = "pub const A_B: f64 = 1.0;\nimpl X {\n    pub const ALL: [u8; 2] = [1, 2];\n    pub const fn name() {}\n}\nconst C: u8 = 3;\n#[cfg(test)]\nmod tests {\n    const D: u8 = 4;\n    fn f() {\n    }\n}\nconst E: u8 = 5;\n";
    let got: Vec<String> = consts_of("x.rs", text).into_iter().map(|(_, n)| n).collect();
    assert_eq!(got, ["A_B", "ALL", "C", "E"]);
}
