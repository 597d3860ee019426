//! How a sensor is mounted on the rotor: which model DOF it sees (pedestal
//! or shaft) and which rotor direction each of its axes measures.

use serde::{Deserialize, Serialize};

/// Which DOF of the model a housing accelerometer sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Location {
    /// The bearing pedestal (housing) DOF at the node.
    Pedestal,
    /// The shaft / outer-ring DOF at the node (no pedestal modelled).
    Shaft,
}

/// A rotor direction a sensor axis maps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    X,
    Y,
    Axial,
}

impl Direction {
    pub fn label(self) -> &'static str {
        match self {
            Direction::X => "x",
            Direction::Y => "y",
            Direction::Axial => "axial",
        }
    }

    /// A signed rotor direction as written in the config (`+x`, `x`, `-x`,
    /// `+y`, `y`, `-y`, `axial`): the direction and its sign.
    pub fn parse_signed(s: &str) -> Option<(Direction, f64)> {
        match s {
            "+x" | "x" => Some((Direction::X, 1.0)),
            "-x" => Some((Direction::X, -1.0)),
            "+y" | "y" => Some((Direction::Y, 1.0)),
            "-y" => Some((Direction::Y, -1.0)),
            "axial" => Some((Direction::Axial, 1.0)),
            _ => None,
        }
    }
}

/// One sensor axis -> (rotor direction, sign).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    pub sensor_axis: usize,
    pub direction: Direction,
    pub sign: f64,
}

impl AxisMap {
    /// The index of a sensor axis named `x`, `y` or `z`.
    pub fn sensor_axis(name: &str) -> Option<usize> {
        match name {
            "x" => Some(0),
            "y" => Some(1),
            "z" => Some(2),
            _ => None,
        }
    }
}
