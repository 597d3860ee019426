//! # rotortwin-codec
//!
//! Sensor data on the wire: payload decoders behind one trait (the BS951-T
//! gateway's JSON v1, Sparkplug B) and the Sparkplug encoder that synthetic
//! sessions use. Pure: bytes in, typed blocks or typed errors out. The MQTT
//! source and MCAP replay (in `rotortwin-io`) feed the same decoders.

pub mod decode;
pub mod format;
pub mod sparkplug;

pub use decode::{AccelBlock, Control, DecodeError, DecodeLimits, Decoded, Decoder, JsonV1, SpeedSample};
pub use format::{decoder, PayloadFormat};
pub use sparkplug::SparkplugB;
