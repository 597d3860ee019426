//! Sensor data on the wire and on disk: payload decoders behind one trait
//! (JSON v1, Sparkplug B), the MQTT source, and MCAP recording and replay.
//! The decoders are pure (bytes in, typed blocks or typed errors out); MQTT
//! and MCAP feed the same decoders.

pub mod mqtt;
pub mod recording;
pub mod recording_config;

pub use recording::{
    ChannelKind, RecordedMessage, Recorder, RecorderOptions, ReplayOptions, SessionHeader, SessionReader,
};
pub use rotortwin_codec::SparkplugB;
pub use rotortwin_codec::{decode, sparkplug};
pub use rotortwin_codec::{AccelBlock, DecodeError, DecodeLimits, Decoded, Decoder, JsonV1, SpeedSample};
