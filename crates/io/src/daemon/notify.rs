//! What the daemon tells systemd while it starts: a cold start computes the
//! twins' model maps (about 20 s for one sensor and 2 min more for clearance
//! per bearing, on 2 cores), longer than the default 90 s start timeout.
//! Until READY=1, each map's start and then every few seconds of its
//! progress send EXTEND_TIMEOUT_USEC and a STATUS line, so systemd waits as
//! long as the work goes on, and no longer once it stalls.

use super::twin::Progress;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How far each message moves the start timeout on.
pub const EXTEND_BY: Duration = Duration::from_secs(60);
/// The least time between two messages during one task.
const EVERY: Duration = Duration::from_secs(5);

struct Task {
    what: String,
    len: u64,
    done: u64,
    sent: Option<Instant>,
}

/// A [`Progress`] that forwards to `inner` and keeps systemd's start
/// timeout ahead of the work (a no-op without `NOTIFY_SOCKET`).
pub struct StartProgress<'a> {
    inner: &'a dyn Progress,
    task: Mutex<Task>,
}

impl<'a> StartProgress<'a> {
    pub fn new(inner: &'a dyn Progress) -> Self {
        StartProgress {
            inner,
            task: Mutex::new(Task {
                what: String::new(),
                len: 0,
                done: 0,
                sent: None,
            }),
        }
    }

    fn tell(t: &mut Task, now: Instant) {
        let status = format!("starting: {} {}/{}", t.what, t.done, t.len);
        let usec = u32::try_from(EXTEND_BY.as_micros()).unwrap_or(u32::MAX);
        let _ = sd_notify::notify(&[
            sd_notify::NotifyState::ExtendTimeoutUsec(usec),
            sd_notify::NotifyState::Status(&status),
        ]);
        t.sent = Some(now);
    }
}

impl Progress for StartProgress<'_> {
    fn start(&self, what: &str, len: u64) {
        self.inner.start(what, len);
        let mut t = self.task.lock().unwrap_or_else(|p| p.into_inner());
        *t = Task {
            what: what.to_string(),
            len,
            done: 0,
            sent: None,
        };
        Self::tell(&mut t, Instant::now());
    }

    fn tick(&self) {
        self.inner.tick();
        let mut t = self.task.lock().unwrap_or_else(|p| p.into_inner());
        t.done += 1;
        let now = Instant::now();
        if t.sent.is_none_or(|s| now.duration_since(s) >= EVERY) {
            Self::tell(&mut t, now);
        }
    }

    fn note(&self, message: &str) {
        self.inner.note(message);
    }

    fn finish(&self) {
        self.inner.finish();
    }
}
