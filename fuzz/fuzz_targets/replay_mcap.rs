#![no_main]
//! MCAP replay reader on hostile bytes: never panics, never allocates past
//! its record limit (libFuzzer's -rss_limit_mb catches that), and ends.
use libfuzzer_sys::fuzz_target;
use rotortwin::ingest::recording::reader_from_bytes;
use rotortwin::ingest::ReplayOptions;

fuzz_target!(|data: &[u8]| {
    let opts = ReplayOptions {
        record_limit_bytes: 1 << 20,
        ..Default::default()
    };
    let mut r = reader_from_bytes(data, opts);
    let mut n = 0usize;
    for m in r.by_ref() {
        n += 1;
        if m.is_err() || n > 100_000 {
            break;
        }
    }
});
