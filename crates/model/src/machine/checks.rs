//! A collector of keyed [`Issue`]s for config sections: each section checks
//! itself under its own key prefix (`mqtt`, `asset.1.analysis`), and the
//! common "positive number" and "integer in a range" checks are written once.

use super::Issue;
use std::fmt::Display;
use std::ops::RangeInclusive;

/// True for a finite number above zero.
pub fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Issues found under one key prefix.
pub struct Checks<'a> {
    prefix: String,
    issues: &'a mut Vec<Issue>,
}

impl<'a> Checks<'a> {
    /// Issues under `prefix` (a dotted key, or "" for the top level).
    pub fn new(prefix: impl Into<String>, issues: &'a mut Vec<Issue>) -> Self {
        Checks {
            prefix: prefix.into(),
            issues,
        }
    }

    /// The full key of `key` under this prefix ("" is the prefix itself).
    pub fn key(&self, key: &str) -> String {
        match (self.prefix.is_empty(), key.is_empty()) {
            (true, _) => key.to_string(),
            (false, true) => self.prefix.clone(),
            (false, false) => format!("{}.{key}", self.prefix),
        }
    }

    pub fn push(&mut self, key: &str, message: impl Into<String>, fix: impl Into<String>) {
        let key = self.key(key);
        self.issues.push(Issue {
            key,
            message: message.into(),
            fix: fix.into(),
        });
    }

    /// `v` must be finite and above zero: "{v} is not positive".
    pub fn positive(&mut self, key: &str, v: f64, fix: &str) {
        if !positive(v) {
            self.push(key, format!("{v} is not positive"), fix);
        }
    }

    /// `v` must lie in `range`: "{v} is outside {lo}..={hi}".
    pub fn within<T: PartialOrd + Display>(&mut self, key: &str, v: T, range: RangeInclusive<T>, fix: &str) {
        if !range.contains(&v) {
            let message = format!("{v} is outside {}..={}", range.start(), range.end());
            self.push(key, message, fix);
        }
    }
}
