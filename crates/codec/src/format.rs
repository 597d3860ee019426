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
    /// The topics a stream on `topic` arrives on: a Sparkplug B device also
    /// publishes a birth certificate (DBIRTH), which declares the metric
    /// aliases and datatypes its data (DDATA) use, and a death certificate
    /// (DDEATH). Its edge node's own births and deaths are the node's
    /// (`sparkplug::host`).
    pub fn topics(self, topic: &str) -> Vec<String> {
        match self {
            PayloadFormat::JsonV1 => vec![topic.to_string()],
            PayloadFormat::SparkplugB => {
                let mut t = vec![topic.to_string()];
                for ty in ["/DBIRTH/", "/DDEATH/"] {
                    let other = topic.replacen("/DDATA/", ty, 1);
                    if other != topic {
                        t.push(other);
                    }
                }
                t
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
