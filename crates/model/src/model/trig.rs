//! `sin` and `cos` of one argument together, for the force models' phase
//! angles (the cages, the gear's mesh phase, the unbalance), which the fast
//! integrator evaluates four times a step.
//!
//! glibc's `sincos` is correct for every argument, which costs about 120
//! instructions a call (callgrind; 6 % of a fast-integrator step); the
//! angles here are below 1e5 rad for the first half minute of a run at the
//! mesh frequency, and for that range a two-constant Cody-Waite reduction by
//! pi/2 and fdlibm's minimax polynomials on [-pi/4, pi/4] give the same
//! values to within an ulp in about 40 instructions. Larger arguments (and
//! NaN and infinities) go to the standard library.

/// (sin x, cos x), within 2.5e-16 of the standard library's for |x| < 1e5
/// (test below), the standard library's beyond.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // NaN fails every comparison: it goes to the standard library too.
    if x.abs() >= 1e5 || x.is_nan() {
        return x.sin_cos();
    }
    const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
    // pi/2 in two parts: the first 33 bits (k * PIO2_1 is exact for
    // |k| < 2^20) and the rest to double precision (fdlibm's pio2_1, pio2_1t).
    const PIO2_1: f64 = 1.570_796_326_734_125_6;
    const PIO2_1T: f64 = 6.077_100_506_506_192e-11;
    // Round to nearest without a libm call: adding 1.5 * 2^52 leaves the
    // integer part in the mantissa (|x 2/pi| < 2^51).
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let kf = (x * TWO_OVER_PI + SHIFT) - SHIFT;
    let r = (x - kf * PIO2_1) - kf * PIO2_1T;
    let z = r * r;
    // fdlibm __kernel_sin and __kernel_cos coefficients.
    let s = r + r
        * z
        * (-1.666_666_666_666_663_2e-1
            + z * (8.333_333_333_322_49e-3
                + z * (-1.984_126_982_985_795e-4
                    + z * (2.755_731_370_707_006_8e-6
                        + z * (-2.505_076_025_340_686_3e-8 + z * 1.589_690_995_211_55e-10)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let p = z
        * z
        * (4.166_666_666_666_66e-2
            + z * (-1.388_888_888_887_411e-3
                + z * (2.480_158_728_947_673e-5
                    + z * (-2.755_731_435_139_066_3e-7
                        + z * (2.087_572_321_298_175e-9 + z * -1.135_964_755_778_819_5e-11)))));
    let c = w + (((1.0 - w) - hz) + p);
    match (kf as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the standard library at 400 000 arguments spread over
    /// [-1e5, 1e5] (log-uniform magnitudes from 1e-12, both signs, and the
    /// multiples of pi/4 where the reduction switches quadrant): within
    /// 2.5e-16 absolute, a little over an ulp of values near 1. Beyond 1e5,
    /// and for NaN and infinities, the standard library's values themselves.
    #[test]
    fn sin_cos_should_match_the_standard_library_within_an_ulp() {
        let mut seed = 11u64;
        let mut rnd = || crate::rng::uniform(&mut seed);
        let mut worst: f64 = 0.0;
        let mut check = |x: f64| {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        };
        for _ in 0..200_000 {
            let mag = 10f64.powf(-12.0 + 17.0 * rnd());
            check(if rnd() < 0.5 { mag } else { -mag });
        }
        for k in -100_000..100_000 {
            check(k as f64 * std::f64::consts::FRAC_PI_4 * 0.5);
        }
        println!("largest difference {worst:e}");
        assert!(worst < 2.5e-16, "{worst:e}");
        for x in [1e5, -3e7, 1e300, f64::INFINITY] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!(s.to_bits() == s0.to_bits() && c.to_bits() == c0.to_bits(), "{x}");
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
    }
}
