#![no_std]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Wire frames between comcal flight software and simulator.
