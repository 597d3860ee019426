//! Sensor data on the wire: payload decoders behind one trait. Pure code:
//! bytes in, typed blocks or typed errors out (no network, no clock).
//! The MQTT and MCAP sources (issue 4) will feed the same decoders.

pub mod decode;

pub use decode::{AccelBlock, DecodeError, DecodeLimits, Decoded, Decoder, JsonV1, SpeedSample};
