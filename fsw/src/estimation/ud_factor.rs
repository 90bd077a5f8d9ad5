//! The UD factorisation `P = U D U^T` (`U` unit upper triangular, `D`
//! diagonal and positive) and the entry access it and the UD filter
//! ([`super::ud`]) share: on its own so that the Joseph-form filter
//! ([`super::kf`]) can test a covariance by it without depending on the
//! filter that depends on it.

use nalgebra::{RealField, SMatrix, SVector};

/// Entry `(i, j)`; zero outside the matrix (never asked for: the loops
/// below stay inside, and indexing that could panic is not allowed here).
#[inline]
pub(super) fn at<T: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
    i: usize,
    j: usize,
) -> T {
    m.get((i, j)).copied().unwrap_or_else(T::zero)
}

#[inline]
pub(super) fn put<T: RealField + Copy, const R: usize, const C: usize>(
    m: &mut SMatrix<T, R, C>,
    i: usize,
    j: usize,
    v: T,
) {
    if let Some(e) = m.get_mut((i, j)) {
        *e = v;
    }
}

#[inline]
pub(super) fn el<T: RealField + Copy, const N: usize>(v: &SVector<T, N>, i: usize) -> T {
    v.get(i).copied().unwrap_or_else(T::zero)
}

/// Finite and above zero (false for NaN).
#[inline]
pub(super) fn positive<T: RealField + Copy>(v: T) -> bool {
    v > T::zero() && v.is_finite()
}

/// `P = U D U^T` for a symmetric positive-definite `P` (the upper modified
/// Cholesky factorisation, last column first), or `None` when some `d_j`
/// is not finite and above zero (`P` not positive definite, or not
/// finite). Only the upper triangle of `p` is read.
pub(super) fn factor<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
) -> Option<(SMatrix<T, N, N>, SVector<T, N>)> {
    let mut u = SMatrix::<T, N, N>::identity();
    let mut d = SVector::<T, N>::zeros();
    for j in (0..N).rev() {
        let mut dj = at(p, j, j);
        for k in j + 1..N {
            let ujk = at(&u, j, k);
            dj -= el(&d, k) * ujk * ujk;
        }
        if !positive(dj) {
            return None;
        }
        if let Some(e) = d.get_mut(j) {
            *e = dj;
        }
        for i in 0..j {
            let mut pij = at(p, i, j);
            for k in j + 1..N {
                pij -= el(&d, k) * at(&u, i, k) * at(&u, j, k);
            }
            put(&mut u, i, j, pij / dj);
        }
    }
    Some((u, d))
}
