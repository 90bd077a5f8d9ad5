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

pub mod config;
pub mod estimation;
pub mod maneuver;
pub mod math;
pub mod onboard;
