//! rotortwin's own JSON payloads (docs/ingest.md, configs/schemas/):
//! - acceleration block v1: `{"sensor", "seq", "t0_ns", "fs_hz", "unit": "m/s2" | "g", "x"?, "y"?, "z"?}`;
//! - speed v1: `{"t_ns", "speed_rpm"}`.
//!
//! Every failure is a [`DecodeError`] with a bounded `reason()` label for
//! metrics; nothing here panics on any input (fuzzing targets come with the
//! daemon).

use serde::Deserialize;
use thiserror::Error;

/// Standard gravity, for payloads in g [m/s^2].
pub const G0: f64 = 9.806_65;

/// A decoded block of accelerations in m/s^2.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelBlock {
    pub sensor: String,
    pub seq: u64,
    /// UTC time of the first sample [ns].
    pub t0_ns: i64,
    pub fs_hz: f64,
    /// Per axis (x, y, z); None when the axis is absent.
    pub axes: [Option<Vec<f64>>; 3],
}

impl AccelBlock {
    pub fn len(&self) -> usize {
        self.axes.iter().flatten().map(Vec::len).next().unwrap_or(0)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// When the block's last sample ends [ns] (saturating: a timestamp near
    /// the end of the clock's range cannot overflow).
    pub fn end_ns(&self) -> i64 {
        self.t0_ns
            .saturating_add((self.len() as f64 * 1e9 / self.fs_hz).round() as i64)
    }
}

/// A speed reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedSample {
    pub t_ns: i64,
    pub speed_rpm: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Accel(AccelBlock),
    Speed(SpeedSample),
    /// A valid message that carries no samples (a Sparkplug birth or death
    /// certificate); counted, not an error.
    Control(Control),
}

/// What a control message was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// An edge node's birth (NBIRTH): its devices are unknown until theirs.
    NodeBirth,
    /// An edge node's death (NDEATH): all its devices are offline.
    NodeDeath,
    /// A device's birth (DBIRTH): it is online, its aliases declared.
    DeviceBirth,
    /// A device's death (DDEATH): it is offline.
    DeviceDeath,
    /// Anything else that carries no samples (NDATA, commands).
    Other,
}

/// Bounds on what a payload may carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeLimits {
    pub max_payload_bytes: usize,
    pub max_samples_per_axis: usize,
}

impl Default for DecodeLimits {
    fn default() -> Self {
        DecodeLimits {
            max_payload_bytes: 4 << 20,
            max_samples_per_axis: 65_536,
        }
    }
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum DecodeError {
    #[error("payload of {0} bytes exceeds the {1}-byte limit")]
    PayloadTooLarge(usize, usize),
    #[error("not valid JSON: {0}")]
    Malformed(String),
    #[error("JSON does not match the schema: {0}")]
    Schema(String),
    #[error("sample rate {0} Hz is not a positive finite number")]
    BadSampleRate(f64),
    #[error("unknown unit `{0}`; use \"m/s2\" or \"g\"")]
    UnknownUnit(String),
    #[error("the block carries no axis (x, y or z)")]
    NoAxes,
    #[error("axes have unequal lengths: {0:?}")]
    UnequalAxes([usize; 3]),
    #[error("axis has {0} samples, over the limit of {1}")]
    TooManySamples(usize, usize),
    #[error("sample {index} of axis {axis} is not finite")]
    NonFinite { axis: char, index: usize },
    #[error("speed {0} r/min is not a finite number >= 0")]
    BadSpeed(f64),
    #[error("not a valid Sparkplug B protobuf payload: {0}")]
    Protobuf(String),
    #[error("topic `{0}` is not a Sparkplug B device topic spBv1.0/<group>/<type>/<edge>/<device>")]
    BadTopic(String),
    #[error("metric `{0}` has the wrong data type or value; see docs/ingest.md")]
    BadMetric(String),
    #[error(
        "metric alias {0} was not declared by the device's birth certificate (DBIRTH); a rebirth is needed"
    )]
    UnknownAlias(u64),
    #[error("metric `{0}` carries no datatype and no birth certificate (DBIRTH) declared one; a rebirth is needed")]
    NoBirth(String),
}

impl DecodeError {
    /// Bounded label for the `reason` of the decode-error metric.
    pub fn reason(&self) -> &'static str {
        match self {
            DecodeError::PayloadTooLarge(..) => "too_large",
            DecodeError::Malformed(_) => "malformed",
            DecodeError::Schema(_) => "schema",
            DecodeError::BadSampleRate(_) => "bad_sample_rate",
            DecodeError::UnknownUnit(_) => "unknown_unit",
            DecodeError::NoAxes => "no_axes",
            DecodeError::UnequalAxes(_) => "unequal_axes",
            DecodeError::TooManySamples(..) => "too_many_samples",
            DecodeError::NonFinite { .. } => "non_finite",
            DecodeError::BadSpeed(_) => "bad_speed",
            DecodeError::Protobuf(_) => "protobuf",
            DecodeError::BadTopic(_) => "bad_topic",
            DecodeError::BadMetric(_) => "bad_metric",
            DecodeError::UnknownAlias(_) => "unknown_alias",
            DecodeError::NoBirth(_) => "no_birth",
        }
    }

    /// Whether the sender's birth certificate is what is missing (a
    /// Sparkplug host then asks the edge node for a rebirth).
    pub fn needs_rebirth(&self) -> bool {
        matches!(self, DecodeError::UnknownAlias(_) | DecodeError::NoBirth(_))
    }
}

/// Checks every sample is finite and scales the axes to m/s^2 (shared by the
/// decoders).
pub(crate) fn scale_finite(axes: &mut [Option<Vec<f64>>; 3], scale: f64) -> Result<(), DecodeError> {
    for (ai, axis) in axes.iter_mut().enumerate() {
        if let Some(v) = axis {
            for (index, s) in v.iter_mut().enumerate() {
                if !s.is_finite() {
                    return Err(DecodeError::NonFinite {
                        axis: ['x', 'y', 'z'][ai],
                        index,
                    });
                }
                *s *= scale;
            }
        }
    }
    Ok(())
}

/// The sample rates a block may claim [Hz]. Outside them a block's duration
/// in nanoseconds is not representable (below) or no accelerometer samples
/// that fast (above).
pub const SAMPLE_RATE_RANGE_HZ: (f64, f64) = (1.0, 1.0e6);
/// The largest shaft speed a reading may claim [r/min] (a pellet mill turns
/// at a few hundred; above this the line frequencies lose meaning).
pub const MAX_SPEED_RPM: f64 = 1.0e5;

/// The scale to m/s^2 of a block's unit (shared by the decoders).
pub(crate) fn unit_scale(unit: &str) -> Result<f64, DecodeError> {
    match unit {
        "m/s2" => Ok(1.0),
        "g" => Ok(G0),
        other => Err(DecodeError::UnknownUnit(other.chars().take(32).collect())),
    }
}

/// A speed reading's value, checked (shared by the decoders).
pub(crate) fn check_speed(rpm: f64) -> Result<f64, DecodeError> {
    if rpm.is_finite() && (0.0..=MAX_SPEED_RPM).contains(&rpm) {
        Ok(rpm)
    } else {
        Err(DecodeError::BadSpeed(rpm))
    }
}

/// A block's sample rate, checked (shared by the decoders).
pub(crate) fn check_sample_rate(fs_hz: f64) -> Result<f64, DecodeError> {
    let (lo, hi) = SAMPLE_RATE_RANGE_HZ;
    if fs_hz.is_finite() && (lo..=hi).contains(&fs_hz) {
        Ok(fs_hz)
    } else {
        Err(DecodeError::BadSampleRate(fs_hz))
    }
}

/// A block's axes: at least one, all of one length, at most `max` samples
/// (shared by the decoders).
/// Checks the axes and returns their common length.
pub(crate) fn check_axes(axes: &[Option<Vec<f64>>; 3], max: usize) -> Result<usize, DecodeError> {
    let lens = [0, 1, 2].map(|i| axes[i].as_ref().map(Vec::len).unwrap_or(0));
    let Some(first) = (0..3).find(|&i| axes[i].is_some()) else {
        return Err(DecodeError::NoAxes);
    };
    let n = lens[first];
    if (0..3).any(|i| axes[i].is_some() && lens[i] != n) {
        return Err(DecodeError::UnequalAxes(lens));
    }
    if n > max {
        return Err(DecodeError::TooManySamples(n, max));
    }
    Ok(n)
}

/// One payload format. A real gateway's format is one more implementation.
///
/// `topic` is where the payload arrived (MQTT topic or MCAP channel topic);
/// formats that carry the sensor id in the topic (Sparkplug B) read it there.
/// A decoder may keep state between payloads (Sparkplug B metric aliases
/// declared in a birth certificate), so `decode` takes `&mut self`.
pub trait Decoder {
    fn decode(&mut self, topic: &str, payload: &[u8]) -> Result<Decoded, DecodeError>;
}

/// rotortwin's JSON v1 formats; tells block from speed by its keys.
#[derive(Debug, Clone, Copy, Default)]
pub struct JsonV1 {
    pub limits: DecodeLimits,
}

/// Either JSON v1 message, parsed straight into its fields: no
/// `serde_json::Value` tree in between (that cost about 16 bytes of memory
/// a byte of payload; a sample is now the 8 bytes of its f64). Which one it
/// is, and what each lacks, is told after the parse.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MessageV1 {
    sensor: Option<String>,
    seq: Option<u64>,
    t0_ns: Option<i64>,
    fs_hz: Option<f64>,
    unit: Option<String>,
    x: Option<Vec<f64>>,
    y: Option<Vec<f64>>,
    z: Option<Vec<f64>>,
    t_ns: Option<i64>,
    speed_rpm: Option<f64>,
}

fn missing(field: &str) -> DecodeError {
    DecodeError::Schema(format!("missing field `{field}`"))
}

impl MessageV1 {
    fn speed(self) -> Result<Decoded, DecodeError> {
        let block_keys = [
            self.sensor.is_some(),
            self.seq.is_some(),
            self.t0_ns.is_some(),
            self.fs_hz.is_some(),
            self.unit.is_some(),
            self.x.is_some() || self.y.is_some() || self.z.is_some(),
        ];
        if block_keys.iter().any(|&k| k) {
            return Err(DecodeError::Schema(
                "a speed reading (`speed_rpm`) with a block's fields".into(),
            ));
        }
        Ok(Decoded::Speed(SpeedSample {
            t_ns: self.t_ns.ok_or_else(|| missing("t_ns"))?,
            speed_rpm: check_speed(self.speed_rpm.unwrap_or(f64::NAN))?,
        }))
    }

    fn block(self, limits: &DecodeLimits) -> Result<Decoded, DecodeError> {
        if self.t_ns.is_some() {
            return Err(DecodeError::Schema(
                "unknown field `t_ns` in a block (a speed reading needs `speed_rpm`)".into(),
            ));
        }
        let sensor = self.sensor.ok_or_else(|| missing("sensor"))?;
        let seq = self.seq.ok_or_else(|| missing("seq"))?;
        let t0_ns = self.t0_ns.ok_or_else(|| missing("t0_ns"))?;
        let fs_hz = self.fs_hz.ok_or_else(|| missing("fs_hz"))?;
        let unit = self.unit.ok_or_else(|| missing("unit"))?;
        check_sample_rate(fs_hz)?;
        let scale = unit_scale(&unit)?;
        let mut axes = [self.x, self.y, self.z];
        check_axes(&axes, limits.max_samples_per_axis)?;
        scale_finite(&mut axes, scale)?;
        Ok(Decoded::Accel(AccelBlock {
            sensor,
            seq,
            t0_ns,
            fs_hz,
            axes,
        }))
    }
}

impl Decoder for JsonV1 {
    fn decode(&mut self, _topic: &str, payload: &[u8]) -> Result<Decoded, DecodeError> {
        if payload.len() > self.limits.max_payload_bytes {
            return Err(DecodeError::PayloadTooLarge(
                payload.len(),
                self.limits.max_payload_bytes,
            ));
        }
        let m: MessageV1 = serde_json::from_slice(payload).map_err(|e| match e.classify() {
            // Valid JSON of the wrong shape: a type, an unknown key.
            serde_json::error::Category::Data => DecodeError::Schema(e.to_string()),
            _ => DecodeError::Malformed(e.to_string()),
        })?;
        if m.speed_rpm.is_some() {
            m.speed()
        } else {
            m.block(&self.limits)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dec(s: &str) -> Result<Decoded, DecodeError> {
        JsonV1::default().decode("t", s.as_bytes())
    }

    #[test]
    fn a_good_block_in_g_should_come_out_in_m_per_s2() {
        let d = dec(r#"{"sensor":"A302-0017","seq":1234,"t0_ns":1700000000000000000,"fs_hz":2560.0,"unit":"g","x":[1.0,-0.5],"y":[0.0,2.0]}"#)
            .unwrap();
        let Decoded::Accel(b) = d else {
            panic!("not a block")
        };
        assert_eq!((b.sensor.as_str(), b.seq, b.len()), ("A302-0017", 1234, 2));
        assert_eq!(b.axes[0].as_ref().unwrap(), &vec![G0, -0.5 * G0]);
        assert!(b.axes[2].is_none());
    }

    #[test]
    fn a_speed_reading_should_decode() {
        assert_eq!(
            dec(r#"{"t_ns":5,"speed_rpm":300.0}"#).unwrap(),
            Decoded::Speed(SpeedSample {
                t_ns: 5,
                speed_rpm: 300.0
            })
        );
        assert_eq!(
            dec(r#"{"t_ns":5,"speed_rpm":-3.0}"#).unwrap_err().reason(),
            "bad_speed"
        );
    }

    #[test]
    fn every_kind_of_bad_payload_should_give_its_reason_without_panicking() {
        let base = |extra: &str| format!(r#"{{"sensor":"s","seq":1,"t0_ns":0,"unit":"m/s2",{extra}}}"#);
        let cases: Vec<(String, &str)> = vec![
            ("{not json".into(), "malformed"),
            (
                r#"{"sensor":1,"seq":1,"t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1]}"#.into(),
                "schema",
            ),
            (base(r#""fs_hz":"fast","x":[1]"#), "schema"),
            (base(r#""fs_hz":0.0,"x":[1]"#), "bad_sample_rate"),
            (base(r#""fs_hz":-2560.0,"x":[1]"#), "bad_sample_rate"),
            (base(r#""fs_hz":2560.0,"x":[1,2],"y":[1]"#), "unequal_axes"),
            (base(r#""fs_hz":2560.0"#), "no_axes"),
            (base(r#""fs_hz":2560.0,"x":[1e999]"#), "malformed"),
            (base(r#""fs_hz":2560.0,"x":[1],"extra":3"#), "schema"),
            (
                r#"{"sensor":"s","seq":1,"t0_ns":0,"fs_hz":1.0,"unit":"mm/s","x":[1]}"#.into(),
                "unknown_unit",
            ),
            (
                r#"{"sensor":"s","seq":-1,"t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1]}"#.into(),
                "schema",
            ),
            ("[]".into(), "schema"),
            ("".into(), "malformed"),
            (r#"{"t_ns":5}"#.into(), "schema"),
            (r#"{"speed_rpm":300.0}"#.into(), "schema"),
            (r#"{"t_ns":5,"speed_rpm":300.0,"seq":1}"#.into(), "schema"),
            (base(r#""fs_hz":2560.0,"x":[1],"t_ns":5"#), "schema"),
            (
                r#"{"seq":1,"t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1]}"#.into(),
                "schema",
            ),
            (base(r#""fs_hz":2560.0,"x":[1]} trailing"#), "malformed"),
        ];
        for (payload, reason) in cases {
            let e = dec(&payload).unwrap_err();
            assert_eq!(e.reason(), reason, "{payload}: {e}");
        }
    }

    #[test]
    fn limits_should_bound_payload_and_samples() {
        let mut small = JsonV1 {
            limits: DecodeLimits {
                max_payload_bytes: 1 << 20,
                max_samples_per_axis: 4,
            },
        };
        let p = r#"{"sensor":"s","seq":1,"t0_ns":0,"fs_hz":1.0,"unit":"g","x":[1,2,3,4,5]}"#;
        assert_eq!(
            small.decode("t", p.as_bytes()).unwrap_err().reason(),
            "too_many_samples"
        );
        let mut tiny = JsonV1 {
            limits: DecodeLimits {
                max_payload_bytes: 10,
                max_samples_per_axis: 4,
            },
        };
        assert_eq!(tiny.decode("t", p.as_bytes()).unwrap_err().reason(), "too_large");
    }

    #[test]
    fn arbitrary_bytes_should_never_panic() {
        const ALPHABET: &[u8] = b"{}[]\":,0123456789.eE-+ xyzfs_hzunitgseq";
        let mut st = 1u64;
        for len in 0..300 {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    st = st
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ALPHABET[(st >> 33) as usize % ALPHABET.len()]
                })
                .collect();
            let _ = JsonV1::default().decode("t", &bytes);
        }
    }

    #[test]
    fn a_sample_rate_or_speed_outside_the_physical_range_should_be_refused() {
        for fs in ["1e-300", "0.5", "2e6"] {
            let p = format!(r#"{{"sensor":"s","seq":1,"t0_ns":0,"fs_hz":{fs},"unit":"g","x":[1.0]}}"#);
            assert!(matches!(dec(&p), Err(DecodeError::BadSampleRate(_))), "{fs}");
        }
        assert!(dec(r#"{"sensor":"s","seq":1,"t0_ns":0,"fs_hz":1e6,"unit":"g","x":[1.0]}"#).is_ok());
        assert!(matches!(
            dec(r#"{"t_ns":5,"speed_rpm":1e308}"#),
            Err(DecodeError::BadSpeed(_))
        ));
    }
}
