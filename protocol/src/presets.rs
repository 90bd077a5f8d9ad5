//! The paper's spacecraft, written once: its inertia and the benchmark
//! thruster layout, used by the truth's defaults, the flight software's
//! presets and the tests alike.

use crate::frames::{ThrusterSpec, MAX_THRUSTERS};
use heapless::Vec;

/// Inertia of the paper's spacecraft about its nominal COM, body axes,
/// kg m^2.
pub const PAPER_INERTIA_KG_M2: [[f64; 3]; 3] =
    [[1020.0, 0.0, 0.0], [0.0, 1823.0, 0.0], [0.0, 0.0, 1018.0]];

/// Mass of the paper's spacecraft, kg.
pub const PAPER_MASS_KG: f64 = 600.0;

/// Maximum thrust of each thruster of the benchmark layout, N (100 uN).
pub const PAPER_MAX_THRUST_N: f64 = 100e-6;

/// The benchmark layout (docs/design.md, "Thrusters"): four clusters at
/// `c = (sx, sy, sx*sy/2)` m for `(sx, sy)` in `(+,+), (+,-), (-,+), (-,-)`,
/// each with three thrusters pushing inward along `(-sx,0,0)`, `(0,-sy,0)`,
/// `(0,0,-sx*sy)`; index `k = 3*cluster + axis`.
pub fn paper_thruster_layout() -> Vec<ThrusterSpec, MAX_THRUSTERS> {
    let mut v = Vec::new();
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let r_m = [sx, sy, sx * sy * 0.5];
        for dir in [[-sx, 0.0, 0.0], [0.0, -sy, 0.0], [0.0, 0.0, -sx * sy]] {
            // 12 thrusters fit in 16: the push cannot fail.
            let _ = v.push(ThrusterSpec {
                r_m,
                dir,
                max_n: PAPER_MAX_THRUST_N,
            });
        }
    }
    v
}

/// The paper's sensor noise, 1-sigma per sample at 10 Hz: gyro (rad/s),
/// angular-acceleration output (rad/s^2), accelerometer (m/s^2: an ASD of
/// 1.85e-10 m/s^2/sqrt(Hz) times sqrt(5 Hz)), beam tilt (rad), star
/// tracker (rad), and the thrust noise of each firing thruster (N).
pub const PAPER_SIGMA_GYRO_RAD_S: f64 = 1e-8;
/// See [`PAPER_SIGMA_GYRO_RAD_S`].
pub const PAPER_SIGMA_ANG_ACCEL_RAD_S2: f64 = 1e-6;
/// See [`PAPER_SIGMA_GYRO_RAD_S`].
pub const PAPER_SIGMA_ACCEL_M_S2: f64 = 1.85e-10 * 2.236_067_977_499_79;
/// See [`PAPER_SIGMA_GYRO_RAD_S`].
pub const PAPER_SIGMA_TILT_RAD: f64 = 0.5e-9;
/// See [`PAPER_SIGMA_GYRO_RAD_S`].
pub const PAPER_SIGMA_STAR_RAD: f64 = 5e-6;
/// See [`PAPER_SIGMA_GYRO_RAD_S`].
pub const PAPER_THRUST_NOISE_N: f64 = 0.3e-6;

impl crate::frames::ConfigFrame {
    /// The paper's spacecraft at 10 Hz with the paper tuning, the plane
    /// normal along inertial +Z and the line of sight turning at the rate
    /// of a 1e5 km orbit, no disturbance fed forward: the fixture unit tests
    /// of the flight software start from (a scenario builds its frames from
    /// its truth instead).
    pub fn paper(role: crate::frames::Role) -> Self {
        let tuning = crate::config::OnboardTuning::paper();
        Self {
            role,
            dt_ns: 100_000_000,
            inertia_kg_m2: PAPER_INERTIA_KG_M2,
            mass_kg: PAPER_MASS_KG,
            thrusters: paper_thruster_layout(),
            plane_normal_inertial: [0.0, 0.0, 1.0],
            // sqrt(GM / r^3) with r = 1e8 m, written out so that no_std
            // needs no square root here.
            orbit_rate_rad_s: 1.996_498_038_566_53e-5,
            beam2_azimuth_rad: None,
            disturbance_ff_nm: [0.0; 3],
            sigma_accel_m_s2: PAPER_SIGMA_ACCEL_M_S2,
            sigma_ang_accel_rad_s2: PAPER_SIGMA_ANG_ACCEL_RAD_S2,
            sigma_gyro_rad_s: PAPER_SIGMA_GYRO_RAD_S,
            sigma_tilt_rad: PAPER_SIGMA_TILT_RAD,
            sigma_star_rad: PAPER_SIGMA_STAR_RAD,
            thrust_noise_n: PAPER_THRUST_NOISE_N,
            tuning: match role {
                crate::frames::Role::Primary => tuning,
                crate::frames::Role::Secondary => tuning.hold_only(),
            },
        }
    }
}
