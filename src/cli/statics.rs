//! `rotortwin static`: static equilibrium under the steady loads and bearing reactions.

use super::{to_json, CliError, MachineArgs};
use crate::machine::SupportModel;
use crate::model::{NodeIndex, Rotor, DOF_TX, DOF_TY, DOF_X, DOF_Y};
use crate::solve::statics::StaticSolution;
use clap::Args;
use serde::Serialize;

#[derive(Debug, Args)]
pub struct StaticArgs {
    #[command(flatten)]
    pub machine: MachineArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct NodeOut {
    node: usize,
    z_m: f64,
    x_m: f64,
    y_m: f64,
    theta_x_rad: f64,
    theta_y_rad: f64,
}

#[derive(Serialize)]
struct ReactionOut {
    bearing: usize,
    fx_n: f64,
    fy_n: f64,
}

#[derive(Serialize)]
struct PedestalOut {
    bearing: usize,
    x_m: f64,
    y_m: f64,
    loaded_balls: u32,
}

#[derive(Serialize)]
struct StaticOut {
    support: SupportModel,
    nonlinear: bool,
    newton_iterations: usize,
    nodes: Vec<NodeOut>,
    reactions: Vec<ReactionOut>,
    pedestals: Vec<PedestalOut>,
}

pub fn run(a: &StaticArgs) -> Result<(), CliError> {
    let m = a.machine.load()?;
    let rotor = Rotor::from_machine(&m.file);
    let st = rotor.run_static()?;
    let out = static_out(&rotor, &st, m.file.bearings.support);
    if a.json {
        println!("{}", to_json(&out));
    } else {
        print_table(&m.file.name, &out);
    }
    Ok(())
}

/// The equilibrium as printed: every node's displacement, the bearing
/// reactions and the pedestals' displacement.
fn static_out(rotor: &Rotor, st: &StaticSolution, support: SupportModel) -> StaticOut {
    let d = &rotor.dofs;
    let nodes: Vec<NodeOut> = (0..rotor.node_count())
        .map(|i| {
            let n = NodeIndex::from_index(i);
            NodeOut {
                node: n.paper(),
                z_m: rotor.node_z_m[i],
                x_m: st.u[d.node(n, DOF_X)],
                y_m: st.u[d.node(n, DOF_Y)],
                theta_x_rad: st.u[d.node(n, DOF_TX)],
                theta_y_rad: st.u[d.node(n, DOF_TY)],
            }
        })
        .collect();
    let pedestals = rotor
        .bearings
        .iter()
        .enumerate()
        .filter_map(|(bi, b)| {
            let px = d.pedestal(bi, 0)?;
            let py = d.pedestal(bi, 1)?;
            Some(PedestalOut {
                bearing: b.number,
                x_m: st.u[px],
                y_m: st.u[py],
                loaded_balls: st.contacts.get(bi).map(|c| c.loaded_balls).unwrap_or(0),
            })
        })
        .collect();
    StaticOut {
        support,
        nonlinear: st.nonlinear,
        newton_iterations: st.iterations,
        nodes,
        reactions: st
            .reactions
            .iter()
            .map(|r| ReactionOut {
                bearing: r.bearing,
                fx_n: r.fx_n,
                fy_n: r.fy_n,
            })
            .collect(),
        pedestals,
    }
}

fn print_table(machine_name: &str, out: &StaticOut) {
    println!(
        "{}: static equilibrium under the steady loads ({} supports{})",
        machine_name,
        out.support,
        if out.nonlinear {
            format!(", Newton {} iterations", out.newton_iterations)
        } else {
            String::new()
        }
    );
    println!(
        "{:>4} {:>9} {:>12} {:>12} {:>13} {:>13}",
        "node", "z [mm]", "x [um]", "y [um]", "theta_x [urad]", "theta_y [urad]"
    );
    for n in &out.nodes {
        println!(
            "{:>4} {:>9.1} {:>12.4} {:>12.4} {:>13.4} {:>13.4}",
            n.node,
            n.z_m * 1e3,
            n.x_m * 1e6,
            n.y_m * 1e6,
            n.theta_x_rad * 1e6,
            n.theta_y_rad * 1e6
        );
    }
    for r in &out.reactions {
        println!(
            "bearing {}: fx = {:.2} N, fy = {:.2} N (force on the shaft)",
            r.bearing, r.fx_n, r.fy_n
        );
    }
    for p in &out.pedestals {
        println!(
            "pedestal {}: x = {:.4} um, y = {:.4} um, {} balls loaded",
            p.bearing,
            p.x_m * 1e6,
            p.y_m * 1e6,
            p.loaded_balls
        );
    }
}
