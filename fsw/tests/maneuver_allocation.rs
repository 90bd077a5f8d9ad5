//! Thruster allocation: produced wrench, bounds, pure couples, minimum thrust,
//! no residue commands.

use fsw::{default_layout, AllocationError, Allocator, ThrusterSpec};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn rand_vec(rng: &mut Pcg64, m: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-m..m),
        rng.random_range(-m..m),
        rng.random_range(-m..m),
    )
}

#[test]
fn random_wrenches_within_capability_are_met_exactly() -> Result<(), AllocationError> {
    let layout = default_layout();
    let a = Allocator::<f64>::new(&layout)?;
    let mut rng = Pcg64::seed_from_u64(0xa110c);
    for _ in 0..20_000 {
        let f = rand_vec(&mut rng, 20e-6);
        let t = rand_vec(&mut rng, 20e-6);
        let r = a.allocate(&f, &t)?;
        assert!(!r.saturated);
        let scale = f.norm() + t.norm();
        // Produced wrench recomputed here from the layout, independently.
        let (mut pf, mut pt) = (Vector3::zeros(), Vector3::zeros());
        for (spec, fk) in layout.iter().zip(r.forces_n.iter()) {
            assert!(*fk >= 0.0 && *fk <= spec.max_n);
            let d = Vector3::from(spec.dir) * *fk;
            pf += d;
            pt += Vector3::from(spec.r_m).cross(&d);
        }
        // Exact but for the commands below MIN_COMMAND_N the allocator
        // zeroes (at most six basic thrusters, arms under 1.5 m).
        let floor = 6.0 * fsw::MIN_COMMAND_N;
        assert!((pf - f).norm() <= 1e-9 * scale + floor, "force {pf} vs {f}");
        assert!(
            (pt - t).norm() <= 1e-9 * scale + 1.5 * floor,
            "torque {pt} vs {t}"
        );
        assert!((r.force_n - pf).norm() <= 1e-12 * scale);
        assert!(
            r.n_firing <= 6,
            "a basic solution fires at most 6, got {}",
            r.n_firing
        );
    }
    Ok(())
}

#[test]
fn pure_torques_make_no_net_force_with_minimum_thrust() -> Result<(), AllocationError> {
    let a = Allocator::<f64>::new(&default_layout())?;
    let mut rng = Pcg64::seed_from_u64(0x7043);
    for _ in 0..5_000 {
        let t = rand_vec(&mut rng, 50e-6);
        let r = a.allocate(&Vector3::zeros(), &t)?;
        assert!(r.force_n.norm() <= 1e-12 * t.norm(), "{}", r.force_n);
        assert!((r.torque_nm - t).norm() <= 1e-9 * t.norm());
    }
    // Single-axis couples: in this layout one newton gives at most 1 N m
    // about any one axis, so sum f >= |tau|; the 1 m couples reach it.
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let mut t = Vector3::zeros();
            t[axis] = sign * 40e-6;
            let r = a.allocate(&Vector3::zeros(), &t)?;
            let total: f64 = r.forces_n.iter().sum();
            assert!((total - 40e-6).abs() < 1e-15, "axis {axis}: {total}");
            assert_eq!(r.n_firing, 2);
        }
    }
    Ok(())
}

#[test]
fn saturation_scales_the_wrench_and_is_reported() -> Result<(), AllocationError> {
    let a = Allocator::<f64>::new(&default_layout())?;
    let t = Vector3::new(0.0, 0.0, 1e-3); // five times what 1 m couples give
    let r = a.allocate(&Vector3::zeros(), &t)?;
    assert!(r.saturated && r.scale < 1.0);
    // Four thrusters give +tau_z at 1 m each with cancelling forces: the
    // capability is 4e-4 N m, so the largest feasible fraction is 0.4.
    assert!((r.scale - 0.4).abs() < 1e-3, "{}", r.scale);
    assert!(r.forces_n.iter().all(|f| *f <= 100e-6 * (1.0 + 1e-12)));
    assert!((r.torque_nm - t * r.scale).norm() <= 1e-9 * t.norm());
    Ok(())
}

/// Beyond capability, the scale found is the largest feasible fraction to
/// the bisection's resolution (twelve halvings of what the scaled
/// unbounded solution leaves, at most 2^-12): the wrench fits just below
/// it and no longer a little above it; the wrench produced is that
/// fraction of the one wanted, in its direction, within the bounds.
/// (Just below: phase 1 accepts a residual relative to the wrench it is
/// asked for, in the bisection's probes as in `fits`.)
#[test]
fn saturated_scale_is_the_largest_feasible_fraction() -> Result<(), AllocationError> {
    let a = Allocator::<f64>::new(&default_layout())?;
    let mut rng = Pcg64::seed_from_u64(0x5a7);
    let mut saturated = 0;
    for _ in 0..200 {
        let f = rand_vec(&mut rng, 600e-6);
        let t = rand_vec(&mut rng, 600e-6);
        let r = a.allocate(&f, &t)?;
        if !r.saturated {
            continue;
        }
        saturated += 1;
        let s = r.scale;
        assert!(s > 0.0 && s < 1.0, "{s}");
        let below = s * (1.0 - 1e-4);
        assert!(
            a.fits(&(f * below), &(t * below))?,
            "does not fit below {s}"
        );
        assert!(r
            .forces_n
            .iter()
            .all(|x| *x >= 0.0 && *x <= 100e-6 * (1.0 + 1e-12)));
        let above = (s + 2.0_f64.powi(-11)).min(1.0);
        assert!(!a.fits(&(f * above), &(t * above))?, "fits above {s}");
        let bend =
            ((r.force_n - f * s).norm() + (r.torque_nm - t * s).norm()) / (f.norm() + t.norm());
        // At the edge of capability the simplex's thrusts may pass their
        // bounds by its tolerance and are clamped back, which bends the
        // wrench by about that much (1.4e-8 at worst here).
        assert!(bend <= 1e-7, "bent by {bend:e} at {s}");
    }
    assert!(saturated > 100, "{saturated} of 200 saturated");
    Ok(())
}

#[test]
fn infeasible_direction_is_an_error_and_f32_works() -> Result<(), AllocationError> {
    let one = [ThrusterSpec {
        r_m: [1.0, 0.0, 0.0],
        dir: [0.0, 1.0, 0.0],
        max_n: 1e-4,
    }];
    let a = Allocator::<f64>::new(&one)?;
    let r = a.allocate(
        &Vector3::new(0.0, -1e-5, 0.0),
        &Vector3::new(0.0, 0.0, -1e-5),
    );
    assert_eq!(r.err(), Some(AllocationError::Infeasible));
    let a32 = Allocator::<f32>::new(&default_layout())?;
    let t = Vector3::new(1e-5_f32, -2e-5, 3e-5);
    let r = a32.allocate(&Vector3::new(5e-6, 0.0, -5e-6), &t)?;
    assert!((r.torque_nm - t).norm() <= 1e-4 * t.norm());
    Ok(())
}

/// The same physical layout listed in any order gives the same commands
/// (each thruster the same force, wherever it is listed), in f64 and f32:
/// the tie-break follows the thruster, not its index.
#[test]
fn any_listing_order_gives_the_same_commands() -> Result<(), AllocationError> {
    use rand::seq::SliceRandom;
    let layout = default_layout();
    let mut rng = Pcg64::seed_from_u64(0x0de7);
    let a = Allocator::<f64>::new(&layout)?;
    let a32 = Allocator::<f32>::new(&layout)?;
    for _ in 0..20 {
        let mut order: Vec<usize> = (0..layout.len()).collect();
        order.shuffle(&mut rng);
        let listed: Vec<ThrusterSpec> = order.iter().map(|&k| layout[k]).collect();
        let b = Allocator::<f64>::new(&listed)?;
        let b32 = Allocator::<f32>::new(&listed)?;
        for _ in 0..200 {
            // Pure couples and small wrenches: where ties are the rule.
            let t = rand_vec(&mut rng, 50e-6);
            let f = if rng.random::<bool>() {
                Vector3::zeros()
            } else {
                rand_vec(&mut rng, 5e-6)
            };
            let (x, y) = (a.allocate(&f, &t)?, b.allocate(&f, &t)?);
            let (x32, y32) = (
                a32.allocate(&f.cast::<f32>(), &t.cast::<f32>())?,
                b32.allocate(&f.cast::<f32>(), &t.cast::<f32>())?,
            );
            for (j, &k) in order.iter().enumerate() {
                assert!(
                    (x.forces_n[k] - y.forces_n[j]).abs() <= 1e-12 * 100e-6,
                    "thruster {k}: {} vs {}",
                    x.forces_n[k],
                    y.forces_n[j]
                );
                assert!(
                    (x32.forces_n[k] - y32.forces_n[j]).abs() <= 1e-4 * 100e-6,
                    "f32 thruster {k}: {} vs {}",
                    x32.forces_n[k],
                    y32.forces_n[j]
                );
            }
        }
    }
    Ok(())
}

/// Noise weights steer a couple onto the thrusters whose noise the
/// estimator can afford: a yaw couple made by the X-pushing pair when noise
/// on accelerometer Y is costly, by the Y-pushing pair when X is; and with
/// no weights the allocation is the minimum-thrust one.
#[test]
fn noise_weights_choose_the_thruster_group() -> Result<(), AllocationError> {
    let layout = default_layout();
    let mut a = Allocator::<f64>::new(&layout)?;
    let yaw = Vector3::new(0.0, 0.0, 1e-4);
    let along = |r: &fsw::Allocation<f64>, axis: usize| -> f64 {
        layout
            .iter()
            .zip(r.forces_n.iter())
            .filter(|(s, _)| s.dir[axis] != 0.0)
            .map(|(_, f)| *f)
            .sum()
    };
    let min_thrust = a.allocate(&Vector3::zeros(), &yaw)?;
    let total = |r: &fsw::Allocation<f64>| r.forces_n.iter().sum::<f64>();
    a.set_noise_weights(&[0.0, 10.0, 0.0]);
    let on_x = a.allocate(&Vector3::zeros(), &yaw)?;
    assert!(
        along(&on_x, 1) == 0.0 && along(&on_x, 0) > 0.0,
        "{:?}",
        on_x.forces_n
    );
    a.set_noise_weights(&[10.0, 0.0, 0.0]);
    let on_y = a.allocate(&Vector3::zeros(), &yaw)?;
    assert!(
        along(&on_y, 0) == 0.0 && along(&on_y, 1) > 0.0,
        "{:?}",
        on_y.forces_n
    );
    for r in [&on_x, &on_y] {
        assert!((r.torque_nm - yaw).norm() <= 1e-12 && r.force_n.norm() <= 1e-15);
        // Both are pure couples on a 1 m arm: the same thrust as the
        // minimum-thrust answer, to the tie-break.
        assert!((total(r) - total(&min_thrust)).abs() <= 2e-3 * total(&min_thrust));
    }
    Ok(())
}

/// No thruster is left with a rounding residue: every command is zero or at
/// least MIN_COMMAND_N (a thruster commanded at all fires with its full
/// noise).
#[test]
fn no_thruster_fires_for_a_residue() -> Result<(), AllocationError> {
    let layout = default_layout();
    let mut a = Allocator::<f64>::new(&layout)?;
    let mut rng = Pcg64::seed_from_u64(0x5e5);
    // A nanonewton, written out: the test must not move with the constant.
    let min = 1e-9;
    assert!(fsw::MIN_COMMAND_N >= min);
    for _ in 0..20_000 {
        let t = rand_vec(&mut rng, 20e-6);
        let f = if rng.random::<bool>() {
            Vector3::zeros()
        } else {
            rand_vec(&mut rng, 2e-6)
        };
        // Noise weights too: they change which vertex is degenerate.
        a.set_noise_weights(&[0.0, if rng.random::<bool>() { 10.0 } else { 0.0 }, 0.0]);
        let r = a.allocate(&f, &t)?;
        for fk in r.forces_n.iter() {
            assert!(*fk == 0.0 || *fk >= min, "residue command {fk} N");
        }
    }
    Ok(())
}

/// How far f32 and f64 may disagree on where a wrench stops fitting,
/// relative to its size. Phase 1 of the simplex accepts a residual of
/// `sqrt(eps)` (3.5e-4 in f32, 1.5e-8 in f64) times one plus the wrench's
/// sum of components (in units of the largest thrust); near the edge that
/// is up to about four times the same share of the size (1.3e-3 at worst
/// over the 300 wrenches below).
const F32_EDGE_TOL: f64 = 2e-3;

/// The largest pure couple about body `axis` (sign `sign`) the layout could
/// make if nothing had to cancel: every thruster whose torque about the
/// axis has that sign at full thrust, N m. An upper bound from the geometry
/// alone, no simplex; in the paper layout it is reached (3e-4 N m about X:
/// two 1 m couples and two 0.5 m ones, all cancelling in force and in the
/// other torques), which the f64 allocator confirms below.
fn geometric_couple_bound_nm(layout: &[ThrusterSpec], axis: usize, sign: f64) -> f64 {
    layout
        .iter()
        .map(|s| {
            let d = Vector3::from(s.dir).normalize();
            let tau = Vector3::from(s.r_m).cross(&d)[axis] * sign;
            tau.max(0.0) * s.max_n
        })
        .sum()
}

/// A bisection probe of a wrench far beyond capability is judged with the
/// tolerance of the fraction probed, not of the whole wrench: in f32 the
/// allocator once scaled a 10 N m couple about X to 2.64e-3 N m, nine
/// times the paper layout's 3e-4 N m, and the capture search built on it
/// overstated the authority as much. Both widths, every axis and sign,
/// wrenches from 3 to 30,000 times capability.
#[test]
fn saturation_never_exceeds_the_largest_couple() -> Result<(), AllocationError> {
    let layout = default_layout();
    let a64 = Allocator::<f64>::new(&layout)?;
    let a32 = Allocator::<f32>::new(&layout)?;
    let zero = Vector3::zeros();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let bound = geometric_couple_bound_nm(&layout, axis, sign);
            let couple = |size: f64| {
                let mut t = Vector3::zeros();
                t[axis] = sign * size;
                t
            };
            // Reached: the geometric bound is the largest couple.
            assert!(a64.fits(&zero, &couple(bound * (1.0 - 1e-6)))?);
            assert!(!a64.fits(&zero, &couple(bound * (1.0 + 1e-6)))?);
            assert!(a32.fits(&zero.cast(), &couple(bound * (1.0 - F32_EDGE_TOL)).cast())?);
            assert!(!a32.fits(&zero.cast(), &couple(bound * (1.0 + F32_EDGE_TOL)).cast())?);
            assert!(!a32.fits(&zero.cast(), &couple(2.64e-3).cast())?);
            for size in [1e-3, 1e-2, 1.0, 10.0] {
                let s64 = a64.allocate(&zero, &couple(size))?.scale * size;
                let s32 = f64::from(a32.allocate(&zero.cast(), &couple(size).cast())?.scale) * size;
                assert!(
                    s64 <= bound * (1.0 + 1e-6) && s32 <= bound * (1.0 + F32_EDGE_TOL),
                    "axis {axis} sign {sign} size {size} N m: scaled to f64 {s64:e}, \
                     f32 {s32:e} N m, largest {bound:e} N m"
                );
            }
        }
    }
    Ok(())
}

/// f32 and f64 agree on feasibility to `F32_EDGE_TOL` of the wrench
/// near the edge of capability. For random wrenches (force and torque
/// together) each width finds the largest feasible size by its own
/// bisection on `fits`; the f32 edge is within the tolerance of the f64
/// one, and the f32 saturation of a wrench 3 to 1000 times beyond (the
/// bisection probes of the allocator) never scales it past the f64 edge by
/// more than it.
#[test]
fn f32_and_f64_agree_on_feasibility_near_the_edge() -> Result<(), AllocationError> {
    let layout = default_layout();
    let a64 = Allocator::<f64>::new(&layout)?;
    let a32 = Allocator::<f32>::new(&layout)?;
    let mut rng = Pcg64::seed_from_u64(0xed9e);
    let (mut worst_edge, mut worst_scale) = (0.0_f64, f64::NEG_INFINITY);
    for _ in 0..300 {
        // Shape only, sized below: forces up to 1 N, torques up to 1 N m.
        let f = rand_vec(&mut rng, 1.0);
        let t = rand_vec(&mut rng, 1.0);
        let edge_of = |fits: &dyn Fn(f64) -> Result<bool, AllocationError>| {
            let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if fits(mid)? {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Ok::<f64, AllocationError>(lo)
        };
        let e64 = edge_of(&|k| a64.fits(&(f * k), &(t * k)))?;
        let e32 = edge_of(&|k| a32.fits(&(f * k).cast(), &(t * k).cast()))?;
        worst_edge = worst_edge.max((e32 / e64 - 1.0).abs());
        for beyond in [3.0, 30.0, 1000.0] {
            let k = e64 * beyond;
            let s32 = f64::from(a32.allocate(&(f * k).cast(), &(t * k).cast())?.scale);
            worst_scale = worst_scale.max(s32 * k / e64 - 1.0);
        }
    }
    assert!(
        worst_edge <= F32_EDGE_TOL,
        "f32 edge off the f64 one by {worst_edge:e}"
    );
    assert!(
        worst_scale <= F32_EDGE_TOL,
        "f32 saturation past the f64 edge by {worst_scale:e}"
    );
    Ok(())
}
