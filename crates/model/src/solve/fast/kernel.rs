//! The fast integrator's inner kernels: the pass over the packed modes, the
//! output rows and a dot product (the condensed Newton's small solve is
//! `newmark::dense::solve_fixed`).

use super::{FastState, MAX_PAIR_COORDS};

/// The mode pass on the CPU at hand: AVX2 and FMA intrinsics when `simd`
/// is true ([`has_avx2_fma`]), else the portable code. The two differ only
/// in rounding (FMA rounds once where the portable code rounds twice).
#[inline]
pub(super) fn advance<const N: usize>(
    packed: &[f64],
    s: &mut FastState,
    ft: &[f64; MAX_PAIR_COORDS],
    simd: bool,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is true only when the running CPU reports AVX2 and
        // FMA (`has_avx2_fma`), which is all `advance_avx2` requires.
        return unsafe { advance_avx2::<N>(packed, s, ft) };
    }
    let _ = simd;
    advance_portable::<N>(packed, s, ft)
}

/// Whether the running CPU has AVX2 and FMA (checked once per integrator).
pub(super) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`advance_portable`] with AVX2/FMA intrinsics, one block of four modes a
/// register.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn advance_avx2<const N: usize>(
    packed: &[f64],
    s: &mut FastState,
    ft: &[f64; MAX_PAIR_COORDS],
) -> bool {
    use std::arch::x86_64::*;
    const L: usize = LANES;
    let blk = (4 * N + 4) * L;
    let nblocks = packed.len() / blk;
    assert!(
        s.zr.len() >= nblocks * L
            && s.zi.len() >= nblocks * L
            && s.yr.len() >= nblocks * L
            && s.yi.len() >= nblocks * L
    );
    let ftv: [__m256d; N] = std::array::from_fn(|c| _mm256_set1_pd(ft[c]));
    let mut czr: [__m256d; N] = [_mm256_setzero_pd(); N];
    let mut check = _mm256_setzero_pd();
    let zero = _mm256_setzero_pd();
    // Raw pointers inside the bounds asserted above: slicing each of the
    // 4 N + 8 loads and stores a block cost a third of the pass's
    // instructions in index arithmetic and bounds checks (callgrind).
    let (zr, zi, yr, yi) = (
        s.zr.as_mut_ptr(),
        s.zi.as_mut_ptr(),
        s.yr.as_mut_ptr(),
        s.yi.as_mut_ptr(),
    );
    for b in 0..nblocks {
        // SAFETY: b < nblocks = packed.len() / blk, so the block's blk
        // values are inside `packed`.
        let m = packed.as_ptr().add(b * blk);
        // SAFETY: r < 4 N + 4, so r L + L <= blk.
        let ld = |r: usize| _mm256_loadu_pd(m.add(r * L));
        let (mut qr, mut qi) = (zero, zero);
        for c in 0..N {
            qr = _mm256_fmadd_pd(ld(c), ftv[c], qr);
            qi = _mm256_fmadd_pd(ld(N + c), ftv[c], qi);
        }
        let o = b * L;
        // SAFETY: o + L <= nblocks L <= the state vectors' lengths (asserted).
        let a = _mm256_add_pd(_mm256_loadu_pd(zr.add(o)), qr);
        let bb = _mm256_add_pd(_mm256_loadu_pd(zi.add(o)), qi);
        _mm256_storeu_pd(yr.add(o), a);
        _mm256_storeu_pd(yi.add(o), bb);
        let (rr, ri, gr, gi) = (ld(4 * N), ld(4 * N + 1), ld(4 * N + 2), ld(4 * N + 3));
        let nzr = _mm256_add_pd(
            _mm256_fnmadd_pd(ri, bb, _mm256_mul_pd(rr, a)),
            _mm256_add_pd(qr, gr),
        );
        let nzi = _mm256_add_pd(
            _mm256_fmadd_pd(ri, a, _mm256_mul_pd(rr, bb)),
            _mm256_add_pd(qi, gi),
        );
        _mm256_storeu_pd(zr.add(o), nzr);
        _mm256_storeu_pd(zi.add(o), nzi);
        for c in 0..N {
            czr[c] = _mm256_fnmadd_pd(ld(3 * N + c), nzi, _mm256_fmadd_pd(ld(2 * N + c), nzr, czr[c]));
        }
        // 0 * x is NaN exactly when x is not finite.
        check = _mm256_add_pd(
            check,
            _mm256_add_pd(_mm256_mul_pd(nzr, zero), _mm256_mul_pd(nzi, zero)),
        );
    }
    s.cz = [0.0; MAX_PAIR_COORDS];
    for c in 0..N {
        s.cz[c] = lane_sum(czr[c]);
    }
    let mut v = [0.0; L];
    _mm256_storeu_pd(v.as_mut_ptr(), check);
    v.iter().all(|x| *x == 0.0)
}

/// The sum of a register's four lanes, in the portable paths' order
/// `(l0 + l1) + (l2 + l3)`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn lane_sum(v: std::arch::x86_64::__m256d) -> f64 {
    let mut l = [0.0; LANES];
    std::arch::x86_64::_mm256_storeu_pd(l.as_mut_ptr(), v);
    (l[0] + l[1]) + (l[2] + l[3])
}

/// Modes a block of the packed layout (the SIMD width the kernel is written for).
pub const LANES: usize = 4;

/// One pass over the packed modes with `N` pair coordinates (monomorphised
/// so the inner loops unroll, and written lane-wise so they vectorise):
/// `q = w (f - f_ref)`, `y = z + q`, `z' = rho y + q + 2 g_F`, and
/// `Re(C z')` for the next predictor. Returns false on a non-finite state.
#[inline(always)]
fn advance_portable<const N: usize>(packed: &[f64], s: &mut FastState, ft: &[f64; MAX_PAIR_COORDS]) -> bool {
    const L: usize = LANES;
    let blk = (4 * N + 4) * L;
    let mut cz = [[0.0; L]; N];
    let mut finite = true;
    let states =
        s.zr.chunks_exact_mut(L)
            .zip(s.zi.chunks_exact_mut(L))
            .zip(s.yr.chunks_exact_mut(L).zip(s.yi.chunks_exact_mut(L)));
    for (m, ((zr, zi), (yr, yi))) in packed.chunks_exact(blk).zip(states) {
        let row = |r: usize| -> &[f64; L] { m[r * L..(r + 1) * L].try_into().expect("block row") };
        let (mut qr, mut qi) = ([0.0; L], [0.0; L]);
        for c in 0..N {
            let (wr, wi) = (row(c), row(N + c));
            for l in 0..L {
                qr[l] += wr[l] * ft[c];
                qi[l] += wi[l] * ft[c];
            }
        }
        let (rr, ri, gr, gi) = (row(4 * N), row(4 * N + 1), row(4 * N + 2), row(4 * N + 3));
        let (mut nzr, mut nzi) = ([0.0; L], [0.0; L]);
        for l in 0..L {
            let (a, b) = (zr[l] + qr[l], zi[l] + qi[l]);
            yr[l] = a;
            yi[l] = b;
            nzr[l] = rr[l] * a - ri[l] * b + qr[l] + gr[l];
            nzi[l] = rr[l] * b + ri[l] * a + qi[l] + gi[l];
            zr[l] = nzr[l];
            zi[l] = nzi[l];
        }
        for c in 0..N {
            let (cr, ci) = (row(2 * N + c), row(3 * N + c));
            for l in 0..L {
                cz[c][l] += cr[l] * nzr[l] - ci[l] * nzi[l];
            }
        }
        finite &= nzr.iter().chain(&nzi).all(|v| v.is_finite());
    }
    s.cz = [0.0; MAX_PAIR_COORDS];
    for c in 0..N {
        s.cz[c] = (cz[c][0] + cz[c][1]) + (cz[c][2] + cz[c][3]);
    }
    finite
}

/// Rows a block of an output's packed layout: Re and Im of u, v and a.
/// `Re(r . y)` for an output's `Q` packed rows over the modes (`Q = 3`: u,
/// v and a; `Q = 1`: a alone): `packed` holds, per block of [`LANES`]
/// modes, the rows `Re r_1, Im r_1, .., Re r_Q, Im r_Q`, each `LANES` wide,
/// so the state is read once for all of them. AVX2/FMA when `simd` is true.
#[inline]
pub(super) fn output_rows<const Q: usize>(packed: &[f64], yr: &[f64], yi: &[f64], simd: bool) -> [f64; Q] {
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is true only when the running CPU reports AVX2 and
        // FMA (`has_avx2_fma`), which is all `output_rows_avx2` requires.
        return unsafe { output_rows_avx2::<Q>(packed, yr, yi) };
    }
    let _ = simd;
    output_rows_portable::<Q>(packed, yr, yi)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_rows_avx2<const Q: usize>(packed: &[f64], yr: &[f64], yi: &[f64]) -> [f64; Q] {
    use std::arch::x86_64::*;
    const L: usize = LANES;
    let blk = 2 * Q * L;
    let nblocks = packed.len() / blk;
    assert!(yr.len() >= nblocks * L && yi.len() >= nblocks * L);
    let mut acc = [_mm256_setzero_pd(); Q];
    for b in 0..nblocks {
        // SAFETY: as in `advance_avx2`: the block and the state lanes are
        // inside the slices by the assertion above.
        let m = packed.as_ptr().add(b * blk);
        let ld = |r: usize| _mm256_loadu_pd(m.add(r * L));
        let o = b * L;
        let (a, bb) = (
            _mm256_loadu_pd(yr.as_ptr().add(o)),
            _mm256_loadu_pd(yi.as_ptr().add(o)),
        );
        for (q, acc) in acc.iter_mut().enumerate() {
            *acc = _mm256_fnmadd_pd(ld(2 * q + 1), bb, _mm256_fmadd_pd(ld(2 * q), a, *acc));
        }
    }
    acc.map(|a| lane_sum(a))
}

#[inline(always)]
fn output_rows_portable<const Q: usize>(packed: &[f64], yr: &[f64], yi: &[f64]) -> [f64; Q] {
    const L: usize = LANES;
    let mut acc = [[0.0; L]; Q];
    let states = yr.chunks_exact(L).zip(yi.chunks_exact(L));
    for (m, (a, b)) in packed.chunks_exact(2 * Q * L).zip(states) {
        for (q, acc) in acc.iter_mut().enumerate() {
            let (re, im) = (
                &m[2 * q * L..(2 * q + 1) * L],
                &m[(2 * q + 1) * L..(2 * q + 2) * L],
            );
            for l in 0..L {
                acc[l] += re[l] * a[l] - im[l] * b[l];
            }
        }
    }
    acc.map(|a| (a[0] + a[1]) + (a[2] + a[3]))
}

/// Dot product with four accumulators (lets the compiler vectorise).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ar.iter().zip(br) {
        s += x * y;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dot_product_handles_every_remainder() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 + 1.0).collect();
            let b: Vec<f64> = (0..n).map(|i| 2.0 * i as f64 - 3.0).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert_eq!(dot(&a, &b), want, "n = {n}");
        }
    }

    /// The packed output rows against a plain complex dot product, on both
    /// paths (3 blocks of random rows and state), for three rows (u, v, a)
    /// and for one (a alone): within 1e-12 of the scale.
    #[test]
    fn the_packed_output_rows_should_equal_the_real_part_of_the_row_times_the_state() {
        check_output_rows::<3>();
        check_output_rows::<1>();
    }

    fn check_output_rows<const Q: usize>() {
        let mut seed = 7u64;
        let mut rnd = || crate::rng::uniform(&mut seed) - 0.5;
        let blocks = 3;
        let packed: Vec<f64> = (0..blocks * 2 * Q * LANES).map(|_| rnd()).collect();
        let yr: Vec<f64> = (0..blocks * LANES).map(|_| rnd()).collect();
        let yi: Vec<f64> = (0..blocks * LANES).map(|_| rnd()).collect();
        let mut want = [0.0; Q];
        for (j, (a, b)) in yr.iter().zip(&yi).enumerate() {
            let m = &packed[(j / LANES) * 2 * Q * LANES..];
            for (q, w) in want.iter_mut().enumerate() {
                *w += m[2 * q * LANES + j % LANES] * a - m[(2 * q + 1) * LANES + j % LANES] * b;
            }
        }
        for simd in [false, has_avx2_fma()] {
            let got = output_rows::<Q>(&packed, &yr, &yi, simd);
            for q in 0..Q {
                assert!(
                    (got[q] - want[q]).abs() < 1e-12,
                    "simd {simd}, row {q}: {} vs {}",
                    got[q],
                    want[q]
                );
            }
        }
    }

    /// The AVX2/FMA mode pass against the portable one on random data
    /// (3 blocks, 8 pair coordinates): the same state and predictor within
    /// 1e-12 of their scale (they differ only by FMA's single rounding).
    /// Skipped where the CPU has no AVX2/FMA.
    #[test]
    fn the_simd_mode_pass_should_match_the_portable_one() {
        if !has_avx2_fma() {
            return;
        }
        let mut seed = 99u64;
        let mut rnd = || crate::rng::uniform(&mut seed) - 0.5;
        const N: usize = 8;
        let blocks = 3;
        let packed: Vec<f64> = (0..blocks * (4 * N + 4) * LANES).map(|_| rnd()).collect();
        let k = blocks * LANES;
        let mk = |r: &mut dyn FnMut() -> f64| FastState {
            t: 0.0,
            zr: (0..k).map(|_| r()).collect(),
            zi: (0..k).map(|_| r()).collect(),
            yr: vec![0.0; k],
            yi: vec![0.0; k],
            p: [0.0; MAX_PAIR_COORDS],
            pv: [0.0; MAX_PAIR_COORDS],
            f: [0.0; MAX_PAIR_COORDS],
            cz: [0.0; MAX_PAIR_COORDS],
        };
        let mut a = mk(&mut rnd);
        let mut b = a.clone();
        let mut ft = [0.0; MAX_PAIR_COORDS];
        ft.iter_mut().take(N).for_each(|v| *v = rnd());
        assert!(advance::<N>(&packed, &mut a, &ft, true));
        assert!(advance::<N>(&packed, &mut b, &ft, false));
        let close = |x: &[f64], y: &[f64]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| (p - q).abs() < 1e-12 * (1.0 + q.abs()))
        };
        assert!(close(&a.zr, &b.zr) && close(&a.zi, &b.zi) && close(&a.yr, &b.yr) && close(&a.yi, &b.yi));
        assert!(close(&a.cz, &b.cz), "{:?} vs {:?}", a.cz, b.cz);
        // A non-finite input is reported by both.
        a.zr[5] = f64::NAN;
        b.zr[5] = f64::NAN;
        assert!(!advance::<N>(&packed, &mut a, &ft, true));
        assert!(!advance::<N>(&packed, &mut b, &ft, false));
    }
}
