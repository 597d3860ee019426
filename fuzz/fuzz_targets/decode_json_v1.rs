#![no_main]
//! JSON v1 (acceleration block and speed) decoder: never panics; what it
//! accepts is finite, of equal axis lengths and within the limits.
use libfuzzer_sys::fuzz_target;
use rotortwin::ingest::{DecodeLimits, Decoded, Decoder, JsonV1};

fuzz_target!(|data: &[u8]| {
    let mut d = JsonV1 {
        limits: DecodeLimits {
            max_payload_bytes: 1 << 16,
            max_samples_per_axis: 1024,
        },
    };
    if let Ok(Decoded::Accel(b)) = d.decode("t", data) {
        assert!(b.fs_hz.is_finite() && b.fs_hz > 0.0);
        let n = b.len();
        assert!(n <= 1024);
        for a in b.axes.iter().flatten() {
            assert_eq!(a.len(), n);
            assert!(a.iter().all(|v| v.is_finite()));
        }
    }
});
