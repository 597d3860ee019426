//! What decoding a JSON v1 block costs in memory, measured with a counting
//! allocator: the samples' own f64s (and the growth of their vectors), not
//! a `serde_json::Value` tree of the payload (about 32 bytes a sample, and
//! the issue measured 16 x the payload's size). The bound, 2.5 x the
//! payload, leaves room for a vector's doubling (at most 2 x its final
//! size) on payloads of about 10 characters a sample.

use rotortwin_codec::{Decoder, JsonV1};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let n = NOW.fetch_add(l.size(), Ordering::SeqCst) + l.size();
        PEAK.fetch_max(n, Ordering::SeqCst);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        NOW.fetch_sub(l.size(), Ordering::SeqCst);
        System.dealloc(p, l)
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn a_json_block_should_decode_in_little_more_memory_than_its_samples() {
    let samples: Vec<String> = (0..65_536)
        .map(|i| format!("{:.6}", (i as f64 * 0.1).sin()))
        .collect();
    let axis = samples.join(",");
    let payload = format!(
        r#"{{"sensor":"A302-0017","seq":1,"t0_ns":0,"fs_hz":2560.0,"unit":"g","x":[{axis}],"y":[{axis}]}}"#
    );
    let mut d = JsonV1 {
        limits: rotortwin_codec::DecodeLimits {
            max_payload_bytes: 64 << 20,
            max_samples_per_axis: 1 << 20,
        },
    };
    let base = NOW.load(Ordering::SeqCst);
    PEAK.store(base, Ordering::SeqCst);
    let block = d.decode("t", payload.as_bytes()).unwrap();
    let peak = PEAK.load(Ordering::SeqCst) - base;
    drop(block);
    let ratio = peak as f64 / payload.len() as f64;
    eprintln!(
        "JSON v1 block of {} bytes (2 x 65 536 samples): peak {} bytes while decoding, {ratio:.2} x the payload",
        payload.len(),
        peak
    );
    assert!(ratio < 2.5, "peak {peak} bytes for {} of payload", payload.len());
}
