//! Motion classification from a once-per-period Poincare section.
//!
//! # Method
//! 1. **Periodicity.** The smallest p <= `max_period` such that every point
//!    returns within `tolerance_rel * scale` of itself after p sections:
//!    p = 1 is period-1, p > 1 period-n. `scale` is the size of the orbit
//!    (its peak-to-peak), so the test is independent of units.
//! 2. **0-1 test for chaos** (Gottwald & Melbourne, SIAM J. Appl. Dyn. Syst.
//!    8 (2009) 129-145, the "modified" mean-square displacement with the
//!    oscillatory term removed) on the first coordinate of the section: K
//!    near 1 is chaotic, near 0 regular. K is the median over 100 values of c
//!    drawn from (pi/5, 4 pi/5) with a fixed seed, so the result is repeatable.
//!    Not periodic and K < `k_threshold` (0.5) is quasi-periodic.
//! 3. With fewer than `min_points` sections the 0-1 test is not reliable and a
//!    non-periodic record is reported as undetermined.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    #[serde(rename = "period-1")]
    Period1,
    #[serde(rename = "period-n")]
    PeriodN,
    QuasiPeriodic,
    Chaotic,
    /// Too few Poincare points to tell quasi-periodic from chaotic.
    Undetermined,
}

#[derive(Debug, Clone, Copy)]
pub struct MotionOptions {
    pub tolerance_rel: f64,
    pub max_period: usize,
    pub min_points: usize,
    pub k_threshold: f64,
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions {
            tolerance_rel: 1e-3,
            max_period: 8,
            min_points: 64,
            k_threshold: 0.5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Classification {
    pub motion: Motion,
    /// The period in sections for period-n (1 for period-1).
    pub period: Option<usize>,
    /// K of the 0-1 test, when it was run.
    pub k_01: Option<f64>,
    pub points: usize,
}

/// Classifies the motion from Poincare points; `scale` is the orbit size.
pub fn classify(points: &[(f64, f64)], scale: f64, opts: MotionOptions) -> Classification {
    let n = points.len();
    let tol = opts.tolerance_rel * scale.abs().max(f64::MIN_POSITIVE);
    if n >= 2 {
        for p in 1..=opts.max_period.min(n - 1) {
            // Need at least two full returns to call it periodic.
            if n < 2 * p + 1 && p > 1 {
                break;
            }
            let periodic = (0..n - p).all(|j| {
                let (a, b) = (points[j], points[j + p]);
                (a.0 - b.0).abs() <= tol && (a.1 - b.1).abs() <= tol
            });
            if periodic {
                let motion = if p == 1 { Motion::Period1 } else { Motion::PeriodN };
                return Classification {
                    motion,
                    period: Some(p),
                    k_01: None,
                    points: n,
                };
            }
        }
    }
    if n < opts.min_points {
        return Classification {
            motion: Motion::Undetermined,
            period: None,
            k_01: None,
            points: n,
        };
    }
    let phi: Vec<f64> = points.iter().map(|p| p.0).collect();
    let k = zero_one_k(&phi);
    let motion = if k > opts.k_threshold {
        Motion::Chaotic
    } else {
        Motion::QuasiPeriodic
    };
    Classification {
        motion,
        period: None,
        k_01: Some(k),
        points: n,
    }
}

/// K of the 0-1 test (median over c), on at most 2000 points.
pub fn zero_one_k(phi_in: &[f64]) -> f64 {
    let phi: Vec<f64> = if phi_in.len() > 2000 {
        phi_in[phi_in.len() - 2000..].to_vec()
    } else {
        phi_in.to_vec()
    };
    let n = phi.len();
    if n < 10 {
        return f64::NAN;
    }
    let mean = phi.iter().sum::<f64>() / n as f64;
    let ncut = (n / 10).max(2);
    let mut seed = 0x5DEECE66Du64;
    let mut ks = Vec::with_capacity(100);
    let (mut p, mut q) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..100 {
        let u = crate::rng::uniform(&mut seed);
        let c = std::f64::consts::PI * (0.2 + 0.6 * u);
        let (mut sp, mut sq) = (0.0, 0.0);
        for j in 0..n {
            let (s, co) = ((j as f64 + 1.0) * c).sin_cos();
            sp += phi[j] * co;
            sq += phi[j] * s;
            p[j] = sp;
            q[j] = sq;
        }
        let mut d = Vec::with_capacity(ncut);
        for lag in 1..=ncut {
            let mut m = 0.0;
            for j in 0..n - lag {
                let (dp, dq) = (p[j + lag] - p[j], q[j + lag] - q[j]);
                m += dp * dp + dq * dq;
            }
            m /= (n - lag) as f64;
            let vosc = mean * mean * (1.0 - (lag as f64 * c).cos()) / (1.0 - c.cos());
            d.push(m - vosc);
        }
        ks.push(correlation_with_index(&d));
    }
    ks.retain(|k| k.is_finite());
    if ks.is_empty() {
        return 0.0;
    }
    ks.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    ks[ks.len() / 2]
}

/// Pearson correlation of d(n) with n = 1..len.
fn correlation_with_index(d: &[f64]) -> f64 {
    let n = d.len() as f64;
    let mx = (n + 1.0) / 2.0;
    let my = d.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (i, &y) in d.iter().enumerate() {
        let dx = i as f64 + 1.0 - mx;
        let dy = y - my;
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if syy <= 0.0 {
        return 0.0;
    }
    sxy / (sxx * syy).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Fixed-step RK4 of x'' = f(x, x', t); returns the section (x, x') at t = k T.
    fn rk4_section(
        f: impl Fn(f64, f64, f64) -> f64,
        x0: f64,
        v0: f64,
        period: f64,
        per_period: usize,
        periods: usize,
        discard: usize,
    ) -> (Vec<(f64, f64)>, f64) {
        let h = period / per_period as f64;
        let (mut x, mut v, mut t) = (x0, v0, 0.0);
        let mut pts = Vec::new();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..periods {
            for _ in 0..per_period {
                let k1x = v;
                let k1v = f(x, v, t);
                let k2x = v + 0.5 * h * k1v;
                let k2v = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v, t + 0.5 * h);
                let k3x = v + 0.5 * h * k2v;
                let k3v = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v, t + 0.5 * h);
                let k4x = v + h * k3v;
                let k4v = f(x + h * k3x, v + h * k3v, t + h);
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                t += h;
                if k >= discard {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            if k >= discard {
                pts.push((x, v));
            }
        }
        (pts, hi - lo)
    }

    #[test]
    fn forced_linear_oscillator_should_be_period_1() {
        let (w, z, om) = (2.0, 0.05, 1.3);
        let (pts, scale) = rk4_section(
            |x, v, t| -2.0 * z * w * v - w * w * x + (om * t).cos(),
            0.3,
            0.0,
            2.0 * PI / om,
            200,
            400,
            300,
        );
        let c = classify(&pts, scale, MotionOptions::default());
        assert_eq!(c.motion, Motion::Period1, "{c:?}");
    }

    #[test]
    fn subharmonic_signal_should_be_period_2() {
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|k| {
                let t = 2.0 * PI * k as f64;
                (t.cos() + 0.3 * (0.5 * t).cos(), -t.sin() - 0.15 * (0.5 * t).sin())
            })
            .collect();
        let c = classify(&pts, 2.6, MotionOptions::default());
        assert_eq!((c.motion, c.period), (Motion::PeriodN, Some(2)), "{c:?}");
    }

    #[test]
    fn two_incommensurate_tones_should_be_quasi_periodic() {
        let s2 = 2f64.sqrt();
        let pts: Vec<(f64, f64)> = (0..1000)
            .map(|k| {
                let t = 2.0 * PI * k as f64;
                (
                    t.sin() + 0.5 * (s2 * t).sin(),
                    t.cos() + 0.5 * s2 * (s2 * t).cos(),
                )
            })
            .collect();
        let c = classify(&pts, 3.0, MotionOptions::default());
        println!("two tones: {c:?}");
        assert_eq!(c.motion, Motion::QuasiPeriodic, "{c:?}");
        assert!(c.k_01.unwrap() < 0.2);
    }

    /// Duffing oscillator x'' + 0.3 x' - x + x^3 = 0.5 cos(1.2 t), chaotic
    /// (Guckenheimer & Holmes, Nonlinear Oscillations, 1983, section 2.2).
    #[test]
    fn duffing_oscillator_in_its_chaotic_regime_should_be_chaotic() {
        let om = 1.2;
        // Its section under forcing `f`, after `discard` periods.
        let duffing = |f: f64, periods: usize, discard: usize| {
            rk4_section(
                |x, v, t| -0.3 * v + x - x * x * x + f * (om * t).cos(),
                1.0,
                0.0,
                2.0 * PI / om,
                200,
                periods,
                discard,
            )
        };
        let (pts, scale) = duffing(0.5, 1600, 100);
        let c = classify(&pts, scale, MotionOptions::default());
        println!("Duffing: {c:?}");
        assert_eq!(c.motion, Motion::Chaotic, "{c:?}");
        assert!(c.k_01.unwrap() > 0.8);
        // The same oscillator with weak forcing settles on a period-1 orbit.
        let (pts, scale) = duffing(0.2, 600, 400);
        assert_eq!(
            classify(&pts, scale, MotionOptions::default()).motion,
            Motion::Period1
        );
    }

    #[test]
    fn too_few_points_should_be_undetermined() {
        let pts: Vec<(f64, f64)> = (0..20).map(|k| ((k as f64 * 1.7).sin(), 0.0)).collect();
        assert_eq!(
            classify(&pts, 2.0, MotionOptions::default()).motion,
            Motion::Undetermined
        );
    }
}
