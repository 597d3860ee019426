//! The twin's state across a restart: its snapshot (`alarms.json`) and
//! its restore, which keeps the filters only with the reference they were
//! made with.

use super::{AssetTwin, Snapshot};

impl AssetTwin {
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            tracker: Some(self.tracker.clone()),
            alarms: self.alarms.alarms().to_vec(),
            windows: self.windows,
            passes: self.passes,
            evaluated: self.evaluated,
            reference: (!self.reference.is_commissioned()).then(|| self.reference.clone()),
            reference_id: Some(self.reference_id()),
            split: self.split.as_ref().map(|l| l.split.state.clone()),
            last_window_ns: self.last_window_ns,
            schedule: Some(self.schedule.clone()),
            silent: self.silent,
            last_fit_t0_ns: self.last_fit_t0_ns,
            evidence: self.evidence,
            measured: self.measured,
        }
    }

    /// Which reference the filters' state is relative to: the
    /// commissioning's id, or "uncommissioned".
    fn reference_id(&self) -> String {
        self.commissioning()
            .map_or_else(|| "uncommissioned".to_string(), |c| c.id.clone())
    }

    /// Restores a snapshot taken with the same alarm set; alarms whose kind
    /// and severity are not in it keep their fresh state.
    pub fn restore(&mut self, s: Snapshot) {
        // The filters' state is relative to the reference it was made with:
        // after a new commissioning (or one no longer used) it starts afresh
        // at the reference's state; the alarms are restored either way.
        // (A file without the id predates commissioning: uncommissioned.)
        let made_with = s.reference_id.clone().unwrap_or_else(|| "uncommissioned".into());
        let same = made_with == self.reference_id();
        if let (true, Some(link), Some(state)) = (same, self.split.as_mut(), s.split) {
            link.split.restore(state);
        }
        let tracker = match same {
            true => s.tracker,
            false => {
                tracing::warn!(asset = %self.asset, saved = %made_with, now = %self.reference_id(),
                    "the saved drift-filter state was made with another reference (a new commissioning); the filters start afresh at its state (alarms are restored)");
                Some(self.tracker.clone())
            }
        };
        // Snapshot's reader has checked it (`lenient_tracker`).
        match tracker {
            Some(t) => self.tracker = t,
            None => tracing::warn!(
                asset = %self.asset,
                "the saved drift-filter state is of another version or malformed; the filters start afresh (alarms are restored)"
            ),
        }
        // A commissioned twin keeps its commissioning; an uncommissioned one
        // its provisional reference, so that wear since is not learned away.
        if let (false, "uncommissioned", Some(r)) =
            (self.reference.is_commissioned(), made_with.as_str(), s.reference)
        {
            self.reference = r;
        }
        self.alarms.restore(s.alarms);
        if s.last_window_ns > self.last_window_ns {
            self.last_window_ns = s.last_window_ns;
            self.resuming = true;
        }
        // The learnt gaps and the missed count, under today's keys.
        if let Some(sch) = s.schedule {
            let (cfg, floor) = (self.schedule.config(), self.cfg.no_data_s);
            self.schedule = sch.with_config(cfg, floor);
        }
        self.silent = s.silent;
        if same {
            self.last_fit_t0_ns = s.last_fit_t0_ns;
        }
        self.evidence = s.evidence;
        self.measured = s.measured;
        self.windows = s.windows;
        self.passes = s.passes;
        self.evaluated = s.evaluated;
    }
}
