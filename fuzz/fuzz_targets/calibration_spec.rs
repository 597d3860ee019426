#![no_main]
//! Calibration spec parser and checker (pure: text in, a checked problem or
//! a list of keyed issues out), against the bundled machine file: any text
//! gives one of the two, never a panic, and runs no model.
use libfuzzer_sys::fuzz_target;

const MACHINE: &str = include_str!("../../configs/szlh420.toml");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = rotortwin::calibrate::prepare(
            text,
            std::path::Path::new("spec.toml"),
            MACHINE,
            std::path::Path::new("configs/szlh420.toml"),
        );
    }
});
