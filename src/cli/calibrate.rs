//! `rotortwin calibrate`: fits free machine-file parameters to measured
//! targets (docs/calibration.md). The engine is `rotortwin_model::calibrate`;
//! here the files are read and written, the clock read, the bar drawn.

use super::{to_json, write_file, Bar, CliError};
use crate::calibrate::{self, report::Report};
use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Machine file (TOML), e.g. configs/szlh420.toml.
    #[arg(long, value_name = "FILE")]
    pub machine: PathBuf,
    /// Calibration spec (TOML): free parameters, targets, runs
    /// (e.g. configs/calibration/example.toml).
    #[arg(long, value_name = "SPEC.toml")]
    pub spec: PathBuf,
    /// Output directory: results.json, calibrated.toml, residuals.svg/png.
    #[arg(long, default_value = "out/calibrate")]
    pub out: PathBuf,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct CalibrateOut<'a> {
    machine: &'a Path,
    spec: &'a Path,
    calibrated_machine: PathBuf,
    wall_s: f64,
    #[serde(flatten)]
    report: &'a Report,
}

pub fn run(a: &CalibrateArgs) -> Result<(), CliError> {
    let machine = crate::files::load_machine(&a.machine, &[])?;
    let text = String::from_utf8_lossy(&machine.source).into_owned();
    let spec_text = std::fs::read_to_string(&a.spec).map_err(|source| CliError::Read {
        path: a.spec.clone(),
        source,
    })?;
    let (spec, problem) = calibrate::prepare(&spec_text, &a.spec, &text, &a.machine)?;
    let wall = std::time::Instant::now();
    let report = calibrate::calibrate(
        &problem,
        &spec.solver,
        &text,
        &a.machine,
        &Bar::at_most("iterations"),
    )?;
    let wall_s = wall.elapsed().as_secs_f64();
    let calibrated = calibrate::calibrated_machine(&text, &report, &a.spec.display().to_string())?;
    let calibrated_path = a.out.join("calibrated.toml");
    write_file(&calibrated_path, &calibrated)?;
    let out = CalibrateOut {
        machine: &a.machine,
        spec: &a.spec,
        calibrated_machine: calibrated_path,
        wall_s,
        report: &report,
    };
    let json = to_json(&out);
    write_file(&a.out.join("results.json"), &json)?;
    let names: Vec<String> = report.residuals.iter().map(|r| r.target.clone()).collect();
    let before: Vec<f64> = report.residuals.iter().map(|r| r.before_sigmas).collect();
    let after: Vec<f64> = report.residuals.iter().map(|r| r.after_sigmas).collect();
    let fig = crate::plot::calibration::ResidualFigure {
        title: format!(
            "{}: calibration residuals, chi2 {:.3} -> {:.3}",
            machine.file.name, report.chi2_before, report.chi2_after
        ),
        names: &names,
        before: &before,
        after: &after,
    };
    let files = crate::plot::calibration::draw(&fig, &a.out, "residuals")?;
    if a.json {
        println!("{json}");
    } else {
        print_text(&out, &machine.file.name);
        for f in files
            .iter()
            .chain([&out.calibrated_machine, &a.out.join("results.json")])
        {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}

/// A number in 4 significant digits, or "-" for none.
fn num(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.4e}"))
}

fn print_text(out: &CalibrateOut, name: &str) {
    let r = out.report;
    println!(
        "{name}: {} parameter(s) to {} target(s): {} after {} iterations, {} model evaluations, {:.1} s wall",
        r.parameters.len(),
        r.residuals.len(),
        if r.converged { "converged" } else { "NOT converged" },
        r.iterations,
        r.evaluations,
        out.wall_s
    );
    println!(
        "chi2 {:.4} -> {:.4}, dof {}, covariance scale {:.3} (stop: {:?})",
        r.chi2_before, r.chi2_after, r.dof, r.covariance_scale, r.stop
    );
    println!(
        "\n{:<44} {:>12} {:>12} {:>12}  note",
        "parameter", "start", "fitted", "std error"
    );
    for p in &r.parameters {
        let note = match (p.at_bound, p.identifiable) {
            (Some(b), _) => format!("at the {b:?} bound").to_lowercase(),
            (None, false) => "not identifiable".into(),
            _ => String::new(),
        };
        println!(
            "{:<44} {:>12} {:>12} {:>12}  {note}",
            p.key,
            num(Some(p.start)),
            num(Some(p.value)),
            num(p.standard_error)
        );
    }
    for p in &r.priors {
        println!(
            "  prior on {}: {} +- {}, {:+.2} -> {:+.2} sigma",
            p.key,
            num(Some(p.value)),
            num(Some(p.sigma)),
            p.before_sigmas,
            p.after_sigmas
        );
    }
    println!("\ncorrelation");
    for (k, row) in r.correlation.keys.iter().zip(&r.correlation.matrix) {
        let cells: Vec<String> = row
            .iter()
            .map(|c| c.map_or("     -".into(), |c| format!("{c:+.3}")))
            .collect();
        println!("  {:<44} {}", k, cells.join(" "));
    }
    let sv: Vec<String> = r
        .singular_values
        .iter()
        .map(|s| {
            format!(
                "{:.3e} ({:.1e}){}",
                s.value,
                s.relative,
                if s.identifiable { "" } else { " weak" }
            )
        })
        .collect();
    println!("\nsingular values of the scaled Jacobian: {}", sv.join(", "));
    if !r.not_identifiable.is_empty() {
        println!(
            "NOT identifiable from the targets: {}",
            r.not_identifiable.join(", ")
        );
    }
    print_residuals(r);
}

fn print_residuals(r: &Report) {
    println!(
        "\n{:<44} {:>6} {:>12} {:>10} {:>12} {:>12} {:>8} {:>8}",
        "target", "unit", "measured", "sigma", "before", "after", "before", "after"
    );
    for t in &r.residuals {
        println!(
            "{:<44} {:>6} {:>12.5e} {:>10.3e} {:>12.5e} {:>12.5e} {:>7.2}s {:>7.2}s",
            t.target,
            format!("{:?}", t.unit).to_lowercase(),
            t.measured,
            t.sigma,
            t.before,
            t.after,
            t.before_sigmas,
            t.after_sigmas
        );
    }
}
