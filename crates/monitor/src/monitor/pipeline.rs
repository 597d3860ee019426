//! Per-sensor pipeline, a pure state machine: a bounded reorder buffer, gap
//! and duplicate detection by sequence number, continuity by time, and
//! windows of configurable length and overlap. Time comes in with the data;
//! nothing here reads a clock.

use rotortwin_codec::AccelBlock;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    /// Samples per analysis window.
    pub window_samples: usize,
    /// Fraction of a window shared with the next one, in [0, 1).
    pub overlap: f64,
    /// Blocks held back waiting for a missing sequence number.
    pub reorder_depth: usize,
    /// A block whose start differs from the expected time by more than this
    /// many sample periods breaks continuity.
    pub time_tolerance_samples: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            window_samples: 4096,
            overlap: 0.5,
            reorder_depth: 4,
            time_tolerance_samples: 0.5,
        }
    }
}

/// A complete, contiguous analysis window.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// UTC time of the first sample [ns].
    pub t0_ns: i64,
    pub fs_hz: f64,
    /// Accelerations [m/s^2] per axis (x, y, z); None for absent axes.
    pub axes: [Option<Vec<f64>>; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Window(Window),
    /// Blocks that never arrived (sequence numbers skipped).
    Gap {
        missing: u64,
    },
    Duplicate {
        seq: u64,
    },
    /// A block arrived out of order and was put back in sequence.
    Reordered {
        seq: u64,
    },
    /// The time of a block did not follow its predecessor (or fs changed): the
    /// partial window was dropped.
    Discontinuity {
        seq: u64,
        jump_ns: i64,
    },
}

/// Counters by outcome, for the ingest metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub blocks: u64,
    pub windows: u64,
    pub duplicates: u64,
    pub missing_blocks: u64,
    pub discontinuities: u64,
}

/// Where a stream stands between blocks: what a restarted daemon needs to
/// tell a redelivered block (a duplicate), the next one, and a gap that
/// spans the restart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Resume {
    /// The sequence number expected next.
    pub next_seq: u64,
    /// End of the last block taken [ns].
    pub last_end_ns: i64,
}

#[derive(Debug, Clone)]
pub struct SensorPipeline {
    cfg: PipelineConfig,
    next_seq: Option<u64>,
    pending: BTreeMap<u64, AccelBlock>,
    buf: [Vec<f64>; 3],
    present: [bool; 3],
    buf_t0_ns: i64,
    fs_hz: f64,
    expected_t_ns: Option<i64>,
    /// End of the last block taken [ns] (kept across gaps, to tell a
    /// sensor's restart from a duplicate).
    last_end_ns: Option<i64>,
    pub counters: Counters,
}

impl SensorPipeline {
    pub fn new(cfg: PipelineConfig) -> Self {
        SensorPipeline {
            cfg,
            next_seq: None,
            pending: BTreeMap::new(),
            buf: [Vec::new(), Vec::new(), Vec::new()],
            present: [false; 3],
            buf_t0_ns: 0,
            fs_hz: 0.0,
            expected_t_ns: None,
            last_end_ns: None,
            counters: Counters::default(),
        }
    }

    /// Where the stream stands (None before its first block). Blocks held
    /// for reordering are not counted as taken: after a restart they come
    /// again, or count as missing.
    pub fn resume_point(&self) -> Option<Resume> {
        Some(Resume {
            next_seq: self.next_seq?,
            last_end_ns: self.last_end_ns?,
        })
    }

    /// Carries on a stream from a saved point, before its first block: the
    /// numbering continues (a gap across the restart is counted, a block
    /// taken before it is a duplicate), the window starts empty.
    pub fn resume_from(&mut self, r: Resume) {
        if self.next_seq.is_none() {
            self.next_seq = Some(r.next_seq);
            self.last_end_ns = Some(r.last_end_ns);
        }
    }

    /// The sample rate of the stream [Hz] (0 before its first block).
    pub fn fs_hz(&self) -> f64 {
        self.fs_hz
    }

    fn hop(&self) -> usize {
        ((self.cfg.window_samples as f64 * (1.0 - self.cfg.overlap.clamp(0.0, 0.95))).round() as usize).max(1)
    }

    /// Feeds one decoded block; returns what happened, in order.
    pub fn push(&mut self, block: AccelBlock) -> Vec<Event> {
        let mut ev = Vec::new();
        self.counters.blocks += 1;
        let seq = block.seq;
        match self.next_seq {
            Some(next) if seq < next && self.is_restart(&block) => {
                // The sensor started counting again (a reboot): take what is
                // held, then start a new stream at this block.
                if !self.pending.is_empty() {
                    self.give_up_missing(next, &mut ev);
                }
                let jump_ns = block
                    .t0_ns
                    .saturating_sub(self.last_end_ns.unwrap_or(block.t0_ns));
                self.counters.discontinuities += 1;
                ev.push(Event::Discontinuity { seq, jump_ns });
                self.reset_window();
            }
            Some(next) if seq < next || self.pending.contains_key(&seq) => {
                self.counters.duplicates += 1;
                ev.push(Event::Duplicate { seq });
                return ev;
            }
            Some(next) if seq > next => {
                self.pending.insert(seq, block);
                if self.pending.len() > self.cfg.reorder_depth {
                    self.give_up_missing(next, &mut ev);
                }
                return ev;
            }
            _ => {}
        }
        self.consume(block, &mut ev);
        self.drain(&mut ev);
        ev
    }

    /// A block numbered below the next expected one is a restart of the
    /// sensor's numbering, not a duplicate, when it starts at or after the
    /// end of the last block taken (a duplicate is old data).
    fn is_restart(&self, b: &AccelBlock) -> bool {
        let tol_ns = self.cfg.time_tolerance_samples * 1e9 / b.fs_hz;
        self.last_end_ns
            .is_some_and(|end| b.t0_ns as f64 >= end as f64 - tol_ns)
    }

    /// Gives up on the blocks missing before the held ones: jumps to the
    /// oldest held block and takes what follows it.
    fn give_up_missing(&mut self, next: u64, ev: &mut Vec<Event>) {
        let Some(&first) = self.pending.keys().next() else {
            return;
        };
        let missing = first - next;
        self.counters.missing_blocks = self.counters.missing_blocks.saturating_add(missing);
        ev.push(Event::Gap { missing });
        self.reset_window();
        self.next_seq = Some(first);
        self.drain(ev);
    }

    fn drain(&mut self, ev: &mut Vec<Event>) {
        while let Some(next) = self.next_seq {
            match self.pending.remove(&next) {
                Some(b) => {
                    ev.push(Event::Reordered { seq: next });
                    self.consume(b, ev);
                }
                None => break,
            }
        }
    }

    fn reset_window(&mut self) {
        self.buf.iter_mut().for_each(Vec::clear);
        self.expected_t_ns = None;
    }

    fn consume(&mut self, b: AccelBlock, ev: &mut Vec<Event>) {
        self.next_seq = Some(b.seq.saturating_add(1));
        let present = [0, 1, 2].map(|i| b.axes[i].is_some());
        let period_ns = 1e9 / b.fs_hz;
        if let Some(exp) = self.expected_t_ns {
            let jump = b.t0_ns.saturating_sub(exp);
            let broken = (jump as f64).abs() > self.cfg.time_tolerance_samples * period_ns
                || b.fs_hz != self.fs_hz
                || present != self.present;
            if broken {
                self.counters.discontinuities += 1;
                ev.push(Event::Discontinuity {
                    seq: b.seq,
                    jump_ns: jump,
                });
                self.reset_window();
            }
        }
        if self.buf.iter().all(Vec::is_empty) {
            self.buf_t0_ns = b.t0_ns;
            self.fs_hz = b.fs_hz;
            self.present = present;
        }
        let end_ns = b.end_ns();
        self.last_end_ns = Some(end_ns);
        for (i, axis) in b.axes.into_iter().enumerate() {
            if let Some(v) = axis {
                self.buf[i].extend_from_slice(&v);
            }
        }
        self.expected_t_ns = Some(end_ns);
        let w = self.cfg.window_samples;
        let hop = self.hop();
        while self
            .buf
            .iter()
            .zip(&self.present)
            .any(|(v, &p)| p && v.len() >= w)
        {
            let axes = [0, 1, 2].map(|i| {
                if self.present[i] {
                    Some(self.buf[i][..w].to_vec())
                } else {
                    None
                }
            });
            ev.push(Event::Window(Window {
                t0_ns: self.buf_t0_ns,
                fs_hz: self.fs_hz,
                axes,
            }));
            self.counters.windows += 1;
            for v in self.buf.iter_mut() {
                let k = hop.min(v.len());
                v.drain(..k);
            }
            self.buf_t0_ns = self
                .buf_t0_ns
                .saturating_add((hop as f64 * 1e9 / self.fs_hz).round() as i64);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FS: f64 = 1000.0;

    fn block(seq: u64, n: usize) -> AccelBlock {
        let t0 = (seq as f64 * n as f64 * 1e9 / FS) as i64;
        let x: Vec<f64> = (0..n).map(|i| (seq as usize * n + i) as f64).collect();
        AccelBlock {
            sensor: "s".into(),
            seq,
            t0_ns: t0,
            fs_hz: FS,
            axes: [Some(x.clone()), Some(x), None],
        }
    }

    fn cfg() -> PipelineConfig {
        PipelineConfig {
            window_samples: 100,
            overlap: 0.5,
            reorder_depth: 2,
            time_tolerance_samples: 0.5,
        }
    }

    fn windows(ev: &[Event]) -> Vec<&Window> {
        ev.iter()
            .filter_map(|e| if let Event::Window(w) = e { Some(w) } else { None })
            .collect()
    }

    #[test]
    fn in_order_blocks_should_give_overlapping_contiguous_windows() {
        let mut p = SensorPipeline::new(cfg());
        let mut all = Vec::new();
        for s in 0..10 {
            all.extend(p.push(block(s, 50)));
        }
        let w = windows(&all);
        // 500 samples, windows of 100 with hop 50: starts at 0, 50, ..., 400.
        assert_eq!(w.len(), 9);
        assert_eq!(w[1].axes[0].as_ref().unwrap()[0], 50.0);
        assert_eq!(w[1].t0_ns, 50_000_000);
        assert!(w[0].axes[2].is_none());
        assert_eq!(p.counters.windows, 9);
    }

    #[test]
    fn out_of_order_block_should_be_put_back_in_sequence() {
        let mut p = SensorPipeline::new(cfg());
        let mut all = Vec::new();
        for s in [0, 2, 1, 3] {
            all.extend(p.push(block(s, 50)));
        }
        assert!(all.contains(&Event::Reordered { seq: 2 }));
        let w = windows(&all);
        assert_eq!(w.len(), 3);
        // Contiguous data: each window is 100 consecutive sample indices.
        for win in w {
            let x = win.axes[0].as_ref().unwrap();
            assert!(x.windows(2).all(|p| p[1] - p[0] == 1.0));
        }
    }

    #[test]
    fn duplicates_should_be_counted_and_dropped() {
        let mut p = SensorPipeline::new(cfg());
        p.push(block(0, 50));
        p.push(block(1, 50));
        let ev = p.push(block(1, 50));
        assert_eq!(ev, vec![Event::Duplicate { seq: 1 }]);
        p.push(block(3, 50));
        assert_eq!(p.push(block(3, 50)), vec![Event::Duplicate { seq: 3 }]);
        assert_eq!(p.counters.duplicates, 2);
    }

    #[test]
    fn a_lost_block_should_be_reported_as_a_gap_and_break_the_window() {
        let mut p = SensorPipeline::new(cfg());
        let mut all = Vec::new();
        for s in [0, 1, 3, 4, 5, 6, 7] {
            all.extend(p.push(block(s, 50)));
        }
        assert!(all.contains(&Event::Gap { missing: 1 }), "{all:?}");
        assert_eq!(p.counters.missing_blocks, 1);
        for win in windows(&all) {
            let x = win.axes[0].as_ref().unwrap();
            assert!(x.windows(2).all(|p| p[1] - p[0] == 1.0), "a window spans the gap");
        }
    }

    #[test]
    fn a_time_jump_should_break_continuity() {
        let mut p = SensorPipeline::new(cfg());
        p.push(block(0, 50));
        let mut b = block(1, 50);
        b.t0_ns += 5_000_000; // 5 samples late
        let ev = p.push(b);
        assert!(matches!(
            ev[0],
            Event::Discontinuity {
                seq: 1,
                jump_ns: 5_000_000
            }
        ));
        assert_eq!(p.counters.discontinuities, 1);
        let mut b = block(2, 50);
        b.t0_ns += 5_000_000;
        b.fs_hz = 2000.0;
        assert!(matches!(p.push(b)[0], Event::Discontinuity { .. }));
    }

    #[test]
    fn the_last_sequence_number_and_a_timestamp_at_the_clock_end_should_not_overflow() {
        let mut p = SensorPipeline::new(cfg());
        let mut b = block(0, 200);
        b.seq = u64::MAX;
        b.t0_ns = i64::MAX - 5;
        let ev = p.push(b.clone());
        assert_eq!(windows(&ev).len(), 3);
        // The same block again: no wrap to seq 0 (it cannot be told from
        // the next, which has no number left; it is taken as such).
        assert!(!p.push(b).is_empty());
        assert_eq!(p.counters.blocks, 2);
    }

    #[test]
    fn a_sensor_that_restarts_its_numbering_should_be_followed_not_dropped_as_duplicates() {
        let mut p = SensorPipeline::new(cfg());
        for s in 0..6 {
            p.push(block(s, 50));
        }
        let before = p.counters.windows;
        // Rebooted: numbers from 0 again, time goes on from 300 ms.
        let mut all = Vec::new();
        for k in 0..4u64 {
            let mut b = block(k, 50);
            b.t0_ns = 300_000_000 + k as i64 * 50_000_000;
            all.extend(p.push(b));
        }
        assert!(
            matches!(all[0], Event::Discontinuity { seq: 0, jump_ns: 0 }),
            "{:?}",
            all[0]
        );
        assert_eq!(p.counters.duplicates, 0);
        // 200 new samples in windows of 100 with hop 50: three windows.
        assert_eq!(p.counters.windows - before, 3);
        // An old block resent after the restart is still a duplicate.
        assert_eq!(p.push(block(1, 50)), vec![Event::Duplicate { seq: 1 }]);
    }

    #[test]
    fn a_resumed_stream_should_count_a_gap_across_the_restart_and_refuse_what_it_took_before() {
        let cfg = PipelineConfig {
            window_samples: 8,
            overlap: 0.0,
            reorder_depth: 2,
            time_tolerance_samples: 0.5,
        };
        let block = |seq: u64| AccelBlock {
            sensor: "s".into(),
            seq,
            t0_ns: seq as i64 * 4_000_000,
            fs_hz: 1000.0,
            axes: [Some(vec![0.0; 4]), None, None],
        };
        let mut before = SensorPipeline::new(cfg);
        for seq in 0..10 {
            before.push(block(seq));
        }
        let saved = before.resume_point().unwrap();
        assert_eq!(saved.next_seq, 10);
        // Restarted: block 9 again (redelivered) is a duplicate; 10..=12
        // were lost while it was away; 13.. come.
        let mut after = SensorPipeline::new(cfg);
        after.resume_from(saved);
        assert_eq!(after.push(block(9)), vec![Event::Duplicate { seq: 9 }]);
        let ev: Vec<Event> = (13..17).flat_map(|s| after.push(block(s))).collect();
        assert!(ev.contains(&Event::Gap { missing: 3 }), "{ev:?}");
        assert_eq!(after.counters.missing_blocks, 3);
        // A fresh pipeline (no saved point) sees no gap at all.
        let mut fresh = SensorPipeline::new(cfg);
        let ev: Vec<Event> = (13..17).flat_map(|s| fresh.push(block(s))).collect();
        assert!(!ev.iter().any(|e| matches!(e, Event::Gap { .. })), "{ev:?}");
    }
}
