//! Soak: the f32 flight software in closed loop with the full truth for
//! 10^7 control steps (10^6 s simulated, about 11.6 days), every frame
//! encoded and decoded. Not part of the default `cargo test` (it takes a few
//! minutes in release); run it with
//!
//!     cargo test --release -p comcal-tests --test soak -- --ignored --nocapture
//!
//! and shorten it with `COMCAL_SOAK_STEPS` (at least 1,000).
//!
//! What must hold at every step (`comcal_tests::check_replies`): every
//! reply decodes, every thrust is finite and within `[0, max_n]`, every
//! estimate frame is finite; and every 10^4
//! steps each model's covariance held on board is finite, symmetric and
//! positive definite (a Cholesky factorisation exists), the classic way a
//! long f32 Kalman filter dies.

use comcal_tests::check_replies;
use fsw::{Link, MAX_REPLY_BYTES};
use nalgebra::Matrix3;
use protocol::{decode, Frame};
use sim_host::error::SimError;
use sim_host::link::FswLink;
use sim_host::scenario::{FswFloat, Scenario};
use sim_host::sil::{run_with, RunOptions};

const DEFAULT_STEPS: u64 = 10_000_000;
const CHECK_EVERY: u64 = 10_000;

/// The f32 flight software in this process, checked as it runs.
struct Soaked {
    link: Box<Link<f32>>,
    out: Vec<u8>,
    max_n: Vec<f64>,
    exchanges: u64,
    covariance_checks: u64,
    worst_asymmetry: f64,
    smallest_eigen_ratio: f64,
    failure: Option<String>,
}

impl Soaked {
    fn new() -> Self {
        Self {
            link: Box::default(),
            out: vec![0u8; MAX_REPLY_BYTES],
            max_n: Vec::new(),
            exchanges: 0,
            covariance_checks: 0,
            worst_asymmetry: 0.0,
            smallest_eigen_ratio: f64::INFINITY,
            failure: None,
        }
    }

    /// Each model's covariance: finite, symmetric, positive definite (a
    /// secondary has no estimator and nothing to check).
    fn check_covariance(&mut self) -> Result<(), String> {
        let Some(summary) = self.link.onboard().summary() else {
            return Ok(());
        };
        for (name, m) in [
            ("accel", summary.accel),
            ("dynamics", summary.dynamics),
            ("fused", summary.fused),
        ] {
            let p = Matrix3::from_fn(|i, j| m.cov_m2[i][j]);
            if !p.iter().all(|v| v.is_finite()) {
                return Err(format!("{name}: covariance not finite: {p}"));
            }
            let scale = p.diagonal().max();
            let asym = (p - p.transpose()).abs().max() / scale;
            if asym > 1e-6 {
                return Err(format!("{name}: covariance asymmetric by {asym:e}: {p}"));
            }
            self.worst_asymmetry = self.worst_asymmetry.max(asym);
            let sym = (p + p.transpose()) * 0.5;
            if sym.cholesky().is_none() {
                return Err(format!("{name}: covariance not positive definite: {p}"));
            }
            let eig = sym.symmetric_eigenvalues();
            self.smallest_eigen_ratio = self.smallest_eigen_ratio.min(eig.min() / eig.max());
        }
        self.covariance_checks += 1;
        Ok(())
    }
}

impl FswLink for Soaked {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        // The thrusters' limits are those of the configuration it was sent.
        if self.max_n.is_empty() {
            if let Ok(Frame::Config(c)) = decode(request) {
                self.max_n = c.thrusters.iter().map(|t| t.max_n).collect();
            }
        }
        let n = self.link.push(request, &mut self.out);
        let replies = self.out.get(..n).unwrap_or(&[]);
        reply.extend_from_slice(replies);
        self.exchanges += 1;
        let mut checked = check_replies(replies, &self.max_n).map(|_| ());
        if checked.is_ok() && self.exchanges.is_multiple_of(CHECK_EVERY) {
            checked = self.check_covariance();
        }
        if let Err(e) = checked {
            let e = format!("exchange {}: {e}", self.exchanges);
            self.failure.get_or_insert(e.clone());
            return Err(SimError::Link(e.into()));
        }
        Ok(())
    }
}

#[test]
#[ignore = "ten million steps: run by hand in release (see the module doc)"]
fn ten_million_f32_steps_stay_finite_and_positive_definite() {
    let steps = std::env::var("COMCAL_SOAK_STEPS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(DEFAULT_STEPS)
        .max(1_000);
    let mut s = Scenario::load("optimal").unwrap_or_else(|e| unreachable!("optimal: {e}"));
    s.onboard.float = FswFloat::F32;
    s.duration_s = steps as f64 * s.truth.dt_s;
    println!(
        "soak: scenario optimal, f32, seed {}, {steps} steps ({} s simulated)",
        s.seed, s.duration_s
    );
    let mut links = [Soaked::new(), Soaked::new()];
    let started = std::time::Instant::now();
    let run = run_with(&s, &RunOptions::default(), &mut links);
    let [primary, secondary] = &links;
    for (name, l) in [("primary", primary), ("secondary", secondary)] {
        assert!(l.failure.is_none(), "{name}: {:?}", l.failure);
        assert!(!l.max_n.is_empty(), "{name}: never configured");
    }
    assert!(run.is_ok(), "{:?}", run.err());
    println!(
        "soak: {} exchanges with the primary in {:.0} s; {} covariance checks, \
         worst asymmetry {:.1e}, smallest eigenvalue ratio {:.1e}",
        primary.exchanges,
        started.elapsed().as_secs_f64(),
        primary.covariance_checks,
        primary.worst_asymmetry,
        primary.smallest_eigen_ratio
    );
    assert!(
        primary.exchanges >= steps,
        "{} exchanges",
        primary.exchanges
    );
    assert!(primary.covariance_checks >= steps / CHECK_EVERY - 1);
}
