//! Paper table 1: maximum rotation angle over 160 s under the three
//! excitation waveforms (u = 100 uN amplitude, period 16 s, pitch couple of
//! the default layout, 1 m arm, stepwise activation at 10 Hz, open loop, no
//! noise, no disturbances, paper inertia).
//!
//! Run: `cargo run -p sim-host --example table1 --release`

use nalgebra::{Matrix3, Vector3};
use sim_host::truth::attitude::RigidBody;
use sim_host::truth::table1::{self, Sampling, Wave};
use sim_host::truth::thrusters::default_layout;

fn main() {
    let Some(body) = RigidBody::new(Matrix3::from_diagonal(&Vector3::new(
        1020.0, 1823.0, 1018.0,
    ))) else {
        eprintln!("inertia rejected");
        std::process::exit(1);
    };
    let layout = default_layout();
    let d = Vector3::new(2e-4, 2e-4, 2e-4);
    let (period, dt, dur) = (16.0, 0.1, 160.0);
    let omega = 2.0 * std::f64::consts::PI / period;
    let a = 2.0 * 100e-6 / 1823.0;
    println!("Table 1 (paper: cosine 0..5 nrad, sine >= 15 nrad, square >= 500 nrad)");
    println!("tau_y = 2 u x 1 m, u = 100 uN -> 2e-4 N m; J_yy = 1823 kg m^2; 160 s");
    println!(
        "{:<8} {:>22} {:>22} {:>18}",
        "signal", "max angle, hold@t_k", "max angle, hold@mid", "analytic"
    );
    for (name, wave, analytic) in [
        ("cosine", Wave::Cosine, 2.0 * a / (omega * omega)),
        ("sine", Wave::Sine, a / omega * dur),
        ("square", Wave::Square, 10.0 * a * period * period / 4.0),
    ] {
        let s = table1::max_rotation_rad(
            &body,
            &layout,
            &d,
            wave,
            Sampling::StepStart,
            period,
            dt,
            dur,
        );
        let m = table1::max_rotation_rad(
            &body,
            &layout,
            &d,
            wave,
            Sampling::StepMidpoint,
            period,
            dt,
            dur,
        );
        println!(
            "{:<8} {:>18.1} nrad {:>18.1} nrad {:>13.1} nrad",
            name,
            s * 1e9,
            m * 1e9,
            analytic * 1e9
        );
    }
    println!("analytic: cosine 2a/Omega^2 (bound), sine ~ a t/Omega, square a T^2/4 per period");
}
