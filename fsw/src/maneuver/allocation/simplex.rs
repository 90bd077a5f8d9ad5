//! The two-phase simplex the allocator solves its linear program with
//! (Bland's rule, a fixed iteration budget): the tableau, its rows and
//! objectives, and the pivots.

use nalgebra::{RealField, SMatrix};

use super::error::AllocationError;
use crate::math::lit;
use protocol::MAX_THRUSTERS;

/// Wrench rows.
pub(super) const WR: usize = 6;
/// Tableau rows: the wrench, then one upper-bound row `x_k + s_k = u_k` per
/// thruster.
pub(super) const ROWS: usize = WR + MAX_THRUSTERS;
/// Columns: thrusts, bound slacks, wrench artificials, right-hand side.
pub(super) const SLACK0: usize = MAX_THRUSTERS;
pub(super) const ART0: usize = 2 * MAX_THRUSTERS;
pub(super) const COLS: usize = ART0 + WR + 1;
pub(super) const RHS: usize = COLS - 1;
const ITER_BUDGET: usize = 160;

/// What the tableau is built from: the layout's columns `[dir; r x dir]`
/// per unit force, its upper bounds, N, the largest of them (the unit of
/// the scaled wrench), N, and its number of thrusters.
pub(super) struct Layout<'a, T: RealField + Copy> {
    pub(super) b: &'a SMatrix<T, WR, MAX_THRUSTERS>,
    pub(super) max_n: &'a [T; MAX_THRUSTERS],
    pub(super) f_ref: T,
    pub(super) count: usize,
}

impl<T: RealField + Copy> Layout<'_, T> {
    /// Phase 1 into the zeroed `tab`: the sum of the artificials
    /// minimised from the initial basis; [`AllocationError::Infeasible`]
    /// when it stays above the tolerance.
    // Always inlined, as it was as an `Allocator` method: out of line
    // behind the `Layout` the allocator lends it, the configuring stack
    // grew (f64: 84,880 B inlined, 87,872 B not; f32: 53,772 B, 55,100 B).
    #[inline(always)]
    pub(super) fn phase1(
        &self,
        tab: &mut Tableau<T>,
        basis: &mut [usize; ROWS],
        rhs: &[T; WR],
        lambda: T,
        bounded: bool,
    ) -> Result<(), AllocationError> {
        let eps = simplex_eps::<T>();
        self.fill_wrench_rows(tab, basis, rhs, lambda);
        self.fill_bound_rows(tab, basis, bounded);
        set_phase1_objective(tab);
        run_simplex(tab, basis, bounded, eps, self.count)?;
        let resid = -tab
            .get(ROWS)
            .and_then(|r| r.get(RHS))
            .copied()
            .unwrap_or(T::zero());
        // Relative to the wrench asked of this phase 1, `lambda rhs`, not
        // to `rhs`: a bisection probe at a small fraction of a wrench far
        // beyond capability was judged with the tolerance of the whole
        // wrench, and in f32 (eps 3.5e-6) a 10 N m probe of the paper
        // layout then accepted 2.64e-3 N m about X, whose largest couple
        // is 3e-4 N m. `lambda = 1` (every `fits`) is unchanged to the bit.
        let scale_b = rhs.iter().fold(T::one(), |a, v| a + (*v * lambda).abs());
        if resid > eps * lit::<T>(100.0) * scale_b {
            return Err(AllocationError::Infeasible);
        }
        Ok(())
    }

    /// The wrench rows `B x + a = lambda rhs`, each negated where its
    /// right-hand side is negative so that the artificials start feasible
    /// (at `|lambda rhs|`) as the initial basis.
    pub(super) fn fill_wrench_rows(
        &self,
        tab: &mut Tableau<T>,
        basis: &mut [usize; ROWS],
        rhs: &[T; WR],
        lambda: T,
    ) {
        let n = self.count;
        let rows = tab.iter_mut().zip(rhs.iter()).zip(self.b.row_iter());
        for (i, ((row, bv), b_row)) in rows.enumerate() {
            let bv = *bv * lambda;
            let sign = if bv < T::zero() { -T::one() } else { T::one() };
            for (cell, bij) in row.iter_mut().zip(b_row.iter()).take(n) {
                *cell = *bij * sign;
            }
            if let Some(a) = row.get_mut(ART0 + i) {
                *a = T::one();
            }
            if let Some(r) = row.get_mut(RHS) {
                *r = bv * sign;
            }
            if let Some(bs) = basis.get_mut(i) {
                *bs = ART0 + i;
            }
        }
    }

    /// The bound rows `x_k + s_k = u_k`, their slacks basic from the start.
    /// Unbounded, only the slacks are set (`s_k = 0`): the rows constrain
    /// nothing, and the tableau keeps one layout for both modes.
    pub(super) fn fill_bound_rows(
        &self,
        tab: &mut Tableau<T>,
        basis: &mut [usize; ROWS],
        bounded: bool,
    ) {
        let n = self.count;
        for (k, (row, bs)) in tab
            .iter_mut()
            .skip(WR)
            .zip(basis.iter_mut().skip(WR))
            .enumerate()
        {
            *bs = SLACK0 + k;
            if let Some(sl) = row.get_mut(SLACK0 + k) {
                *sl = T::one();
            }
            if bounded && k < n {
                if let Some(xk) = row.get_mut(k) {
                    *xk = T::one();
                }
                if let (Some(r), Some(mx)) = (row.get_mut(RHS), self.max_n.get(k)) {
                    *r = *mx / self.f_ref;
                }
            }
        }
    }
}

pub(super) type Tableau<T> = [[T; COLS]; ROWS + 1];

/// The simplex's pivot and feasibility tolerance.
pub(super) fn simplex_eps<T: RealField + Copy>() -> T {
    T::default_epsilon().sqrt() * lit::<T>(0.01)
}

/// Phase 1's reduced costs: the sum of the artificials, expressed in the
/// non-basic columns by subtracting the wrench rows (where the artificials
/// are basic).
pub(super) fn set_phase1_objective<T: RealField + Copy>(tab: &mut Tableau<T>) {
    let mut obj = [T::zero(); COLS];
    for row in tab.iter().take(WR) {
        for (o, (j, v)) in obj.iter_mut().zip(row.iter().enumerate()) {
            if j < ART0 || j == RHS {
                *o -= *v;
            }
        }
    }
    if let Some(last) = tab.get_mut(ROWS) {
        *last = obj;
    }
}

/// An artificial left basic at zero level after phase 1 would block
/// phase 2 from reading the solution off the basis: pivot it out on any
/// allowed column with a usable entry (a row with none is redundant and
/// keeps its artificial at zero).
pub(super) fn drive_out_artificials<T: RealField + Copy>(
    tab: &mut Tableau<T>,
    basis: &mut [usize; ROWS],
    bounded: bool,
    eps: T,
    n: usize,
) {
    let allowed = |j: usize| j < n || (bounded && (SLACK0..SLACK0 + n).contains(&j));
    for i in 0..ROWS {
        let Some(&bi) = basis.get(i) else { continue };
        if bi < ART0 {
            continue;
        }
        let col = tab.get(i).and_then(|row| {
            (0..ART0).find(|&j| allowed(j) && row.get(j).is_some_and(|v| v.abs() > eps))
        });
        if let Some(j) = col {
            pivot(tab, basis, i, j, n);
        }
    }
}

/// Phase 2's reduced costs: the LP's cost per unit of thrust, expressed in
/// the non-basic columns by subtracting the rows of the basic thrusts times
/// their cost.
pub(super) fn set_phase2_objective<T: RealField + Copy>(
    tab: &mut Tableau<T>,
    basis: &[usize; ROWS],
    cost: &[T; MAX_THRUSTERS],
    n: usize,
) {
    let mut obj = [T::zero(); COLS];
    for (o, c) in obj.iter_mut().zip(cost.iter()).take(n) {
        *o = *c;
    }
    for (row, &bi) in tab.iter().take(ROWS).zip(basis.iter()) {
        if let (true, Some(&c)) = (bi < n, cost.get(bi)) {
            for (o, v) in obj.iter_mut().zip(row.iter()) {
                *o -= c * *v;
            }
        }
    }
    if let Some(last) = tab.get_mut(ROWS) {
        *last = obj;
    }
}

/// The thrusts of a final tableau: basic thrusts at their row's
/// right-hand side, the non-basic ones at zero (upper bounds are rows
/// here, so a thrust at its bound is basic too).
pub(super) fn basic_solution<T: RealField + Copy>(
    tab: &Tableau<T>,
    basis: &[usize; ROWS],
) -> [T; MAX_THRUSTERS] {
    let mut x = [T::zero(); MAX_THRUSTERS];
    for (row, &bi) in tab.iter().take(ROWS).zip(basis.iter()) {
        if let (Some(xv), Some(v)) = (x.get_mut(bi), row.get(RHS)) {
            *xv = *v;
        }
    }
    x
}

pub(super) fn run_simplex<T: RealField + Copy>(
    tab: &mut Tableau<T>,
    basis: &mut [usize; ROWS],
    bounded: bool,
    eps: T,
    n: usize,
) -> Result<(), AllocationError> {
    // The columns allowed to enter, in index order (Bland's rule scans them
    // lowest first): thrusts, then the bound slacks when bounded.
    let n = n.min(MAX_THRUSTERS);
    let slacks = if bounded { SLACK0..SLACK0 + n } else { 0..0 };
    for _ in 0..ITER_BUDGET {
        let Some(obj) = tab.get(ROWS) else {
            return Err(AllocationError::IterationBudget);
        };
        // Bland: lowest-index column with a negative reduced cost.
        let enter = (0..n)
            .chain(slacks.clone())
            .find(|&j| obj.get(j).is_some_and(|v| *v < -eps));
        let Some(j) = enter else { return Ok(()) };
        let mut best: Option<(usize, T)> = None;
        for (i, row) in tab.iter().take(ROWS).enumerate() {
            let (Some(&a), Some(&r)) = (row.get(j), row.get(RHS)) else {
                continue;
            };
            if a > eps {
                let ratio = r / a;
                let better = match best {
                    None => true,
                    Some((bi, br)) => {
                        ratio < br
                            || (ratio <= br
                                && basis.get(i).copied().unwrap_or(usize::MAX)
                                    < basis.get(bi).copied().unwrap_or(usize::MAX))
                    }
                };
                if better {
                    best = Some((i, ratio));
                }
            }
        }
        let Some((i, _)) = best else {
            // Unbounded cannot happen for a non-negative cost; treat as failure.
            return Err(AllocationError::Infeasible);
        };
        pivot(tab, basis, i, j, n);
    }
    Err(AllocationError::IterationBudget)
}

/// The column ranges a pivot has to update: thrusts and bound slacks of
/// the `n` thrusters in the layout, and the right-hand side. The columns of
/// absent thrusters are zero in every row and stay zero; the artificial
/// columns are never read (an artificial never re-enters, and the basis
/// records which row it held), so leaving both out changes no value that
/// is read.
pub(super) fn active_ranges(n: usize) -> [core::ops::Range<usize>; 3] {
    let n = n.min(MAX_THRUSTERS);
    [0..n, SLACK0..SLACK0 + n, RHS..COLS]
}

pub(super) fn pivot<T: RealField + Copy>(
    tab: &mut Tableau<T>,
    basis: &mut [usize; ROWS],
    i: usize,
    j: usize,
    n: usize,
) {
    let Some(prow) = tab.get_mut(i) else {
        return;
    };
    let Some(&p) = prow.get(j) else { return };
    if p == T::zero() {
        return;
    }
    let ranges = active_ranges(n);
    for r in ranges.iter() {
        if let Some(seg) = prow.get_mut(r.clone()) {
            for v in seg.iter_mut() {
                *v /= p;
            }
        }
    }
    let prow = *prow;
    for (k, row) in tab.iter_mut().enumerate() {
        if k == i {
            continue;
        }
        let f = row.get(j).copied().unwrap_or(T::zero());
        if f == T::zero() {
            continue;
        }
        for r in ranges.iter() {
            if let (Some(dst), Some(src)) = (row.get_mut(r.clone()), prow.get(r.clone())) {
                for (v, pv) in dst.iter_mut().zip(src.iter()) {
                    *v -= f * *pv;
                }
            }
        }
    }
    if let Some(b) = basis.get_mut(i) {
        *b = j;
    }
}
