//! A dot product with AVX2/FMA where the CPU has them (chosen at run time),
//! for the FIR filters of the twin's model signal (257 taps at 4 x 2560 Hz:
//! a map run filters 2 x 4096 outputs, a live window 2 x 4096).

/// `a . b` over the shorter length: four AVX2 accumulators of four lanes
/// with FMA, else four scalar ones (which the compiler vectorises for SSE2).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU reports AVX2 and FMA, all `dot_avx2` requires.
        return unsafe { dot_avx2(a, b) };
    }
    crate::solve::fast::dot(a, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_avx2(a: &[f64], b: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = [_mm256_setzero_pd(); 4];
    let mut i = 0;
    while i + 16 <= n {
        for (q, acc) in acc.iter_mut().enumerate() {
            // SAFETY: i + 4 q + 4 <= i + 16 <= n, inside both slices.
            let (x, y) = (
                _mm256_loadu_pd(pa.add(i + 4 * q)),
                _mm256_loadu_pd(pb.add(i + 4 * q)),
            );
            *acc = _mm256_fmadd_pd(x, y, *acc);
        }
        i += 16;
    }
    let v = _mm256_add_pd(_mm256_add_pd(acc[0], acc[1]), _mm256_add_pd(acc[2], acc[3]));
    let mut l = [0.0; 4];
    _mm256_storeu_pd(l.as_mut_ptr(), v);
    let mut s = (l[0] + l[1]) + (l[2] + l[3]);
    for j in i..n {
        s += a[j] * b[j];
    }
    s
}

#[cfg(test)]
mod tests {
    /// Against the plain sum for every length up to 70 (the SIMD body, the
    /// tail, and both) and slices of unequal length: within 1e-13 of the
    /// sum of |a_i b_i| (rounding of another summation order).
    #[test]
    fn the_dot_product_should_equal_the_plain_sum() {
        for n in 0..70 {
            let a: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.3).collect();
            let b: Vec<f64> = (0..n + 3).map(|i| ((i * 13 % 7) as f64 - 3.0) * 1.7).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            let scale: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum::<f64>().max(1.0);
            let got = super::dot(&a, &b);
            assert!((got - want).abs() < 1e-13 * scale, "n = {n}: {got} vs {want}");
        }
    }
}
