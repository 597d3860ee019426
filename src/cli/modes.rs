//! `rotortwin modes`: complex modal analysis at one speed.

use super::{to_json, CliError, MachineArgs};
use crate::model::Rotor;
use crate::solve::modal::ModalOptions;
use clap::Args;

#[derive(Debug, Args)]
pub struct ModesArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Speed [r/min]; default: the machine file's speed_rpm.
    #[arg(long)]
    pub speed_rpm: Option<f64>,
    /// Number of modes to report.
    #[arg(long, default_value_t = 12)]
    pub count: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &ModesArgs) -> Result<(), CliError> {
    let m = a.machine.load()?;
    let speed = a.speed_rpm.unwrap_or(m.file.speed_rpm);
    if !(speed.is_finite() && speed >= 0.0) {
        return Err(CliError::Argument {
            arg: "--speed-rpm",
            message: format!("{speed} is not a speed >= 0"),
        });
    }
    if a.count == 0 {
        return Err(CliError::Argument {
            arg: "--count",
            message: "ask for at least one mode".into(),
        });
    }
    let rotor = Rotor::from_machine(&m.file);
    let res = rotor.run_modal(
        speed,
        ModalOptions {
            count: a.count,
            ..Default::default()
        },
    )?;
    if a.json {
        println!("{}", to_json(&res));
    } else {
        println!(
            "{} at {speed} r/min ({} supports)",
            m.file.name, m.file.bearings.support
        );
        println!(
            "{:>4} {:>12} {:>12} {:>10} {:>10}  whirl",
            "mode", "freq [Hz]", "undamped", "zeta", "log dec"
        );
        for (i, md) in res.modes.iter().enumerate() {
            println!(
                "{:>4} {:>12.3} {:>12.3} {:>10.5} {:>10.5}  {:?}",
                i + 1,
                md.frequency_hz,
                md.undamped_frequency_hz,
                md.damping_ratio,
                md.log_decrement,
                md.whirl
            );
        }
        println!(
            "({} overdamped and {} spurious roots not shown)",
            res.overdamped_roots, res.spurious_roots
        );
        if res.unstable_modes > 0 {
            println!(
                "UNSTABLE: {} mode(s) with negative damping (least damping ratio {:.5})",
                res.unstable_modes, res.min_damping_ratio
            );
        } else {
            println!("stable: least damping ratio {:.5}", res.min_damping_ratio);
        }
    }
    Ok(())
}
