//! The checks of a target's place (node or pedestal, axis) and of its
//! frequency fields against its run, before any run.

use super::check::{Place, Run, Unit};
use super::spec::{Quantity, TargetSpec};
use crate::machine::Issue;
use crate::model::{NodeIndex, Rotor};

fn push(issues: &mut Vec<Issue>, key: String, message: impl Into<String>, fix: impl Into<String>) {
    issues.push(Issue {
        key,
        message: message.into(),
        fix: fix.into(),
    });
}

/// The node or pedestal a displacement target names, checked against the
/// run's rotor (None for modal targets, or when the run itself is invalid).
pub(super) fn place(
    t: &TargetSpec,
    key: &str,
    rotor: Option<&Rotor>,
    issues: &mut Vec<Issue>,
) -> Option<Place> {
    let q = t.quantity;
    if !q.needs_place() {
        for (field, given) in [
            ("node", t.node.is_some()),
            ("pedestal", t.pedestal.is_some()),
            ("axis", t.axis.is_some()),
        ] {
            if given {
                push(
                    issues,
                    format!("{key}.{field}"),
                    format!("a {} target is a property of the whole rotor", q.name()),
                    format!("remove `{field}`"),
                );
            }
        }
        return None;
    }
    if t.axis.is_none() {
        push(
            issues,
            format!("{key}.axis"),
            "required key is missing",
            "add axis = \"x\" or \"y\"",
        );
    }
    let rotor = rotor?;
    match (t.node, t.pedestal) {
        (Some(n), None) => match NodeIndex::from_paper(n).filter(|i| i.index() < rotor.node_count()) {
            Some(i) => Some(Place::Node(i)),
            None => {
                push(
                    issues,
                    format!("{key}.node"),
                    format!("node {n} does not exist"),
                    format!("use a node from 1 to {}", rotor.node_count()),
                );
                None
            }
        },
        (None, Some(b)) => {
            let index = rotor.bearings.iter().position(|br| br.number == b);
            match index {
                Some(index) if rotor.has_pedestals() => Some(Place::Pedestal { index, number: b }),
                Some(_) => {
                    push(
                        issues,
                        format!("{key}.pedestal"),
                        "this run's supports have no pedestals",
                        "use a node, or bearings.support = \"hertz-pedestal\" in the run",
                    );
                    None
                }
                None => {
                    push(
                        issues,
                        format!("{key}.pedestal"),
                        format!("bearing {b} does not exist"),
                        format!("use a bearing from 1 to {}", rotor.bearings.len()),
                    );
                    None
                }
            }
        }
        _ => {
            push(
                issues,
                format!("{key}.node"),
                format!("a {} target needs exactly one of node and pedestal", q.name()),
                "give node = N (the paper's number) or pedestal = B (the bearing's number)",
            );
            None
        }
    }
}

/// `near_hz` and the line's search half-width, checked against the run:
/// a time-response target needs the run's time response, a line must lie
/// inside the spectrum and be wider than one frequency bin.
pub(super) fn frequency(t: &TargetSpec, key: &str, run: &Run, issues: &mut Vec<Issue>) -> (f64, f64) {
    let q = t.quantity;
    let unused = |field: &str, given: bool, issues: &mut Vec<Issue>| {
        if given {
            push(
                issues,
                format!("{key}.{field}"),
                format!("not used by a {} target", q.name()),
                format!("remove `{field}`"),
            );
        }
    };
    if q.needs_time_response() && run.time.is_none() {
        push(
            issues,
            format!("{key}.run"),
            format!(
                "a {} target needs a time response, and run `{}` has none",
                q.name(),
                run.name
            ),
            format!("add duration_s (and dt_s, discard_s) to [runs.{}]", run.name),
        );
    }
    if !q.is_line() {
        unused("band_hz", t.band_hz.is_some(), issues);
    }
    if !q.is_modal() {
        unused("whirl", t.whirl.is_some(), issues);
    }
    if !q.is_line() && !q.is_modal() {
        unused("near_hz", t.near_hz.is_some(), issues);
        return (0.0, 0.0);
    }
    let Some(near) = t.near_hz.filter(|f| *f > 0.0 && f.is_finite()) else {
        push(
            issues,
            format!("{key}.near_hz"),
            "required, and must be > 0",
            "give the frequency where the line or mode is at the start parameters",
        );
        return (0.0, 0.0);
    };
    match (&run.time, q.is_line()) {
        (Some(time), true) => {
            let fs = 1.0 / (time.dt_s * time.output_every.max(1) as f64);
            let df = 1.0 / (time.duration_s - time.discard_s);
            let band = t.band_hz.unwrap_or(5.0 * df);
            if band.is_nan() || band < df {
                push(
                    issues,
                    format!("{key}.band_hz"),
                    format!("{band} Hz is narrower than one frequency bin ({df:.4} Hz)"),
                    "widen band_hz or run longer (duration_s - discard_s)",
                );
            } else if near - band < df || near + band > fs / 2.0 - df {
                push(
                    issues,
                    format!("{key}.near_hz"),
                    format!(
                        "the window {near} +- {band} Hz leaves the run's spectrum ({df:.3} to {:.1} Hz)",
                        fs / 2.0 - df
                    ),
                    "move the line inside, narrow band_hz, or change dt_s/duration_s",
                );
            }
            (near, band)
        }
        _ => (near, 0.0),
    }
}

/// The unit fields a target gave: (unit, measured, sigma), or an issue.
fn value_fields(t: &TargetSpec) -> Vec<(Unit, Option<f64>, Option<f64>)> {
    vec![
        (Unit::Mm, t.measured_mm, t.sigma_mm),
        (Unit::Um, t.measured_um, t.sigma_um),
        (Unit::Hz, t.measured_hz, t.sigma_hz),
        (Unit::Ratio, t.measured, t.sigma),
    ]
}

fn allowed_units(q: Quantity) -> &'static [Unit] {
    match q {
        Quantity::LineFrequency | Quantity::ModalFrequency => &[Unit::Hz],
        Quantity::ModalDamping => &[Unit::Ratio],
        _ => &[Unit::Mm, Unit::Um],
    }
}

pub(super) fn value(t: &TargetSpec, key: &str, issues: &mut Vec<Issue>) -> Option<(Unit, f64, f64)> {
    let allowed = allowed_units(t.quantity);
    let names: Vec<String> = allowed
        .iter()
        .map(|u| format!("measured{0} and sigma{0}", u.suffix()))
        .collect();
    let given: Vec<(Unit, Option<f64>, Option<f64>)> = value_fields(t)
        .into_iter()
        .filter(|(_, m, s)| m.is_some() || s.is_some())
        .collect();
    let fix = format!("a {} target takes {}", t.quantity.name(), names.join(" or "));
    match given.as_slice() {
        [(u, Some(m), Some(s))] if allowed.contains(u) => {
            if !(s.is_finite() && *s > 0.0 && m.is_finite()) {
                push(
                    issues,
                    format!("{key}.sigma{}", u.suffix()),
                    "the measured value must be finite and sigma > 0",
                    "give the measurement's standard uncertainty",
                );
                return None;
            }
            Some((*u, m * u.si(), s * u.si()))
        }
        [(u, m, _)] if allowed.contains(u) => {
            let missing = if m.is_none() { "measured" } else { "sigma" };
            push(
                issues,
                format!("{key}.{missing}{}", u.suffix()),
                "required key is missing",
                fix,
            );
            None
        }
        _ => {
            push(
                issues,
                format!("{key}.measured"),
                format!(
                    "{} value field(s) in units this quantity does not have",
                    given.len()
                ),
                fix,
            );
            None
        }
    }
}
