//! `rotortwin check`: validate a machine file and summarise the model it
//! builds, or validate a daemon config and every machine file it names.

use super::{CliError, MachineArgs};
use crate::model::Rotor;
use clap::Args;

/// Validate a machine file (`--machine`) or a daemon config and every
/// machine file it names (`--config`), without running anything.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The machine file to check.
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "config",
        conflicts_with = "config"
    )]
    pub machine: Option<std::path::PathBuf>,
    /// Machine-file overrides KEY=VALUE (with --machine).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The daemon config to check (configs/rotortwin.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
}

fn check_config(path: &std::path::Path) -> Result<(), CliError> {
    let s = crate::daemon::load(path)?;
    println!("{}: OK", path.display());
    match &s.mqtt {
        Some(m) => println!(
            "  mqtt             {}:{} ({:?}{}), client id {}",
            m.host,
            m.port,
            m.protocol,
            if m.tls.is_some() { ", TLS" } else { "" },
            m.client_id
        ),
        None => println!("  mqtt             none (replay only)"),
    }
    match s.metrics_listen {
        Some(a) => println!("  metrics          http://{a}/metrics"),
        None => println!("  metrics          off"),
    }
    println!("  state dir        {}", s.state_dir.display());
    let ops: Vec<&String> = s.commands.keys.0.keys().collect();
    if ops.is_empty() {
        println!("  commands         none taken (no [commands] keys_file)");
    } else {
        println!(
            "  commands         signed by {} operator(s): {} (max age {} s)",
            ops.len(),
            ops.iter().map(|o| o.as_str()).collect::<Vec<_>>().join(", "),
            s.commands.max_age_s
        );
    }
    for a in &s.assets {
        println!(
            "  asset {:<10} machine {} (sha256 {}), speed {}",
            a.name,
            a.machine.path.display(),
            &a.machine.source_sha256[..12],
            a.speed_topic
                .as_deref()
                .map(|t| format!("from {t}"))
                .unwrap_or(format!("fixed {} r/min", a.fixed_rpm))
        );
        for sn in &a.sensors {
            let axes: Vec<String> = sn
                .axes
                .iter()
                .map(|m| {
                    format!(
                        "{}->{}{}",
                        ['x', 'y', 'z'][m.sensor_axis],
                        if m.sign < 0.0 { "-" } else { "+" },
                        m.direction.label()
                    )
                })
                .collect();
            println!(
                "    sensor {} node {} ({:?}) on {} [{:?}] axes {}",
                sn.id,
                sn.node,
                sn.location,
                sn.topic,
                sn.format,
                axes.join(" ")
            );
        }
        println!("    twin           {}", commissioning_line(a));
        println!("    clearance      {}", clearance_line(a));
    }
    Ok(())
}

/// Whether the twin estimates clearance per bearing (a sensor at each) or
/// one combined value.
fn clearance_line(a: &crate::daemon::config::Asset) -> String {
    use crate::daemon::config::Commissioning;
    match a.split_sensors {
        None => "one value for both bearings (no x/y pedestal sensor at each bearing)".into(),
        Some([s1, s2]) => {
            let refs = match &a.commissioning {
                Commissioning::Active(c) if c.split.is_some() => "commissioned references".to_string(),
                Commissioning::Active(c) => format!(
                    "references learnt from the first windows ({})",
                    c.split_unused
                        .as_deref()
                        .unwrap_or("the commissioning was made with one sensor")
                ),
                _ => "references learnt from the first windows".to_string(),
            };
            format!(
                "per bearing, from {} (node {}) and {} (node {}); {refs}",
                a.sensors[s1].id, a.sensors[s1].node, a.sensors[s2].id, a.sensors[s2].node
            )
        }
    }
}

/// What the asset's twin runs on: its commissioning, or why none.
fn commissioning_line(a: &crate::daemon::config::Asset) -> String {
    use crate::daemon::config::Commissioning;
    match &a.commissioning {
        Commissioning::None => {
            "uncommissioned (no commissioning file; `rotortwin commission` makes one)".to_string()
        }
        Commissioning::Unusable { file, reason } => {
            format!("uncommissioned: {} is not used: {reason}", file.display())
        }
        Commissioning::Active(c) => {
            let hypotheses: Vec<String> = c
                .split
                .iter()
                .flat_map(|sc| sc.hypotheses.iter().map(|h| h.pedestal.label()))
                .collect();
            let weighed = match hypotheses.is_empty() {
                true => String::new(),
                false => format!("; pedestal hypotheses weighed: {}", hypotheses.join(", ")),
            };
            format!(
                "commissioned by {} (id {:.16}), state {:.1} um / {:.5} m, ISO alert {:.2} mm/s{weighed}",
                c.file
                    .as_ref()
                    .map_or("this process".into(), |f| f.display().to_string()),
                c.correction.id,
                c.correction.state.clearance_m * 1e6,
                c.correction.state.eccentricity_m,
                c.correction.iso_alert_mm_s
            )
        }
    }
}

pub fn run(a: &CheckArgs) -> Result<(), CliError> {
    if let Some(c) = &a.config {
        return check_config(c);
    }
    let machine = MachineArgs {
        machine: a
            .machine
            .clone()
            .expect("clap requires --machine without --config"),
        set: a.set.clone(),
    };
    let m = machine.load()?;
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
    let sense = match f.rotation {
        crate::machine::Rotation::Ccw => "ccw (spin about +z)",
        crate::machine::Rotation::Cw => "cw (spin about -z)",
    };
    println!("  rotation         {sense}, seen from the die end");
    Ok(())
}
