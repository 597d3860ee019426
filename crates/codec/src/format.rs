//! The payload formats a stream can arrive in, as named in the daemon config
//! (`format = "json-v1"` or `"sparkplug-b"`), and the decoder of each.

use crate::{DecodeLimits, Decoder, JsonV1, SparkplugB};
use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PayloadFormat {
    JsonV1,
    SparkplugB,
}

impl PayloadFormat {
    /// The topics a stream on `topic` arrives on: Sparkplug B devices also
    /// publish a birth certificate (DBIRTH) that declares the metric
    /// aliases their data (DDATA) use.
    pub fn topics(self, topic: &str) -> Vec<String> {
        match self {
            PayloadFormat::JsonV1 => vec![topic.to_string()],
            PayloadFormat::SparkplugB => {
                let birth = topic.replacen("/DDATA/", "/DBIRTH/", 1);
                if birth == topic {
                    vec![topic.to_string()]
                } else {
                    vec![topic.to_string(), birth]
                }
            }
        }
    }
}

/// A fresh decoder for payloads in `format`.
pub fn decoder(format: PayloadFormat, limits: DecodeLimits) -> Box<dyn Decoder + Send> {
    match format {
        PayloadFormat::JsonV1 => Box::new(JsonV1 { limits }),
        PayloadFormat::SparkplugB => Box::new(SparkplugB::new(limits)),
    }
}
