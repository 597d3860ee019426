//! Sparkplug B (Eclipse Sparkplug 3.0) device data, decoded with prost.
//!
//! The protobuf messages below are the subset of `sparkplug_b.proto` that
//! rotortwin reads, written as prost derives with the spec's field numbers,
//! so no `protoc` is needed to build. Fields not listed here (metadata,
//! property sets, data sets, templates, extensions) are skipped by prost as
//! unknown fields, as protobuf requires.
//!
//! rotortwin's metric convention (docs/ingest.md):
//! - topic `spBv1.0/<group>/DDATA/<edge>/<device>`; the device id is the
//!   sensor id;
//! - `accel/x`, `accel/y`, `accel/z`: FloatArray (30) or DoubleArray (31),
//!   packed little-endian in `bytes_value` (Sparkplug 3.0 arrays);
//! - `fs_hz`: Float or Double; `block_seq`: UInt64 (or any integer type);
//! - `t0_ns`: Int64/UInt64, the UTC time of the first sample in ns. Without
//!   it, blocks are timed by `block_seq` and the sample rate from the first
//!   one, whose samples are taken to end at the payload timestamp (ms, the
//!   send time): see [`BlockClock`];
//! - `unit`: String `"m/s2"` (default) or `"g"`;
//! - `speed_rpm`: Float or Double, for a speed reading (payload timestamp).
//!
//! A DBIRTH declares each metric's name, alias and datatype; DDATA may then
//! name metrics by alias only and, as Sparkplug 3.0 recommends, leave out
//! the datatypes. A DDEATH forgets the device's birth, and an NBIRTH or
//! NDEATH of its edge node forgets the births of all its devices: data that
//! then names a metric by an alias alone is refused as `unknown_alias` (the
//! daemon asks the edge node for a rebirth: [`host`]). Birth and death
//! certificates are [`Decoded::Control`].

pub mod host;

use crate::decode::{
    check_axes, check_sample_rate, check_speed, scale_finite, unit_scale, AccelBlock, Control, DecodeError,
    DecodeLimits, Decoded, Decoder, SpeedSample,
};
use prost::Message;
use std::collections::HashMap;

/// Sparkplug B `Payload` (fields 1-5).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Payload {
    #[prost(uint64, optional, tag = "1")]
    pub timestamp: Option<u64>,
    #[prost(message, repeated, tag = "2")]
    pub metrics: Vec<Metric>,
    #[prost(uint64, optional, tag = "3")]
    pub seq: Option<u64>,
    #[prost(string, optional, tag = "4")]
    pub uuid: Option<String>,
    #[prost(bytes = "vec", optional, tag = "5")]
    pub body: Option<Vec<u8>>,
}

/// Sparkplug B `Payload.Metric` (scalar, string and bytes values).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Metric {
    #[prost(string, optional, tag = "1")]
    pub name: Option<String>,
    #[prost(uint64, optional, tag = "2")]
    pub alias: Option<u64>,
    #[prost(uint64, optional, tag = "3")]
    pub timestamp: Option<u64>,
    #[prost(uint32, optional, tag = "4")]
    pub datatype: Option<u32>,
    #[prost(bool, optional, tag = "5")]
    pub is_historical: Option<bool>,
    #[prost(bool, optional, tag = "6")]
    pub is_transient: Option<bool>,
    #[prost(bool, optional, tag = "7")]
    pub is_null: Option<bool>,
    #[prost(oneof = "metric::Value", tags = "10, 11, 12, 13, 14, 15, 16")]
    pub value: Option<metric::Value>,
}

pub mod metric {
    #[derive(Clone, PartialEq, prost::Oneof)]
    pub enum Value {
        #[prost(uint32, tag = "10")]
        IntValue(u32),
        #[prost(uint64, tag = "11")]
        LongValue(u64),
        #[prost(float, tag = "12")]
        FloatValue(f32),
        #[prost(double, tag = "13")]
        DoubleValue(f64),
        #[prost(bool, tag = "14")]
        BooleanValue(bool),
        #[prost(string, tag = "15")]
        StringValue(String),
        #[prost(bytes = "vec", tag = "16")]
        BytesValue(Vec<u8>),
    }
}

/// Sparkplug B data types used here (Sparkplug 3.0, section 6.4.16).
pub mod datatype {
    pub const INT8: u32 = 1;
    pub const INT64: u32 = 4;
    pub const UINT8: u32 = 5;
    pub const BOOLEAN: u32 = 11;
    pub const UINT64: u32 = 8;
    pub const FLOAT: u32 = 9;
    pub const DOUBLE: u32 = 10;
    pub const STRING: u32 = 12;
    pub const FLOAT_ARRAY: u32 = 30;
    pub const DOUBLE_ARRAY: u32 = 31;
}

/// Most devices and aliases remembered from birth certificates; beyond these
/// a birth is still accepted but its aliases are not learned, so memory stays
/// bounded whatever a broker delivers.
const MAX_DEVICES: usize = 1024;
/// The most metrics a payload may carry. An empty metric is 2 bytes on the
/// wire and about 120 in memory, so without a bound a 4 MiB payload would
/// take some 250 MB to decode. A device's birth certificate lists all its
/// metrics; a few thousand is far more than any gateway sends.
const MAX_METRICS: usize = 4096;

/// Walks the top-level fields of a protobuf message without decoding them
/// (the wire format: a varint key, then a varint, 8 bytes, a
/// length-prefixed run or 4 bytes), handing `on` each field number and, for
/// a varint field, its value; `on` returns true to stop. None when the
/// bytes are not a well-formed sequence of fields.
pub(crate) fn walk_fields(mut b: &[u8], mut on: impl FnMut(u64, Option<u64>) -> bool) -> Option<()> {
    fn varint(b: &mut &[u8]) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&byte, rest) = b.split_first()?;
            *b = rest;
            v |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }
    while !b.is_empty() {
        let key = varint(&mut b)?;
        let (value, skip) = match key & 7 {
            0 => (Some(varint(&mut b)?), 0),
            1 => (None, 8),
            2 => (None, usize::try_from(varint(&mut b)?).ok()?),
            5 => (None, 4),
            _ => return None,
        };
        b = b.get(skip..)?;
        if on(key >> 3, value) {
            break;
        }
    }
    Some(())
}

/// Counts the top-level `metrics` records (field 2) of a Payload without
/// decoding them. None when the bytes are not a well-formed sequence of
/// fields; the decoder then reports why.
fn count_metrics(b: &[u8]) -> Option<usize> {
    let mut n = 0;
    walk_fields(b, |field, _| {
        n += usize::from(field == 2);
        false
    })?;
    Some(n)
}
const MAX_ALIASES_PER_DEVICE: usize = 256;

/// What a device's birth certificate declared: the name of each alias and
/// the datatype of each metric (DDATA may leave both out).
#[derive(Debug, Clone, Default)]
struct Birth {
    names: HashMap<u64, String>,
    types: HashMap<String, u32>,
}

/// The Sparkplug B decoder of one device: remembers what its DBIRTH
/// declared, and times blocks that carry no `t0_ns`.
#[derive(Debug, Clone, Default)]
pub struct SparkplugB {
    pub limits: DecodeLimits,
    births: HashMap<String, Birth>,
    clocks: HashMap<String, BlockClock>,
}

impl SparkplugB {
    pub fn new(limits: DecodeLimits) -> Self {
        SparkplugB {
            limits,
            ..Default::default()
        }
    }
}

/// The parts of a Sparkplug topic: (group, message type, edge node, device).
pub(crate) fn parse_topic(topic: &str) -> Option<(&str, &str, &str, Option<&str>)> {
    let mut it = topic.split('/');
    let (ns, group, ty, edge) = (it.next()?, it.next()?, it.next()?, it.next()?);
    let device = it.next();
    if ns != "spBv1.0" || it.next().is_some() || edge.is_empty() {
        return None;
    }
    Some((group, ty, edge, device))
}

fn as_f64(m: &Metric, name: &str) -> Result<f64, DecodeError> {
    match m.value {
        Some(metric::Value::DoubleValue(v)) => Ok(v),
        Some(metric::Value::FloatValue(v)) => Ok(v as f64),
        _ => Err(DecodeError::BadMetric(name.into())),
    }
}

fn as_u64(m: &Metric, name: &str) -> Result<u64, DecodeError> {
    match m.value {
        Some(metric::Value::LongValue(v)) => Ok(v),
        Some(metric::Value::IntValue(v)) => Ok(v as u64),
        _ => Err(DecodeError::BadMetric(name.into())),
    }
}

/// Unpacks a Sparkplug 3.0 FloatArray or DoubleArray (little-endian bytes).
fn as_array(m: &Metric, name: &str, dt: Option<u32>, max: usize) -> Result<Vec<f64>, DecodeError> {
    let Some(metric::Value::BytesValue(b)) = &m.value else {
        return Err(DecodeError::BadMetric(name.into()));
    };
    let width = match dt {
        None => return Err(DecodeError::NoBirth(name.into())),
        Some(datatype::FLOAT_ARRAY) => 4,
        Some(datatype::DOUBLE_ARRAY) => 8,
        _ => return Err(DecodeError::BadMetric(name.into())),
    };
    if b.len() % width != 0 {
        return Err(DecodeError::BadMetric(name.into()));
    }
    let n = b.len() / width;
    if n > max {
        return Err(DecodeError::TooManySamples(n, max));
    }
    Ok(if width == 4 {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
            .collect()
    } else {
        b.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect()
    })
}

impl Decoder for SparkplugB {
    fn decode(&mut self, topic: &str, payload: &[u8]) -> Result<Decoded, DecodeError> {
        if payload.len() > self.limits.max_payload_bytes {
            return Err(DecodeError::PayloadTooLarge(
                payload.len(),
                self.limits.max_payload_bytes,
            ));
        }
        let bad_topic = || DecodeError::BadTopic(topic.chars().take(128).collect());
        let Some((_, ty, edge, device)) = parse_topic(topic) else {
            return Err(bad_topic());
        };
        if let Some(n) = count_metrics(payload).filter(|&n| n > MAX_METRICS) {
            return Err(DecodeError::Protobuf(format!(
                "{n} metrics in one payload (at most {MAX_METRICS})"
            )));
        }
        let p = Payload::decode(payload).map_err(|e| DecodeError::Protobuf(e.to_string()))?;
        let key = format!("{edge}/{}", device.unwrap_or(""));
        match (ty, device) {
            ("NBIRTH", None) | ("NDEATH", None) => {
                // Every device of the node is new (or gone) until its DBIRTH.
                let node = format!("{edge}/");
                self.births.retain(|k, _| !k.starts_with(&node));
                self.clocks.retain(|k, _| !k.starts_with(&node));
                Ok(Decoded::Control(if ty == "NBIRTH" {
                    Control::NodeBirth
                } else {
                    Control::NodeDeath
                }))
            }
            ("DBIRTH", Some(_)) => {
                self.birth(key, &p);
                Ok(Decoded::Control(Control::DeviceBirth))
            }
            ("DDEATH", Some(_)) => {
                self.births.remove(&key);
                self.clocks.remove(&key);
                Ok(Decoded::Control(Control::DeviceDeath))
            }
            ("DDATA", Some(device)) => {
                let max = self.limits.max_samples_per_axis;
                let metrics = DataMetrics::read(&p, self.births.get(&key), max)?;
                let decoded = metrics.into_decoded(device, p.timestamp, max, self.clocks.get(&key))?;
                if let Decoded::Accel(b) = &decoded {
                    if self.clocks.len() < MAX_DEVICES || self.clocks.contains_key(&key) {
                        self.clocks.insert(key, BlockClock::after(b));
                    }
                }
                Ok(decoded)
            }
            ("NDATA", None) | ("NCMD", None) | ("DCMD", Some(_)) => Ok(Decoded::Control(Control::Other)),
            _ => Err(bad_topic()),
        }
    }
}

impl SparkplugB {
    /// A birth certificate: the device's aliases and datatypes, afresh
    /// (bounded in devices and metrics), and a fresh clock.
    fn birth(&mut self, key: String, p: &Payload) {
        self.clocks.remove(&key);
        if self.births.len() < MAX_DEVICES || self.births.contains_key(&key) {
            let b = self.births.entry(key).or_default();
            b.names.clear();
            b.types.clear();
            for m in &p.metrics {
                let Some(n) = &m.name else { continue };
                if b.types.len() >= MAX_ALIASES_PER_DEVICE {
                    break;
                }
                if let Some(a) = m.alias {
                    b.names.insert(a, n.clone());
                }
                if let Some(dt) = m.datatype {
                    b.types.insert(n.clone(), dt);
                }
            }
        }
    }
}

/// How a device's blocks without `t0_ns` are timed: from the end of the
/// last block, by `block_seq` and the sample rate (a block whose samples
/// are 256 long and numbered 2 after the last starts one block-length after
/// its end). The payload timestamp is the send time, in milliseconds with
/// a millisecond or two of jitter, so it only anchors the first block (its
/// samples end at it), a renumbered one, or one that has drifted more than
/// [`MAX_CLOCK_SKEW_NS`] from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockClock {
    seq: u64,
    end_ns: i64,
    fs_hz: f64,
    len: usize,
}

/// How far the block clock may run from the payload timestamps before it is
/// anchored again [ns]: far more than a send's jitter and transit, far less
/// than a lost minute.
pub const MAX_CLOCK_SKEW_NS: i64 = 2_000_000_000;

impl BlockClock {
    fn after(b: &AccelBlock) -> Self {
        BlockClock {
            seq: b.seq,
            end_ns: b.end_ns(),
            fs_hz: b.fs_hz,
            len: b.len(),
        }
    }

    /// The first-sample time of block `seq` of `len` samples at `fs_hz`
    /// sent at `sent_ns`.
    fn t0_ns(clock: Option<&BlockClock>, seq: u64, len: usize, fs_hz: f64, sent_ns: i64) -> i64 {
        let duration = |n: f64| (n * len as f64 * 1e9 / fs_hz).round() as i64;
        let anchored = sent_ns.saturating_sub(duration(1.0));
        let Some(c) = clock.filter(|c| c.fs_hz == fs_hz && c.len == len && seq > c.seq) else {
            return anchored;
        };
        let skipped = (seq - c.seq - 1).min(1 << 32) as f64;
        let t0 = c.end_ns.saturating_add(duration(skipped));
        if t0.saturating_add(duration(1.0)).abs_diff(sent_ns) > MAX_CLOCK_SKEW_NS as u64 {
            anchored
        } else {
            t0
        }
    }
}

/// The metrics of a DDATA payload in rotortwin's convention.
struct DataMetrics {
    axes: [Option<Vec<f64>>; 3],
    fs_hz: Option<f64>,
    seq: Option<u64>,
    t0_ns: Option<i64>,
    scale: f64,
    speed: Option<f64>,
}

impl DataMetrics {
    /// Reads the metrics it knows, by name or by the birth's alias, with the
    /// birth's datatype where the metric carries none; other metrics of the
    /// device are not ours. An alias the birth did not declare is refused:
    /// the metric it stands for cannot be known.
    fn read(p: &Payload, birth: Option<&Birth>, max: usize) -> Result<Self, DecodeError> {
        let mut d = DataMetrics {
            axes: [None, None, None],
            fs_hz: None,
            seq: None,
            t0_ns: None,
            scale: 1.0,
            speed: None,
        };
        for m in &p.metrics {
            let name = match (&m.name, m.alias) {
                (Some(n), _) => n.clone(),
                (None, Some(a)) => birth
                    .and_then(|b| b.names.get(&a).cloned())
                    .ok_or(DecodeError::UnknownAlias(a))?,
                (None, None) => continue,
            };
            let dt = m
                .datatype
                .or_else(|| birth.and_then(|b| b.types.get(&name).copied()));
            match name.as_str() {
                "accel/x" => d.axes[0] = Some(as_array(m, &name, dt, max)?),
                "accel/y" => d.axes[1] = Some(as_array(m, &name, dt, max)?),
                "accel/z" => d.axes[2] = Some(as_array(m, &name, dt, max)?),
                "fs_hz" => d.fs_hz = Some(as_f64(m, &name)?),
                "block_seq" => d.seq = Some(as_u64(m, &name)?),
                "t0_ns" => d.t0_ns = Some(as_u64(m, &name)? as i64),
                "speed_rpm" => d.speed = Some(as_f64(m, &name)?),
                "unit" => {
                    d.scale = match &m.value {
                        Some(metric::Value::StringValue(u)) => unit_scale(u)?,
                        _ => return Err(DecodeError::BadMetric(name)),
                    }
                }
                _ => {}
            }
        }
        Ok(d)
    }

    /// A speed reading (a speed and no axes) or a checked block.
    fn into_decoded(
        mut self,
        device: &str,
        timestamp_ms: Option<u64>,
        max: usize,
        clock: Option<&BlockClock>,
    ) -> Result<Decoded, DecodeError> {
        let ts_ns = timestamp_ms.map(|ms| (ms.min(i64::MAX as u64) as i64).saturating_mul(1_000_000));
        if let Some(rpm) = self.speed {
            if self.axes.iter().all(Option::is_none) {
                let speed_rpm = check_speed(rpm)?;
                let t_ns = ts_ns.ok_or_else(|| DecodeError::BadMetric("timestamp".into()))?;
                return Ok(Decoded::Speed(SpeedSample { t_ns, speed_rpm }));
            }
        }
        let len = check_axes(&self.axes, max)?;
        let fs_hz = check_sample_rate(self.fs_hz.ok_or_else(|| DecodeError::BadMetric("fs_hz".into()))?)?;
        let seq = self
            .seq
            .ok_or_else(|| DecodeError::BadMetric("block_seq".into()))?;
        let t0_ns = match (self.t0_ns, ts_ns) {
            (Some(t0), _) => t0,
            (None, Some(sent)) => BlockClock::t0_ns(clock, seq, len, fs_hz, sent),
            (None, None) => return Err(DecodeError::BadMetric("t0_ns".into())),
        };
        scale_finite(&mut self.axes, self.scale)?;
        Ok(Decoded::Accel(AccelBlock {
            sensor: device.chars().take(128).collect(),
            seq,
            t0_ns,
            fs_hz,
            axes: self.axes,
        }))
    }
}

/// Builds a Sparkplug B DDATA payload for a block, in rotortwin's metric
/// convention (for `synth`, tests and the fuzz corpus).
pub fn encode_block(block: &AccelBlock, timestamp_ms: u64, use_float: bool) -> Vec<u8> {
    let mut metrics = Vec::new();
    for (i, axis) in block.axes.iter().enumerate() {
        if let Some(v) = axis {
            let (dt, bytes) = if use_float {
                (
                    datatype::FLOAT_ARRAY,
                    v.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect(),
                )
            } else {
                (
                    datatype::DOUBLE_ARRAY,
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            };
            metrics.push(Metric {
                name: Some(format!("accel/{}", ['x', 'y', 'z'][i])),
                datatype: Some(dt),
                value: Some(metric::Value::BytesValue(bytes)),
                ..Default::default()
            });
        }
    }
    metrics.push(Metric {
        name: Some("fs_hz".into()),
        datatype: Some(datatype::DOUBLE),
        value: Some(metric::Value::DoubleValue(block.fs_hz)),
        ..Default::default()
    });
    metrics.push(Metric {
        name: Some("block_seq".into()),
        datatype: Some(datatype::UINT64),
        value: Some(metric::Value::LongValue(block.seq)),
        ..Default::default()
    });
    metrics.push(Metric {
        name: Some("t0_ns".into()),
        datatype: Some(datatype::INT64),
        value: Some(metric::Value::LongValue(block.t0_ns as u64)),
        ..Default::default()
    });
    metrics.push(Metric {
        name: Some("unit".into()),
        datatype: Some(datatype::STRING),
        value: Some(metric::Value::StringValue("m/s2".into())),
        ..Default::default()
    });
    Payload {
        timestamp: Some(timestamp_ms),
        metrics,
        seq: Some(block.seq % 256),
        uuid: None,
        body: None,
    }
    .encode_to_vec()
}

#[cfg(test)]
mod tests;
