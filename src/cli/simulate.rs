//! `rotortwin simulate`: time response of the full nonlinear model, with the
//! paper's figures (time, FFT, phase diagram, Poincare section), CSV and JSON.

use super::{to_json, write_file, CliError, MachineArgs};
use crate::analysis::{amplitude_spectrum, Window};
use crate::model::{NodeIndex, Rotor};
use crate::solve::newmark::{NewmarkOptions, Start};
use crate::solve::response::{first_index, summarize, NodeSummary};
use crate::solve::{TimeOptions, TimeResponse};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, ValueEnum, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum StartArg {
    /// From the static equilibrium under the steady loads.
    Equilibrium,
    /// From u = 0, v = 0 (use --ramp-s to ramp the die load).
    Rest,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Speed [r/min]; default: the machine file's speed_rpm.
    #[arg(long)]
    pub speed_rpm: Option<f64>,
    /// Simulated time [s].
    #[arg(long)]
    pub duration_s: f64,
    /// Time step [s].
    #[arg(long, default_value_t = 1e-4)]
    pub dt_s: f64,
    #[arg(long, value_enum, default_value_t = StartArg::Equilibrium)]
    pub start: StartArg,
    /// Ramp the die load from zero over this time when starting from rest [s].
    #[arg(long, default_value_t = 0.0)]
    pub ramp_s: f64,
    /// Nodes to record (the paper's numbers); default 19 and 2.
    #[arg(long = "node")]
    pub nodes: Vec<usize>,
    /// Pedestals (bearing housings) to record, by the paper's bearing number.
    #[arg(long = "pedestal")]
    pub pedestals: Vec<usize>,
    #[command(flatten)]
    pub integration: super::IntegratorArgs,
    /// Newmark gamma (1/2: average acceleration).
    #[arg(long, default_value_t = 0.5)]
    pub gamma: f64,
    /// Newmark beta (1/4: average acceleration).
    #[arg(long, default_value_t = 0.25)]
    pub beta: f64,
    /// Leave out the first seconds from the analysis (transients).
    #[arg(long, default_value_t = 0.0)]
    pub discard_s: f64,
    /// Record every k-th step.
    #[arg(long, default_value_t = 1)]
    pub output_every: usize,
    /// Output directory for the CSV, the figures and summary.json.
    #[arg(long, default_value = "out/simulate")]
    pub out: PathBuf,
    /// Print the JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
pub struct SimulateOut {
    pub speed_rpm: f64,
    pub duration_s: f64,
    pub dt_s: f64,
    pub start: StartArg,
    /// "fast" or "reference".
    pub integrator: super::IntegratorArg,
    pub discard_s: f64,
    pub steps: usize,
    pub newton_iterations_per_step: f64,
    pub wall_s: f64,
    pub nodes: Vec<NodeSummary>,
}

pub(crate) fn parse_nodes(nodes: &[usize], rotor: &Rotor) -> Result<Vec<NodeIndex>, CliError> {
    let list = if nodes.is_empty() {
        vec![19, 2]
    } else {
        nodes.to_vec()
    };
    list.iter()
        .map(|&n| {
            NodeIndex::from_paper(n)
                .filter(|i| i.index() < rotor.node_count())
                .ok_or_else(|| CliError::Argument {
                    arg: "--node",
                    message: format!("node {n} does not exist; use 1 to {}", rotor.node_count()),
                })
        })
        .collect()
}

pub fn run(a: &SimulateArgs) -> Result<(), CliError> {
    let m = a.machine.load()?;
    let rotor = Rotor::from_machine(&m.file);
    let speed = a.speed_rpm.unwrap_or(m.file.speed_rpm);
    validate(a)?;
    let opts = time_options(a, &rotor, speed)?;
    let wall = std::time::Instant::now();
    let resp = rotor.run_time_response(&opts)?;
    let wall_s = wall.elapsed().as_secs_f64();
    let nodes = summarize(&resp, a.discard_s, 5);
    let out = SimulateOut {
        speed_rpm: speed,
        duration_s: a.duration_s,
        dt_s: a.dt_s,
        start: a.start,
        integrator: a.integration.integrator,
        discard_s: a.discard_s,
        steps: resp.stats.steps,
        newton_iterations_per_step: resp.stats.newton_iterations as f64 / resp.stats.steps.max(1) as f64,
        wall_s,
        nodes,
    };
    write_csv(&resp, &a.out.join("timeseries.csv"))?;
    let json = to_json(&out);
    write_file(&a.out.join("summary.json"), &json)?;
    let files = draw_figures(&resp, &out.nodes, a.discard_s, &m.file.name, &a.out)?;
    if a.json {
        println!("{json}");
    } else {
        print_text(a, &m.file.name, &out, &files);
    }
    Ok(())
}

fn validate(a: &SimulateArgs) -> Result<(), CliError> {
    if !(a.duration_s > 0.0 && a.duration_s.is_finite()) {
        return Err(CliError::Argument {
            arg: "--duration-s",
            message: format!("{} must be > 0", a.duration_s),
        });
    }
    if !(a.dt_s > 0.0 && a.dt_s < a.duration_s) {
        return Err(CliError::Argument {
            arg: "--dt-s",
            message: format!("{} must be > 0 and below the duration", a.dt_s),
        });
    }
    if a.discard_s >= a.duration_s || a.discard_s < 0.0 {
        return Err(CliError::Argument {
            arg: "--discard-s",
            message: "must be >= 0 and below --duration-s".into(),
        });
    }
    Ok(())
}

/// The solver's options from the arguments: the probed nodes and pedestals
/// checked against the rotor.
fn time_options(a: &SimulateArgs, rotor: &Rotor, speed: f64) -> Result<TimeOptions, CliError> {
    let probes = parse_nodes(&a.nodes, rotor)?;
    let mut pedestals = Vec::new();
    for &b in &a.pedestals {
        if b == 0 || b > rotor.bearings.len() || !rotor.has_pedestals() {
            return Err(CliError::Argument {
                arg: "--pedestal",
                message: format!(
                    "bearing {b} has no pedestal; bearings are 1 to {} and need bearings.support = \"hertz-pedestal\"",
                    rotor.bearings.len()
                ),
            });
        }
        pedestals.push(b - 1);
    }
    Ok(TimeOptions {
        newmark: NewmarkOptions {
            dt_s: a.dt_s,
            gamma: a.gamma,
            beta: a.beta,
            ..Default::default()
        },
        start: if a.start == StartArg::Rest {
            Start::Rest
        } else {
            Start::Equilibrium
        },
        ramp_s: a.ramp_s,
        output_every: a.output_every.max(1),
        probes,
        pedestals,
        integrator: a.integration.integrator(),
        ..TimeOptions::new(speed, a.duration_s, a.dt_s)
    })
}

fn print_text(a: &SimulateArgs, machine_name: &str, out: &SimulateOut, files: &[PathBuf]) {
    println!(
        "{}: {} steps of {} s at {} r/min in {:.2} s wall ({:.1} x real time), {:.2} Newton iterations a step",
        machine_name,
        out.steps,
        a.dt_s,
        out.speed_rpm,
        out.wall_s,
        a.duration_s / out.wall_s.max(1e-9),
        out.newton_iterations_per_step
    );
    for n in &out.nodes {
        let label = match n.pedestal {
            Some(b) => format!("pedestal {b}"),
            None => format!("node {:>2}", n.node),
        };
        println!(
            "{label}: max |x| {:.4} mm, max |y| {:.4} mm; mean ({:.4}, {:.4}) mm; p-p ({:.3}, {:.3}) um; x: {:?}",
            n.max_abs_x_m * 1e3,
            n.max_abs_y_m * 1e3,
            n.mean_x_m * 1e3,
            n.mean_y_m * 1e3,
            n.pp_x_m * 1e6,
            n.pp_y_m * 1e6,
            n.motion
        );
        let pk: Vec<String> = n
            .peaks_x
            .iter()
            .map(|p| format!("{:.2} Hz {:.3} um", p.frequency_hz, p.amplitude_m * 1e6))
            .collect();
        println!("         x peaks: {}", pk.join(", "));
    }
    for f in files {
        println!("wrote {}", f.display());
    }
    println!("wrote {}", a.out.join("timeseries.csv").display());
    println!("wrote {}", a.out.join("summary.json").display());
}

/// `n19` for node 19, `p1` for the pedestal of bearing 1.
fn probe_tag(node: usize, pedestal: Option<usize>) -> String {
    match pedestal {
        Some(b) => format!("p{b}"),
        None => format!("n{node}"),
    }
}

fn write_csv(resp: &TimeResponse, path: &std::path::Path) -> Result<(), CliError> {
    let mut s = String::from("t_s");
    for p in &resp.probes {
        let tag = probe_tag(p.node, p.pedestal);
        let _ = write!(s, ",{tag}_x_m,{tag}_y_m,{tag}_ax_m_per_s2,{tag}_ay_m_per_s2");
    }
    s.push('\n');
    for (i, t) in resp.t_s.iter().enumerate() {
        let _ = write!(s, "{t:.7}");
        for p in &resp.probes {
            let _ = write!(
                s,
                ",{:e},{:e},{:e},{:e}",
                p.x_m[i], p.y_m[i], p.ax_m_per_s2[i], p.ay_m_per_s2[i]
            );
        }
        s.push('\n');
    }
    write_file(path, &s)
}

pub(crate) fn draw_figures(
    resp: &TimeResponse,
    nodes: &[NodeSummary],
    discard_s: f64,
    name: &str,
    dir: &std::path::Path,
) -> Result<Vec<PathBuf>, CliError> {
    let i0 = first_index(resp, discard_s);
    let fs = 1.0 / resp.sample_dt_s;
    let mut files = Vec::new();
    for (p, sm) in resp.probes.iter().zip(nodes) {
        let (what, stem) = match p.pedestal {
            Some(b) => (format!("pedestal of bearing {b}"), format!("pedestal{b}")),
            None => (format!("node {}", p.node), format!("node{}", p.node)),
        };
        for (axis, x, v, pts) in [
            ("x", &p.x_m, &p.vx_m_per_s, &sm.poincare_x),
            ("y", &p.y_m, &p.vy_m_per_s, &sm.poincare_y),
        ] {
            let spec = amplitude_spectrum(&x[i0..], fs, Window::Hann);
            let fig = crate::plot::response::ResponseFigure {
                title: format!("{name}: {what} {axis}, {} r/min", resp.speed_rpm),
                t_s: &resp.t_s[i0..],
                x_m: &x[i0..],
                v_m_per_s: &v[i0..],
                spectrum_hz: &spec.frequency_hz,
                spectrum_m: &spec.amplitude,
                poincare: pts,
                f_max_hz: (fs / 2.0).min(1000.0),
            };
            files.extend(crate::plot::response::draw(&fig, dir, &format!("{stem}_{axis}"))?);
        }
        files.extend(crate::plot::response::draw_orbit(
            &format!("{name}: {what} orbit, {} r/min", resp.speed_rpm),
            &p.x_m[i0..],
            &p.y_m[i0..],
            dir,
            &format!("{stem}_orbit"),
        )?);
    }
    Ok(files)
}
