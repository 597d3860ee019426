//! Poincare sections taken once per period (once per shaft revolution).

/// Samples the pair (x, y) at `t0 + k period` for all k inside the record,
/// interpolating linearly between samples of the uniformly sampled series
/// starting at `t_start` with step `dt`.
pub fn poincare_section(
    t_start: f64,
    dt: f64,
    x: &[f64],
    y: &[f64],
    t0: f64,
    period: f64,
) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    if n < 2 || !(dt > 0.0 && period > 0.0) {
        return vec![];
    }
    let t_end = t_start + dt * (n - 1) as f64;
    let mut k = ((t_start - t0) / period).ceil().max(0.0);
    let mut out = Vec::new();
    loop {
        let t = t0 + k * period;
        if t > t_end + 1e-12 * period {
            break;
        }
        let pos = ((t - t_start) / dt).max(0.0);
        let i = (pos.floor() as usize).min(n - 2);
        let f = (pos - i as f64).clamp(0.0, 1.0);
        out.push((x[i] + f * (x[i + 1] - x[i]), y[i] + f * (y[i + 1] - y[i])));
        k += 1.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_periodic_signal_should_give_one_point_per_period() {
        let dt = 1e-3;
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let x: Vec<f64> = (0..2001).map(|i| (w * i as f64 * dt).cos()).collect();
        let v: Vec<f64> = (0..2001).map(|i| -w * (w * i as f64 * dt).sin()).collect();
        let p = poincare_section(0.0, dt, &x, &v, 0.0, 0.2);
        assert_eq!(p.len(), 11);
        for (a, b) in p {
            assert!((a - 1.0).abs() < 1e-9 && b.abs() < 1e-6);
        }
    }
}
