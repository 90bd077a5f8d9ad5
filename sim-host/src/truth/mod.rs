//! Truth models of the two-spacecraft constellation (docs/design.md, "Truth models").
//!
//! - [`attitude`]: Euler's equations and quaternion kinematics (eqs. 6-8,
//!   17-18), relative attitude and rate (eqs. 10-12, 19), RK4.
//! - [`thrusters`]: layout, clamping, noise, torque about the true COM (eq. 23).
//! - [`gravity`]: EGM96 to degree 8 (eq. 41), gravity-gradient torque.
//! - [`orbit`]: RK4 of the translational state.
//! - [`srp`]: polyhedral solar radiation pressure (eqs. 36-40).
//! - [`pointing`]: beam tilt from the line of sight, relative measure (eqs. 13-15).
//! - [`config`]: the configuration of both spacecraft, the sensor noise,
//!   the orbit and SRP, their defaults and checks.
//! - [`sensors`]: the sensor samples, noise streams and accelerometer bias.
//! - [`csv`]: the truth CSV rows.
//! - [`world`]: both spacecraft's dynamics, the API the driver steps.

pub mod attitude;
pub mod config;
pub mod csv;
pub mod faults;
pub mod gravity;
pub mod orbit;
pub mod pointing;
pub mod sensors;
pub mod srp;
pub mod table1;
pub mod thrusters;
pub mod world;

pub use config::{
    craft_name, Constellation, OrbitConfig, SecondTelescope, SensorNoise, SpacecraftConfig,
    SrpConfig, TruthConfig, DEFAULT_ACCEL_BIAS_DRIFT_M_S3, DEFAULT_ACCEL_BIAS_M_S2,
    DEFAULT_ACCEL_BIAS_WALK_M_S2_RT_S, MAX_THRUSTER_MISALIGNMENT_RAD, MAX_THRUSTER_SCALE_SIGMA,
};
pub use csv::{write_truth_csv_header, TruthRow, TruthRowSc};
pub use sensors::SensorSample;
pub use thrusters::ThrusterSpec;
pub use world::{AppliedLoads, PlantState, PointingTruth, StepTruth, World};

/// A truth configuration or call that cannot be honoured.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum TruthError {
    /// The control step is not finite and positive.
    BadStep,
    /// Inertia not symmetric positive definite (which spacecraft).
    BadInertia(&'static str),
    /// Mass not finite and positive.
    BadMass(&'static str),
    /// COM offset or box size not finite (box edges must be positive).
    BadGeometry(&'static str),
    /// A thruster with non-finite position, negative or non-finite maximum,
    /// or a direction that is not a unit vector.
    BadThruster(&'static str),
    /// Thruster misalignment or thrust-scale sigma not finite, negative,
    /// or at or above its limit (0.1 rad, 0.5).
    BadThrusterError(&'static str),
    /// A noise level negative or not finite.
    BadNoise,
    /// Orbit radius below the Earth, non-finite angles, zero separation, or
    /// a harmonic degree above 8.
    BadOrbit,
    /// SRP irradiance, Sun direction or optical coefficients invalid (they
    /// must be non-negative and sum to 1, eq. 37).
    BadSrp,
    /// A thrust command vector of the wrong length.
    ThrustLength {
        /// Thrusters in the layout.
        expected: usize,
        /// Commands given.
        got: usize,
    },
    /// A thrust command that is NaN or infinite.
    NonFiniteCommand,
}

impl core::fmt::Display for TruthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadStep => write!(f, "control step must be finite and positive"),
            Self::BadInertia(w) => write!(f, "{w}: inertia must be symmetric positive definite"),
            Self::BadMass(w) => write!(f, "{w}: mass must be finite and positive"),
            Self::BadGeometry(w) => write!(f, "{w}: COM offset or box size invalid"),
            Self::BadThruster(w) => {
                write!(f, "{w}: thruster position, direction or maximum invalid")
            }
            Self::BadThrusterError(w) => write!(
                f,
                "{w}: thruster misalignment must be in [0, 0.1) rad and thrust-scale sigma in [0, 0.5)"
            ),
            Self::BadNoise => write!(f, "noise levels must be finite and non-negative"),
            Self::BadOrbit => write!(f, "orbit configuration invalid"),
            Self::BadSrp => write!(f, "SRP configuration invalid"),
            Self::ThrustLength { expected, got } => {
                write!(f, "expected {expected} thrust commands, got {got}")
            }
            Self::NonFiniteCommand => write!(f, "thrust command not finite"),
        }
    }
}

impl std::error::Error for TruthError {}
