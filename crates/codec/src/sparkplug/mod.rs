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
//! - `t0_ns`: Int64/UInt64, the UTC time of the first sample in ns; when it
//!   is absent the payload timestamp (ms) is used;
//! - `unit`: String `"m/s2"` (default) or `"g"`;
//! - `speed_rpm`: Float or Double, for a speed reading (payload timestamp).
//!
//! A DBIRTH declares metric aliases; DDATA may then name metrics by alias
//! only. Birth and death certificates are [`Decoded::Control`].

use crate::decode::{
    check_axes, check_sample_rate, check_speed, scale_finite, unit_scale, AccelBlock, DecodeError,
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

/// Counts the top-level `metrics` records (field 2) of a Payload without
/// decoding them (the protobuf wire format: a varint key, then a varint,
/// 8 bytes, a length-prefixed run or 4 bytes). None when the bytes are not
/// a well-formed sequence of fields; the decoder then reports why.
fn count_metrics(mut b: &[u8]) -> Option<usize> {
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
    let mut n = 0;
    while !b.is_empty() {
        let key = varint(&mut b)?;
        let skip = match key & 7 {
            0 => {
                varint(&mut b)?;
                0
            }
            1 => 8,
            2 => usize::try_from(varint(&mut b)?).ok()?,
            5 => 4,
            _ => return None,
        };
        b = b.get(skip..)?;
        if key >> 3 == 2 {
            n += 1;
        }
    }
    Some(n)
}
const MAX_ALIASES_PER_DEVICE: usize = 256;

/// The Sparkplug B decoder; remembers aliases declared in DBIRTH messages.
#[derive(Debug, Clone, Default)]
pub struct SparkplugB {
    pub limits: DecodeLimits,
    aliases: HashMap<String, HashMap<u64, String>>,
}

impl SparkplugB {
    pub fn new(limits: DecodeLimits) -> Self {
        SparkplugB {
            limits,
            aliases: HashMap::new(),
        }
    }
}

/// The parts of a Sparkplug topic: (message type, edge node, device).
fn parse_topic(topic: &str) -> Option<(&str, &str, Option<&str>)> {
    let mut it = topic.split('/');
    let (ns, _group, ty, edge) = (it.next()?, it.next()?, it.next()?, it.next()?);
    let device = it.next();
    if ns != "spBv1.0" || it.next().is_some() || edge.is_empty() {
        return None;
    }
    Some((ty, edge, device))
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
fn as_array(m: &Metric, name: &str, max: usize) -> Result<Vec<f64>, DecodeError> {
    let Some(metric::Value::BytesValue(b)) = &m.value else {
        return Err(DecodeError::BadMetric(name.into()));
    };
    let width = match m.datatype {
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
        let Some((ty, edge, device)) = parse_topic(topic) else {
            return Err(bad_topic());
        };
        if let Some(n) = count_metrics(payload).filter(|&n| n > MAX_METRICS) {
            return Err(DecodeError::Protobuf(format!(
                "{n} metrics in one payload (at most {MAX_METRICS})"
            )));
        }
        let p = Payload::decode(payload).map_err(|e| DecodeError::Protobuf(e.to_string()))?;
        let key = format!("{edge}/{}", device.unwrap_or(""));
        match ty {
            "DBIRTH" | "NBIRTH" => {
                self.birth(key, &p);
                Ok(Decoded::Control)
            }
            "DDATA" => {
                let device = device.ok_or_else(bad_topic)?;
                let metrics =
                    DataMetrics::read(&p, self.aliases.get(&key), self.limits.max_samples_per_axis)?;
                metrics.into_decoded(device, p.timestamp, self.limits.max_samples_per_axis)
            }
            "NDATA" | "NDEATH" | "DDEATH" | "STATE" | "NCMD" | "DCMD" => Ok(Decoded::Control),
            _ => Err(bad_topic()),
        }
    }
}

impl SparkplugB {
    /// A birth certificate: the device's alias table, afresh (bounded in
    /// devices and aliases).
    fn birth(&mut self, key: String, p: &Payload) {
        if self.aliases.len() < MAX_DEVICES || self.aliases.contains_key(&key) {
            let table = self.aliases.entry(key).or_default();
            table.clear();
            for m in &p.metrics {
                if let (Some(a), Some(n)) = (m.alias, &m.name) {
                    if table.len() < MAX_ALIASES_PER_DEVICE {
                        table.insert(a, n.clone());
                    }
                }
            }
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
    /// Reads the metrics it knows, by name or by the birth's alias; other
    /// metrics of the device are not ours.
    fn read(p: &Payload, table: Option<&HashMap<u64, String>>, max: usize) -> Result<Self, DecodeError> {
        let name_of = |m: &Metric| -> Option<String> {
            m.name
                .clone()
                .or_else(|| m.alias.and_then(|a| table.and_then(|t| t.get(&a).cloned())))
        };
        let mut d = DataMetrics {
            axes: [None, None, None],
            fs_hz: None,
            seq: None,
            t0_ns: None,
            scale: 1.0,
            speed: None,
        };
        for m in &p.metrics {
            let Some(name) = name_of(m) else { continue };
            match name.as_str() {
                "accel/x" => d.axes[0] = Some(as_array(m, &name, max)?),
                "accel/y" => d.axes[1] = Some(as_array(m, &name, max)?),
                "accel/z" => d.axes[2] = Some(as_array(m, &name, max)?),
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
    ) -> Result<Decoded, DecodeError> {
        let ts_ns = timestamp_ms.map(|ms| (ms as i64).saturating_mul(1_000_000));
        if let Some(rpm) = self.speed {
            if self.axes.iter().all(Option::is_none) {
                let speed_rpm = check_speed(rpm)?;
                let t_ns = ts_ns.ok_or_else(|| DecodeError::BadMetric("timestamp".into()))?;
                return Ok(Decoded::Speed(SpeedSample { t_ns, speed_rpm }));
            }
        }
        check_axes(&self.axes, max)?;
        let fs_hz = check_sample_rate(self.fs_hz.ok_or_else(|| DecodeError::BadMetric("fs_hz".into()))?)?;
        let seq = self
            .seq
            .ok_or_else(|| DecodeError::BadMetric("block_seq".into()))?;
        let t0_ns = self
            .t0_ns
            .or(ts_ns)
            .ok_or_else(|| DecodeError::BadMetric("t0_ns".into()))?;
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
