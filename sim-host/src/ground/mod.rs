//! On the ground: the telemetry CSV of what a flight software took and
//! commanded (docs/telemetry-format.md), the flight software's estimator
//! and the host methods run on it (`comcal estimate`), and the time series
//! of an estimate (`--timeseries`).
//!
//! - [`format`]: the columns, their units and how each is written.
//! - [`export`]: the writer a run feeds with its links' traffic
//!   (`comcal run --export-telemetry`).
//! - [`read`]: the reader, which names the line, column and unit of any
//!   value it refuses.
//! - [`estimate`]: the estimation-only flight software on the file, through
//!   encoded frames, and the host methods beside it.
//! - [`timeseries`]: the estimate's history as CSV; [`log_series`]: that
//!   of a telemetry log (`comcal replay --timeseries`).

pub mod estimate;
pub mod export;
pub mod format;
pub mod log_series;
pub mod read;
pub mod timeseries;

pub use estimate::{estimate, GroundEstimate, HostMethod};
pub use export::Export;
pub use read::{read_telemetry, Telemetry, TelemetryError};
