//! Bearing defect frequencies from the bearing geometry and the shaft speed.
//!
//! With ball diameter d, pitch diameter D, contact angle phi, N balls and
//! shaft frequency f: FTF = f/2 (1 - d/D cos phi), BPFO = N FTF,
//! BPFI = N f/2 (1 + d/D cos phi), BSF = D/(2d) f (1 - (d/D)^2 cos^2 phi).
//! For the paper's Table 2 radii (outer race R_b, inner race r) d = R_b - r and
//! D = R_b + r, so FTF = f r / (R_b + r), the cage speed of Eq 6, and BPFO is
//! the varying-compliance frequency N_b f_cage.

use rotortwin_model::model::HertzContact;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DefectFrequencies {
    pub ftf_hz: f64,
    pub bpfo_hz: f64,
    pub bpfi_hz: f64,
    pub bsf_hz: f64,
}

pub fn defect_frequencies(
    ball_count: u32,
    ball_d_m: f64,
    pitch_d_m: f64,
    contact_angle_rad: f64,
    shaft_hz: f64,
) -> DefectFrequencies {
    let r = ball_d_m / pitch_d_m * contact_angle_rad.cos();
    let n = ball_count as f64;
    DefectFrequencies {
        ftf_hz: shaft_hz / 2.0 * (1.0 - r),
        bpfo_hz: n * shaft_hz / 2.0 * (1.0 - r),
        bpfi_hz: n * shaft_hz / 2.0 * (1.0 + r),
        bsf_hz: pitch_d_m / (2.0 * ball_d_m) * shaft_hz * (1.0 - r * r),
    }
}

/// Defect frequencies of a bearing described by the paper's race radii.
pub fn from_contact(c: &HertzContact, shaft_hz: f64) -> DefectFrequencies {
    let d = c.outer_race_radius_m - c.inner_race_radius_m;
    let pitch = c.outer_race_radius_m + c.inner_race_radius_m;
    defect_frequencies(c.ball_count, d, pitch, 0.0, shaft_hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand calculation for the 6412 of Table 2 at 300 r/min (5 Hz):
    /// d = 14.9 mm, D = 96.2 mm, d/D = 0.154886; FTF = 2.5 x 0.845114 = 2.11279 Hz,
    /// BPFO = 19 FTF = 40.143 Hz, BPFI = 47.5 x 1.154886 = 54.857 Hz,
    /// BSF = 96.2 / 29.8 x 5 x (1 - 0.023990) = 15.754 Hz.
    #[test]
    fn defect_frequencies_should_match_a_hand_calculation_for_the_6412() {
        // The 6412 of the bundled machine file.
        let c = HertzContact::example();
        let f = from_contact(&c, 5.0);
        assert!((f.ftf_hz - 2.11279).abs() < 1e-4, "{f:?}");
        assert!((f.bpfo_hz - 40.143).abs() < 1e-3);
        assert!((f.bpfi_hz - 54.857).abs() < 1e-3);
        assert!((f.bsf_hz - 15.754).abs() < 1e-3);
        // BPFO is the varying-compliance frequency of the Hertz model.
        assert!((f.bpfo_hz - c.varying_compliance_hz(5.0 * 2.0 * std::f64::consts::PI)).abs() < 1e-9);
    }
}
