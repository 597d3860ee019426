//! The acceptance's bounds (docs/twin.md, "Validation in plant time"),
//! scored over every plant's sessions. A checkpoint is every evaluated
//! window after a session's first day. Pooled figures cover every plant;
//! where a share is bounded, no plant may be below 75 %.

use super::run::{PlantRun, SessionRun, Setup};
use super::{Kind, STEP_DAY};
use crate::common::sessions::crossing;
use std::collections::BTreeMap;
use std::fmt::Write;

const DAY_NS: f64 = 86_400e9;

/// The clearance bound [um]: max(10 %, 3 um) from 20 um, 5 um below.
pub fn clearance_bound(truth_um: f64) -> f64 {
    if truth_um >= 20.0 {
        (0.1 * truth_um).max(3.0)
    } else {
        5.0
    }
}

/// The deadband an alarm's timing allows about its limit [um].
fn timing_band(limit_um: f64) -> f64 {
    (0.1 * limit_um).max(3.0)
}

/// One clearance checkpoint: the truth, the estimate and its sigma [um].
#[derive(Clone, Copy)]
struct Point {
    truth: f64,
    value: f64,
    sigma: f64,
}

impl Point {
    fn err(&self) -> f64 {
        (self.value - self.truth).abs()
    }
}

/// Shares of a set of checkpoints.
#[derive(Default, Clone, Copy)]
struct Shares {
    n: usize,
    in_bound: usize,
    in_1s: usize,
    in_2s: usize,
}

impl Shares {
    fn add(&mut self, p: Point) {
        self.n += 1;
        self.in_bound += usize::from(p.err() <= clearance_bound(p.truth));
        self.in_1s += usize::from(p.err() <= p.sigma);
        self.in_2s += usize::from(p.err() <= 2.0 * p.sigma);
    }
    fn pct(k: usize, n: usize) -> f64 {
        if n == 0 {
            f64::NAN
        } else {
            100.0 * k as f64 / n as f64
        }
    }
    fn bound(&self) -> f64 {
        Self::pct(self.in_bound, self.n)
    }
    fn one(&self) -> f64 {
        Self::pct(self.in_1s, self.n)
    }
    fn two(&self) -> f64 {
        Self::pct(self.in_2s, self.n)
    }
    fn merge(&mut self, o: &Shares) {
        self.n += o.n;
        self.in_bound += o.in_bound;
        self.in_1s += o.in_1s;
        self.in_2s += o.in_2s;
    }
}

/// The checkpoints of a session: (run, window index) after its first day.
fn checkpoints(s: &SessionRun) -> impl Iterator<Item = &super::run::Step> {
    let from = s.start_ns + DAY_NS as i64;
    s.steps.iter().filter(move |w| w.t_ns >= from && !w.faulty)
}

/// Bearing `b`'s truth (1-based) at a capture.
pub(super) fn bearing_truth(t: &rotortwin::synth::Truth, b: usize) -> f64 {
    t.bearing_clearance_um
        .get(&b.to_string())
        .copied()
        .unwrap_or(t.clearance_um)
}

/// Clearance points of a session: with two sensors each bearing's, with
/// one the combined value against both bearings' (equal) truth.
fn points(s: &SessionRun, setup: Setup) -> Vec<Point> {
    let mut v = Vec::new();
    for w in checkpoints(s) {
        let t = s.truth_at(w.t_ns);
        match setup {
            Setup::TwoSensors => {
                for (i, &(value, sigma)) in w.bearings_um.iter().enumerate() {
                    v.push(Point {
                        truth: bearing_truth(t, i + 1),
                        value,
                        sigma,
                    });
                }
            }
            Setup::OneSensor => v.push(Point {
                truth: t.clearance_um,
                value: w.clearance_um.0,
                sigma: w.clearance_um.1,
            }),
        }
    }
    v
}

/// Whether an alarm at `limit` on `f` of the truth was raised in time:
/// after the truth reaches limit - band, and before it reaches limit +
/// band plus the persistence (`persist` captures). Returns the raising
/// day and the verdict; None when it was not raised.
fn timing(
    s: &SessionRun,
    f: impl Fn(&rotortwin::synth::Truth) -> f64 + Copy,
    kind: &str,
    severity: &str,
    limit: f64,
    persist: u32,
) -> (Option<f64>, bool) {
    let Some(t) = s.raised_ns(kind, severity) else {
        return (None, false);
    };
    let band = timing_band(limit);
    let end = s.truth.last().unwrap().t_ns + (s.interval_s * 1e9) as i64;
    let lo = crossing(&s.truth, f, limit - band).unwrap_or(end);
    let hi =
        crossing(&s.truth, f, limit + band).unwrap_or(end) + (persist as f64 * s.interval_s * 1e9) as i64;
    let day = (t - s.start_ns) as f64 / DAY_NS;
    (Some(day), t >= lo && t <= hi)
}

/// The alarms a session must raise, as "kind severity".
fn expected(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::Wear | Kind::Bearing1 => &["clearance alert", "clearance danger"],
        Kind::Eccentricity => &["eccentricity alert"],
        _ => &[],
    }
}

/// One plant's figures with one setup.
#[derive(Default)]
struct PlantFigures {
    commission_s: f64,
    refused: Option<String>,
    false_alarms: Vec<String>,
    wrong_alarms: Vec<String>,
    clearance: Shares,
    /// One sensor, bearing 1 alone: the combined value +- 2 sigma holds
    /// bearing 1's clearance.
    worse_contains: (usize, usize),
    /// Median 4-sigma width of bearing 1's reading in the bearing-1
    /// session [um] (one sensor: the combined value's).
    b1_width_um: f64,
    /// (session, severity, raised day, in time).
    timings: Vec<(Kind, &'static str, Option<f64>, bool)>,
    ecc: (usize, usize),
    bands: BTreeMap<i64, Shares>,
}

fn figures(r: &PlantRun, persist: u32) -> PlantFigures {
    let mut f = PlantFigures {
        commission_s: r.commission_s,
        refused: r.refused.clone(),
        b1_width_um: f64::NAN,
        ..Default::default()
    };
    for s in &r.sessions {
        let raised: Vec<String> = s.raised.iter().map(|(k, v, _)| format!("{k} {v}")).collect();
        if s.kind == Kind::Healthy {
            f.false_alarms.extend(raised.iter().cloned());
        } else {
            let want = expected(s.kind);
            for a in &raised {
                if !want.contains(&a.as_str()) {
                    f.wrong_alarms.push(format!("{}: {a}", s.kind.label()));
                }
            }
            for w in want {
                if !raised.iter().any(|a| a == w) {
                    f.wrong_alarms.push(format!("{}: no {w}", s.kind.label()));
                }
            }
        }
        // One sensor's combined value is judged as a clearance where the
        // bearings wear alike; bearing 1 alone is judged as the worse
        // bearing's interval.
        let judged = r.setup == Setup::TwoSensors || s.kind != Kind::Bearing1;
        if judged {
            for p in points(s, r.setup) {
                f.clearance.add(p);
                f.bands
                    .entry((p.truth / 10.0).floor() as i64 * 10)
                    .or_default()
                    .add(p);
            }
        }
        if s.kind == Kind::Bearing1 {
            let mut widths = Vec::new();
            for w in checkpoints(s) {
                let t1 = bearing_truth(s.truth_at(w.t_ns), 1);
                let (v, sg) = match r.setup {
                    Setup::OneSensor => w.clearance_um,
                    Setup::TwoSensors => w.bearings_um.first().copied().unwrap_or((f64::NAN, f64::NAN)),
                };
                f.worse_contains.1 += 1;
                f.worse_contains.0 += usize::from((v - t1).abs() <= 2.0 * sg);
                widths.push(4.0 * sg);
            }
            widths.sort_by(f64::total_cmp);
            f.b1_width_um = widths.get(widths.len() / 2).copied().unwrap_or(f64::NAN);
        }
        let b1 = |t: &rotortwin::synth::Truth| bearing_truth(t, 1);
        if s.kind == Kind::Wear || s.kind == Kind::Bearing1 {
            for (sev, limit) in [("alert", 40.0), ("danger", 70.0)] {
                let (day, ok) = timing(s, b1, "clearance", sev, limit, persist);
                f.timings.push((s.kind, sev, day, ok));
            }
        }
        if s.kind == Kind::Eccentricity {
            for w in checkpoints(s) {
                let day = (w.t_ns - s.start_ns) as f64 / DAY_NS;
                if day >= STEP_DAY + 3.0 {
                    let t = s.truth_at(w.t_ns).eccentricity_m;
                    f.ecc.1 += 1;
                    f.ecc.0 += usize::from((w.eccentricity_m.0 - t).abs() <= 0.2e-3);
                }
            }
        }
    }
    f
}

/// Every plant's runs, one sensor and two.
pub struct Report {
    plants: Vec<Row>,
    persist: u32,
}

type Row = (String, PlantFigures, PlantFigures);

fn one_of(p: &Row) -> &PlantFigures {
    &p.1
}

fn two_of(p: &Row) -> &PlantFigures {
    &p.2
}

fn pct(k: usize, n: usize) -> f64 {
    Shares::pct(k, n)
}

impl Report {
    pub fn new() -> Report {
        Report {
            plants: Vec::new(),
            persist: rotortwin::twin::TwinSettings::default().persistence,
        }
    }

    pub fn add(&mut self, name: &str, one: &PlantRun, two: &PlantRun) {
        self.plants.push((
            name.to_string(),
            figures(one, self.persist),
            figures(two, self.persist),
        ));
    }

    /// Every criterion: (name, met, figures).
    pub fn criteria(&self) -> Vec<(String, bool, String)> {
        let mut c = Vec::new();
        for (si, setup) in ["one sensor", "two sensors"].iter().enumerate() {
            let fig = if si == 0 { one_of } else { two_of };
            // A criterion met when no plant lists anything, each entry
            // named by its plant.
            let mut none_of = |name: &str, list: &dyn Fn(&PlantFigures) -> &[String]| {
                let all: Vec<String> = self
                    .plants
                    .iter()
                    .flat_map(|p| list(fig(p)).iter().map(move |a| format!("{}: {a}", p.0)))
                    .collect();
                c.push((format!("{setup}: {name}"), all.is_empty(), all.join("; ")));
            };
            none_of("every plant commissions", &|f| f.refused.as_slice());
            none_of("no alarm on a healthy session", &|f| &f.false_alarms);
            none_of("each fault session raises exactly its alarms", &|f| {
                &f.wrong_alarms
            });
            let mut pooled = Shares::default();
            let mut bands: BTreeMap<i64, Shares> = BTreeMap::new();
            for p in &self.plants {
                pooled.merge(&fig(p).clearance);
                for (b, s) in &fig(p).bands {
                    bands.entry(*b).or_default().merge(s);
                }
            }
            let worst = |g: fn(&Shares) -> f64| {
                self.plants
                    .iter()
                    .map(|p| g(&fig(p).clearance))
                    .filter(|v| v.is_finite())
                    .fold(f64::INFINITY, f64::min)
            };
            let what = if si == 0 {
                "combined clearance (bearings alike)"
            } else {
                "clearance per bearing"
            };
            c.push((
                format!("{setup}: {what} within max(10 %, 3 um) (5 um below 20 um) at >= 90 %, no plant below 75 %"),
                pooled.bound() >= 90.0 && worst(Shares::bound) >= 75.0,
                format!("{:.1} % of {}, worst plant {:.1} %", pooled.bound(), pooled.n, worst(Shares::bound)),
            ));
            c.push((
                format!(
                    "{setup}: |error| <= 2 sigma at >= 90 % and <= 1 sigma at 55-80 %, no plant below 75 %"
                ),
                pooled.two() >= 90.0 && (55.0..=80.0).contains(&pooled.one()) && worst(Shares::two) >= 75.0,
                format!(
                    "2 sigma {:.1} %, 1 sigma {:.1} %, worst plant 2 sigma {:.1} %",
                    pooled.two(),
                    pooled.one(),
                    worst(Shares::two)
                ),
            ));
            let mut mid = Shares::default();
            for (_, s) in bands.range(20..60) {
                mid.merge(s);
            }
            c.push((
                format!("{setup}: the 20-60 um band on its own meets the coverage"),
                mid.two() >= 90.0 && (55.0..=80.0).contains(&mid.one()),
                format!(
                    "{} points: 2 sigma {:.1} %, 1 sigma {:.1} %",
                    mid.n,
                    mid.two(),
                    mid.one()
                ),
            ));
            let late: Vec<String> = self
                .plants
                .iter()
                .flat_map(|p| {
                    fig(p).timings.iter().filter(|t| !t.3).map(move |t| {
                        format!(
                            "{} {} {}: {}",
                            p.0,
                            t.0.label(),
                            t.1,
                            t.2.map_or("not raised".into(), |d| format!("day {d:.1}"))
                        )
                    })
                })
                .collect();
            let n: usize = self.plants.iter().map(|p| fig(p).timings.len()).sum();
            c.push((
                format!("{setup}: clearance alert and danger in time (limit +- max(10 %, 3 um), plus persistence)"),
                late.is_empty(),
                format!("{} of {n} in time; {}", n - late.len(), late.join("; ")),
            ));
            let (k, m) = self
                .plants
                .iter()
                .fold((0, 0), |a, p| (a.0 + fig(p).ecc.0, a.1 + fig(p).ecc.1));
            c.push((
                format!("{setup}: eccentricity within 0.2 mm from 3 days after the step at >= 90 %"),
                pct(k, m) >= 90.0,
                format!("{:.1} % of {m}", pct(k, m)),
            ));
        }
        let (k, m) = self.plants.iter().fold((0, 0), |a, p| {
            (a.0 + p.1.worse_contains.0, a.1 + p.1.worse_contains.1)
        });
        c.push((
            "one sensor, bearing 1 alone: value +- 2 sigma holds bearing 1's clearance at >= 90 %".into(),
            pct(k, m) >= 90.0,
            format!("{:.1} % of {m}", pct(k, m)),
        ));
        let wide: Vec<String> = self
            .plants
            .iter()
            .filter(|p| p.1.refused.is_none() && p.2.refused.is_none())
            .filter(|p| {
                use std::cmp::Ordering::{Equal, Less};
                // Not within twice (NaN, a missing width, is not).
                !matches!(
                    p.1.b1_width_um.partial_cmp(&(2.0 * p.2.b1_width_um)),
                    Some(Less | Equal)
                )
            })
            .map(|p| {
                format!(
                    "{}: {:.1} against {:.1} um",
                    p.0, p.1.b1_width_um, p.2.b1_width_um
                )
            })
            .collect();
        c.push((
            "one sensor, bearing 1 alone: median interval width at most twice the two-sensor one".into(),
            wide.is_empty(),
            wide.join("; "),
        ));
        let slow: Vec<String> = self
            .plants
            .iter()
            .filter(|p| p.1.refused.is_none() && p.2.refused.is_none())
            .filter_map(|p| {
                let alert = |f: &PlantFigures| {
                    f.timings
                        .iter()
                        .find(|t| t.0 == Kind::Bearing1 && t.1 == "alert")
                        .and_then(|t| t.2)
                };
                match (alert(&p.1), alert(&p.2)) {
                    (Some(a), Some(b)) if (a - b).abs() <= 4.0 => None,
                    (a, b) => {
                        let day = |d: Option<f64>| d.map_or("none".into(), |d| format!("day {d:.1}"));
                        Some(format!("{}: one sensor {}, two {}", p.0, day(a), day(b)))
                    }
                }
            })
            .collect();
        c.push((
            "one sensor, bearing 1 alone: the alert within 4 days of the two-sensor one".into(),
            slow.is_empty(),
            slow.join("; "),
        ));
        c
    }

    /// The tables and the criteria, as markdown.
    pub fn render(&self) -> String {
        let mut t = String::new();
        writeln!(t, "| plant | sensors | commission [s] | healthy alarms | clearance in bound | 2 sigma | 1 sigma | alert / danger day (wear) | eccentricity in 0.2 mm |").unwrap();
        writeln!(t, "|---|---|---|---|---|---|---|---|---|").unwrap();
        for (name, one, two) in &self.plants {
            for (label, f) in [("1", one), ("2", two)] {
                let days: Vec<String> = f
                    .timings
                    .iter()
                    .filter(|x| x.0 == Kind::Wear)
                    .map(|x| {
                        x.2.map_or("-".into(), |d| format!("{d:.1}{}", if x.3 { "" } else { "!" }))
                    })
                    .collect();
                writeln!(
                    t,
                    "| {name} | {label} | {:.0} | {} | {:.0} % | {:.0} % | {:.0} % | {} | {:.0} % |",
                    f.commission_s,
                    f.false_alarms.len(),
                    f.clearance.bound(),
                    f.clearance.two(),
                    f.clearance.one(),
                    days.join(" / "),
                    pct(f.ecc.0, f.ecc.1)
                )
                .unwrap();
            }
        }
        for (si, setup) in ["one sensor", "two sensors"].iter().enumerate() {
            let mut bands: BTreeMap<i64, Shares> = BTreeMap::new();
            for p in &self.plants {
                for (b, s) in &(if si == 0 { &p.1 } else { &p.2 }).bands {
                    bands.entry(*b).or_default().merge(s);
                }
            }
            writeln!(t, "\n{setup}, pooled by 10 um band of the truth:\n\n| band [um] | points | in bound | 2 sigma | 1 sigma |\n|---|---|---|---|---|").unwrap();
            for (b, s) in &bands {
                writeln!(
                    t,
                    "| {b}-{} | {} | {:.0} % | {:.0} % | {:.0} % |",
                    b + 10,
                    s.n,
                    s.bound(),
                    s.two(),
                    s.one()
                )
                .unwrap();
            }
        }
        writeln!(t).unwrap();
        for (name, met, why) in self.criteria() {
            writeln!(t, "- [{}] {name}: {why}", if met { "x" } else { " " }).unwrap();
        }
        t
    }

    /// The ratchet of a run whose criteria are not all met yet: panics
    /// when a criterion outside `open` fails (a regression), and when one
    /// in `open` holds (it is met now: take it out, so the list stays
    /// true).
    pub fn assert_ratchet(&self, open: &[&str]) {
        let criteria = self.criteria();
        let mut wrong = Vec::new();
        for (name, met, why) in &criteria {
            match (open.contains(&name.as_str()), *met) {
                (false, false) => wrong.push(format!("not met: {name}: {why}")),
                (true, true) => wrong.push(format!("met now, take it out of the open list: {name}: {why}")),
                _ => {}
            }
        }
        for o in open {
            if !criteria.iter().any(|c| c.0 == *o) {
                wrong.push(format!("no such criterion: {o}"));
            }
        }
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    /// Panics with every criterion not met.
    pub fn assert_met(&self) {
        let failed: Vec<String> = self
            .criteria()
            .into_iter()
            .filter(|c| !c.1)
            .map(|c| format!("{}: {}", c.0, c.2))
            .collect();
        assert!(failed.is_empty(), "not met:\n{}", failed.join("\n"));
    }
}
