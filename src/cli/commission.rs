//! `rotortwin commission --config FILE --asset NAME SESSION.mcap
//! [--clearance-um X] [--eccentricity-m Y] [--json]`: commissions an
//! asset's twin on a recorded healthy baseline and writes
//! `<state_dir>/commissioning/<asset>.json` (docs/twin.md, "Commissioning").

use super::CliError;
use crate::daemon::commission::{self, Commissioned};
use crate::twin::features::NAMES;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

/// Commission an asset's twin on a healthy baseline recording: calibrate
/// the declared plant parameters, keep the residual as a correction, set
/// the alarm baselines, and recompute the twin's map.
#[derive(Debug, Args)]
pub struct CommissionArgs {
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The asset (its [[asset]] name).
    #[arg(long, value_name = "NAME")]
    pub asset: String,
    /// A recording of the healthy machine (at least 20 windows).
    #[arg(value_name = "SESSION.mcap")]
    pub session: PathBuf,
    #[command(flatten)]
    pub state: StateArgs,
    /// Print the commissioning file's JSON instead of the report.
    #[arg(long)]
    pub json: bool,
}

/// The machine's known state when the baseline was recorded.
#[derive(Debug, Args, Clone, Copy)]
pub struct StateArgs {
    /// Bearing clearance at installation [um] (default: the machine file's).
    #[arg(long, value_name = "UM")]
    pub clearance_um: Option<f64>,
    /// Roller eccentricity at installation [m] (default: the machine file's).
    #[arg(long, value_name = "M")]
    pub eccentricity_m: Option<f64>,
}

impl StateArgs {
    pub fn check(&self) -> Result<(Option<f64>, Option<f64>), CliError> {
        for (arg, v) in [
            ("--clearance-um", self.clearance_um),
            ("--eccentricity-m", self.eccentricity_m),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(CliError::Argument {
                        arg,
                        message: format!("{v} is not a non-negative number"),
                    });
                }
            }
        }
        Ok((self.clearance_um, self.eccentricity_m))
    }
}

pub fn run(a: &CommissionArgs) -> Result<(), CliError> {
    let state = a.state.check()?;
    let s = crate::daemon::load(&a.config)?;
    let started = Instant::now();
    let c = commission::commission(&s, &a.asset, &a.session, state, &super::Bar::at_most("steps"))?;
    let path = commission::write(&s, &a.asset, &c.json)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&c.json).expect("the document serialises")
        );
    } else {
        report(&c);
        println!("written          {}", path.display());
        println!("wall time        {:.1} s", started.elapsed().as_secs_f64());
    }
    Ok(())
}

fn report(c: &Commissioned) {
    let b = &c.baseline;
    let k = &c.calibration;
    println!(
        "baseline         {} windows ({} good), speed {:.1} r/min ({:.1}-{:.1}), velocity {:.2} +- {:.2} mm/s",
        b.windows, b.good_windows, b.speed_rpm.median, b.speed_rpm.min, b.speed_rpm.max, b.velocity_mm_s[0], b.velocity_mm_s[1]
    );
    println!(
        "calibration      chi2 {:.1} -> {:.1} over {} targets, {} iterations ({} model evaluations), {}",
        k.chi2_start, k.chi2, k.targets_used, k.iterations, k.evaluations, k.stop
    );
    for p in &k.parameters {
        let sigma = p.sigma.map_or("-".to_string(), |s| format!("{s:.4}"));
        println!(
            "  {:<40} {:>12.5} -> {:>12.5} +- {sigma} ({:+.1} %)",
            p.key,
            p.nominal,
            p.value,
            100.0 * (p.value / p.nominal - 1.0)
        );
    }
    let sv: Vec<String> = k.singular_relative.iter().map(|v| format!("{v:.3}")).collect();
    println!(
        "singular values  {} (over the largest, {:.3})",
        sv.join(", "),
        k.singular_values.first().copied().unwrap_or(0.0)
    );
    let r = &c.active.correction;
    println!(
        "correction       feature: offset at {:.1} r/min, spread (log), corrected",
        r.speed_ref_rpm
    );
    for (i, name) in NAMES.iter().enumerate() {
        println!(
            "  {name:<8} {:+7.1} %  {:5.1} %  {}",
            100.0 * r.offset[i],
            100.0 * r.spread[i],
            match (r.corrected[i], r.unresolved[i], r.ceiling[i]) {
                (true, ..) => "yes".to_string(),
                (false, Some(n), _) => format!(
                    "no (not detected; the model far under the bound: compared above the noise, {n:.1e} m/s^2)"
                ),
                (false, None, Some(c)) => format!(
                    "no (not detected; the model scaled down {:.0} % to the bound)",
                    100.0 * (1.0 - c.exp())
                ),
                (false, None, None) => "no (not detected)".to_string(),
            }
        );
    }
    if let Some(sp) = &c.active.split {
        println!("per bearing      each sensor's offset against the two-sensor map (log %), bearing 1's / bearing 2's");
        for (i, name) in NAMES.iter().enumerate() {
            let [a, b] = [0, 1].map(|k| &sp.corrections[k]);
            let cell = |c: &crate::twin::commissioned::Correction| match c.corrected[i] {
                true => format!("{:+7.1} %", 100.0 * c.offset[i]),
                false => "      -  ".to_string(),
            };
            println!("  {name:<8} {} / {}", cell(a), cell(b));
        }
        for h in &sp.hypotheses {
            println!(
                "hypothesis       {}: calibration chi^2 {:.2} ({})",
                h.pedestal.label(),
                h.calibration_chi2,
                h.overrides.join(", ")
            );
        }
    }
    println!(
        "ISO alert        {:.2} mm/s (baseline + 0.25 x zone B)",
        r.iso_alert_mm_s
    );
    println!("id               {}", r.id);
}
