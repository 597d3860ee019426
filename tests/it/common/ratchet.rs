//! Bounds known not to hold yet, kept as ratchets: each is named with its
//! figure in docs/twin.md, "Known deviations", prints while it fails, and
//! fails its test once it holds, so that the entry is taken out and the
//! assertion restored. A bound that cannot fail is a defect; these fail
//! both ways.

/// A bound known not to hold yet (named, with its figure, in docs/twin.md,
/// "Known deviations"): prints it while it fails, and fails the test when
/// it holds, so the entry is taken out and the assertion restored.
pub fn known_open(name: &str, holds: bool, figure: &str) {
    assert!(!holds, "{name} holds now ({figure}): restore its assertion");
    println!("known open: {name}: {figure}");
}

/// The checks of a table-like test (plants x sessions x bounds) against a
/// list of those known not to hold yet (named in docs/twin.md, "Known
/// deviations"). Each check is recorded by key with its figure; at the end
/// a failure not in the list fails the test (a regression), and so does a
/// listed check that holds (take it out: its bound is met again). Every
/// check runs, so one failure does not hide the next plant's figures.
pub struct Ratchet {
    open: &'static [&'static str],
    failed: Vec<(String, String)>,
    held: Vec<String>,
}

impl Ratchet {
    pub fn new(open: &'static [&'static str]) -> Self {
        Ratchet {
            open,
            failed: Vec::new(),
            held: Vec::new(),
        }
    }

    pub fn check(&mut self, key: String, holds: bool, figure: String) {
        if holds {
            self.held.push(key);
        } else {
            println!("not met: {key}: {figure}");
            self.failed.push((key, figure));
        }
    }

    /// Panics on a failure outside the list, or on a listed check that held.
    pub fn finish(self) {
        let new: Vec<_> = self
            .failed
            .iter()
            .filter(|(k, _)| !self.open.contains(&k.as_str()))
            .collect();
        let mended: Vec<_> = self
            .held
            .iter()
            .filter(|k| self.open.contains(&k.as_str()))
            .collect();
        let unseen: Vec<_> = self
            .open
            .iter()
            .filter(|k| {
                !self
                    .held
                    .iter()
                    .chain(self.failed.iter().map(|f| &f.0))
                    .any(|h| h == *k)
            })
            .collect();
        assert!(
            unseen.is_empty(),
            "known-open checks this run never made: {unseen:#?}"
        );
        assert!(
            new.is_empty(),
            "checks that fail and are not known open: {new:#?}"
        );
        assert!(
            mended.is_empty(),
            "known-open checks that hold now (take them out of the list): {mended:#?}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::Ratchet;

    const OPEN: &[&str] = &["plant x: a bound"];

    #[test]
    fn a_ratchet_should_pass_when_exactly_its_listed_checks_fail() {
        let mut r = Ratchet::new(OPEN);
        r.check("plant x: a bound".into(), false, "1.0".into());
        r.check("plant x: another".into(), true, "2.0".into());
        r.finish();
    }

    #[test]
    #[should_panic(expected = "not known open")]
    fn a_ratchet_should_fail_on_a_failure_it_does_not_list() {
        let mut r = Ratchet::new(OPEN);
        r.check("plant x: a bound".into(), false, "1.0".into());
        r.check("plant x: another".into(), false, "2.0".into());
        r.finish();
    }

    #[test]
    #[should_panic(expected = "hold now")]
    fn a_ratchet_should_fail_when_a_listed_check_holds() {
        let mut r = Ratchet::new(OPEN);
        r.check("plant x: a bound".into(), true, "1.0".into());
        r.finish();
    }

    #[test]
    #[should_panic(expected = "never made")]
    fn a_ratchet_should_fail_when_a_listed_check_is_never_made() {
        Ratchet::new(OPEN).finish();
    }
}
