//! `rotortwin sweep`: bifurcation diagram over any machine-file key, in
//! parallel over the cores, with a progress bar.

use super::simulate::parse_nodes;
use super::{to_json, write_file, CliError, MachineArgs};
use crate::analysis::Motion;
use crate::machine::{Machine, Override};
use crate::model::{NodeIndex, Rotor};
use crate::solve::response::summarize;
use crate::solve::TimeOptions;
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Machine-file key to vary (dotted, 1-based numbers), e.g. bearings.1.clearance_um.
    #[arg(long)]
    pub param: String,
    #[arg(long)]
    pub from: f64,
    #[arg(long)]
    pub to: f64,
    /// Number of parameter values, from FROM to TO inclusive.
    #[arg(long)]
    pub steps: usize,
    /// Node whose Poincare points are drawn (paper's number).
    #[arg(long, default_value_t = 19)]
    pub node: usize,
    /// Simulated time of each run [s].
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    /// Transient left out of each run [s].
    #[arg(long, default_value_t = 2.0)]
    pub discard_s: f64,
    #[arg(long, default_value_t = 1e-4)]
    pub dt_s: f64,
    /// Speed [r/min]; default: the machine file's speed_rpm.
    #[arg(long)]
    pub speed_rpm: Option<f64>,
    /// Also vary these keys together with --param (e.g. both bearings' clearance).
    #[arg(long = "with")]
    pub with: Vec<String>,
    #[command(flatten)]
    pub integration: super::IntegratorArgs,
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct PointOut {
    value: f64,
    poincare_x_m: Vec<f64>,
    poincare_y_m: Vec<f64>,
    max_abs_x_m: f64,
    max_abs_y_m: f64,
    mean_x_m: f64,
    mean_y_m: f64,
    pp_x_m: f64,
    pp_y_m: f64,
    motion: Motion,
    motion_y: Motion,
}

#[derive(Serialize)]
struct SweepOut {
    param: String,
    node: usize,
    speed_rpm: f64,
    duration_s: f64,
    discard_s: f64,
    dt_s: f64,
    wall_s: f64,
    points: Vec<PointOut>,
}

pub fn run(a: &SweepArgs) -> Result<(), CliError> {
    validate(a)?;
    let base = a.machine.load()?;
    let (values, machines) = variants(a, &base)?;
    let speed = a.speed_rpm.unwrap_or(base.file.speed_rpm);
    let node = parse_nodes(&[a.node], &Rotor::from_machine(&base.file))?[0];
    let bar = indicatif::ProgressBar::new(values.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("sweep {bar:40} {pos}/{len} runs [{elapsed}<{eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let wall = std::time::Instant::now();
    let results: Vec<Result<PointOut, CliError>> = machines
        .par_iter()
        .zip(values.par_iter())
        .map(|(m, &value)| {
            let p = run_point(a, m, value, speed, node)?;
            bar.inc(1);
            Ok(p)
        })
        .collect();
    bar.finish_and_clear();
    let points = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let out = SweepOut {
        param: a.param.clone(),
        node: a.node,
        speed_rpm: speed,
        duration_s: a.duration_s,
        discard_s: a.discard_s,
        dt_s: a.dt_s,
        wall_s: wall.elapsed().as_secs_f64(),
        points,
    };
    let (json, files) = write_outputs(a, &out, &base.file.name)?;
    if a.json {
        println!("{json}");
    } else {
        print_text(a, &out, &files);
    }
    Ok(())
}

fn validate(a: &SweepArgs) -> Result<(), CliError> {
    if a.steps < 2 {
        return Err(CliError::Argument {
            arg: "--steps",
            message: "need at least 2 parameter values".into(),
        });
    }
    if !(a.discard_s >= 0.0 && a.discard_s < a.duration_s) {
        return Err(CliError::Argument {
            arg: "--discard-s",
            message: "must be >= 0 and below --duration-s".into(),
        });
    }
    Ok(())
}

/// The swept values and one machine per value, every variant validated
/// before running anything, so a bad key fails at once.
fn variants(a: &SweepArgs, base: &Machine) -> Result<(Vec<f64>, Vec<Machine>), CliError> {
    let values: Vec<f64> = (0..a.steps)
        .map(|i| a.from + (a.to - a.from) * i as f64 / (a.steps - 1) as f64)
        .collect();
    let mut machines = Vec::with_capacity(values.len());
    for v in &values {
        let mut o = base.overrides.clone();
        for key in std::iter::once(&a.param).chain(&a.with) {
            o.push(Override::parse(&format!("{key}={v}"))?);
        }
        machines.push(crate::files::load_machine(&base.path, &o)?);
    }
    Ok((values, machines))
}

/// One run of the sweep: the time response at `value`, summarised at `node`.
fn run_point(
    a: &SweepArgs,
    m: &Machine,
    value: f64,
    speed: f64,
    node: NodeIndex,
) -> Result<PointOut, CliError> {
    let rotor = Rotor::from_machine(&m.file);
    let opts = TimeOptions {
        probes: vec![node],
        integrator: a.integration.integrator(),
        ..TimeOptions::new(speed, a.duration_s, a.dt_s)
    };
    let resp = rotor.run_time_response(&opts)?;
    let s = summarize(&resp, a.discard_s, 3).remove(0);
    Ok(PointOut {
        value,
        poincare_x_m: s.poincare_x.iter().map(|p| p.0).collect(),
        poincare_y_m: s.poincare_y.iter().map(|p| p.0).collect(),
        max_abs_x_m: s.max_abs_x_m,
        max_abs_y_m: s.max_abs_y_m,
        mean_x_m: s.mean_x_m,
        mean_y_m: s.mean_y_m,
        pp_x_m: s.pp_x_m,
        pp_y_m: s.pp_y_m,
        motion: s.motion,
        motion_y: s.motion_y,
    })
}

/// bifurcation.csv, bifurcation.json and the figure; returns the JSON and
/// the figure's files.
fn write_outputs(
    a: &SweepArgs,
    out: &SweepOut,
    machine_name: &str,
) -> Result<(String, Vec<PathBuf>), CliError> {
    let mut csv = String::from("value,axis,poincare_m\n");
    for p in &out.points {
        for v in &p.poincare_x_m {
            let _ = writeln!(csv, "{},x,{:e}", p.value, v);
        }
        for v in &p.poincare_y_m {
            let _ = writeln!(csv, "{},y,{:e}", p.value, v);
        }
    }
    write_file(&a.out.join("bifurcation.csv"), &csv)?;
    let json = to_json(out);
    write_file(&a.out.join("bifurcation.json"), &json)?;
    let runs: Vec<(f64, Vec<f64>, Vec<f64>)> = out
        .points
        .iter()
        .map(|p| {
            let about = |v: &[f64], m: f64| v.iter().map(|x| x - m).collect::<Vec<f64>>();
            (
                p.value,
                about(&p.poincare_x_m, p.mean_x_m),
                about(&p.poincare_y_m, p.mean_y_m),
            )
        })
        .collect();
    let fig = crate::plot::bifurcation::BifurcationFigure {
        title: format!(
            "{}: bifurcation over {} at node {}, {} r/min, about each run's mean",
            machine_name, a.param, a.node, out.speed_rpm
        ),
        param_label: a.param.clone(),
        runs: &runs,
    };
    let files = crate::plot::bifurcation::draw(&fig, &a.out, "bifurcation")?;
    Ok((json, files))
}

fn print_text(a: &SweepArgs, out: &SweepOut, files: &[PathBuf]) {
    for p in &out.points {
        println!(
            "{} = {}: max |x| {:.4} mm, max |y| {:.4} mm, p-p ({:.3}, {:.3}) um, {:?}",
            a.param,
            p.value,
            p.max_abs_x_m * 1e3,
            p.max_abs_y_m * 1e3,
            p.pp_x_m * 1e6,
            p.pp_y_m * 1e6,
            p.motion
        );
    }
    for f in files {
        println!("wrote {}", f.display());
    }
    println!("wrote {}", a.out.join("bifurcation.csv").display());
    println!("wrote {}", a.out.join("bifurcation.json").display());
    println!("{} runs in {:.1} s wall", out.points.len(), out.wall_s);
}
