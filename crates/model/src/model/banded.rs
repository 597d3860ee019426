//! General band matrices and a band LU with partial pivoting (LAPACK `gbtrf`
//! layout), so the solvers keep the band structure of the assembled rotor.
//!
//! Storage is column-major with `ldab = 2 kl + ku + 1` rows; entry (i, j) of the
//! matrix sits at row `kl + ku + i - j` of column j. The extra `kl` rows hold
//! the fill-in created by row interchanges during factorisation.

use nalgebra::DMatrix;
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum BandError {
    #[error("entry ({row}, {col}) lies outside the band (kl = {kl}, ku = {ku})")]
    OutsideBand {
        row: usize,
        col: usize,
        kl: usize,
        ku: usize,
    },
    #[error("matrix is singular: zero pivot in column {col}")]
    Singular { col: usize },
    #[error("dimension mismatch: matrix is {n} x {n}, vector has {len} entries")]
    Dimension { n: usize, len: usize },
}

/// A square band matrix with `kl` sub- and `ku` super-diagonals.
#[derive(Debug, Clone, PartialEq)]
pub struct BandMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    ldab: usize,
    ab: Vec<f64>,
}

impl BandMatrix {
    pub fn zeros(n: usize, kl: usize, ku: usize) -> Self {
        let ldab = 2 * kl + ku + 1;
        BandMatrix {
            n,
            kl,
            ku,
            ldab,
            ab: vec![0.0; ldab * n],
        }
    }

    pub fn n(&self) -> usize {
        self.n
    }
    pub fn kl(&self) -> usize {
        self.kl
    }
    pub fn ku(&self) -> usize {
        self.ku
    }

    #[inline]
    fn idx(&self, i: usize, j: usize) -> usize {
        (self.kl + self.ku + i - j) + j * self.ldab
    }

    #[inline]
    pub fn in_band(&self, i: usize, j: usize) -> bool {
        i < self.n && j < self.n && i + self.ku >= j && j + self.kl >= i
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        if self.in_band(i, j) {
            self.ab[self.idx(i, j)]
        } else {
            0.0
        }
    }

    /// Adds the dense block `a` on rows and columns `dofs`: entry (r, c) of
    /// `a` goes to (dofs\[r\], dofs\[c\]). The band is checked once for the
    /// block (its DOFs' spread), not per entry; the DOFs must be distinct,
    /// as an element's are, so each entry receives one addition.
    pub fn add_block<const N: usize>(
        &mut self,
        dofs: &[usize; N],
        a: &nalgebra::SMatrix<f64, N, N>,
    ) -> Result<(), BandError> {
        let (lo, hi) = dofs
            .iter()
            .fold((usize::MAX, 0), |(lo, hi), &d| (lo.min(d), hi.max(d)));
        if N > 0 && !(hi < self.n && hi - lo <= self.kl.min(self.ku)) {
            return Err(BandError::OutsideBand {
                row: hi,
                col: lo,
                kl: self.kl,
                ku: self.ku,
            });
        }
        let diag = self.kl + self.ku;
        for (c, &j) in dofs.iter().enumerate() {
            let col = j * self.ldab + diag - j;
            for (r, &i) in dofs.iter().enumerate() {
                self.ab[col + i] += a[(r, c)];
            }
        }
        Ok(())
    }

    /// Adds `v` to entry (i, j).
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) -> Result<(), BandError> {
        if !self.in_band(i, j) {
            return Err(BandError::OutsideBand {
                row: i,
                col: j,
                kl: self.kl,
                ku: self.ku,
            });
        }
        let k = self.idx(i, j);
        self.ab[k] += v;
        Ok(())
    }

    /// `self += a * other` for matrices of the same shape and band.
    /// Feeds the matrix (shape and every stored value, bit for bit) into a
    /// hasher: a cache key for what is derived from it.
    pub fn hash_into(&self, h: &mut impl std::hash::Hasher) {
        use std::hash::Hash;
        (self.n, self.kl, self.ku).hash(h);
        for v in &self.ab {
            v.to_bits().hash(h);
        }
    }

    pub fn axpy(&mut self, a: f64, other: &BandMatrix) {
        assert_eq!((self.n, self.kl, self.ku), (other.n, other.kl, other.ku));
        for (s, o) in self.ab.iter_mut().zip(&other.ab) {
            *s += a * o;
        }
    }

    pub fn scaled(&self, a: f64) -> BandMatrix {
        let mut m = self.clone();
        m.ab.iter_mut().for_each(|v| *v *= a);
        m
    }

    /// y = A x.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        y[..self.n].iter_mut().for_each(|v| *v = 0.0);
        self.mul_vec_add(x, y);
    }

    /// y += A x, column by column over contiguous band slices (the Newmark hot loop).
    pub fn mul_vec_add(&self, x: &[f64], y: &mut [f64]) {
        let n = self.n;
        let (kl, ku, ldab) = (self.kl, self.ku, self.ldab);
        let x = &x[..n];
        let y = &mut y[..n];
        for (j, &xj) in x.iter().enumerate() {
            if xj == 0.0 {
                continue;
            }
            let lo = j.saturating_sub(ku);
            let hi = (j + kl).min(n - 1);
            // Entry (i, j) sits at ab[j * ldab + kl + ku + i - j].
            let start = j * ldab + kl + ku + lo - j;
            let col = &self.ab[start..start + (hi - lo + 1)];
            for (yi, a) in y[lo..=hi].iter_mut().zip(col) {
                *yi += a * xj;
            }
        }
    }

    pub fn to_dense(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }

    /// Factorises a copy of the matrix (band LU with partial pivoting).
    pub fn lu(&self) -> Result<BandLu, BandError> {
        BandLu::factor(self.clone())
    }
}

/// The LU factors of a band matrix.
#[derive(Debug, Clone)]
pub struct BandLu {
    a: BandMatrix,
    ipiv: Vec<usize>,
}

impl BandLu {
    fn factor(mut a: BandMatrix) -> Result<BandLu, BandError> {
        let (n, kl, ku, ldab) = (a.n, a.kl, a.ku, a.ldab);
        let kv = ku + kl;
        let mut ipiv = vec![0; n];
        let mut ju = 0usize;
        let ab = &mut a.ab;
        for j in 0..n {
            let km = kl.min(n - 1 - j);
            let col = j * ldab;
            let mut jp = 0;
            let mut best = ab[col + kv].abs();
            for r in 1..=km {
                let v = ab[col + kv + r].abs();
                if v > best {
                    best = v;
                    jp = r;
                }
            }
            ipiv[j] = j + jp;
            if best == 0.0 || !best.is_finite() {
                return Err(BandError::Singular { col: j });
            }
            ju = ju.max((j + ku + jp).min(n - 1));
            if jp != 0 {
                for c in j..=ju {
                    let a1 = c * ldab + kv + j - c;
                    let a2 = c * ldab + kv + j + jp - c;
                    ab.swap(a1, a2);
                }
            }
            if km > 0 {
                let piv = ab[col + kv];
                for r in 1..=km {
                    ab[col + kv + r] /= piv;
                }
                for c in (j + 1)..=ju {
                    let ccol = c * ldab;
                    let ajc = ab[ccol + kv + j - c];
                    if ajc != 0.0 {
                        for r in 1..=km {
                            let l = ab[col + kv + r];
                            ab[ccol + kv + j + r - c] -= l * ajc;
                        }
                    }
                }
            }
        }
        Ok(BandLu { a, ipiv })
    }

    pub fn n(&self) -> usize {
        self.a.n
    }

    /// Solves A x = b in place.
    pub fn solve_in_place(&self, b: &mut [f64]) -> Result<(), BandError> {
        let (n, kl, ku, ldab) = (self.a.n, self.a.kl, self.a.ku, self.a.ldab);
        if b.len() != n {
            return Err(BandError::Dimension { n, len: b.len() });
        }
        let kv = ku + kl;
        let ab = &self.a.ab;
        for j in 0..n {
            let l = self.ipiv[j];
            if l != j {
                b.swap(l, j);
            }
            let km = kl.min(n - 1 - j);
            let bj = b[j];
            if bj != 0.0 && km > 0 {
                let col = j * ldab + kv;
                let l = &ab[col + 1..col + 1 + km];
                for (bi, li) in b[j + 1..j + 1 + km].iter_mut().zip(l) {
                    *bi -= li * bj;
                }
            }
        }
        for j in (0..n).rev() {
            let col = j * ldab;
            b[j] /= ab[col + kv];
            let bj = b[j];
            if bj != 0.0 && j > 0 {
                let lo = j.saturating_sub(kv);
                // U(i, j) for i in lo..j sits at ab[col + kv + i - j].
                let u = &ab[col + kv + lo - j..col + kv];
                for (bi, ui) in b[lo..j].iter_mut().zip(u) {
                    *bi -= ui * bj;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo_random(seed: &mut u64) -> f64 {
        crate::rng::uniform(seed) - 0.5
    }

    #[test]
    fn band_lu_should_match_a_dense_solve_on_a_matrix_that_needs_pivoting() {
        let (n, kl, ku) = (40, 3, 5);
        let mut s = 7u64;
        let mut a = BandMatrix::zeros(n, kl, ku);
        for i in 0..n {
            for j in i.saturating_sub(kl)..(i + ku + 1).min(n) {
                // Small diagonal forces row interchanges.
                let v = if i == j {
                    1e-3 * pseudo_random(&mut s)
                } else {
                    pseudo_random(&mut s)
                };
                a.add(i, j, v).unwrap();
            }
        }
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut x = b.clone();
        a.lu().unwrap().solve_in_place(&mut x).unwrap();
        let dense = a.to_dense();
        let xd = dense
            .clone()
            .lu()
            .solve(&nalgebra::DVector::from_vec(b.clone()))
            .unwrap();
        for i in 0..n {
            assert!((x[i] - xd[i]).abs() < 1e-9 * xd.amax().max(1.0), "x[{i}]");
        }
        let mut ax = vec![0.0; n];
        a.mul_vec(&x, &mut ax);
        let r: f64 = ax.iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(r < 1e-10, "residual {r}");
    }

    #[test]
    fn a_block_should_add_as_its_entries_do_and_be_refused_outside_the_band() {
        let mut seed = 7;
        let a = nalgebra::SMatrix::<f64, 3, 3>::from_fn(|_, _| pseudo_random(&mut seed));
        let dofs = [4, 2, 5];
        let (mut by_block, mut by_entry) = (BandMatrix::zeros(8, 3, 3), BandMatrix::zeros(8, 3, 3));
        by_block.add(2, 2, 1.5).unwrap();
        by_entry.add(2, 2, 1.5).unwrap();
        by_block.add_block(&dofs, &a).unwrap();
        for r in 0..3 {
            for c in 0..3 {
                by_entry.add(dofs[r], dofs[c], a[(r, c)]).unwrap();
            }
        }
        assert_eq!(by_block.ab, by_entry.ab, "bit for bit");
        // A spread of 4 does not fit a half-bandwidth of 3.
        assert!(by_block.add_block(&[1, 5, 3], &a).is_err());
        assert!(by_block.add_block(&[6, 7, 8], &a).is_err(), "row 8 of 8");
    }

    #[test]
    fn entries_outside_the_band_should_be_rejected() {
        let mut a = BandMatrix::zeros(5, 1, 1);
        assert!(a.add(0, 2, 1.0).is_err());
        assert!(a.add(1, 2, 1.0).is_ok());
    }

    #[test]
    fn a_singular_matrix_should_give_an_error_not_nan() {
        let a = BandMatrix::zeros(4, 1, 1);
        assert!(matches!(a.lu(), Err(BandError::Singular { col: 0 })));
    }
}
