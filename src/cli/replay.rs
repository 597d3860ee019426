//! `rotortwin replay --config FILE SESSION.mcap [--json]`: the daemon's
//! pipeline over a recording, as fast as it can (or paced).

use super::CliError;
use crate::daemon::replay::{replay_with, ReplaySettings};
use crate::daemon::run::WindowSink;
use crate::daemon::summary::{AlarmLog, ReplaySummary};
use crate::daemon::{Action, Core};
use crate::ingest::ReplayOptions;
use crate::twin::AlarmEvent;
use clap::Args;
use std::path::PathBuf;

/// Replay a recorded session through the same decode and analysis path as
/// live data and print a summary.
///
/// Exit codes: 0 the whole session was read; 4 nothing could be read (not
/// MCAP, or no message of the topics and times asked); 5 the session is
/// damaged after good data (a truncated file: the summary covers what was
/// read); 2 a bad config or argument; 1 any other error.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The daemon config (its [mqtt] table is not needed).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The MCAP session to replay.
    #[arg(value_name = "SESSION.mcap")]
    pub session: PathBuf,
    /// End with one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// Replay at this multiple of the recorded pace (default: as fast as possible).
    #[arg(long, value_name = "K")]
    pub pace: Option<f64>,
    /// Only these topics (repeatable).
    #[arg(long = "topic", value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// Only messages logged at or after this UTC time [ns].
    #[arg(long, value_name = "NS")]
    pub start_ns: Option<u64>,
    /// Only messages logged before this UTC time [ns].
    #[arg(long, value_name = "NS")]
    pub end_ns: Option<u64>,
    /// Write each window's report as a JSON line to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    pub windows_out: Option<PathBuf>,
    /// Write each twin step (conformance checks, estimates, prediction,
    /// events, and the window's speed and features) as a JSON line.
    #[arg(long, value_name = "FILE.jsonl")]
    pub twin_out: Option<PathBuf>,
    /// Leave the twin out (windows and indicators only).
    #[arg(long)]
    pub no_twin: bool,
    /// Commission every asset's twin on this healthy baseline first (in
    /// memory; nothing is written), as `rotortwin commission` would.
    #[arg(long, value_name = "BASELINE.mcap")]
    pub commission_from: Option<PathBuf>,
    #[command(flatten)]
    pub state: super::commission::StateArgs,
}

pub fn run(a: &ReplayArgs) -> Result<(), CliError> {
    if let Some(k) = a.pace {
        if !(k.is_finite() && k > 0.0) {
            return Err(CliError::Argument {
                arg: "--pace",
                message: format!("{k} is not a positive factor"),
            });
        }
    }
    let mut s = crate::daemon::load(&a.config)?;
    if let Some(baseline) = &a.commission_from {
        commission_all(&mut s, baseline, a.state.check()?)?;
    }
    let opts = ReplaySettings {
        session: ReplayOptions {
            topics: (!a.topics.is_empty()).then(|| a.topics.clone()),
            start_ns: a.start_ns,
            end_ns: a.end_ns,
            ..Default::default()
        },
        pace: a.pace,
    };
    let mut sink = a.windows_out.as_deref().map(WindowSink::create).transpose()?;
    let mut twin_sink = a.twin_out.as_deref().map(WindowSink::create).transpose()?;
    let core = if a.no_twin {
        Core::with_twins(&s, s.assets.iter().map(|_| None).collect())
    } else {
        crate::daemon::twin::core_with_twins(&s, &super::Bar::new("model runs"))?
    };
    let mut alarms = AlarmLog::default();
    let mut on_events = |ev: &[AlarmEvent]| {
        for e in ev {
            println!("{}", serde_json::to_string(e).expect("events serialise"));
            alarms.push(e);
        }
    };
    let r = replay_with(core, &a.session, &opts, |o, _| match o {
        Action::Window(w) => {
            if let Some(sink) = &mut sink {
                if let Err(e) = sink.write(w) {
                    tracing::error!(error = %e, "cannot write the window report");
                }
            }
        }
        Action::AlarmTransition { event, .. } => on_events(std::slice::from_ref(event)),
        Action::Twin(step) => {
            if let Some(sink) = &mut twin_sink {
                write_twin_step(sink, step);
            }
        }
        Action::Publish { .. }
        | Action::PersistState(_)
        | Action::Sparkplug { .. }
        | Action::EventEchoed { .. }
        | Action::HostStateOffline => {}
    })?;
    for (sink, path) in [(&mut twin_sink, &a.twin_out), (&mut sink, &a.windows_out)] {
        if let Some(sink) = sink {
            sink.flush().map_err(|source| CliError::Write {
                path: path.clone().unwrap_or_default(),
                source,
            })?;
        }
    }
    if r.messages == 0 {
        return Err(CliError::Unreadable {
            path: a.session.clone(),
            reason: r.error.clone().unwrap_or_else(|| "no message".into()),
        });
    }
    let summary = ReplaySummary::new(&a.session, &r, s.assets.len(), alarms.into_records());
    if a.json {
        println!("{}", serde_json::to_string(&summary).expect("summary serialises"));
    } else {
        print_summary(&summary);
        print_last_windows(&r.core);
    }
    outcome(&a.session, &r)
}

/// What the exit code says of a replay that read `r.messages` (at least
/// one): 0 for a whole session, 5 ([`CliError::Damaged`]) for one damaged
/// after good data.
/// One line of `--twin-out`: the step, with its speed and features.
fn write_twin_step(sink: &mut WindowSink, step: &crate::twin::TwinStep) {
    let m = &step.measured;
    let line = serde_json::json!({"step": step, "speed_rpm": m.speed_rpm,
        "features": m.features.values, "noise": m.features.noise});
    if let Err(e) = sink.write_json(&line) {
        tracing::error!(error = %e, "cannot write the twin step");
    }
}

fn outcome(path: &std::path::Path, r: &crate::daemon::replay::Replay) -> Result<(), CliError> {
    match &r.error {
        None => Ok(()),
        Some(e) => Err(CliError::Damaged {
            path: path.to_path_buf(),
            messages: r.messages,
            reason: e.clone(),
        }),
    }
}

/// Commissions every asset with a twin on `baseline` (in memory).
fn commission_all(
    s: &mut crate::daemon::Settings,
    baseline: &std::path::Path,
    state: (Option<f64>, Option<f64>),
) -> Result<(), CliError> {
    use crate::daemon::commission::commission;
    use crate::daemon::config::Commissioning;
    for ai in 0..s.assets.len() {
        if crate::daemon::twin::spec_for(s, ai).is_none() {
            continue;
        }
        let name = s.assets[ai].name.clone();
        let c = commission(s, &name, baseline, state, &super::Bar::at_most("steps"))?;
        eprintln!(
            "commissioned {name} on {} (id {:.16})",
            baseline.display(),
            c.active.correction.id
        );
        s.assets[ai].commissioning = Commissioning::Active(Box::new(c.active));
    }
    Ok(())
}

fn print_summary(summary: &ReplaySummary) {
    println!("session          {}", summary.session);
    println!("messages         {}", summary.messages);
    println!("windows          {}", summary.windows);
    println!("missing blocks   {}", summary.missing_blocks);
    for (k, v) in &summary.decode_errors {
        println!("decode errors    {k}: {v}");
    }
    println!(
        "wall time        {:.3} s for {:.1} s recorded ({:.0} x real time)",
        summary.wall_s, summary.session_s, summary.realtime_factor
    );
    if let Some(l) = &summary.live_prediction {
        println!(
            "live prediction  {} windows ({} cold starts, {} failed), {:.1} ms a window on average, {:.1} ms at most",
            l.windows,
            l.cold_starts,
            l.failures,
            1e3 * l.compute_s_total / (l.windows.max(1) as f64),
            1e3 * l.compute_s_max
        );
    }
    if let Some(e) = &summary.estimates {
        println!(
            "estimates        clearance {:.1} +- {:.1} um, eccentricity {:.5} +- {:.5} m",
            e.clearance_um.value, e.clearance_um.sigma, e.eccentricity_m.value, e.eccentricity_m.sigma
        );
    }
    if let Some(c) = &summary.commissioning {
        match &c.id {
            Some(id) => println!(
                "commissioning    {} ({:.16})",
                c.file.as_deref().unwrap_or("made for this replay"),
                id
            ),
            None => println!(
                "commissioning    none: the twin ran uncommissioned ({} reference, docs/twin.md)",
                c.reference
            ),
        }
        if let Some(u) = &c.unusable {
            println!("                 not used: {u}");
        }
    }
    if let Some(p) = summary.conformance_pass_ratio {
        println!(
            "conformance      {:.1} % of {} windows within the paper's tolerances",
            p * 100.0,
            summary.twin_windows
        );
    }
    for al in &summary.alarms {
        println!(
            "alarm            {} {} {}: raised {} cleared {}",
            al.asset,
            al.kind.label(),
            al.severity.label(),
            al.raised_ns,
            al.cleared_ns.map(|c| c.to_string()).unwrap_or("-".into())
        );
    }
}

/// Each sensor axis's indicators in its last window.
fn print_last_windows(core: &Core) {
    for h in core.health(0) {
        for sn in h.sensors {
            if let Some(w) = sn.last_window {
                for ax in w.axes {
                    println!(
                        "{} node {} {:<5}  v_rms {:.3} mm/s (zone {:?}), a_rms {:.3} m/s2, 1X {:.4} m/s2",
                        h.asset,
                        sn.node,
                        ax.direction.label(),
                        ax.indicators.velocity_rms_m_per_s * 1e3,
                        ax.indicators.iso_zone,
                        ax.indicators.acceleration_rms_m_per_s2,
                        ax.indicators.one_x.amplitude_m_per_s2
                    );
                }
            }
        }
    }
}
