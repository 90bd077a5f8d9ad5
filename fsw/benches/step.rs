//! `Maneuver::step` and `Estimator::step` per control step, f32 and f64.
//!
//! The maneuver inputs are recorded once from a closed loop (a small
//! per-axis rigid-body harness with the paper plan, all three channels
//! exciting) and replayed, so that the timed loop holds only `step`: the
//! guard and the allocation see the states and commands of a real run.

use criterion::{criterion_group, criterion_main, Criterion};
use fsw::{
    Channel, ExcitationPlan, Maneuver, ManeuverConfig, ManeuverInput, ManeuverOutput, Waveform,
};
use fsw::{Estimator, EstimatorConfig, EstimatorInput};
use nalgebra::RealField;
use std::hint::black_box;

const J: [f64; 3] = [1020.0, 1823.0, 1018.0];
/// Replayed steps (from t = 80 s, after every channel has started).
const STEPS: usize = 2000;
const START: usize = 800;

fn cosine(amplitude: f64, period_s: f64, start_s: f64) -> Channel {
    Channel {
        waveform: Waveform::Cosine,
        amplitude,
        period_s,
        start_s,
        ..Channel::OFF
    }
}

fn paper_config(hold_only: bool) -> ManeuverConfig {
    let peak = 5e-9;
    let tau = |period: f64, j: f64| {
        let w = 2.0 * core::f64::consts::PI / period;
        0.5 * peak * w * w * j
    };
    let mut plan = ExcitationPlan::NONE;
    plan.torque = [
        cosine(2e-4, 16.0, 0.0),
        cosine(tau(1.70, J[1]), 1.70, 60.0),
        cosine(tau(1.27, J[2]), 1.27, 70.0),
    ];
    let mut cfg = ManeuverConfig::paper(plan);
    cfg.initial_disturbance_nm = [0.0, 0.0, 4e-7];
    cfg.hold_only = hold_only;
    cfg
}

fn input_at(t: f64, th: [f64; 3], w_orb: f64) -> ManeuverInput {
    // Body = LOS frame rotated by small angles th; LOS turns about +Z.
    let q_los = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), w_orb * t);
    let q = q_los * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(th));
    let qv = q.quaternion();
    ManeuverInput {
        t_s: t,
        t_ns: fsw::ns_from_s(t),
        gyro_rad_s: [0.0, 0.0, w_orb],
        tilt_rad: [th[1], th[2]],
        star_q_bn: [qv.i, qv.j, qv.k, qv.w],
        valid: true,
        star_valid: true,
        tilt2_rad: [0.0; 2],
        tilt2_valid: false,
        accel_m_s2: [0.0; 3],
        accel_valid: false,
        gyro_valid: true,
        flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
    }
}

/// The maneuver state at step `START` and the inputs of the next `STEPS`.
fn recorded<T: RealField + Copy>(
    cfg: &ManeuverConfig,
) -> Option<(Maneuver<T>, Vec<ManeuverInput>)> {
    let mut m = Maneuver::<T>::new(cfg).ok()?;
    let (mut th, mut w) = ([0.0_f64; 3], [0.0_f64; 3]);
    let dt = cfg.dt_s;
    let mut saved = None;
    let mut inputs = Vec::with_capacity(STEPS);
    for k in 0..START + STEPS {
        let t = k as f64 * dt;
        let input = input_at(t, th, cfg.orbit_rate_rad_s);
        if k == START {
            saved = Some(m.clone());
        }
        if k >= START {
            inputs.push(input);
        }
        let out: ManeuverOutput = m.step(&input).ok()?;
        let gg = [0.0, 0.0, 4e-7];
        for (((a, b), tq), (j, g)) in th
            .iter_mut()
            .zip(w.iter_mut())
            .zip(out.torque_cmd_nm.iter())
            .zip(J.iter().zip(gg.iter()))
        {
            let acc = (tq + g) / j;
            *a += *b * dt + 0.5 * acc * dt * dt;
            *b += acc * dt;
        }
    }
    Some((saved?, inputs))
}

fn bench_maneuver<T: RealField + Copy>(c: &mut Criterion, name: &str, hold_only: bool) {
    let cfg = paper_config(hold_only);
    let Some((m0, inputs)) = recorded::<T>(&cfg) else {
        eprintln!("{name}: recording failed");
        return;
    };
    let mut m = m0.clone();
    let mut it = inputs.iter().cycle().enumerate();
    c.bench_function(name, |b| {
        b.iter(|| {
            let (i, input) = it.next()?;
            if i % STEPS == 0 {
                m = m0.clone();
            }
            let r = m.step(black_box(input));
            Some(black_box(r))
        })
    });
}

fn est_input(k: u64) -> EstimatorInput {
    let t = k as f64 * 0.1;
    let c = (t * 0.39).cos();
    EstimatorInput {
        t_s: t,
        gyro_rad_s: [
            5e-7 * (t * 0.39).sin(),
            1.8e-8 * c,
            2.5e-8 * (t * 4.9).sin(),
        ],
        ang_accel_rad_s2: [2e-7 * c, 6.8e-8 * (t * 3.7).cos(), 1.2e-7 * (t * 4.9).cos()],
        accel_m_s2: [1e-9 * c, -2e-9, 5e-10],
        torque_cmd_nm: [2e-4 * c, 1.2e-4 * (t * 3.7).cos(), 1.2e-4 * (t * 4.9).cos()],
        force_cmd_n: [1e-6, 0.0, 0.0],
        n_firing: 6,
        firing_axes: [6.0; 3],
        thrust_n: [0.0; protocol::MAX_THRUSTERS],
        tilt_rad: [0.0; 2],
        tilt_valid: false,
        roll_rad: None,
        valid: true,
    }
}

fn bench_estimator<T: RealField + Copy>(c: &mut Criterion, name: &str) {
    let Ok(mut est) = Estimator::<T>::new(&EstimatorConfig::default()) else {
        return;
    };
    // Inputs precomputed so the timed loop holds only `step`.
    let inputs: Vec<EstimatorInput<T>> = (1..=20_000).map(|k| est_input(k).in_float()).collect();
    let (warm, rest) = inputs.split_at(1000);
    for i in warm {
        let _ = est.step(i);
    }
    let span_s = rest.len() as f64 * 0.1;
    let mut it = rest.iter().cycle().enumerate();
    c.bench_function(name, |b| {
        b.iter(|| {
            let (i, input) = it.next()?;
            // Replayed rounds keep the time increasing.
            let mut input = *input;
            input.t_s += span_s * (i / rest.len()) as f64;
            Some(black_box(est.step(black_box(&input))))
        })
    });
}

/// The allocation alone on a slowly turning wrench (control-like torques on
/// three axes), from scratch and warm-started (see
/// `Allocator::allocate_warm`: same optimum, different tie-breaking, so the
/// maneuver does not use it yet).
fn bench_allocation<T: RealField + Copy>(c: &mut Criterion, name: &str) {
    use fsw::{default_layout, Allocator, WarmStart};
    use nalgebra::Vector3;
    let Ok(a) = Allocator::<T>::new(&default_layout()) else {
        return;
    };
    let wrenches: Vec<(Vector3<T>, Vector3<T>)> = (0..4000)
        .map(|k| {
            let t = f64::from(k) * 0.1;
            let v = |x: f64| nalgebra::convert::<f64, T>(x);
            (
                Vector3::zeros(),
                Vector3::new(
                    v(3e-5 * (0.39 * t).cos()),
                    v(2e-5 * (3.7 * t).cos()),
                    v(2e-5 * (4.9 * t).sin() + 4e-7),
                ),
            )
        })
        .collect();
    let mut it = wrenches.iter().cycle();
    c.bench_function(&format!("{name}_cold"), |b| {
        b.iter(|| {
            let (f, t) = it.next()?;
            Some(black_box(a.allocate(black_box(f), black_box(t))))
        })
    });
    let mut warm = WarmStart::default();
    c.bench_function(&format!("{name}_warm"), |b| {
        b.iter(|| {
            let (f, t) = it.next()?;
            Some(black_box(a.allocate_warm(
                black_box(f),
                black_box(t),
                &mut warm,
            )))
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_maneuver::<f32>(c, "maneuver_step_f32", false);
    bench_maneuver::<f64>(c, "maneuver_step_f64", false);
    bench_maneuver::<f32>(c, "maneuver_step_hold_f32", true);
    bench_maneuver::<f64>(c, "maneuver_step_hold_f64", true);
    bench_estimator::<f32>(c, "estimator_step_f32");
    bench_estimator::<f64>(c, "estimator_step_f64");
    bench_allocation::<f32>(c, "allocate_f32");
    bench_allocation::<f64>(c, "allocate_f64");
}

criterion_group!(step, benches);
criterion_main!(step);
