//! Small dense solves for the condensed Newton (n_s x n_s, a dozen DOFs).

/// Inverse of a small dense row-major n x n matrix, column by column with
/// [`solve_small`]; None if singular.
pub(crate) fn invert_small(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let mut m = a.to_vec();
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        if !solve_small(&mut m, &mut e, n) {
            return None;
        }
        for r in 0..n {
            inv[r * n + c] = e[r];
        }
    }
    Some(inv)
}

/// Solves the small dense system `a x = b` in place (Gaussian elimination with
/// partial pivoting; `a` row-major n x n, overwritten). False if singular.
#[inline(always)]
pub(crate) fn solve_small(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    let b = &mut b[..n];
    for k in 0..n {
        let mut p = k;
        let mut best = a[k * n + k].abs();
        for r in k + 1..n {
            let v = a[r * n + k].abs();
            if v > best {
                best = v;
                p = r;
            }
        }
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        if p != k {
            let (top, bottom) = a.split_at_mut(p * n);
            top[k * n..k * n + n].swap_with_slice(&mut bottom[..n]);
            b.swap(k, p);
        }
        let (upper, lower) = a.split_at_mut((k + 1) * n);
        let pivot_row = &upper[k * n + k..k * n + n];
        let piv = pivot_row[0];
        let bk = b[k];
        for (ri, row) in lower.chunks_exact_mut(n).enumerate() {
            let f = row[k] / piv;
            if f != 0.0 {
                for (x, y) in row[k..].iter_mut().zip(pivot_row) {
                    *x -= f * y;
                }
                b[k + 1 + ri] -= f * bk;
            }
        }
    }
    for k in (0..n).rev() {
        let row = &a[k * n..k * n + n];
        let acc: f64 = row[k + 1..].iter().zip(&b[k + 1..]).map(|(x, y)| x * y).sum();
        b[k] = (b[k] - acc) / row[k];
    }
    true
}

/// [`solve_small`] for a fixed size `N` (the fast integrator's condensed
/// Newton, 2 to 16 unknowns): the same elimination with partial pivoting,
/// arranged for the compiler to unroll and vectorise: every row update
/// runs over the whole row (the eliminated entries are set to exact zeros,
/// so the pivot row's left part is zero and contributes nothing), and each
/// pivot costs one division (its reciprocal scales the column and the back
/// substitution). False if singular.
#[inline(always)]
pub(crate) fn solve_fixed<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N]) -> bool {
    let mut inv = [0.0; N];
    for k in 0..N {
        let mut p = k;
        let mut best = a[k][k].abs();
        for (r, row) in a.iter().enumerate().skip(k + 1) {
            if row[k].abs() > best {
                best = row[k].abs();
                p = r;
            }
        }
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        if p != k {
            a.swap(k, p);
            b.swap(k, p);
        }
        inv[k] = 1.0 / a[k][k];
        let pivot_row = a[k];
        let bk = b[k];
        for r in k + 1..N {
            let f = a[r][k] * inv[k];
            for (x, y) in a[r].iter_mut().zip(&pivot_row) {
                *x -= f * y;
            }
            a[r][k] = 0.0;
            b[r] -= f * bk;
        }
    }
    // Back substitution over whole rows: x is zero where not yet known.
    let mut x = [0.0; N];
    for k in (0..N).rev() {
        let acc: f64 = a[k].iter().zip(&x).map(|(u, v)| u * v).sum();
        x[k] = (b[k] - acc) * inv[k];
    }
    *b = x;
    true
}
