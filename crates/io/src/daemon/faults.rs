//! The daemon's own faults: a panic anywhere ends the process, and faults
//! the fault campaign injects (tests/it/faults.rs, docs/reliability.md).
//!
//! A panic on the analysis thread used to end that thread only: the metrics
//! endpoint and the MQTT client lived on, so the daemon looked up while it
//! analysed nothing, and with no watchdog configured systemd never knew.
//! [`exit_on_panic`] makes any panic, on any thread or task, print its
//! message and end the process with SIGABRT, so `Restart=on-failure`
//! starts it again and every message not yet acknowledged is resent.

use std::time::Duration;

/// Installs the process-wide panic hook: the default report (message and
/// backtrace on stderr), an ERROR log line, then `abort`.
pub fn exit_on_panic() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default(info);
        tracing::error!(panic = %info, "panic: ending the process so that it is restarted");
        std::process::abort();
    }));
}

/// The environment variable that injects faults, for the fault campaign
/// only, separated by commas: `panic-after-messages=N`,
/// `stall-after-messages=N` (the analysis thread sleeps 600 s at the N-th
/// message), `clock-step-after-messages=N:S` (the wall clock the analysis
/// thread reads steps by S seconds, + or -, once N messages are analysed).
pub const INJECT_ENV: &str = "ROTORTWIN_FAULT_INJECT";

/// An injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Inject {
    #[default]
    None,
    PanicAfter(u64),
    StallAfter(u64),
    /// (messages, step in ns).
    ClockStepAfter(u64, i64),
}

impl Inject {
    /// Parses the variable's value; anything else injects nothing.
    pub fn parse(v: Option<&str>) -> Inject {
        let Some((k, n)) = v.and_then(|v| v.split_once('=')) else {
            return Inject::None;
        };
        if k.trim() == "clock-step-after-messages" {
            let step = n
                .split_once(':')
                .and_then(|(n, s)| Some((n.trim().parse::<u64>().ok()?, s.trim().parse::<f64>().ok()?)));
            return match step {
                Some((n, s)) if s.is_finite() && s.abs() < 1e9 => Inject::ClockStepAfter(n, (s * 1e9) as i64),
                _ => Inject::None,
            };
        }
        match (k.trim(), n.trim().parse::<u64>()) {
            ("panic-after-messages", Ok(n)) => Inject::PanicAfter(n),
            ("stall-after-messages", Ok(n)) => Inject::StallAfter(n),
            _ => Inject::None,
        }
    }

    /// The offset of the wall clock once `messages` are analysed.
    fn clock_offset_ns(self, messages: u64) -> i64 {
        match self {
            Inject::ClockStepAfter(n, d) if messages >= n => d,
            _ => 0,
        }
    }

    /// Carried out before the `n`-th message (1-based) is analysed.
    pub fn at_message(self, n: u64) {
        match self {
            Inject::PanicAfter(k) if n == k => panic!("injected panic at message {n} ({INJECT_ENV})"),
            Inject::StallAfter(k) if n == k => std::thread::sleep(Duration::from_secs(600)),
            _ => {}
        }
    }
}

/// Every fault armed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Injected(pub Vec<Inject>);

impl Injected {
    /// Comma-separated faults; those not well formed are left out.
    pub fn parse(v: Option<&str>) -> Injected {
        Injected(
            v.unwrap_or_default()
                .split(',')
                .map(|f| Inject::parse(Some(f)))
                .filter(|i| *i != Inject::None)
                .collect(),
        )
    }

    /// From the environment, with a warning when a fault is armed.
    pub fn from_env() -> Injected {
        let i = Injected::parse(std::env::var(INJECT_ENV).ok().as_deref());
        if !i.0.is_empty() {
            tracing::warn!(faults = ?i.0, "{INJECT_ENV} is set: faults will be injected (tests only)");
        }
        i
    }

    pub fn at_message(&self, n: u64) {
        self.0.iter().for_each(|i| i.at_message(n));
    }

    /// What the injected steps add to the wall clock once `messages` are
    /// analysed.
    pub fn clock_offset_ns(&self, messages: u64) -> i64 {
        self.0.iter().map(|i| i.clock_offset_ns(messages)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_well_formed_fault_should_be_armed() {
        assert_eq!(Inject::parse(None), Inject::None);
        assert_eq!(
            Inject::parse(Some("panic-after-messages=5")),
            Inject::PanicAfter(5)
        );
        assert_eq!(
            Inject::parse(Some(" stall-after-messages = 2 ")),
            Inject::StallAfter(2)
        );
        assert_eq!(Inject::parse(Some("panic-after-messages=x")), Inject::None);
        assert_eq!(Inject::parse(Some("reboot=1")), Inject::None);
        let steps = Injected::parse(Some(
            "clock-step-after-messages=100:+3600,clock-step-after-messages=200:-3600,x=1",
        ));
        assert_eq!(steps.0.len(), 2);
        assert_eq!(
            (
                steps.clock_offset_ns(99),
                steps.clock_offset_ns(100),
                steps.clock_offset_ns(250)
            ),
            (0, 3_600_000_000_000, 0)
        );
    }

    #[test]
    #[should_panic(expected = "injected panic at message 3")]
    fn an_armed_panic_should_fire_at_its_message_only() {
        let i = Inject::PanicAfter(3);
        i.at_message(1);
        i.at_message(2);
        i.at_message(3);
    }
}
