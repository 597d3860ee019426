//! The `[commands]` table: who may acknowledge and shelve alarms. Each
//! operator has a key; a command is taken only with a valid HMAC under it
//! (`daemon::core::auth`). Without a keys file every command is refused.
//!
//! The keys file (TOML, readable by the daemon only):
//! ```toml
//! [operators]
//! alice = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"
//! ```
//! A key is hex, at least 16 bytes; `openssl rand -hex 32` makes one.

use rotortwin_model::machine::checks::Checks;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandsSection {
    /// The operators' keys (relative to the config file).
    pub keys_file: Option<String>,
    /// How far a command's time may be from its receipt, either way.
    pub max_age_s: f64,
}

impl Default for CommandsSection {
    fn default() -> Self {
        CommandsSection {
            keys_file: None,
            max_age_s: 300.0,
        }
    }
}

impl CommandsSection {
    pub fn validate(&self, c: &mut Checks) {
        c.within(
            "max_age_s",
            self.max_age_s,
            1.0..=86_400.0,
            "use 300 (five minutes)",
        );
    }
}

/// The shortest key taken [bytes].
pub const MIN_KEY_BYTES: usize = 16;

/// Operators' keys by name; `Debug` shows the names only.
#[derive(Clone, Default, PartialEq)]
pub struct OperatorKeys(pub BTreeMap<String, Vec<u8>>);

impl std::fmt::Debug for OperatorKeys {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.0.keys()).finish()
    }
}

/// What the daemon checks commands with.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandSettings {
    pub keys: OperatorKeys,
    pub max_age_s: f64,
}

impl Default for CommandSettings {
    fn default() -> Self {
        CommandSettings {
            keys: OperatorKeys::default(),
            max_age_s: CommandsSection::default().max_age_s,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeysFile {
    operators: BTreeMap<String, String>,
}

/// Parses a keys file; the error says what is wrong and how to fix it.
pub fn parse_keys(text: &str) -> Result<OperatorKeys, (String, String)> {
    let f: KeysFile = toml::from_str(text).map_err(|e| {
        (
            format!("not a keys file: {}", e.message()),
            "write `[operators]` and one `name = \"hex key\"` line per operator".to_string(),
        )
    })?;
    let mut keys = BTreeMap::new();
    for (name, hex_key) in f.operators {
        match hex::decode(hex_key.trim()) {
            Ok(k) if k.len() >= MIN_KEY_BYTES => {
                keys.insert(name, k);
            }
            Ok(k) => {
                return Err((
                    format!(
                        "the key of `{name}` has {} bytes, fewer than {MIN_KEY_BYTES}",
                        k.len()
                    ),
                    "make a new one with `openssl rand -hex 32`".to_string(),
                ))
            }
            Err(e) => {
                return Err((
                    format!("the key of `{name}` is not hex: {e}"),
                    "write the key as hex digits (`openssl rand -hex 32`)".to_string(),
                ))
            }
        }
    }
    Ok(OperatorKeys(keys))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_keys_file_should_give_each_operator_a_key_and_refuse_short_or_non_hex_ones() {
        let k = parse_keys("[operators]\nalice = \"00112233445566778899aabbccddeeff\"\n").unwrap();
        assert_eq!(k.0["alice"].len(), 16);
        assert_eq!(format!("{k:?}"), "[\"alice\"]", "names only, never keys");
        let (msg, _) = parse_keys("[operators]\nbob = \"0011\"\n").unwrap_err();
        assert!(msg.contains("2 bytes"), "{msg}");
        let (msg, _) = parse_keys("[operators]\nbob = \"xyz\"\n").unwrap_err();
        assert!(msg.contains("not hex"), "{msg}");
        assert!(parse_keys("alice = 1").is_err());
    }
}
