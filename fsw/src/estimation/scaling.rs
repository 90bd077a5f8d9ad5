//! The accelerometer model's internal acceleration unit, apart from the
//! model: its consider covariance ([`super::consider`]) scales by it too,
//! and the model uses the consider state, so neither can own it without
//! the two importing each other.
//!
//! This is a filter scaling, not a unit conversion: 1e-10 m/s^2 is no unit
//! anyone reads, it is what gives `f32` the dynamic range the model needs.

/// Internal acceleration units per m/s^2 (unit 1e-10 m/s^2).
pub const ACC_UNITS_PER_M_S2: f64 = 1e10;
