//! The bound's own linear algebra (host side; the flight software has its
//! own in `fsw::math` and `fsw::estimation::kf`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// `[v x]`, so that `skew(a) b = a x b` (host side; the flight software has
/// its own in `fsw::math`).
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The Joseph covariance of one scalar update with gain `k` and `P h`
/// already at hand, re-symmetrised, for any state size (the
/// accelerometer channel's 9 states, the attitude-response channel's 11 or 15;
/// `super::joseph_update` says how the products are associated).
pub(super) fn joseph_covariance_n<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    h: &SVector<f64, N>,
    ph: &SVector<f64, N>,
    k: &SVector<f64, N>,
    r: f64,
) {
    let x = *p - k * ph.transpose();
    let xh = x * h;
    let updated = x - xh * k.transpose() + k * k.transpose() * r;
    *p = (updated + updated.transpose()) * 0.5;
}

/// A measurement row by its non-zero entries `(index, value)` in ascending
/// index order: an axis's accelerometer sample has five of nine, a tilt one
/// of eleven.
pub(super) type SparseRow<'a> = &'a [(usize, f64)];

/// `P h` for a sparse `h`. The dense product sums `P[:, j] h_j` over `j`
/// in ascending order; the zero terms left out add nothing, so this is
/// the same number (to the sign of an exact zero).
pub(super) fn mul_sparse<const N: usize>(
    p: &SMatrix<f64, N, N>,
    h: SparseRow<'_>,
) -> SVector<f64, N> {
    let mut out = [0.0; N];
    for &(j, hj) in h {
        if let Some(col) = p.data.0.get(j) {
            for (o, &pe) in out.iter_mut().zip(col) {
                *o += pe * hj;
            }
        }
    }
    SVector::from(out)
}

/// `X h` with `X = P - k (P h)^T`, over `h`'s non-zeros only, without
/// forming `X`: what both sparse Joseph updates start from (`cols` is `P`
/// column by column, as stored).
fn x_times_h<const N: usize>(
    cols: &[[f64; N]; N],
    h: SparseRow<'_>,
    ph: &[f64],
    k: &[f64],
) -> [f64; N] {
    let mut xh = [0.0; N];
    for &(j, hj) in h {
        if let (Some(col), Some(&phj)) = (cols.get(j), ph.get(j)) {
            for ((o, &pe), &kr) in xh.iter_mut().zip(col).zip(k) {
                *o += (pe - kr * phj) * hj;
            }
        }
    }
    xh
}

/// [`joseph_covariance_n`] for a sparse `h`, the same operations on each
/// entry in the same order (so the same numbers), without the dense
/// temporaries: `X = P - k (P h)^T`, `X h` over `h`'s non-zeros only, `U =
/// X - (X h) k^T + r k k^T`, then `(U + U^T) / 2`.
pub(super) fn joseph_covariance_sparse<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    h: SparseRow<'_>,
    ph: &SVector<f64, N>,
    k: &SVector<f64, N>,
    r: f64,
) {
    let (ph, k) = (ph.as_slice(), k.as_slice());
    let cols = &mut p.data.0;
    let xh = x_times_h(cols, h, ph, k);
    // Column-major, as the storage: `u[c][r]` is `U[(r, c)]`. Formed whole
    // first (contiguous columns, which vectorise), then averaged with its
    // transpose: forming each pair `(r, c)`, `(c, r)` at once in place cost
    // twice the instructions.
    let mut u = [[0.0; N]; N];
    for (((uc, pc), &phc), &kc) in u.iter_mut().zip(cols.iter()).zip(ph).zip(k) {
        for (((ue, &pe), &kr), &xhr) in uc.iter_mut().zip(pc).zip(k).zip(&xh) {
            *ue = ((pe - kr * phc) - xhr * kc) + (kr * kc) * r;
        }
    }
    for (col, pc) in cols.iter_mut().enumerate() {
        for (row, pe) in pc.iter_mut().enumerate() {
            *pe = (u[col][row] + u[row][col]) * 0.5;
        }
    }
}

/// [`joseph_covariance_sparse`] for a `p` that is symmetric to the bit (the
/// accelerometer channel's always is: a diagonal prior, a diagonal walk,
/// and each update's result averaged with its transpose), the same numbers
/// with half the entries formed. Entry `(r, c)` of the result is `(U_rc +
/// U_cr) / 2`, its transpose's to the bit; `U_cr`'s `P_cr` is `P_rc`, so
/// both `U`s of an entry of the upper triangle come from `P`'s column `c`
/// (contiguous, as the storage is column-major) with `r`'s and `c`'s
/// entries of `k`, `P h` and `X h`, and the triangle is then mirrored.
pub(super) fn joseph_covariance_sparse_symmetric<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    h: SparseRow<'_>,
    ph: &SVector<f64, N>,
    k: &SVector<f64, N>,
    r: f64,
) {
    let (ph, k) = (ph.as_slice(), k.as_slice());
    let cols = &mut p.data.0;
    let xh = x_times_h(cols, h, ph, k);
    for (c, (((pc, &phc), &kc), &xhc)) in cols.iter_mut().zip(ph).zip(k).zip(&xh).enumerate() {
        let rows = pc.iter_mut().zip(k).zip(ph).zip(&xh).take(c + 1);
        for (((pe, &kr), &phr), &xhr) in rows {
            let u_rc = ((*pe - kr * phc) - xhr * kc) + (kr * kc) * r;
            let u_cr = ((*pe - kc * phr) - xhc * kr) + (kc * kr) * r;
            *pe = (u_rc + u_cr) * 0.5;
        }
    }
    for c in 1..N {
        let (before, from_c) = cols.split_at_mut(c);
        if let Some(pc) = from_c.first() {
            for (pr, &v) in before.iter_mut().zip(pc.iter()) {
                if let Some(e) = pr.get_mut(c) {
                    *e = v;
                }
            }
        }
    }
}

/// Whether every entry is finite, over the storage as one slice and
/// without an early exit (a matrix iterator's per-entry stride logic cost
/// more than the test).
pub(super) fn all_finite<const N: usize>(p: &SMatrix<f64, N, N>) -> bool {
    p.as_slice().iter().fold(true, |ok, x| ok & x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic spread of values in (-1, 1).
    fn uniform(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// `A A^T` plus a wide diagonal, with entries spread over many
    /// magnitudes as the diffuse prior and the data make them.
    fn covariance<const N: usize>(state: &mut u64) -> SMatrix<f64, N, N> {
        let a = SMatrix::<f64, N, N>::from_fn(|i, _| uniform(state) * 10f64.powi(i as i32 % 7));
        a * a.transpose() + SMatrix::<f64, N, N>::from_fn(|i, j| if i == j { 1e12 } else { 0.0 })
    }

    fn same_bits<const N: usize>(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, N>) -> bool {
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// The sparse forms are the dense products term for term: the same
    /// bits for the accelerometer's five-entry rows and a tilt's one, and
    /// the one-triangle form the whole one's on a symmetric `P`.
    #[test]
    fn the_sparse_update_gives_the_dense_update_to_the_bit() {
        let mut state = 2026;
        for trial in 0..40 {
            let axis = trial % 3;
            let p9 = covariance::<9>(&mut state);
            let sparse = [
                (0, uniform(&mut state) * 3e3),
                (1, if trial == 7 { 0.0 } else { uniform(&mut state) }),
                (2, uniform(&mut state) * 1e-2),
                (3 + axis, 0.1 * trial as f64),
                (6 + axis, 1.0),
            ];
            let mut h = SVector::<f64, 9>::zeros();
            for &(j, hj) in &sparse {
                h[j] = hj;
            }
            let ph = p9 * h;
            let ph_sparse = mul_sparse(&p9, &sparse);
            assert!(ph
                .iter()
                .zip(ph_sparse.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits()));
            let r = 1.0 + uniform(&mut state).abs();
            let k = ph / (h.dot(&ph) + r);
            let (mut dense, mut fast) = (p9, p9);
            joseph_covariance_n(&mut dense, &h, &ph, &k, r);
            joseph_covariance_sparse(&mut fast, &sparse, &ph, &k, r);
            assert!(same_bits(&dense, &fast), "trial {trial}");
            // The one-triangle form on a `P` symmetric to the bit, as the
            // accelerometer channel's is.
            let sym = (p9 + p9.transpose()) * 0.5;
            let ph = mul_sparse(&sym, &sparse);
            let k = ph / (h.dot(&ph) + r);
            let (mut whole, mut half) = (sym, sym);
            joseph_covariance_sparse(&mut whole, &sparse, &ph, &k, r);
            joseph_covariance_sparse_symmetric(&mut half, &sparse, &ph, &k, r);
            assert!(same_bits(&whole, &half), "symmetric trial {trial}");

            let p11 = covariance::<11>(&mut state);
            let i = 4 * (trial % 2);
            let mut e = SVector::<f64, 11>::zeros();
            e[i] = 1.0;
            let ph = p11 * e;
            let k = ph / (e.dot(&ph) + r);
            let (mut dense, mut fast) = (p11, p11);
            joseph_covariance_n(&mut dense, &e, &ph, &k, r);
            joseph_covariance_sparse(&mut fast, &[(i, 1.0)], &ph, &k, r);
            assert!(same_bits(&dense, &fast), "tilt trial {trial}");
        }
    }

    #[test]
    fn a_non_finite_entry_anywhere_is_found() {
        let mut p = SMatrix::<f64, 11, 11>::identity();
        assert!(all_finite(&p));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for (r, c) in [(0, 0), (10, 10), (3, 7), (10, 0)] {
                let mut q = p;
                q[(r, c)] = bad;
                assert!(!all_finite(&q), "{bad} at ({r}, {c})");
            }
        }
        p[(5, 5)] = f64::MAX;
        assert!(all_finite(&p));
    }
}
