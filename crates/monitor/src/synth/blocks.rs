//! A capture's samples as the gateway sends them: 256-sample blocks, JSON
//! v1 or Sparkplug B, numbered per sensor, some lost on the radio link.

use super::{Message, Rng, Scenario, Truth};
use rotortwin_codec::sparkplug::encode_block;
use rotortwin_codec::AccelBlock;

/// Where one sensor's blocks go, and whether its capture is faulty.
pub(super) struct BlockOut<'a> {
    pub id: &'a str,
    pub topic: &'a str,
    pub fault: bool,
}

/// A capture's blocks as messages, each numbered (lost ones too) and
/// arriving after its end; some lost on the radio link, all of a dropout.
pub(super) fn capture_blocks(
    sc: &Scenario,
    t: &Truth,
    out: &BlockOut<'_>,
    [ax, ay]: [&[f64]; 2],
    seq: &mut u64,
    crng: &mut Rng,
    msgs: &mut Vec<Message>,
) {
    let ss = &sc.session;
    let b = ss.block_samples;
    for j in 0..ss.capture_samples / b {
        let s = *seq;
        *seq += 1;
        if (out.fault && sc.fault.kind == "dropout") || crng.uniform() < sc.loss.packet_loss {
            continue;
        }
        let t0 = t.t_ns + ((j * b) as f64 * 1e9 / ss.fs_hz).round() as i64;
        let (xb, yb) = (&ax[j * b..(j + 1) * b], &ay[j * b..(j + 1) * b]);
        let payload = if sc.sensor.format == "sparkplug-b" {
            let blk = AccelBlock {
                sensor: out.id.to_string(),
                seq: s,
                t0_ns: t0,
                fs_hz: ss.fs_hz,
                axes: [Some(xb.to_vec()), Some(yb.to_vec()), None],
            };
            encode_block(&blk, (t0 / 1_000_000) as u64, true)
        } else {
            block_json(out.id, s, t0, ss.fs_hz, xb, yb)
        };
        // Arrival: at the end of the block plus a radio/gateway delay.
        let arrival = t0 + ((b as f64 / ss.fs_hz) * 1e9) as i64 + 20_000_000;
        msgs.push(Message {
            topic: out.topic.to_string(),
            log_time_ns: arrival as u64,
            payload,
        });
    }
}

fn block_json(sensor: &str, seq: u64, t0_ns: i64, fs: f64, x: &[f64], y: &[f64]) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = String::with_capacity(32 + 18 * x.len());
    let _ = write!(
        s,
        r#"{{"sensor":"{sensor}","seq":{seq},"t0_ns":{t0_ns},"fs_hz":{fs},"unit":"m/s2","x":["#
    );
    for (i, v) in x.iter().enumerate() {
        let _ = write!(s, "{}{:.5}", if i > 0 { "," } else { "" }, v);
    }
    s.push_str(r#"],"y":["#);
    for (i, v) in y.iter().enumerate() {
        let _ = write!(s, "{}{:.5}", if i > 0 { "," } else { "" }, v);
    }
    s.push_str("]}");
    s.into_bytes()
}
