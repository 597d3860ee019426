//! The daemon's own faults: a panic anywhere ends the process, and faults
//! the fault campaign injects (tests/faults.rs, docs/reliability.md).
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

/// The environment variable that injects a fault, for the fault campaign
/// only: `panic-after-messages=N` or `stall-after-messages=N` (the
/// analysis thread sleeps 600 s at the N-th message).
pub const INJECT_ENV: &str = "ROTORTWIN_FAULT_INJECT";

/// An injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Inject {
    #[default]
    None,
    PanicAfter(u64),
    StallAfter(u64),
}

impl Inject {
    /// Parses the variable's value; anything else injects nothing.
    pub fn parse(v: Option<&str>) -> Inject {
        let Some((k, n)) = v.and_then(|v| v.split_once('=')) else {
            return Inject::None;
        };
        match (k.trim(), n.trim().parse::<u64>()) {
            ("panic-after-messages", Ok(n)) => Inject::PanicAfter(n),
            ("stall-after-messages", Ok(n)) => Inject::StallAfter(n),
            _ => Inject::None,
        }
    }

    /// From the environment, with a warning when a fault is armed.
    pub fn from_env() -> Inject {
        let i = Inject::parse(std::env::var(INJECT_ENV).ok().as_deref());
        if i != Inject::None {
            tracing::warn!(fault = ?i, "{INJECT_ENV} is set: a fault will be injected (tests only)");
        }
        i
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
