//! `rotortwin check`: validate a machine file and summarise the model it builds.

use super::{CliError, MachineArgs};
use crate::model::Rotor;
use clap::Args;

#[derive(Debug, Args)]
pub struct CheckArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
}

pub fn run(a: &CheckArgs) -> Result<(), CliError> {
    let m = a.machine.load()?;
    let rotor = Rotor::from_machine(&m.file);
    let (alpha, beta) = m.rayleigh();
    let f = &m.file;
    println!("{}: OK ({})", m.path.display(), f.name);
    println!("  sha256           {}", m.source_sha256);
    if !m.overrides.is_empty() {
        let keys: Vec<String> = m
            .overrides
            .iter()
            .map(|o| format!("{}={}", o.key, o.value))
            .collect();
        println!("  overrides        {}", keys.join(", "));
    }
    println!(
        "  shaft            {} elements, {} nodes, length {:.1} mm",
        rotor.elements.len(),
        rotor.node_count(),
        rotor.node_z_m.last().copied().unwrap_or(0.0) * 1e3
    );
    println!(
        "  mass             {:.1} kg (shaft and gear)",
        rotor.rotor_mass_kg()
    );
    println!(
        "  DOFs             {} (half-bandwidth {})",
        rotor.dofs.n(),
        rotor.half_bandwidth()
    );
    println!("  support          {}", f.bearings.support);
    for b in &rotor.bearings {
        println!(
            "  bearing {}        {} at node {}, clearance {} um",
            b.number,
            b.designation,
            b.node.paper(),
            b.contact.clearance_m * 1e6
        );
    }
    println!("  gear             node {}, {} kg", f.gear.node, f.gear.mass_kg);
    println!(
        "  die              node {}, e = {} m, {} roller(s)",
        f.die.node, f.die.eccentricity_m, f.die.roller_count
    );
    println!(
        "  damping          profile {:?}: alpha0 = {alpha} 1/s, beta0 = {beta} s",
        f.damping.profile
    );
    println!("  speed            {} r/min", f.speed_rpm);
    Ok(())
}
