//! The `[mqtt]` config table (with `[mqtt.tls]`): the broker, session,
//! credentials and backoff of the MQTT source, its checks, and the
//! [`MqttSettings`] it builds once the password and TLS files are read.

use super::{MqttSettings, Protocol, Secret, TlsSettings};
use rotortwin_model::machine::checks::Checks;
use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ProtocolName {
    #[serde(rename = "5")]
    V5,
    #[serde(rename = "3.1.1")]
    V311,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MqttSection {
    pub host: String,
    pub port: u16,
    pub protocol: ProtocolName,
    pub client_id: String,
    pub clean_session: bool,
    pub session_expiry_s: u32,
    pub keep_alive_s: u64,
    pub username: Option<String>,
    pub password: Option<String>,
    pub password_file: Option<String>,
    pub tls: Option<TlsSection>,
    /// Allow a username and password over plain TCP to a broker that is not
    /// on this host (anyone on the network between can read them).
    pub allow_insecure: bool,
    pub reconnect_initial_ms: u64,
    pub reconnect_max_ms: u64,
    pub max_packet_bytes: usize,
    pub topic_prefix: String,
    /// Sparkplug B 3.0 host id: the daemon then publishes its STATE
    /// (`spBv1.0/STATE/<id>`, retained) online on each connection, with an
    /// offline one as its will, so edge nodes that name it as their primary
    /// host know whether it is there.
    pub sparkplug_host_id: Option<String>,
}

impl Default for MqttSection {
    fn default() -> Self {
        MqttSection {
            host: "127.0.0.1".into(),
            port: 1883,
            protocol: ProtocolName::V5,
            client_id: "rotortwin".into(),
            clean_session: false,
            session_expiry_s: 3600,
            keep_alive_s: 30,
            username: None,
            password: None,
            password_file: None,
            tls: None,
            allow_insecure: false,
            reconnect_initial_ms: 250,
            reconnect_max_ms: 30_000,
            max_packet_bytes: 4 << 20,
            topic_prefix: "rotortwin".into(),
            sparkplug_host_id: None,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSection {
    pub ca_file: String,
    #[serde(default)]
    pub client_cert_file: Option<String>,
    #[serde(default)]
    pub client_key_file: Option<String>,
}

/// The config text with its secrets (`mqtt.password`) replaced by
/// `"<redacted>"`, for anything recorded or logged. The rest of the text,
/// comments and layout included, is kept as written.
pub fn redacted(text: &str) -> String {
    const MARK: &str = "<redacted>";
    match text.parse::<toml_edit::DocumentMut>() {
        Ok(mut doc) => {
            if let Some(m) = doc.get_mut("mqtt").and_then(|t| t.as_table_like_mut()) {
                if let Some(p) = m.get_mut("password") {
                    *p = toml_edit::value(MARK);
                }
            }
            doc.to_string()
        }
        // Not TOML (a config is parsed before it is recorded, so this is a
        // fallback only): every line that sets a password goes.
        Err(_) => text
            .lines()
            .map(|l| {
                if l.contains("password") && !l.contains("password_file") {
                    format!("# a line with a password: {MARK}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n"),
    }
}

/// A host name or address on this host: `localhost` or a loopback address.
fn is_loopback(host: &str) -> bool {
    let h = host.trim_start_matches('[').trim_end_matches(']');
    h.eq_ignore_ascii_case("localhost") || h.parse::<std::net::IpAddr>().is_ok_and(|a| a.is_loopback())
}

/// A topic one can subscribe or publish to: 1 to 1024 bytes, no wildcards.
pub fn valid_topic(s: &str) -> bool {
    !s.is_empty() && s.len() <= 1024 && !s.contains(['+', '#', '\0'])
}

/// Reads the file at `path` (as written in the config) for `key`; None when
/// it cannot be read (the reader reports it).
pub type ReadFile<'a> = dyn FnMut(&str, &str) -> Option<Vec<u8>> + 'a;

impl MqttSection {
    /// Checks the table apart from `[mqtt.tls]` (see [`TlsSection::validate`]);
    /// keys are relative to `issues`' prefix.
    pub fn validate(&self, issues: &mut Checks) {
        if self.host.is_empty() {
            issues.push("host", "empty host", "give the broker's host name or address");
        }
        if self.port == 0 {
            issues.push("port", "port 0", "use 1883 (plain) or 8883 (TLS)");
        }
        if self.client_id.is_empty() || self.client_id.len() > 64 {
            issues.push(
                "client_id",
                "client id must be 1 to 64 characters",
                "use a fixed id per daemon, such as `rotortwin-line1`",
            );
        }
        if self.reconnect_initial_ms == 0 || self.reconnect_max_ms < self.reconnect_initial_ms {
            issues.push(
                "reconnect_max_ms",
                format!(
                    "backoff {}..{} ms is not a positive increasing range",
                    self.reconnect_initial_ms, self.reconnect_max_ms
                ),
                "e.g. reconnect_initial_ms = 250, reconnect_max_ms = 30000",
            );
        }
        if self.max_packet_bytes < 1024 {
            issues.push("max_packet_bytes", "below 1024 bytes", "use e.g. 4194304");
        }
        if !valid_topic(&self.topic_prefix) {
            issues.push(
                "topic_prefix",
                "not a valid topic prefix",
                "use plain levels without + or #, e.g. `rotortwin`",
            );
        }
        if let Some(id) = &self.sparkplug_host_id {
            if id.is_empty() || id.len() > 64 || id.contains(['/', '+', '#']) {
                issues.push(
                    "sparkplug_host_id",
                    format!("`{id}` is not a Sparkplug host id"),
                    "use 1 to 64 characters without /, + or #, e.g. `rotortwin-line1`",
                );
            }
        }
        if self.password.is_some() && self.password_file.is_some() {
            issues.push(
                "password_file",
                "both `password` and `password_file` are set",
                "keep one; `password_file` keeps the secret out of the config",
            );
        }
        let credentials = self.username.is_some() || self.password.is_some() || self.password_file.is_some();
        if credentials && self.tls.is_none() && !is_loopback(&self.host) && !self.allow_insecure {
            issues.push(
                "allow_insecure",
                format!(
                    "a username and password would go in plain text to `{}`, which is not this host",
                    self.host
                ),
                "add [mqtt.tls] with the broker's CA (ca_file) and port 8883, or set allow_insecure = true if the network between is trusted",
            );
        }
        if (self.password.is_some() || self.password_file.is_some()) && self.username.is_none() {
            issues.push(
                "username",
                "a password without a username",
                "add `username = ...`",
            );
        }
    }

    /// The source's settings; the password file and the TLS files are read
    /// through `read` (keys `mqtt.password_file`, `mqtt.tls.*`).
    pub fn settings(&self, read: &mut ReadFile) -> MqttSettings {
        let password = match (&self.password, &self.password_file) {
            (Some(p), _) => Some(p.clone()),
            (None, Some(pf)) => read("mqtt.password_file", pf).map(|b| {
                String::from_utf8_lossy(&b)
                    .trim_end_matches(['\n', '\r'])
                    .to_string()
            }),
            _ => None,
        }
        .map(Secret);
        let tls = self.tls.as_ref().and_then(|t| t.settings(read));
        MqttSettings {
            host: self.host.clone(),
            port: self.port,
            protocol: match self.protocol {
                ProtocolName::V5 => Protocol::V5,
                ProtocolName::V311 => Protocol::V311,
            },
            client_id: self.client_id.clone(),
            clean_session: self.clean_session,
            session_expiry_s: self.session_expiry_s,
            keep_alive_s: self.keep_alive_s,
            username: self.username.clone(),
            password,
            tls,
            reconnect_initial_ms: self.reconnect_initial_ms,
            reconnect_max_ms: self.reconnect_max_ms,
            max_packet_bytes: self.max_packet_bytes,
            queue_bytes: 0,
            receive_maximum: 0,
            sparkplug_host_id: self.sparkplug_host_id.clone(),
        }
    }
}

impl TlsSection {
    /// A client certificate needs both its files; keys are relative to
    /// `issues`' prefix.
    pub fn validate(&self, issues: &mut Checks) {
        if self.client_cert_file.is_some() != self.client_key_file.is_some() {
            issues.push(
                "client_key_file",
                "a client certificate needs both a cert and a key",
                "set both client_cert_file and client_key_file, or neither",
            );
        }
    }

    /// The TLS settings with the CA and client files read through `read`;
    /// None when the CA cannot be read.
    fn settings(&self, read: &mut ReadFile) -> Option<TlsSettings> {
        let ca = read("mqtt.tls.ca_file", &self.ca_file);
        let client = match (&self.client_cert_file, &self.client_key_file) {
            (Some(c), Some(k)) => Some((
                read("mqtt.tls.client_cert_file", c),
                read("mqtt.tls.client_key_file", k),
            )),
            _ => None,
        };
        let client_auth = match client {
            Some((Some(c), Some(k))) => Some((c, k)),
            _ => None,
        };
        ca.map(|ca_pem| TlsSettings { ca_pem, client_auth })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_config_should_keep_everything_but_the_password() {
        let text = "# line 1\n[mqtt]\nhost = \"broker\" # the broker\nusername = \"u\"\npassword = \"hunter2\"\n\n[daemon]\nstate_dir = \"s\"\n";
        let r = redacted(text);
        assert!(!r.contains("hunter2"), "{r}");
        assert!(r.contains("password = \"<redacted>\""), "{r}");
        for kept in [
            "# line 1",
            "host = \"broker\" # the broker",
            "username = \"u\"",
            "state_dir = \"s\"",
        ] {
            assert!(r.contains(kept), "{kept} in {r}");
        }
        // Inline and dotted forms, and a password file (not a secret) kept.
        for text in [
            "mqtt = { username = \"u\", password = \"hunter2\" }\n",
            "mqtt.username = \"u\"\nmqtt.password = \"hunter2\"\n",
        ] {
            let r = redacted(text);
            assert!(!r.contains("hunter2") && r.contains("<redacted>"), "{r}");
        }
        let r = redacted("[mqtt]\npassword_file = \"/etc/rotortwin/pw\"\n");
        assert!(r.contains("/etc/rotortwin/pw"), "{r}");
        // Not TOML: the line goes whole.
        let r = redacted("[mqtt\npassword = \"hunter2\"\n");
        assert!(!r.contains("hunter2"), "{r}");
    }

    fn issues(sec: &MqttSection) -> Vec<String> {
        let mut v = Vec::new();
        sec.validate(&mut Checks::new("mqtt", &mut v));
        v.into_iter().map(|i| i.key).collect()
    }

    #[test]
    fn credentials_over_plain_tcp_to_another_host_should_be_refused_unless_allowed() {
        let remote = MqttSection {
            host: "broker.plant.local".into(),
            username: Some("u".into()),
            password_file: Some("pw".into()),
            ..Default::default()
        };
        assert_eq!(issues(&remote), ["mqtt.allow_insecure"]);
        let allowed = MqttSection {
            allow_insecure: true,
            ..remote.clone()
        };
        assert!(issues(&allowed).is_empty());
        let tls = MqttSection {
            tls: Some(TlsSection {
                ca_file: "ca.pem".into(),
                client_cert_file: None,
                client_key_file: None,
            }),
            ..remote.clone()
        };
        assert!(issues(&tls).is_empty());
        for host in ["127.0.0.1", "localhost", "::1", "[::1]", "127.0.1.1"] {
            let local = MqttSection {
                host: host.into(),
                ..remote.clone()
            };
            assert!(issues(&local).is_empty(), "{host}");
        }
        // No credentials: nothing to leak.
        let anonymous = MqttSection {
            host: "broker.plant.local".into(),
            ..Default::default()
        };
        assert!(issues(&anonymous).is_empty());
    }

    #[test]
    fn the_settings_debug_form_should_not_show_the_password() {
        let sec = MqttSection {
            username: Some("u".into()),
            password: Some("hunter2".into()),
            ..Default::default()
        };
        let s = sec.settings(&mut |_, _| None);
        assert_eq!(s.password.as_ref().map(|p| p.0.as_str()), Some("hunter2"));
        let shown = format!("{s:?}");
        assert!(
            !shown.contains("hunter2") && shown.contains("<redacted>"),
            "{shown}"
        );
    }
}
