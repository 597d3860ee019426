#![no_main]
//! The daemon's core, fed a sequence of messages: sensor blocks (JSON v1
//! and Sparkplug B), speeds and operator commands (signed with the test
//! operator's key, or not), retained or not, at times that move forward,
//! back or jump, with health ticks between. It never panics.
//!
//! Input layout: a sequence of records `[selector, dt, len_lo, len_hi,
//! payload...]`. The selector picks the topic (low 3 bits), the retain flag
//! (bit 3) and a health tick after it (bit 4); `dt` moves the receipt time
//! by (dt - 64) * 100 ms.
use libfuzzer_sys::fuzz_target;
use rotortwin::daemon::config::commands::OperatorKeys;
use rotortwin::daemon::core::auth;
use rotortwin::daemon::{Core, Incoming, Input, Settings};
use std::sync::OnceLock;

const KEY: &[u8] = b"fuzz-operator-key-0123";
const TOPICS: [&str; 8] = [
    "bs951/A302-0017/accel",
    "spBv1.0/plant/DDATA/bs951-01/A302-0018",
    "plant/mill-1/speed",
    "rotortwin/mill-1/alarms/ack",
    "rotortwin/mill-1/alarms/shelve",
    "rotortwin/mill-1/alarms/ack",
    "bs951/A302-0017/accel",
    "not/a/configured/topic",
];

fn settings() -> &'static Settings {
    static S: OnceLock<Settings> = OnceLock::new();
    S.get_or_init(|| {
        let text = r#"
[[asset]]
name = "mill-1"
machine = "szlh420.toml"
[asset.speed]
topic = "plant/mill-1/speed"
[asset.analysis]
window_samples = 256
overlap = 0.5
[[asset.sensor]]
id = "A302-0017"
topic = "bs951/A302-0017/accel"
node = 2
axes = { x = "+x", y = "-y" }
[[asset.sensor]]
id = "A302-0018"
format = "sparkplug-b"
topic = "spBv1.0/plant/DDATA/bs951-01/A302-0018"
node = 9
axes = { x = "-x" }
"#;
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/fuzz.toml");
        let mut s = rotortwin::daemon::config::from_text(text, &path).expect("the fuzz config is valid");
        s.commands.keys = OperatorKeys([("op".to_string(), KEY.to_vec())].into());
        s
    })
}

/// Selector 5 (the second ack topic) signs its payload as a comment, so
/// the verifier's accepting path is reached as well as its refusals.
fn signed_ack(comment: &str, t_ns: i64) -> Vec<u8> {
    let ts_ms = t_ns / 1_000_000;
    let nonce = format!("{:016x}", t_ns as u64);
    let s = auth::Signed {
        topic: TOPICS[5],
        by: "op",
        kind: "",
        severity: "",
        duration_s: None,
        comment,
        ts_ms,
        nonce: &nonce,
    };
    serde_json::to_vec(&serde_json::json!({
        "by": "op", "comment": comment, "ts_ms": ts_ms, "nonce": nonce, "mac": auth::sign(KEY, &s),
    }))
    .unwrap()
}

fuzz_target!(|data: &[u8]| {
    let mut core = Core::new(settings());
    let mut t: i64 = 1_765_000_000_000_000_000;
    let mut rest = data;
    while rest.len() >= 4 {
        let (sel, dt) = (rest[0], rest[1]);
        let len = (u16::from_le_bytes([rest[2], rest[3]]) as usize).min(rest.len() - 4);
        let payload = &rest[4..4 + len];
        rest = &rest[4 + len..];
        t = t.saturating_add((dt as i64 - 64) * 100_000_000);
        let ti = (sel & 7) as usize;
        let signed;
        let body = if ti == 5 {
            signed = signed_ack(&String::from_utf8_lossy(payload), t);
            &signed[..]
        } else {
            payload
        };
        let _ = core.handle(
            Input::Message(Incoming {
                topic: TOPICS[ti],
                payload: body,
                recv_ns: t,
                retain: sel & 8 != 0,
            }),
            t,
        );
        let _ = core.records(TOPICS[ti]);
        if sel & 16 != 0 {
            let _ = core.handle(Input::Health, t);
        }
    }
    let _ = core.handle(Input::Tick, t);
});
