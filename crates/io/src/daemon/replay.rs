//! Replay of a recording through the same core as live data, synchronously
//! and deterministically: each message's receive time is its log time.

use super::config::Settings;
use super::core::{Action, Core, Incoming, Input, WindowReport};
use super::events::ReplayStopped;
use crate::ingest::{ReplayOptions, SessionHeader, SessionReader};
use std::path::Path;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Default)]
pub struct ReplaySettings {
    pub session: ReplayOptions,
    /// None: as fast as possible; Some(k): k times the recorded pace.
    pub pace: Option<f64>,
}

/// The result of a replay.
pub struct Replay {
    pub core: Core,
    pub header: SessionHeader,
    pub messages: u64,
    pub windows: u64,
    /// A corrupt or truncated file: what was read before it still counts.
    pub error: Option<String>,
    pub wall: Duration,
    /// The recorded time the messages span (first to last log time) [s].
    pub session_s: f64,
}

/// Replays `path` through `core`; `on_action` sees every action the core
/// returns, as it is made (a replay publishes and persists nothing).
pub fn replay_with(
    mut core: Core,
    path: &Path,
    opts: &ReplaySettings,
    mut on_action: impl FnMut(&Action, &Core),
) -> Result<Replay, crate::ingest::recording::SessionError> {
    let mut reader = SessionReader::open(path, opts.session.clone())?;
    // The recording holds only the commands the live run took.
    core.trust_recorded_commands();
    let started = Instant::now();
    let mut first_log: Option<u64> = None;
    let mut span: Option<(u64, u64)> = None;
    let (mut messages, mut windows) = (0u64, 0u64);
    let mut error = None;
    while let Some(m) = reader.next_message() {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                core.emit(ReplayStopped {
                    reason: e.reason(),
                    error: &e,
                });
                error = Some(e.to_string());
                break;
            }
        };
        if let Some(k) = opts.pace.filter(|k| *k > 0.0) {
            let first = *first_log.get_or_insert(m.log_time_ns);
            let due = Duration::from_secs_f64(m.log_time_ns.saturating_sub(first) as f64 * 1e-9 / k);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if m.topic == super::core::COMMAND_REFUSED_TOPIC {
            // The live run refused a command here and did nothing with it.
            continue;
        }
        if m.topic == super::core::CLOCK_STEP_TOPIC {
            // The live run's clock stepped here: so does the replay's.
            let step = serde_json::from_slice::<serde_json::Value>(&m.payload)
                .ok()
                .and_then(|v| v["delta_ns"].as_i64());
            if let Some(delta_ns) = step {
                let t = i64::try_from(m.log_time_ns).unwrap_or(i64::MAX);
                for a in core.handle(Input::ClockStep { delta_ns }, t) {
                    on_action(&a, &core);
                }
            }
            continue;
        }
        messages += 1;
        span = Some(span.map_or((m.log_time_ns, m.log_time_ns), |(a, b)| {
            (a.min(m.log_time_ns), b.max(m.log_time_ns))
        }));
        // A log time past the clock's range (a damaged record) saturates.
        let t = i64::try_from(m.log_time_ns).unwrap_or(i64::MAX);
        let incoming = Incoming {
            topic: &m.topic,
            payload: &m.payload,
            recv_ns: t,
            retain: false,
        };
        let actions = core.handle(Input::Message(incoming), t);
        let ticks = core.handle(Input::Tick, t);
        for a in actions.into_iter().chain(ticks) {
            if let Action::Window(..) = a {
                windows += 1;
            }
            on_action(&a, &core);
        }
    }
    Ok(Replay {
        core,
        header: std::mem::take(&mut reader.header),
        messages,
        windows,
        error,
        wall: started.elapsed(),
        session_s: span.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
    })
}

/// Replays `path` through a core without twins; `on_window` sees each
/// window report.
pub fn replay(
    s: &Settings,
    path: &Path,
    opts: &ReplaySettings,
    mut on_window: impl FnMut(&WindowReport, &Core),
) -> Result<Replay, crate::ingest::recording::SessionError> {
    replay_with(Core::new(s), path, opts, |a, c| {
        if let Action::Window(r) = a {
            on_window(r, c)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::{ChannelKind, Recorder, RecorderOptions, SessionHeader};
    use std::collections::HashMap;

    #[test]
    fn a_truncated_recording_should_count_its_error_and_keep_the_good_part() {
        let s = crate::daemon::core::tests::settings();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let topic = "bs951/A302-0017/accel";
        let kinds = HashMap::from([(topic.to_string(), ChannelKind::AccelJsonV1)]);
        let opts = RecorderOptions {
            chunk_bytes: 4096,
            ..Default::default()
        };
        let mut r = Recorder::create(&path, opts, SessionHeader::default(), kinds).unwrap();
        for seq in 0..64u64 {
            let x: Vec<String> = (0..256)
                .map(|i| format!("{:.4}", ((seq * 256 + i) as f64 * 0.3).sin()))
                .collect();
            let t0 = seq * 100_000_000;
            let xs = x.join(",");
            let p = format!(
                r#"{{"sensor":"A302-0017","seq":{seq},"t0_ns":{t0},"fs_hz":2560.0,"unit":"m/s2","x":[{xs}],"y":[{xs}]}}"#
            );
            r.write(topic, seq * 100_000_000, p.as_bytes()).unwrap();
        }
        r.finish().unwrap();
        let full = std::fs::read(&path).unwrap();
        std::fs::write(&path, &full[..full.len() * 2 / 3]).unwrap();
        let rep = replay(&s, &path, &ReplaySettings::default(), |_, _| {}).unwrap();
        assert!(rep.error.is_some());
        assert!(rep.messages > 10 && rep.messages < 64, "{}", rep.messages);
        assert!(rep.windows > 0);
        let m = rep.core.metrics();
        let counted = m
            .get("rotortwin_replay_errors_total", &[("reason", "truncated")])
            .unwrap_or(0.0)
            + m.get("rotortwin_replay_errors_total", &[("reason", "corrupt")])
                .unwrap_or(0.0);
        assert_eq!(counted, 1.0);
    }
}
