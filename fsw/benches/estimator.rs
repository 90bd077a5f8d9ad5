//! One full estimator step (both models, gate, fusion on read-out) on the
//! host, f32 and f64, default pipeline and paper-literal per-sample mode.

use criterion::{criterion_group, criterion_main, Criterion};
use fsw::{Estimator, EstimatorConfig, EstimatorInput};
use std::hint::black_box;

fn input(k: u64) -> EstimatorInput {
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

fn bench_one<T: nalgebra::RealField + Copy>(c: &mut Criterion, name: &str, cfg: &EstimatorConfig) {
    let Ok(mut est) = Estimator::<T>::new(cfg) else {
        return;
    };
    let mut k = 0u64;
    // Warm the filters past their first updates.
    for _ in 0..1000 {
        k += 1;
        let _ = est.step(&input(k).in_float());
    }
    c.bench_function(name, |b| {
        b.iter(|| {
            k += 1;
            let r = est.step(black_box(&input(k).in_float()));
            black_box(r)
        })
    });
    c.bench_function(&format!("{name}_estimate"), |b| {
        b.iter(|| black_box(est.estimate()))
    });
}

fn benches(c: &mut Criterion) {
    let cfg = EstimatorConfig::default();
    bench_one::<f32>(c, "estimator_step_f32", &cfg);
    bench_one::<f64>(c, "estimator_step_f64", &cfg);
    let paper = EstimatorConfig {
        per_sample_inversion: true,
        ..EstimatorConfig::default()
    };
    bench_one::<f32>(c, "estimator_step_per_sample_f32", &paper);
    bench_one::<f64>(c, "estimator_step_per_sample_f64", &paper);
}

criterion_group!(estimator, benches);
criterion_main!(estimator);
