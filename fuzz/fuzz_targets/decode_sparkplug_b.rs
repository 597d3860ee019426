#![no_main]
//! Sparkplug B decoder, with a birth/data topic pair so alias state is
//! exercised: never panics; accepted blocks are finite and within limits.
use libfuzzer_sys::fuzz_target;
use rotortwin::ingest::{DecodeLimits, Decoded, Decoder, SparkplugB};

fuzz_target!(|data: &[u8]| {
    let mut d = SparkplugB::new(DecodeLimits {
        max_payload_bytes: 1 << 16,
        max_samples_per_axis: 1024,
    });
    let (first, rest) = data.split_at(data.len() / 2);
    let _ = d.decode("spBv1.0/g/DBIRTH/e/dev", first);
    if let Ok(Decoded::Accel(b)) = d.decode("spBv1.0/g/DDATA/e/dev", rest) {
        assert!(b.fs_hz.is_finite() && b.fs_hz > 0.0);
        for a in b.axes.iter().flatten() {
            assert!(a.len() <= 1024 && a.iter().all(|v| v.is_finite()));
        }
    }
});
