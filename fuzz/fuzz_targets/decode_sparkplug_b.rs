#![no_main]
//! Sparkplug B decoder and host tracker over a sequence of messages on a
//! device's and its node's topics (births, deaths, data; the first byte of
//! each chunk picks the topic), so alias, datatype and block-clock state
//! are exercised: never panics; accepted blocks are finite and within
//! limits.
use libfuzzer_sys::fuzz_target;
use rotortwin::ingest::sparkplug::host::Nodes;
use rotortwin::ingest::{DecodeLimits, Decoded, Decoder, SparkplugB};

const TOPICS: [&str; 6] = [
    "spBv1.0/g/DDATA/e/dev",
    "spBv1.0/g/DBIRTH/e/dev",
    "spBv1.0/g/DDEATH/e/dev",
    "spBv1.0/g/NBIRTH/e",
    "spBv1.0/g/NDEATH/e",
    "spBv1.0/g/NCMD/e",
];

fuzz_target!(|data: &[u8]| {
    let mut d = SparkplugB::new(DecodeLimits {
        max_payload_bytes: 1 << 16,
        max_samples_per_axis: 1024,
    });
    let mut nodes = Nodes::new([TOPICS[0]]);
    // Chunks separated by 0xA5 0x5A; at most 16.
    let mut rest = data;
    for i in 0..16i64 {
        let (chunk, next) = match rest.windows(2).position(|w| w == [0xA5, 0x5A]) {
            Some(p) => (&rest[..p], &rest[p + 2..]),
            None => (rest, &[][..]),
        };
        let Some((&pick, payload)) = chunk.split_first() else {
            break;
        };
        let topic = TOPICS[pick as usize % TOPICS.len()];
        let _ = nodes.observe(topic, payload, i * 3_000_000_000);
        if let Ok(Decoded::Accel(b)) = d.decode(topic, payload) {
            assert!(b.fs_hz.is_finite() && b.fs_hz > 0.0);
            for a in b.axes.iter().flatten() {
                assert!(a.len() <= 1024 && a.iter().all(|v| v.is_finite()));
            }
        }
        if next.is_empty() {
            break;
        }
        rest = next;
    }
});
