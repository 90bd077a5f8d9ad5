//! Cost of one `World::step` (both spacecraft, default paper physics).

use criterion::{criterion_group, criterion_main, Criterion};
use sim_host::truth::{TruthConfig, World};
use std::hint::black_box;

fn bench_step(c: &mut Criterion) {
    let Ok(mut w) = World::new(&TruthConfig::default(), 1) else {
        return;
    };
    let mut cmd = [0.0; 12];
    cmd[2] = 40e-6;
    cmd[8] = 40e-6;
    cmd[6] = 10e-6;
    let idle = [5e-6; 12];
    c.bench_function("truth_step_both", |b| {
        b.iter(|| {
            let r = w.step(black_box(&cmd), black_box(&idle));
            black_box(r.is_ok())
        })
    });
    c.bench_function("truth_sense_both", |b| b.iter(|| black_box(w.sense())));
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
