//! The spec's semantic checks against the machine file, before any run:
//! every problem is collected as an [`Issue`] with its dotted spec key and a
//! fix, as the machine file's are. What passes becomes a [`Problem`]: free
//! parameters with their transforms, runs with their overrides, targets in
//! SI units with their place in the model.

use super::spec::{
    Axis, IntegratorSpec, ParameterSpec, Prior, Quantity, RunSpec, Spec, StartSpec, TargetSpec, WhirlSpec,
};
use super::transform::Transform;
use crate::machine::{parse_str, Issue, Override};
use crate::model::{NodeIndex, Rotor};
use std::collections::BTreeSet;
use std::path::Path;
use toml::Value;

/// A free parameter, checked.
#[derive(Debug, Clone)]
pub struct FreeParameter {
    pub key: String,
    pub transform: Transform,
    /// Where the fit starts (the spec's `start` or the machine file's value).
    pub start: f64,
    /// The value in the machine file.
    pub machine_value: f64,
    pub prior: Option<Prior>,
}

/// Where a displacement is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    Node(NodeIndex),
    /// The pedestal of a bearing: 0-based index into `Rotor::bearings`, and
    /// the paper's bearing number.
    Pedestal {
        index: usize,
        number: usize,
    },
}

/// The unit a target's value is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    Mm,
    Um,
    Hz,
    /// Dimensionless (a damping ratio).
    Ratio,
}

impl Unit {
    /// One of this unit in SI.
    pub fn si(self) -> f64 {
        match self {
            Unit::Mm => 1e-3,
            Unit::Um => 1e-6,
            Unit::Hz | Unit::Ratio => 1.0,
        }
    }
    pub(super) fn suffix(self) -> &'static str {
        match self {
            Unit::Mm => "_mm",
            Unit::Um => "_um",
            Unit::Hz => "_hz",
            Unit::Ratio => "",
        }
    }
}

/// A target, checked; values in SI.
#[derive(Debug, Clone)]
pub struct Target {
    pub name: String,
    /// Index into [`Problem::runs`].
    pub run: usize,
    pub quantity: Quantity,
    pub place: Option<Place>,
    pub axis: Axis,
    pub near_hz: f64,
    /// Half-width of a line's search window [Hz].
    pub band_hz: f64,
    pub whirl: Option<WhirlSpec>,
    pub measured: f64,
    pub sigma: f64,
    /// The unit the spec wrote it in (for the report).
    pub unit: Unit,
}

/// A time response a run computes.
#[derive(Debug, Clone)]
pub struct TimeSpec {
    pub duration_s: f64,
    pub dt_s: f64,
    pub discard_s: f64,
    pub start: StartSpec,
    pub ramp_s: f64,
    pub integrator: IntegratorSpec,
    pub max_modes: Option<usize>,
    pub output_every: usize,
}

/// A run, checked.
#[derive(Debug, Clone)]
pub struct Run {
    pub name: String,
    pub overrides: Vec<Override>,
    /// The run's speed; None: the machine file's `speed_rpm` at each
    /// evaluation (so it follows a free `speed_rpm`).
    pub speed_rpm: Option<f64>,
    pub time: Option<TimeSpec>,
    pub modes: usize,
}

/// The checked calibration problem.
#[derive(Debug, Clone)]
pub struct Problem {
    pub parameters: Vec<FreeParameter>,
    pub runs: Vec<Run>,
    pub targets: Vec<Target>,
}

fn issue(key: impl Into<String>, message: impl Into<String>, fix: impl Into<String>) -> Issue {
    Issue {
        key: key.into(),
        message: message.into(),
        fix: fix.into(),
    }
}

/// Checks `spec` against the machine file text; every problem is returned.
pub fn check(spec: &Spec, machine_text: &str, machine_path: &Path) -> Result<Problem, Vec<Issue>> {
    let mut issues = Vec::new();
    let tree = match toml::from_str::<toml::Table>(machine_text) {
        Ok(t) => Value::Table(t),
        Err(e) => {
            return Err(vec![issue(
                "(machine)",
                format!("not valid TOML: {e}"),
                "fix the machine file",
            )])
        }
    };
    if spec.parameters.is_empty() {
        issues.push(issue(
            "parameters",
            "no free parameter",
            "add a [[parameters]] table with key and lower",
        ));
    }
    if spec.targets.is_empty() {
        issues.push(issue("targets", "no target", "add a [[targets]] table"));
    }
    let parameters = check_parameters(spec, &tree, machine_text, machine_path, &mut issues);
    let (runs, rotors) = check_runs(spec, machine_text, machine_path, &parameters, &mut issues);
    let mut targets = Vec::new();
    let mut names = BTreeSet::new();
    for (i, t) in spec.targets.iter().enumerate() {
        let key = format!("targets.{}", i + 1);
        if let Some(t) = check_target(t, &key, &runs, &rotors, &mut issues) {
            if !names.insert(t.name.clone()) {
                issues.push(issue(
                    format!("{key}.name"),
                    format!("another target is also named `{}`", t.name),
                    "give each target its own `name`",
                ));
            }
            targets.push(t);
        }
    }
    if issues.is_empty() {
        Ok(Problem {
            parameters,
            runs,
            targets,
        })
    } else {
        Err(issues)
    }
}

/// The value at a dotted machine-file key (1-based array numbers).
pub fn lookup<'a>(tree: &'a Value, key: &str) -> Result<&'a Value, String> {
    let mut cur = tree;
    let mut walked = String::new();
    for seg in key.split('.') {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(seg);
        cur = match cur {
            Value::Table(t) => t.get(seg).ok_or_else(|| {
                let known: Vec<String> = t.keys().cloned().collect();
                match crate::machine::closest(seg, &known) {
                    Some(best) => format!("`{walked}` is not in the machine file; did you mean `{best}`?"),
                    None => format!(
                        "`{walked}` is not in the machine file (keys here: {})",
                        known.join(", ")
                    ),
                }
            })?,
            Value::Array(a) => {
                let n: usize = seg
                    .parse()
                    .map_err(|_| format!("`{walked}`: an array entry needs a 1-based number"))?;
                a.get(n.wrapping_sub(1))
                    .ok_or_else(|| format!("`{walked}`: entry {n} does not exist (1 to {})", a.len()))?
            }
            _ => return Err(format!("`{walked}` is inside a value, not a table")),
        };
    }
    Ok(cur)
}

fn check_parameters(
    spec: &Spec,
    tree: &Value,
    text: &str,
    path: &Path,
    issues: &mut Vec<Issue>,
) -> Vec<FreeParameter> {
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for (i, p) in spec.parameters.iter().enumerate() {
        let key = format!("parameters.{}", i + 1);
        if !seen.insert(p.key.as_str()) {
            issues.push(issue(
                format!("{key}.key"),
                format!("`{}` is already a free parameter", p.key),
                "list each key once",
            ));
            continue;
        }
        let machine_value = match lookup(tree, &p.key) {
            Ok(Value::Float(v)) => *v,
            Ok(Value::Integer(v)) => *v as f64,
            Ok(other) => {
                issues.push(issue(
                    format!("{key}.key"),
                    format!("`{}` is a {}, not a number", p.key, other.type_str()),
                    "free only numeric keys",
                ));
                continue;
            }
            Err(m) => {
                issues.push(issue(
                    format!("{key}.key"),
                    m,
                    "use a key of the machine file, dotted with 1-based numbers (e.g. bearings.1.stiffness_n_per_m)",
                ));
                continue;
            }
        };
        if let Some(fp) = check_parameter(p, &key, machine_value, text, path, issues) {
            out.push(fp);
        }
    }
    out
}

fn check_parameter(
    p: &ParameterSpec,
    key: &str,
    machine_value: f64,
    text: &str,
    path: &Path,
    issues: &mut Vec<Issue>,
) -> Option<FreeParameter> {
    let n0 = issues.len();
    if !p.lower.is_finite() {
        issues.push(issue(
            format!("{key}.lower"),
            "must be finite",
            "give a finite lower bound",
        ));
    }
    if let Some(u) = p.upper {
        if !(u.is_finite() && u > p.lower) {
            issues.push(issue(
                format!("{key}.upper"),
                format!("{u} must be finite and above lower = {}", p.lower),
                "make upper > lower, or leave it out for a parameter bounded below only",
            ));
        }
    }
    if let Some(pr) = p.prior {
        if !(pr.sigma > 0.0 && pr.sigma.is_finite() && pr.value.is_finite()) {
            issues.push(issue(
                format!("{key}.prior"),
                "the prior needs a finite value and sigma > 0",
                "write prior = { value = ..., sigma = ... } with sigma > 0",
            ));
        }
    }
    if issues.len() > n0 {
        return None;
    }
    let transform = Transform::new(p.lower, p.upper);
    let start = p.start.unwrap_or(machine_value);
    let which = if p.start.is_some() {
        "start"
    } else {
        "the machine file's value"
    };
    if !transform.contains(start) {
        let range = match p.upper {
            Some(u) => format!("({}, {u})", p.lower),
            None => format!("({}, inf)", p.lower),
        };
        issues.push(issue(
            format!("{key}.lower"),
            format!("the bounds {range} exclude {which} {start} of `{}`", p.key),
            "widen the bounds so that the start lies strictly inside, or give a `start` inside them",
        ));
        return None;
    }
    // The machine file must accept the start and values just inside the bounds.
    let probes = probe_values(&transform, start);
    for v in probes {
        let o = Override {
            key: p.key.clone(),
            value: Value::Float(v),
        };
        if let Err(e) = parse_str(text, path, &[o]) {
            issues.push(issue(
                format!("{key}.key"),
                format!("the machine file refuses `{}` = {v}: {e}", p.key),
                "keep the bounds within the values the machine file allows (see docs/model.md)",
            ));
            return None;
        }
    }
    Some(FreeParameter {
        key: p.key.clone(),
        transform,
        start,
        machine_value,
        prior: p.prior,
    })
}

/// The start and values just inside each bound.
fn probe_values(t: &Transform, start: f64) -> Vec<f64> {
    let mut v = vec![start];
    match *t {
        Transform::Logit { lower, upper } => {
            let eps = 1e-6 * (upper - lower);
            v.extend([lower + eps, upper - eps]);
        }
        Transform::Log { lower } => v.push(lower + 1e-6 * (start - lower)),
    }
    v
}

fn check_runs(
    spec: &Spec,
    text: &str,
    path: &Path,
    params: &[FreeParameter],
    issues: &mut Vec<Issue>,
) -> (Vec<Run>, Vec<Option<Rotor>>) {
    let mut specs: Vec<(String, RunSpec)> = spec.runs.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    if !spec.runs.contains_key("default") {
        specs.push(("default".into(), RunSpec::default()));
    }
    let starts: Vec<Override> = params
        .iter()
        .map(|p| Override {
            key: p.key.clone(),
            value: Value::Float(p.start),
        })
        .collect();
    let mut runs = Vec::new();
    let mut rotors = Vec::new();
    for (name, r) in specs {
        let key = format!("runs.{name}");
        let (run, rotor) = check_run(&name, &r, &key, text, path, &starts, issues);
        runs.push(run);
        rotors.push(rotor);
    }
    (runs, rotors)
}

fn check_run(
    name: &str,
    r: &RunSpec,
    key: &str,
    text: &str,
    path: &Path,
    starts: &[Override],
    issues: &mut Vec<Issue>,
) -> (Run, Option<Rotor>) {
    let mut overrides = Vec::new();
    for (j, s) in r.set.iter().enumerate() {
        match Override::parse(s) {
            Ok(o) if starts.iter().any(|p| p.key == o.key) => issues.push(issue(
                format!("{key}.set.{}", j + 1),
                format!("`{}` is a free parameter; a run cannot fix it", o.key),
                "remove it from the run's set, or from [[parameters]]",
            )),
            Ok(o) => overrides.push(o),
            Err(e) => issues.push(issue(
                format!("{key}.set.{}", j + 1),
                e.to_string(),
                "write KEY=VALUE",
            )),
        }
    }
    let mut all = overrides.clone();
    all.extend_from_slice(starts);
    let (rotor, speed) = match parse_str(text, path, &all) {
        Ok(f) => (Some(Rotor::from_machine(&f)), f.speed_rpm),
        Err(e) => {
            issues.push(issue(
                format!("{key}.set"),
                format!("the machine file with this run's overrides and the start values is invalid: {e}"),
                "correct the overrides",
            ));
            (None, 0.0)
        }
    };
    let speed_rpm = r.speed_rpm.unwrap_or(speed);
    if !(speed_rpm.is_finite() && speed_rpm >= 0.0) {
        issues.push(issue(
            format!("{key}.speed_rpm"),
            "must be >= 0",
            "give a speed in r/min",
        ));
    }
    if r.modes == 0 {
        issues.push(issue(
            format!("{key}.modes"),
            "must be at least 1",
            "set modes = 12",
        ));
    }
    let time = r.duration_s.map(|d| TimeSpec {
        duration_s: d,
        dt_s: r.dt_s,
        discard_s: r.discard_s,
        start: r.start,
        ramp_s: r.ramp_s,
        integrator: r.integrator,
        max_modes: r.max_modes,
        output_every: r.output_every,
    });
    if let Some(t) = &time {
        check_time(t, key, issues);
    }
    let run = Run {
        name: name.to_string(),
        overrides,
        speed_rpm: r.speed_rpm,
        time,
        modes: r.modes,
    };
    (run, rotor)
}

fn check_time(t: &TimeSpec, key: &str, issues: &mut Vec<Issue>) {
    if !(t.duration_s > 0.0 && t.duration_s.is_finite()) {
        issues.push(issue(
            format!("{key}.duration_s"),
            "must be > 0",
            "give the simulated time in s",
        ));
    }
    if !(t.dt_s > 0.0 && t.dt_s < t.duration_s) {
        issues.push(issue(
            format!("{key}.dt_s"),
            "must be > 0 and below duration_s",
            "e.g. dt_s = 1e-4",
        ));
    }
    if !(t.discard_s >= 0.0 && t.discard_s < t.duration_s) {
        issues.push(issue(
            format!("{key}.discard_s"),
            "must be >= 0 and below duration_s",
            "leave out less of the run",
        ));
    }
    if t.output_every == 0 {
        issues.push(issue(
            format!("{key}.output_every"),
            "must be at least 1",
            "set output_every = 1",
        ));
    }
    if t.max_modes == Some(0) {
        issues.push(issue(
            format!("{key}.max_modes"),
            "must be at least 1",
            "remove max_modes to keep every mode",
        ));
    }
    if t.max_modes.is_some() && t.integrator == IntegratorSpec::Reference {
        issues.push(issue(
            format!("{key}.max_modes"),
            "applies to the fast integrator only",
            "remove max_modes, or set integrator = \"fast\"",
        ));
    }
    if t.ramp_s < 0.0 {
        issues.push(issue(format!("{key}.ramp_s"), "must be >= 0", "set ramp_s = 0"));
    }
}

fn check_target(
    t: &TargetSpec,
    key: &str,
    runs: &[Run],
    rotors: &[Option<Rotor>],
    issues: &mut Vec<Issue>,
) -> Option<Target> {
    let n0 = issues.len();
    let Some(ri) = runs.iter().position(|r| r.name == t.run) else {
        let known: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        issues.push(issue(
            format!("{key}.run"),
            format!("no run `{}`", t.run),
            format!("define [runs.{}] or use one of: {}", t.run, known.join(", ")),
        ));
        return None;
    };
    let value = super::check_target::value(t, key, issues);
    let place = super::check_target::place(t, key, rotors[ri].as_ref(), issues);
    let (near_hz, band_hz) = super::check_target::frequency(t, key, &runs[ri], issues);
    if issues.len() > n0 {
        return None;
    }
    let (unit, measured, sigma) = value?;
    Some(Target {
        name: t.name.clone().unwrap_or_else(|| default_name(t, &runs[ri])),
        run: ri,
        quantity: t.quantity,
        place,
        axis: t.axis.unwrap_or(Axis::X),
        near_hz,
        band_hz,
        whirl: t.whirl,
        measured,
        sigma,
        unit,
    })
}

fn default_name(t: &TargetSpec, run: &Run) -> String {
    let mut s = t.quantity.name().to_string();
    if let Some(n) = t.node {
        s.push_str(&format!(" node {n}"));
    }
    if let Some(b) = t.pedestal {
        s.push_str(&format!(" pedestal {b}"));
    }
    if let Some(a) = t.axis {
        s.push_str(if a == Axis::X { " x" } else { " y" });
    }
    if let Some(f) = t.near_hz {
        s.push_str(&format!(" near {f} Hz"));
    }
    format!("{s} ({})", run.name)
}
