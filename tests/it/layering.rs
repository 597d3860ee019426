//! The architecture as tests (docs/architecture.md): the crate graph only
//! points down, the pure crates build without an async runtime, network or
//! file I/O, and no source file or function outgrows the size limits except
//! the exceptions docs/architecture.md names with their reasons.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The workspace's library crates, lowest first, with the workspace crates
/// each may depend on.
const LAYERS: &[(&str, &[&str])] = &[
    ("rotortwin-model", &[]),
    ("rotortwin-codec", &[]),
    ("rotortwin-monitor", &["rotortwin-model", "rotortwin-codec"]),
    (
        "rotortwin-io",
        &["rotortwin-model", "rotortwin-codec", "rotortwin-monitor"],
    ),
];

/// The crates whose code is pure computation.
const PURE: &[&str] = &["rotortwin-model", "rotortwin-codec", "rotortwin-monitor"];

/// Crates that mean I/O or an async runtime; none may be reachable from a
/// pure crate.
const IMPURE: &[&str] = &[
    "tokio",
    "rumqttc",
    "mcap",
    "sd-notify",
    "rustls",
    "mio",
    "socket2",
];

fn crate_dir(name: &str) -> PathBuf {
    root().join("crates").join(name.trim_start_matches("rotortwin-"))
}

fn manifest(name: &str) -> toml::Table {
    let text = std::fs::read_to_string(crate_dir(name).join("Cargo.toml")).unwrap();
    text.parse().unwrap()
}

#[test]
fn each_crate_should_depend_only_on_the_crates_below_it() {
    for (name, allowed) in LAYERS {
        let m = manifest(name);
        assert_eq!(m["package"]["name"].as_str(), Some(*name));
        for section in ["dependencies", "dev-dependencies"] {
            let Some(deps) = m.get(section).and_then(|d| d.as_table()) else {
                continue;
            };
            for dep in deps.keys().filter(|d| d.starts_with("rotortwin")) {
                assert!(
                    allowed.contains(&dep.as_str()),
                    "{name} [{section}] names {dep}: a crate may only use the crates below it ({allowed:?})"
                );
            }
        }
    }
}

/// Every package the lock file says `name` reaches (normal, build and dev
/// dependencies alike: the lock does not tell them apart, so this is a
/// superset of what the crate builds with).
fn closure(lock: &toml::Table, name: &str) -> BTreeSet<String> {
    let mut deps: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for p in lock["package"].as_array().unwrap() {
        let n = p["name"].as_str().unwrap().to_string();
        let d: Vec<String> = p
            .get("dependencies")
            .and_then(|d| d.as_array())
            .map(|a| {
                a.iter()
                    .map(|s| s.as_str().unwrap().split(' ').next().unwrap().to_string())
                    .collect()
            })
            .unwrap_or_default();
        deps.entry(n).or_default().extend(d);
    }
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(n) = todo.pop() {
        for d in deps.get(&n).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn the_pure_crates_should_not_reach_tokio_mqtt_or_mcap() {
    let lock: toml::Table = std::fs::read_to_string(root().join("Cargo.lock"))
        .unwrap()
        .parse()
        .unwrap();
    for name in PURE {
        let reach = closure(&lock, name);
        assert!(!reach.is_empty(), "{name} is not in Cargo.lock");
        for bad in IMPURE {
            assert!(!reach.contains(*bad), "{name} reaches {bad}: {reach:?}");
        }
    }
    // And the check can fail: the I/O crate does reach them.
    let io = closure(&lock, "rotortwin-io");
    assert!(io.contains("tokio") && io.contains("mcap"), "{io:?}");
}

/// The source files of a crate, with their text up to the first test
/// module (test code may read files and clocks).
fn sources(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "rs")
                && p.file_name().is_some_and(|f| f != "tests.rs")
            {
                let text = std::fs::read_to_string(&p).unwrap();
                let end = text.find("\n#[cfg(test)]").unwrap_or(text.len());
                out.push((p, text[..end].to_string()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_pure_crates_should_read_no_file_clock_network_or_environment() {
    const FORBIDDEN: &[&str] = &[
        "std::fs",
        "std::net",
        "File::open",
        "File::create",
        "Instant::now",
        "SystemTime::now",
        "std::env::var",
        "tokio::",
    ];
    let mut found = Vec::new();
    for name in PURE {
        for (path, text) in sources(&crate_dir(name).join("src")) {
            for (i, line) in text.lines().enumerate() {
                let code = line.split("//").next().unwrap_or("");
                for f in FORBIDDEN {
                    if code.contains(f) {
                        found.push(format!("{}:{}: {f}", path.display(), i + 1));
                    }
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "I/O or clocks in a pure crate:\n{}",
        found.join("\n")
    );
}

/// Body lengths of the `fn`s in `text` (lines between the opening and the
/// closing brace), by a brace count that skips strings, chars and comments.
fn fn_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let strip = |l: &str| -> String {
        let mut out = String::new();
        let mut in_str = false;
        let mut chars = l.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '\\' if in_str => {
                    chars.next();
                }
                '"' => in_str = !in_str,
                '/' if !in_str && chars.peek() == Some(&'/') => break,
                '\'' if !in_str => {
                    // A char literal like '{' (not a lifetime).
                    let rest: String = chars.clone().take(3).collect();
                    if rest.len() >= 2 && rest.chars().nth(1) == Some('\'') {
                        chars.next();
                        chars.next();
                    }
                }
                _ if !in_str => out.push(c),
                _ => {}
            }
        }
        out
    };
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let is_fn = [
            "fn ",
            "pub fn ",
            "pub(crate) fn ",
            "pub(super) fn ",
            "async fn ",
            "pub async fn ",
            "const fn ",
            "pub const fn ",
        ]
        .iter()
        .any(|p| t.starts_with(p));
        if !is_fn {
            continue;
        }
        let name = t
            .split("fn ")
            .nth(1)
            .unwrap_or("")
            .split(['(', '<'])
            .next()
            .unwrap_or("")
            .to_string();
        let (mut depth, mut started) = (0i64, false);
        for (j, l2) in lines.iter().enumerate().skip(i) {
            let s = strip(l2);
            if !started && s.contains(';') && !s.contains('{') {
                break;
            }
            for c in s.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        started = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if started && depth == 0 {
                out.push((name.clone(), i + 1, (j - i).saturating_sub(1)));
                break;
            }
        }
    }
    out
}

/// The exceptions docs/architecture.md names: rows of its size-exceptions
/// table, `| path | item | lines | reason |`.
fn exceptions() -> BTreeSet<(String, String)> {
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let Some(section) = doc.split("## Size exceptions").nth(1) else {
        return BTreeSet::new();
    };
    section
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(|c| c.trim().trim_matches('`')).collect();
            Some((cells.get(1)?.to_string(), cells.get(2)?.to_string()))
        })
        .collect()
}

#[test]
fn no_source_file_or_function_should_outgrow_the_limits_unless_named_with_a_reason() {
    const FILE_LINES: usize = 600;
    const FN_LINES: usize = 80;
    let allowed = exceptions();
    let mut dirs = vec![root().join("src")];
    for (name, _) in LAYERS {
        dirs.push(crate_dir(name).join("src"));
    }
    let mut over = Vec::new();
    for dir in dirs {
        for (path, text) in sources(&dir) {
            let rel = path.strip_prefix(root()).unwrap().display().to_string();
            let n = text.lines().count();
            if n > FILE_LINES && !allowed.contains(&(rel.clone(), "(file)".to_string())) {
                over.push(format!("{rel}: {n} lines (limit {FILE_LINES})"));
            }
            for (f, line, len) in fn_lengths(&text) {
                if len > FN_LINES && !allowed.contains(&(rel.clone(), f.clone())) {
                    over.push(format!("{rel}:{line} fn {f}: {len} lines (limit {FN_LINES})"));
                }
            }
        }
    }
    assert!(
        over.is_empty(),
        "over the size limits (split it, or name it in docs/architecture.md's size exceptions with the reason):\n{}",
        over.join("\n")
    );
}

#[test]
fn the_size_check_should_see_a_long_function() {
    let long = format!(
        "fn long() {{\n{}}}\nfn short() {{ let _s = \"}}\"; }}\n",
        "    let _x = 1;\n".repeat(90)
    );
    let l = fn_lengths(&long);
    assert_eq!(l[0], ("long".to_string(), 1, 90));
    assert_eq!(l[1].0, "short");
}
