//! Unit conversions, written once for every crate.
//!
//! Frames, configurations and the truth carry SI units (m, s, rad, N,
//! N m); people read micrometres, nanoradians and micronewtons. Each
//! factor is given in both directions because `x * 1e-6` and `x / 1e6` do
//! not round alike: a conversion keeps the operation it was written with,
//! so that moving it here changes no bit of any output.

/// Micrometres in a metre: `d_m * UM_PER_M` is `d_um`.
pub const UM_PER_M: f64 = 1e6;
/// Metres in a micrometre: `d_um * M_PER_UM` is `d_m`.
pub const M_PER_UM: f64 = 1e-6;
/// Nanoradians in a radian.
pub const NRAD_PER_RAD: f64 = 1e9;
/// Radians in a nanoradian.
pub const RAD_PER_NRAD: f64 = 1e-9;
/// Micronewtons in a newton (and micronewton metres in a newton metre).
pub const UN_PER_N: f64 = 1e6;
/// Newtons in a micronewton (and newton metres in a micronewton metre).
pub const N_PER_UN: f64 = 1e-6;
/// Nanoseconds in a second.
pub const NS_PER_S: f64 = 1e9;
