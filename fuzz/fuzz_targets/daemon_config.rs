#![no_main]
//! Daemon config parser and validator (the pure step: no file, environment
//! or network access): any text gives the checked file or a list of keyed
//! issues, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = rotortwin::daemon::config::parse(text, std::path::Path::new("/nonexistent/rotortwin.toml"));
    }
});
