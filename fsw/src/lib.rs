#![no_std]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
//! comcal onboard flight software.
//!
//! `no_std`, no allocator, no panics: every fallible step returns a typed
//! error. Generic over `f32` and `f64` through `nalgebra::RealField`.
//!
//! The front door: the modules are private, and what the firmware, the
//! simulator and the tests use is named here, once.

mod config;
mod estimation;
mod maneuver;
mod math;
mod onboard;
mod time;

// The onboard loop behind the wire codec: the firmware and the simulator's
// link.
pub use onboard::{Link, LinkCounters, Onboard, OnboardError, MAX_REPLY_BYTES};

// A configuration frame in the maneuver's terms (tests that build a
// maneuver from a frame).
pub use config::maneuver_config;

// The estimator and what it takes and reports.
pub use estimation::health as estimator_health;
pub use estimation::{
    DynOmegaDotSource, EstimateSummary, Estimator, EstimatorConfig, EstimatorError, EstimatorInput,
    FusionWeights, ModelEstimate, OmegaDotSource,
};

// Parts of the estimator its tests drive alone.
pub use estimation::accel_model::rotation_regressor;
pub use estimation::attitude_response::{
    roll_noise, AttitudeResponse, AttitudeResponseConfig, PairResponse, TriangleResponse,
};
pub use estimation::chi2::chi2_critical;
pub use estimation::dyn_model::min_norm_offset;
pub use estimation::fusion::{fuse_covariance, fuse_fixed};
pub use estimation::kf::{ConstantKf, KfError};
pub use estimation::outlier::{OutlierFilter, OutlierVerdict};
pub use estimation::ud::{
    bierman_scalar_update, thornton_time_update, ud_covariance, ud_factor, UdKf,
};
pub use math::skew;

// Seconds to the onboard clock's nanoseconds (tests that build a
// maneuver's input).
pub use time::ns_from_s;

// The maneuver: its configuration and step (tests, benches), the thruster
// allocation (the simulator's maneuver design, tests, benches) and the
// pointing geometry (tests).
pub use maneuver::allocation::{Allocation, MIN_COMMAND_N};
pub use maneuver::control::roll_from_tilts_rad;
pub use maneuver::pointing::{
    beam_angle_rad, beam_tilt_from_sensors_rad, pointing_matrix_eq15, quadratic_form_eq15,
    tilt_within_cone,
};
pub use maneuver::{
    default_layout, AllocationError, Allocator, Channel, ExcitationPlan, Maneuver, ManeuverConfig,
    ManeuverError, ManeuverInput, ManeuverOutput, ThrusterSpec, WarmStart, Waveform,
    RESUME_SETTLE_S,
};
