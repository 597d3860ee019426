//! `rotortwin campbell`: Campbell diagram over a speed range.

use super::{to_json, write_file, CliError, MachineArgs};
use crate::model::Rotor;
use crate::solve::modal::ModalOptions;
use clap::Args;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CampbellArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Speed range FROM:TO:STEP [r/min], e.g. 0:3000:100.
    #[arg(long, value_name = "FROM:TO:STEP")]
    pub speeds_rpm: String,
    /// Output directory for campbell.svg/.png/.csv/.json.
    #[arg(long, default_value = "out/campbell")]
    pub out: PathBuf,
    /// Number of modes at each speed.
    #[arg(long, default_value_t = 10)]
    pub count: usize,
    /// Print the JSON result on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Parses FROM:TO:STEP into the list of speeds (TO included when on the grid).
pub fn parse_range(s: &str) -> Result<Vec<f64>, CliError> {
    let bad = |m: String| CliError::Argument {
        arg: "--speeds-rpm",
        message: m,
    };
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 3 {
        return Err(bad(format!("`{s}` is not FROM:TO:STEP (e.g. 0:3000:100)")));
    }
    let v: Vec<f64> = parts
        .iter()
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("`{p}` is not a number")))
        })
        .collect::<Result<_, _>>()?;
    let (from, to, step) = (v[0], v[1], v[2]);
    if !(from >= 0.0 && to >= from && step > 0.0 && from.is_finite() && to.is_finite()) {
        return Err(bad(format!("need 0 <= FROM <= TO and STEP > 0, got {s}")));
    }
    let count = ((to - from) / step + 1e-9).floor() as usize + 1;
    if count > 10_000 {
        return Err(bad(format!("{count} speeds is too many; use a larger STEP")));
    }
    Ok((0..count).map(|i| from + step * i as f64).collect())
}

pub fn run(a: &CampbellArgs) -> Result<(), CliError> {
    let speeds = parse_range(&a.speeds_rpm)?;
    let m = a.machine.load()?;
    let rotor = Rotor::from_machine(&m.file);
    let bar = indicatif::ProgressBar::new(speeds.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("campbell {bar:40} {pos}/{len} speeds [{elapsed}<{eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let res = rotor.run_campbell(
        &speeds,
        ModalOptions {
            count: a.count,
            ..Default::default()
        },
        |k| bar.set_position(k as u64),
    )?;
    bar.finish_and_clear();

    let mut csv =
        String::from("speed_rpm,mode,frequency_hz,undamped_frequency_hz,damping_ratio,log_decrement,whirl\n");
    for p in &res.points {
        for (i, md) in p.modes.iter().enumerate() {
            let _ = writeln!(
                csv,
                "{},{},{:.6},{:.6},{:.8},{:.8},{}",
                p.speed_rpm,
                i + 1,
                md.frequency_hz,
                md.undamped_frequency_hz,
                md.damping_ratio,
                md.log_decrement,
                serde_json::to_value(md.whirl)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default()
            );
        }
    }
    write_file(&a.out.join("campbell.csv"), &csv)?;
    let json = to_json(&res);
    write_file(&a.out.join("campbell.json"), &json)?;
    let title = format!(
        "Campbell diagram: {} ({} supports)",
        m.file.name, m.file.bearings.support
    );
    let files = crate::plot::campbell::draw(&res, &title, &a.out)?;
    if a.json {
        println!("{json}");
    } else {
        for f in &files {
            println!("wrote {}", f.display());
        }
        println!("wrote {}", a.out.join("campbell.csv").display());
        println!("wrote {}", a.out.join("campbell.json").display());
        for c in &res.critical_speeds {
            println!(
                "critical speed: mode {} ({:?}) crosses 1X at {:.1} r/min ({:.2} Hz)",
                c.mode + 1,
                c.whirl,
                c.speed_rpm,
                c.frequency_hz
            );
        }
    }
    Ok(())
}
