//! Thruster allocation: from a wanted body wrench (force, and torque about the
//! nominal COM) to push-only per-thruster forces in `[0, max]`.
//!
//! Every firing thruster adds its own thrust noise to the net force seen by
//! the accelerometer, so the allocation fires as few thrusters as it can: it
//! solves the linear program `min sum c_k f_k  s.t.  B f = w, f >= 0` by a
//! two-phase simplex with Bland's rule and a fixed iteration budget. A basic
//! solution fires at most six thrusters; in the default layout a pure couple
//! fires two.
//!
//! The cost `c_k = 1 + sum_i w_i dir_ki^2 + tie_k` is the thrust itself,
//! plus the cost the estimator pays for the noise thruster `k` puts on
//! accelerometer axis `i` (the weights `w` come from the excitation window
//! running, [`Allocator::set_noise_weights`]; zero: minimum thrust), plus a
//! tie-break. In a symmetric layout many thruster sets give the same wrench
//! at the same cost; Bland's rule would then pick one by the order of the
//! list, and the same layout listed in another order would fly other
//! thrusters with other noise. `tie_k` (at most [`TIE_BREAK`], a hash of the
//! thruster's own position, direction and maximum) makes the optimum unique
//! for any listing, so every order gives the same commands (to rounding);
//! only physically identical thrusters still tie.
//! The upper bounds `f_k <= max_k` are rows of the same LP. When no bounded
//! solution exists (the wrench is beyond capability) the wrench is scaled,
//! direction kept, to the largest feasible fraction (bisection between the
//! scaled unbounded solution, always feasible, and 1) and saturation is
//! reported.

use nalgebra::{RealField, SMatrix, Vector3};

use crate::math::{lit, vec3_from_f64};

mod error;
mod inverse;
mod simplex;
pub use error::AllocationError;
use inverse::{add_scaled, try_inverse6};
use simplex::{
    basic_solution, drive_out_artificials, run_simplex, set_phase2_objective, simplex_eps, Layout,
    ART0, COLS, ROWS, SLACK0, WR,
};

/// Largest number of thrusters.
/// Most thrusters a layout may have (the protocol's limit).
pub const MAX_THRUSTERS: usize = protocol::MAX_THRUSTERS;
// The warm start's basis inverse is over the wrench rows.
const _: () = assert!(inverse::N == WR);
/// Commands below this are zeroed, N. A thruster commanded at all fires
/// with its full thrust noise, and the simplex leaves rounding residues
/// (about 1e-20 N) on degenerate basic thrusters: measured on the paper
/// scenario, 3512 of 36,000 commands fired such a thruster for nothing. A
/// nanonewton is far below any thruster's resolution and its torque (1e-9
/// N m on a 1 m arm) far below the attitude loop's; it stays above the f32
/// simplex tolerance (3e-10 N at 100 uN).
pub const MIN_COMMAND_N: f64 = 1e-9;
/// Largest tie-break cost, relative to the cost of thrust: well above the
/// simplex tolerance in f32 (3e-6), well below any physical preference.
pub const TIE_BREAK: f64 = 1e-3;
const BISECTIONS: usize = 12;

/// One thruster (the wire type, so the configuration frame's layout is used
/// as it arrives).
pub use protocol::ThrusterSpec;

/// The default (benchmark) layout: the paper's, written once in protocol.
pub use protocol::paper_thruster_layout as default_layout;

/// Result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation<T: RealField + Copy> {
    /// Per-thruster force, N (first `count` entries used).
    pub forces_n: [T; MAX_THRUSTERS],
    /// Number of thrusters in the layout.
    pub count: usize,
    /// Net force actually produced, body, N.
    pub force_n: Vector3<T>,
    /// Torque about the nominal COM actually produced, body, N m.
    pub torque_nm: Vector3<T>,
    /// Factor applied to the wanted wrench (1 unless saturated).
    pub scale: T,
    /// True when the wanted wrench had to be scaled down.
    pub saturated: bool,
    /// Thrusters with a command > 0.
    pub n_firing: u8,
}

/// A basis of the bounded minimum-thrust LP, for warm starts.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WarmBasis<T: RealField + Copy> {
    /// Thrusters strictly between their bounds (the basis columns).
    cols: [usize; WR],
    /// Thrusters at their upper bound.
    upper: [bool; MAX_THRUSTERS],
    /// Wrench of the thrusters at their upper bound (scaled units).
    fixed: nalgebra::Vector6<T>,
    /// Inverse of the basis matrix.
    b_inv: SMatrix<T, WR, WR>,
}

/// Optimal bases kept by a [`WarmStart`].
pub const WARM_BASES: usize = 8;

/// The last optimal bases of [`Allocator::allocate_warm`] (empty at first).
///
/// Not one basis but a few: a periodic excitation swings the wanted wrench
/// through a few sign patterns, each with its own optimal basis, and the
/// step after a swing needs the basis of the previous swing, not of the
/// previous step. Every basis kept was optimal for the costs in force, so
/// any of them that is still within the bounds is optimal now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart<T: RealField + Copy> {
    bases: [Option<WarmBasis<T>>; WARM_BASES],
    /// Slot of the basis that answered last (tried first).
    last: usize,
    /// Slot the next basis from a cold solve replaces (oldest first).
    next: usize,
}

impl<T: RealField + Copy> Default for WarmStart<T> {
    fn default() -> Self {
        Self {
            bases: [None; WARM_BASES],
            last: 0,
            next: 0,
        }
    }
}

impl<T: RealField + Copy> WarmStart<T> {
    /// Bases kept.
    pub fn len(&self) -> usize {
        self.bases.iter().flatten().count()
    }

    /// No basis kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Keep the final basis of a cold solve, replacing the oldest one.
    fn keep(&mut self, basis: WarmBasis<T>) {
        let slot = self.next % WARM_BASES;
        if let Some(b) = self.bases.get_mut(slot) {
            *b = Some(basis);
        }
        self.last = slot;
        self.next = (slot + 1) % WARM_BASES;
    }
}

/// The allocator for one layout.
#[derive(Debug, Clone)]
pub struct Allocator<T: RealField + Copy> {
    /// Columns `[dir; r x dir]` per unit force.
    b: SMatrix<T, WR, MAX_THRUSTERS>,
    max_n: [T; MAX_THRUSTERS],
    count: usize,
    f_ref: T,
    /// Cost per unit thrust of each thruster (see the module doc).
    cost: [T; MAX_THRUSTERS],
    /// Its tie-break part.
    tie: [f64; MAX_THRUSTERS],
    /// Unit directions (for the noise part of the cost).
    dirs: [[f64; 3]; MAX_THRUSTERS],
}

/// A number in `[0, 1)` from the thruster's own values (FNV-1a over their
/// bits, `-0.0` read as `0.0`), so that it follows the thruster wherever it
/// is listed.
fn tie_hash(spec: &ThrusterSpec) -> f64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in spec
        .r_m
        .iter()
        .chain(spec.dir.iter())
        .chain([spec.max_n].iter())
    {
        for b in (*v + 0.0).to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

impl<T: RealField + Copy> Allocator<T> {
    /// Build from a layout (1 to 16 thrusters).
    pub fn new(layout: &[ThrusterSpec]) -> Result<Self, AllocationError> {
        if layout.is_empty() || layout.len() > MAX_THRUSTERS {
            return Err(AllocationError::BadLayout);
        }
        let mut b = SMatrix::<T, WR, MAX_THRUSTERS>::zeros();
        let mut max_n = [T::zero(); MAX_THRUSTERS];
        let mut tie = [0.0_f64; MAX_THRUSTERS];
        let mut dirs = [[0.0_f64; 3]; MAX_THRUSTERS];
        let mut f_ref = 0.0_f64;
        for ((((spec, mut col), mx), tk), dk) in layout
            .iter()
            .zip(b.column_iter_mut())
            .zip(max_n.iter_mut())
            .zip(tie.iter_mut())
            .zip(dirs.iter_mut())
        {
            let ok = spec
                .r_m
                .iter()
                .chain(spec.dir.iter())
                .all(|v| v.is_finite())
                && spec.max_n.is_finite()
                && spec.max_n > 0.0;
            if !ok {
                return Err(AllocationError::BadLayout);
            }
            let d = vec3_from_f64::<T>(spec.dir);
            let dn = d.norm();
            if dn <= T::zero() {
                return Err(AllocationError::BadLayout);
            }
            let d = d / dn;
            let dnf = libm::sqrt(spec.dir.iter().map(|v| v * v).sum::<f64>());
            *dk = spec.dir.map(|v| v / dnf);
            *tk = TIE_BREAK * tie_hash(spec);
            let r = vec3_from_f64::<T>(spec.r_m);
            let t = r.cross(&d);
            col.fixed_rows_mut::<3>(0).copy_from(&d);
            col.fixed_rows_mut::<3>(3).copy_from(&t);
            *mx = lit(spec.max_n);
            f_ref = f_ref.max(spec.max_n);
        }
        let mut a = Self {
            b,
            max_n,
            count: layout.len(),
            f_ref: lit(f_ref),
            cost: [T::one(); MAX_THRUSTERS],
            tie,
            dirs,
        };
        a.set_noise_weights(&[0.0; 3]);
        Ok(a)
    }

    /// Set the cost of thrust noise on each accelerometer axis (relative to
    /// the cost of thrust; see the module doc). A [`WarmStart`] kept from
    /// other weights is no longer optimal: reset it.
    pub fn set_noise_weights(&mut self, w: &[f64; 3]) {
        for ((c, t), d) in self
            .cost
            .iter_mut()
            .zip(self.tie.iter())
            .zip(self.dirs.iter())
        {
            let noise: f64 = d.iter().zip(w.iter()).map(|(di, wi)| wi * di * di).sum();
            *c = lit(1.0 + noise + *t);
        }
    }

    /// Number of thrusters.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Force and torque (about the nominal COM) of thruster `k` per newton
    /// of its thrust; `None` outside the layout.
    pub fn unit_wrench(&self, k: usize) -> Option<(Vector3<T>, Vector3<T>)> {
        if k >= self.count {
            return None;
        }
        // `column_iter().nth`, not `column`, and the column's iterator,
        // not `fixed_rows`: no index into the matrix can panic on the
        // target.
        let mut col = self.b.column_iter().nth(k)?.into_iter().copied();
        let force = Vector3::new(col.next()?, col.next()?, col.next()?);
        let torque = Vector3::new(col.next()?, col.next()?, col.next()?);
        Some((force, torque))
    }

    /// The most thruster `k` may be commanded, N (0 once it is
    /// [disabled](Allocator::disable)); `None` outside the layout.
    pub fn max_n(&self, k: usize) -> Option<T> {
        if k >= self.count {
            return None;
        }
        self.max_n.get(k).copied()
    }

    /// The most each thruster of the layout may be commanded, N (0 for a
    /// [disabled](Allocator::disable) one): [`Allocator::max_n`] of every
    /// thruster at once, for loops over the layout that would otherwise
    /// ask for each thruster's bound one at a time.
    pub fn max_thrusts_n(&self) -> &[T] {
        self.max_n.get(..self.count).unwrap_or(&[])
    }

    /// Fly without thruster `k` from now on (a failed thruster): its column
    /// and its upper bound become 0, so no solution commands it, bounded or
    /// not (the unbounded solve that starts the bisection has no bound
    /// rows). A [`WarmStart`] kept from before may hold a basis that fires
    /// it: reset it.
    pub fn disable(&mut self, k: usize) -> Result<(), AllocationError> {
        if k >= self.count {
            return Err(AllocationError::BadLayout);
        }
        let (Some(m), Some(mut col)) = (self.max_n.get_mut(k), self.b.column_iter_mut().nth(k))
        else {
            return Err(AllocationError::BadLayout);
        };
        *m = T::zero();
        col.fill(T::zero());
        Ok(())
    }

    /// The wrench `(force, torque about nominal COM)` of per-thruster forces.
    pub fn wrench(&self, forces_n: &[T; MAX_THRUSTERS]) -> (Vector3<T>, Vector3<T>) {
        let mut w = nalgebra::Vector6::<T>::zeros();
        for (col, f) in self.b.column_iter().zip(forces_n.iter()).take(self.count) {
            add_scaled(&mut w, col.iter(), *f);
        }
        (
            w.fixed_rows::<3>(0).into_owned(),
            w.fixed_rows::<3>(3).into_owned(),
        )
    }

    /// Allocate the wanted force (N) and torque (N m, about the nominal COM).
    pub fn allocate(
        &self,
        force_n: &Vector3<T>,
        torque_nm: &Vector3<T>,
    ) -> Result<Allocation<T>, AllocationError> {
        self.allocate_inner(force_n, torque_nm, None)
    }

    /// [`Allocator::allocate`] warm-started from the optimal basis of an
    /// earlier call (kept in `warm`, updated on success). The LP's reduced
    /// costs depend on the basis only, not on the wanted wrench, so a basis
    /// that was optimal stays optimal for any wrench it can still produce
    /// within the bounds: then the solution is one 6x6 product with the
    /// stored basis inverse (`x_B = B^-1 (w - sum_upper b_k u_k)`) and a
    /// bounds check, and it is an optimum of the same LP the simplex solves.
    /// Otherwise the simplex runs from scratch and its final basis is kept.
    ///
    /// The tie-break makes the optimum unique, so the warm answer is the
    /// vertex the simplex from scratch reaches, to rounding; the stored
    /// basis must come from the same costs (reset `warm` after
    /// [`Allocator::set_noise_weights`]).
    pub fn allocate_warm(
        &self,
        force_n: &Vector3<T>,
        torque_nm: &Vector3<T>,
        warm: &mut WarmStart<T>,
    ) -> Result<Allocation<T>, AllocationError> {
        self.allocate_inner(force_n, torque_nm, Some(warm))
    }

    /// Whether the whole wanted wrench is within the layout's capability:
    /// `allocate(..)?.scale >= 1`, without the bisection towards the
    /// largest feasible fraction. That bisection starts from the scaled
    /// unbounded solution and only ever probes fractions below 1, so its
    /// answer reaches 1 exactly when that solution already fits; a caller
    /// that only asks whether the wrench fits (a bisection on a couple's
    /// size, a capability check) is spared the 12 extra simplex solves of
    /// every probe that does not. The only difference: a bisection probe
    /// that would have run out of its iteration budget is not run, so it
    /// cannot fail.
    pub fn fits(
        &self,
        force_n: &Vector3<T>,
        torque_nm: &Vector3<T>,
    ) -> Result<bool, AllocationError> {
        let rhs = self.scaled_rhs(force_n, torque_nm)?;
        match self.min_thrust(&rhs, T::one(), true) {
            Ok(_) => Ok(true),
            Err(AllocationError::Infeasible) => {
                let (xu, _) = self.min_thrust(&rhs, T::one(), false)?;
                // The bisection's start: every thrust within its bound
                // (a NaN thrust is not above it, there as here).
                let over = xu
                    .iter()
                    .zip(self.max_n.iter())
                    .take(self.count)
                    .any(|(xv, mx)| *xv > *mx / self.f_ref);
                Ok(!over)
            }
            Err(e) => Err(e),
        }
    }

    /// The wanted wrench in the simplex's units (per largest thrust).
    fn scaled_rhs(
        &self,
        force_n: &Vector3<T>,
        torque_nm: &Vector3<T>,
    ) -> Result<[T; WR], AllocationError> {
        if !force_n
            .iter()
            .chain(torque_nm.iter())
            .all(|v| v.is_finite())
        {
            return Err(AllocationError::NonFinite);
        }
        let mut rhs = [T::zero(); WR];
        for (r, v) in rhs.iter_mut().zip(force_n.iter().chain(torque_nm.iter())) {
            *r = *v / self.f_ref;
        }
        Ok(rhs)
    }

    fn allocate_inner(
        &self,
        force_n: &Vector3<T>,
        torque_nm: &Vector3<T>,
        warm: Option<&mut WarmStart<T>>,
    ) -> Result<Allocation<T>, AllocationError> {
        let rhs = self.scaled_rhs(force_n, torque_nm)?;
        // Bounded minimum-thrust LP first; if the wrench is beyond the
        // layout's capability, the largest feasible fraction of it (same
        // direction) by bisection between the scaled unbounded solution
        // (always feasible) and 1.
        let (x, scale) = match self.bounded_min_thrust(&rhs, warm) {
            Ok(x) => (x, T::one()),
            Err(AllocationError::Infeasible) => self.largest_feasible_fraction(&rhs)?,
            Err(e) => return Err(e),
        };
        Ok(self.allocation_of(&x, scale))
    }

    /// The full wanted wrench within the bounds: from the warm basis when
    /// it still holds (one product instead of a simplex), else from
    /// scratch, keeping the final basis for the next call.
    fn bounded_min_thrust(
        &self,
        rhs: &[T; WR],
        warm: Option<&mut WarmStart<T>>,
    ) -> Result<[T; MAX_THRUSTERS], AllocationError> {
        let Some(warm) = warm else {
            return self.min_thrust(rhs, T::one(), true).map(|(x, _)| x);
        };
        if let Some(x) = self.solve_warm(warm, rhs) {
            return Ok(x);
        }
        self.min_thrust(rhs, T::one(), true).map(|(x, basis)| {
            if let Some(b) = self.basis_from_tableau(&basis) {
                warm.keep(b);
            }
            x
        })
    }

    /// The solution of the first kept basis still within the bounds: the
    /// one that answered last, then the others in slot order.
    fn solve_warm(&self, warm: &mut WarmStart<T>, rhs: &[T; WR]) -> Option<[T; MAX_THRUSTERS]> {
        let last = warm.last;
        let order = core::iter::once(last).chain((0..WARM_BASES).filter(|&i| i != last));
        for slot in order {
            let Some(Some(b)) = warm.bases.get(slot) else {
                continue;
            };
            if let Some(x) = self.solve_basis(b, rhs) {
                warm.last = slot;
                return Some(x);
            }
        }
        None
    }

    /// Beyond capability, the direction of the wrench matters more than its
    /// size (a torque in the wrong direction would drive the attitude off),
    /// so the wrench is scaled down, never bent: the scaled unbounded
    /// solution is a feasible lower bound, refined by bisection towards 1.
    /// Returns the thrusts and the scale reached.
    ///
    /// A probe only asks whether its fraction is feasible, which phase 1
    /// of the simplex decides alone; the thrusts are solved once, at the
    /// fraction reached. They are those of the last feasible probe, as
    /// when every probe was solved whole (phase 1 is the same
    /// computation either way), with one difference: a probe whose phase
    /// 2 would have run out of its iteration budget no longer fails the
    /// allocation, only the final solve can. In `optimal` the bisection
    /// is 90% of the simplex solves flown.
    fn largest_feasible_fraction(
        &self,
        rhs: &[T; WR],
    ) -> Result<([T; MAX_THRUSTERS], T), AllocationError> {
        let (xu, _) = self.min_thrust(rhs, T::one(), false)?;
        let mut lo = T::one();
        for (xv, mx) in xu.iter().zip(self.max_n.iter()).take(self.count) {
            let u = *mx / self.f_ref;
            if *xv > u {
                lo = lo.min(u / *xv);
            }
        }
        let mut hi = T::one();
        let mut any_feasible = false;
        for _ in 0..BISECTIONS {
            let mid = (lo + hi) * lit::<T>(0.5);
            if self.feasible(rhs, mid)? {
                lo = mid;
                any_feasible = true;
            } else {
                hi = mid;
            }
        }
        if !any_feasible {
            return Ok((xu.map(|v| v * lo), lo));
        }
        let (x, _) = self.min_thrust(rhs, lo, true)?;
        Ok((x, lo))
    }

    /// The simplex solution is clamped into `[0, max]` (it may overshoot by
    /// its tolerance), commands below [`MIN_COMMAND_N`] are zeroed, and the
    /// wrench reported is recomputed from the result: it is what the
    /// thrusters will produce. That zero is +0.0 whatever the sign of what
    /// it replaces: `max(-0.0, 0.0)` may give either zero (IEEE maxNum
    /// leaves it open; the host gave +0.0, the Cortex-M4F -0.0), and the
    /// command frame carries the sign bit, so the in-process and QEMU logs
    /// once differed there (from 51 s on in the paper scenario).
    fn allocation_of(&self, x: &[T; MAX_THRUSTERS], scale: T) -> Allocation<T> {
        let mut forces_n = [T::zero(); MAX_THRUSTERS];
        for ((f, xv), mx) in forces_n
            .iter_mut()
            .zip(x.iter())
            .zip(self.max_n.iter())
            .take(self.count)
        {
            let v = (*xv * self.f_ref).max(T::zero()).min(*mx);
            *f = if v < lit(MIN_COMMAND_N) { T::zero() } else { v };
        }
        let saturated = scale < T::one();
        let n_firing = forces_n.iter().filter(|f| **f > T::zero()).count();
        let n_firing = u8::try_from(n_firing).unwrap_or(u8::MAX);
        let (f_out, t_out) = self.wrench(&forces_n);
        Allocation {
            forces_n,
            count: self.count,
            force_n: f_out,
            torque_nm: t_out,
            scale,
            saturated,
            n_firing,
        }
    }

    /// The warm-start basis of a final bounded tableau: the six thrusters
    /// strictly between their bounds (both `x_k` and its bound slack basic)
    /// and the ones at their upper bound (slack non-basic). `None` when an
    /// artificial is left in the basis or the basis matrix is singular.
    fn basis_from_tableau(&self, basis: &[usize; ROWS]) -> Option<WarmBasis<T>> {
        let n = self.count;
        let mut x_basic = [false; MAX_THRUSTERS];
        let mut s_basic = [false; MAX_THRUSTERS];
        for &bv in basis.iter() {
            if bv < n {
                *x_basic.get_mut(bv)? = true;
            } else if (SLACK0..SLACK0 + n).contains(&bv) {
                *s_basic.get_mut(bv - SLACK0)? = true;
            } else if bv >= ART0 {
                return None;
            }
        }
        let mut cols = [0usize; WR];
        let mut m = 0usize;
        let mut upper = [false; MAX_THRUSTERS];
        let mut fixed = nalgebra::Vector6::<T>::zeros();
        for (k, ((xb, sb), up)) in x_basic
            .iter()
            .zip(s_basic.iter())
            .zip(upper.iter_mut())
            .enumerate()
            .take(n)
        {
            if *xb && *sb {
                *cols.get_mut(m)? = k;
                m += 1;
            } else if *xb {
                *up = true;
                let col = self.b.column_iter().nth(k)?;
                add_scaled(&mut fixed, col.iter(), *self.max_n.get(k)? / self.f_ref);
            }
        }
        if m != WR {
            return None;
        }
        let bm = SMatrix::<T, WR, WR>::from_fn(|r, c| {
            cols.get(c)
                .and_then(|&k| self.b.get((r, k)))
                .copied()
                .unwrap_or(T::zero())
        });
        let b_inv = try_inverse6(&bm)?;
        Some(WarmBasis {
            cols,
            upper,
            fixed,
            b_inv,
        })
    }

    /// The basic solution of `basis` for the scaled wrench `rhs`, if it is
    /// within the bounds (to the simplex tolerance).
    fn solve_basis(&self, basis: &WarmBasis<T>, rhs: &[T; WR]) -> Option<[T; MAX_THRUSTERS]> {
        let eps = simplex_eps::<T>();
        let w = nalgebra::Vector6::from(*rhs) - basis.fixed;
        let mut x = [T::zero(); MAX_THRUSTERS];
        for ((xv, up), mx) in x
            .iter_mut()
            .zip(basis.upper.iter())
            .zip(self.max_n.iter())
            .take(self.count)
        {
            if *up {
                *xv = *mx / self.f_ref;
            }
        }
        // `x_B = B^-1 w` row by row, so that a kept basis that no longer
        // holds is dropped at its first thrust out of bounds: a miss tries
        // every kept basis, and on the target's software double a whole
        // product per try made a miss the costliest step. Each row sums
        // column by column, as the matrix-vector product does, so the
        // thrusts are the same.
        for (row, &k) in basis.b_inv.row_iter().zip(basis.cols.iter()) {
            let mut terms = row.iter().zip(w.iter()).map(|(a, b)| *a * *b);
            let first = terms.next()?;
            let v = terms.fold(first, |acc, t| acc + t);
            let u = *self.max_n.get(k)? / self.f_ref;
            if !(v >= -eps && v <= u + eps) {
                return None;
            }
            *x.get_mut(k)? = v;
        }
        Some(x)
    }

    /// What the simplex builds its tableau from, lent.
    fn layout(&self) -> Layout<'_, T> {
        Layout {
            b: &self.b,
            max_n: &self.max_n,
            f_ref: self.f_ref,
            count: self.count,
        }
    }

    /// Two-phase simplex, Bland's rule: `min sum x s.t. B x = lambda rhs,
    /// 0 <= x (<= u when `bounded`)`.
    fn min_thrust(
        &self,
        rhs: &[T; WR],
        lambda: T,
        bounded: bool,
    ) -> Result<([T; MAX_THRUSTERS], [usize; ROWS]), AllocationError> {
        let n = self.count;
        let eps = simplex_eps::<T>();
        let mut tab = [[T::zero(); COLS]; ROWS + 1];
        let mut basis = [0usize; ROWS];
        self.layout()
            .phase1(&mut tab, &mut basis, rhs, lambda, bounded)?;
        drive_out_artificials(&mut tab, &mut basis, bounded, eps, n);
        // Phase 2: minimise the cost.
        set_phase2_objective(&mut tab, &basis, &self.cost, n);
        run_simplex(&mut tab, &mut basis, bounded, eps, n)?;
        Ok((basic_solution(&tab, &basis), basis))
    }

    /// Whether `B x = lambda rhs` has a solution within the bounds: phase 1
    /// of [`Allocator::min_thrust`] alone, which decides it there.
    // Out of line: inlined into the bisection, its tableau sat in the
    // frame that then calls `min_thrust` with its own (measured: 7 KB
    // more stack on the target).
    #[inline(never)]
    fn feasible(&self, rhs: &[T; WR], lambda: T) -> Result<bool, AllocationError> {
        let mut tab = [[T::zero(); COLS]; ROWS + 1];
        let mut basis = [0usize; ROWS];
        match self
            .layout()
            .phase1(&mut tab, &mut basis, rhs, lambda, true)
        {
            Ok(()) => Ok(true),
            Err(AllocationError::Infeasible) => Ok(false),
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_start_reaches_the_cold_optimum() -> Result<(), AllocationError> {
        // A slowly turning wrench (the basis mostly survives) with jumps
        // (it does not): every warm answer must produce the wanted wrench
        // within the bounds with the same total thrust as the simplex from
        // scratch (the LP optimum), both checked against the layout.
        use rand::{RngExt, SeedableRng};
        let layout = default_layout();
        let a = Allocator::<f64>::new(&layout)?;
        let mut warm = WarmStart::default();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(77);
        let (mut reused, mut total) = (0usize, 0usize);
        for k in 0..4000 {
            let t = f64::from(k) * 0.1;
            let jump = if k % 400 == 0 {
                rng.random::<f64>() * 6.0
            } else {
                0.0
            };
            let f = Vector3::new(2e-6 * (0.3 * t).cos(), 1e-6 * (0.2 * t + jump).sin(), 0.0);
            let tq = Vector3::new(
                3e-5 * (0.39 * t + jump).cos(),
                2e-5 * (3.7 * t).cos(),
                2e-5 * (4.9 * t).sin() + 4e-7,
            );
            let had = warm;
            let w = a.allocate_warm(&f, &tq, &mut warm)?;
            let c = a.allocate(&f, &tq)?;
            // A warm answer leaves the kept bases as they were.
            reused += usize::from(!had.is_empty() && had.bases == warm.bases);
            total += 1;
            let (mut pf, mut pt) = (Vector3::zeros(), Vector3::zeros());
            for (spec, fk) in layout.iter().zip(w.forces_n.iter()) {
                assert!(*fk >= 0.0 && *fk <= spec.max_n);
                let d = Vector3::from(spec.dir) * *fk;
                pf += d;
                pt += Vector3::from(spec.r_m).cross(&d);
            }
            let scale = f.norm() + tq.norm();
            // Exact but for the commands below MIN_COMMAND_N, zeroed (at
            // most six basic thrusters, arms under 1.5 m).
            let floor = 6.0 * MIN_COMMAND_N;
            assert!(
                (pf - f).norm() <= 1e-9 * scale + floor
                    && (pt - tq).norm() <= 1e-9 * scale + 1.5 * floor
            );
            let sum = |x: &[f64; MAX_THRUSTERS]| x.iter().sum::<f64>();
            assert!(
                (sum(&w.forces_n) - sum(&c.forces_n)).abs() <= 1e-12 * scale + 2.0 * floor,
                "step {k}: warm {} cold {}",
                sum(&w.forces_n),
                sum(&c.forces_n)
            );
            assert!(!w.saturated && w.n_firing <= 6);
        }
        // The warm path was taken most of the time (else nothing was tested).
        assert!(reused * 2 > total, "{reused} of {total}");
        Ok(())
    }

    #[test]
    fn pure_couple_fires_two_thrusters() -> Result<(), AllocationError> {
        let a = Allocator::<f64>::new(&default_layout())?;
        let r = a.allocate(&Vector3::zeros(), &Vector3::new(3e-5, 0.0, 0.0))?;
        assert_eq!(r.n_firing, 2);
        assert!(r.force_n.norm() < 1e-18);
        assert!((r.torque_nm.x - 3e-5).abs() < 1e-18);
        Ok(())
    }
}
