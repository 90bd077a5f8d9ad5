//! The 6x6 basis inverse of the warm start, and the column sums of the
//! wrench, written so that no path can panic.
//!
//! nalgebra's `try_inverse` and its matrix-times-scalar on a column view
//! index through runtime asserts the optimiser could not always remove, so
//! the flight build kept `panic_fmt` behind them. These compute the same
//! operations in the same order on plain arrays, so the bits are those of
//! nalgebra (the tests compare them), and an index out of range, which
//! cannot happen, gives `None` instead of a panic.

use nalgebra::{ArrayStorage, RealField, SMatrix};

/// Size of the basis matrix: the six wrench rows (force, torque).
pub(super) const N: usize = 6;

/// A matrix by columns, `m[col][row]`, as nalgebra stores it.
type Columns<T> = [[T; N]; N];

/// `B^-1` of a 6x6 matrix; `None` when it is singular (a zero pivot).
///
/// Bit for bit nalgebra 0.35's `try_inverse` for this size: LU with
/// partial pivoting (the pivot is the first row of largest `|.|` in its
/// column, as `icamax` picks it), the rows of the identity swapped with
/// those of the matrix, then the unit lower and the upper triangular
/// solves against it, one column at a time. Every update is nalgebra's
/// `axpy` with unit factors, `y = (-a) x + y`: multiplying by one is exact,
/// so it is left out.
pub(super) fn try_inverse6<T: RealField + Copy>(m: &SMatrix<T, N, N>) -> Option<SMatrix<T, N, N>> {
    let mut lu: Columns<T> = m.data.0;
    let mut out: Columns<T> = [[T::zero(); N]; N];
    for (c, col) in out.iter_mut().enumerate() {
        *col.get_mut(c)? = T::one();
    }
    for i in 0..N {
        let piv = pivot_row(lu.get(i)?, i)?;
        let diag = *lu.get(i)?.get(piv)?;
        if diag.is_zero() {
            return None;
        }
        if piv != i {
            for col in lu.iter_mut().chain(out.iter_mut()) {
                swap(col, i, piv)?;
            }
        }
        eliminate(&mut lu, diag, i)?;
    }
    for col in out.iter_mut() {
        solve_unit_lower(&lu, col)?;
    }
    for col in out.iter_mut() {
        solve_upper(&lu, col)?;
    }
    Some(SMatrix::from_data(ArrayStorage(out)))
}

/// The row of the first largest `|.|` of `col` from row `i` down.
fn pivot_row<T: RealField + Copy>(col: &[T; N], i: usize) -> Option<usize> {
    let mut the_max = col.get(i)?.abs();
    let mut piv = i;
    for (r, v) in col.iter().enumerate().skip(i + 1) {
        let val = v.abs();
        if val > the_max {
            the_max = val;
            piv = r;
        }
    }
    Some(piv)
}

fn swap<T: Copy>(col: &mut [T; N], a: usize, b: usize) -> Option<()> {
    let va = *col.get(a)?;
    let vb = *col.get(b)?;
    *col.get_mut(a)? = vb;
    *col.get_mut(b)? = va;
    Some(())
}

/// One step of Gaussian elimination on row and column `i` (pivot already
/// in place): the multipliers below the pivot, then each later column
/// updated top to bottom.
fn eliminate<T: RealField + Copy>(lu: &mut Columns<T>, diag: T, i: usize) -> Option<()> {
    let inv_diag = T::one() / diag;
    let (head, tail) = lu.split_at_mut_checked(i + 1)?;
    let coeffs = head.last_mut()?;
    for v in coeffs.iter_mut().skip(i + 1) {
        *v *= inv_diag;
    }
    for col in tail.iter_mut() {
        let a = -*col.get(i)?;
        for (y, x) in col.iter_mut().zip(coeffs.iter()).skip(i + 1) {
            *y = a * *x + *y;
        }
    }
    Some(())
}

/// `L y = b` in place, `L` the unit lower triangle of `lu`. nalgebra
/// divides by the unit diagonal, which is exact, so that is left out too.
fn solve_unit_lower<T: RealField + Copy>(lu: &Columns<T>, b: &mut [T; N]) -> Option<()> {
    for (i, l_col) in lu.iter().enumerate().take(N - 1) {
        let a = -*b.get(i)?;
        for (y, x) in b.iter_mut().zip(l_col.iter()).skip(i + 1) {
            *y = a * *x + *y;
        }
    }
    Some(())
}

/// `U x = y` in place, `U` the upper triangle of `lu`, bottom row first;
/// `None` on a zero diagonal.
fn solve_upper<T: RealField + Copy>(lu: &Columns<T>, b: &mut [T; N]) -> Option<()> {
    for (i, u_col) in lu.iter().enumerate().rev() {
        let diag = *u_col.get(i)?;
        if diag.is_zero() {
            return None;
        }
        let coeff = *b.get(i)? / diag;
        *b.get_mut(i)? = coeff;
        let a = -coeff;
        for (y, x) in b.iter_mut().zip(u_col.iter()).take(i) {
            *y = a * *x + *y;
        }
    }
    Some(())
}

/// `acc += col * s` as nalgebra computes it (the product, then the sum,
/// element by element), from the column's iterator.
pub(super) fn add_scaled<'a, T: RealField + Copy>(
    acc: &mut nalgebra::Vector6<T>,
    col: impl IntoIterator<Item = &'a T>,
    s: T,
) {
    for (a, c) in acc.iter_mut().zip(col) {
        *a += *c * s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::lit;
    use nalgebra::Vector6;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// The bits of a float, to compare results exactly (`==` would take
    /// `-0.0` for `0.0` and never match a NaN).
    trait Bits: RealField + Copy {
        fn bits(self) -> u64;
        fn nan(self) -> bool;
    }
    impl Bits for f32 {
        fn bits(self) -> u64 {
            u64::from(self.to_bits())
        }
        fn nan(self) -> bool {
            self.is_nan()
        }
    }
    impl Bits for f64 {
        fn bits(self) -> u64 {
            self.to_bits()
        }
        fn nan(self) -> bool {
            self.is_nan()
        }
    }

    /// Equal bits, or both NaN: Rust leaves a NaN's sign and payload
    /// unspecified (nalgebra's products by one and ours differ there), and
    /// the allocator's basis matrices are finite.
    fn same_bits<T: Bits>(a: &SMatrix<T, N, N>, b: &SMatrix<T, N, N>) -> bool {
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.bits() == y.bits() || (x.nan() && y.nan()))
    }

    /// The kinds of matrix compared: each draws its entries as f64, then
    /// rounds them to the type under test.
    #[derive(Clone, Copy, Debug)]
    enum Kind {
        /// Uniform in [-1, 1]: well conditioned, mostly.
        Uniform,
        /// Magnitudes over 16 decades, random signs.
        WideRange,
        /// One column a combination of the others plus a perturbation
        /// down to 1e-16 of it: ill conditioned to numerically singular.
        NearlySingular,
        /// Entries in {-1, 0, 1}: ties for the pivot, exact zero pivots.
        Ternary,
        /// Singular in exact arithmetic: a zero column or row (an exact zero
        /// pivot) or a repeated column (rounding may leave a tiny pivot).
        Singular,
        /// Six columns of the default layout's wrench matrix, as the warm
        /// start takes them (repeats included).
        LayoutBasis,
        /// Uniform with one entry infinite (NaN results).
        NonFinite,
    }

    /// A matrix of `kind`, by columns; `None` only if an index were out of
    /// range.
    fn draw(kind: Kind, rng: &mut Pcg64) -> Option<Columns<f64>> {
        let mut m = [[0.0_f64; N]; N];
        let uniform = |rng: &mut Pcg64| rng.random_range(-1.0..1.0);
        match kind {
            Kind::Uniform | Kind::NonFinite => {
                m.iter_mut().flatten().for_each(|v| *v = uniform(rng));
                if matches!(kind, Kind::NonFinite) {
                    let inf = if rng.random::<bool>() {
                        f64::INFINITY
                    } else {
                        f64::NEG_INFINITY
                    };
                    *m.iter_mut().flatten().nth(rng.random_range(0..N * N))? = inf;
                }
            }
            Kind::WideRange => {
                for v in m.iter_mut().flatten() {
                    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    *v = sign * 10f64.powf(rng.random_range(-8.0..8.0));
                }
            }
            Kind::NearlySingular => {
                m.iter_mut().flatten().for_each(|v| *v = uniform(rng));
                let eps = 10f64.powf(-rng.random_range(0.0..16.0));
                let j = rng.random_range(0..N);
                let mut dependent = [0.0_f64; N];
                for (_, c) in m.iter().enumerate().filter(|(k, _)| *k != j) {
                    let w = uniform(rng);
                    for (d, v) in dependent.iter_mut().zip(c.iter()) {
                        *d += w * v;
                    }
                }
                for d in dependent.iter_mut() {
                    *d += eps * uniform(rng);
                }
                *m.get_mut(j)? = dependent;
            }
            Kind::Ternary => {
                for v in m.iter_mut().flatten() {
                    *v = f64::from(rng.random_range(-1_i8..=1));
                }
            }
            Kind::Singular => {
                m.iter_mut().flatten().for_each(|v| *v = uniform(rng));
                let (a, b) = (rng.random_range(0..N), rng.random_range(0..N));
                match rng.random_range(0..3) {
                    0 => *m.get_mut(a)? = [0.0; N],
                    1 if a != b => *m.get_mut(a)? = *m.get(b)?,
                    _ => {
                        for c in m.iter_mut() {
                            *c.get_mut(a)? = 0.0;
                        }
                    }
                }
            }
            Kind::LayoutBasis => {
                let a =
                    super::super::Allocator::<f64>::new(&super::super::default_layout()).ok()?;
                for col in m.iter_mut() {
                    let k = rng.random_range(0..a.count());
                    for (v, b) in col.iter_mut().zip(a.b.column_iter().nth(k)?.iter()) {
                        *v = *b;
                    }
                }
            }
        }
        Some(m)
    }

    /// `(compared, singular)` over `n` draws of `kind`.
    fn compare<T: Bits>(kind: Kind, n: usize, seed: u64) -> Result<(usize, usize), Kind> {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut singular = 0;
        for i in 0..n {
            let cols = draw(kind, &mut rng).ok_or(kind)?;
            let m = SMatrix::from_data(ArrayStorage(cols)).map(lit::<T>);
            let ours = try_inverse6(&m);
            let theirs = m.try_inverse();
            assert_eq!(
                ours.is_some(),
                theirs.is_some(),
                "{kind:?} #{i}: ours {ours:?}, nalgebra {theirs:?}\n{m}"
            );
            if let (Some(a), Some(b)) = (&ours, &theirs) {
                assert!(
                    same_bits(a, b),
                    "{kind:?} #{i}: inverse differs from nalgebra's\n{m}{a}{b}"
                );
            }
            singular += usize::from(ours.is_none());
        }
        Ok((n, singular))
    }

    fn every_kind<T: Bits>(seed: u64) -> Result<(), Kind> {
        use Kind::*;
        for (j, kind) in [
            Uniform,
            WideRange,
            NearlySingular,
            Ternary,
            Singular,
            LayoutBasis,
            NonFinite,
        ]
        .into_iter()
        .enumerate()
        {
            let (n, singular) = compare::<T>(kind, 4000, seed + j as u64)?;
            // Both outcomes occur where they should (else the agreement on
            // `None` was not tested).
            match kind {
                Singular => assert!(singular > n / 2, "{kind:?}"),
                Ternary | LayoutBasis => assert!(singular > 0 && singular < n, "{kind:?}"),
                Uniform | WideRange => assert!(singular < n / 100, "{kind:?}"),
                NearlySingular | NonFinite => {}
            }
        }
        Ok(())
    }

    #[test]
    fn inverse_is_nalgebras_bit_for_bit_f64() -> Result<(), Kind> {
        every_kind::<f64>(6401)
    }

    #[test]
    fn inverse_is_nalgebras_bit_for_bit_f32() -> Result<(), Kind> {
        every_kind::<f32>(3201)
    }

    #[test]
    fn add_scaled_is_nalgebras_column_times_scalar() {
        let mut rng = Pcg64::seed_from_u64(66);
        for _ in 0..10_000 {
            let m = SMatrix::<f64, N, 4>::from_fn(|_, _| rng.random_range(-1e3..1e3));
            let s = rng.random_range(-1e-3..1e-3);
            let (mut ours, mut theirs) = (Vector6::<f64>::zeros(), Vector6::<f64>::zeros());
            let (mut ours32, mut theirs32) = (Vector6::<f32>::zeros(), Vector6::<f32>::zeros());
            let m32 = m.map(|v| v as f32);
            for (col, col32) in m.column_iter().zip(m32.column_iter()) {
                add_scaled(&mut ours, col.iter(), s);
                theirs += col * s;
                add_scaled(&mut ours32, col32.iter(), s as f32);
                theirs32 += col32 * (s as f32);
            }
            assert!(ours
                .iter()
                .zip(theirs.iter())
                .all(|(a, b)| a.bits() == b.bits()));
            assert!(ours32
                .iter()
                .zip(theirs32.iter())
                .all(|(a, b)| a.bits() == b.bits()));
        }
    }
}
