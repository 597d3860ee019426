//! ISO 20816-3 (formerly 10816-3) evaluation zones for broadband velocity RMS
//! on bearing housings (10-1000 Hz), in mm/s.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MachineGroup {
    /// Group 1: 300 kW to 50 MW.
    Group1,
    /// Group 2: 15 kW to 300 kW (a 110 kW pellet mill).
    Group2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Foundation {
    Rigid,
    Flexible,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Zone {
    /// Newly commissioned.
    A,
    /// Unrestricted long-term operation.
    B,
    /// Limited period only.
    C,
    /// Damage likely.
    D,
}

impl Zone {
    /// 1 = A, 2 = B, 3 = C, 4 = D (for gauges).
    pub fn number(self) -> u8 {
        match self {
            Zone::A => 1,
            Zone::B => 2,
            Zone::C => 3,
            Zone::D => 4,
        }
    }
}

/// Zone boundaries A/B, B/C, C/D [mm/s].
pub fn boundaries_mm_per_s(group: MachineGroup, foundation: Foundation) -> [f64; 3] {
    match (group, foundation) {
        (MachineGroup::Group2, Foundation::Rigid) => [1.4, 2.8, 4.5],
        (MachineGroup::Group2, Foundation::Flexible) => [2.3, 4.5, 7.1],
        (MachineGroup::Group1, Foundation::Rigid) => [2.3, 4.5, 7.1],
        (MachineGroup::Group1, Foundation::Flexible) => [3.5, 7.1, 11.0],
    }
}

/// Zone of a velocity RMS [m/s]; a value on a boundary belongs to the upper zone.
pub fn zone(velocity_rms_m_per_s: f64, group: MachineGroup, foundation: Foundation) -> Zone {
    let v = velocity_rms_m_per_s * 1e3;
    let [ab, bc, cd] = boundaries_mm_per_s(group, foundation);
    if v >= cd {
        Zone::D
    } else if v >= bc {
        Zone::C
    } else if v >= ab {
        Zone::B
    } else {
        Zone::A
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Table of the condition-monitoring note (ISO 20816-3).
    #[test]
    fn zone_boundaries_should_follow_the_standard() {
        use Foundation::*;
        use MachineGroup::*;
        assert_eq!(boundaries_mm_per_s(Group2, Rigid), [1.4, 2.8, 4.5]);
        assert_eq!(boundaries_mm_per_s(Group2, Flexible), [2.3, 4.5, 7.1]);
        assert_eq!(boundaries_mm_per_s(Group1, Rigid), [2.3, 4.5, 7.1]);
        assert_eq!(boundaries_mm_per_s(Group1, Flexible), [3.5, 7.1, 11.0]);
        let z = |mm: f64| zone(mm * 1e-3, Group2, Rigid);
        assert_eq!(
            (z(0.0), z(1.39), z(1.4), z(2.79), z(2.8), z(4.49), z(4.5), z(50.0)),
            (
                Zone::A,
                Zone::A,
                Zone::B,
                Zone::B,
                Zone::C,
                Zone::C,
                Zone::D,
                Zone::D
            )
        );
    }
}
