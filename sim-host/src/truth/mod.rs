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
//! - [`craft`]: one spacecraft as flown: state, loads, faulty thrusters,
//!   dropped-out sensors.
//! - [`world`]: both spacecraft's dynamics, the API the driver steps.
//! - [`error`]: what a configuration or call the truth cannot honour is.

pub mod attitude;
pub mod config;
pub mod craft;
pub mod csv;
pub mod error;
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
pub use craft::{AppliedLoads, PlantState};
pub use csv::{write_truth_csv_header, TruthRow, TruthRowSc};
pub use error::TruthError;
pub use sensors::SensorSample;
pub use thrusters::ThrusterSpec;
pub use world::{PointingTruth, StepTruth, World};
