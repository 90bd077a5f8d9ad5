#![no_std]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
//! Wire frames between comcal flight software and simulator.
//!
//! Each frame is `[version][kind][postcard payload][CRC-32C LE]`, COBS
//! encoded and terminated by `0x00`, so a UART byte stream resynchronises at
//! the next delimiter after any corruption. Decoding any byte sequence
//! returns a typed [`DecodeError`] and never panics.

pub mod cobs_fast;
pub mod codec;
pub mod config;
pub mod error;
pub mod frames;
pub mod presets;
pub mod stream;
pub mod units;
pub mod validate;

pub use codec::{
    decode, encode, encode_body, encode_to_array, Body, MAX_ENCODED, PROTOCOL_VERSION,
};
pub use config::{
    AxisExcitation, DynOmegaDotSource, ExcitationChannel, ExcitationWindow, FloatType,
    FusionWeights, OmegaDotSource, OnboardTuning, Waveform, AXIS_OFF, MAX_WINDOWS,
};
pub use error::{DecodeError, EncodeError};
pub use frames::*;
pub use presets::{paper_thruster_layout, PAPER_INERTIA_KG_M2, PAPER_MASS_KG, PAPER_MAX_THRUST_N};
pub use stream::StreamDecoder;
pub use validate::{ConfigError, MAX_MPC_HORIZON_STEPS};
