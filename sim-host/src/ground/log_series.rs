//! `comcal replay --timeseries`: the time series of a telemetry log, from
//! its recorded frames (which a verified replay reproduced bit for bit):
//! the estimate frames, and the primary's measured tilts from its sensor
//! frames (a log holds no truth tilt).

use super::timeseries::{measured, measured_tilt_nrad, TiltSeries};
use crate::error::SimError;
use crate::scenario::Scenario;
use crate::telemetry::{LogError, LogItem, LogReader};
use protocol::{EstimateFrame, Frame};
use std::path::Path;

/// The estimate frames and measured tilts a log recorded; frames that do
/// not decode are left out (replay names them).
pub fn series_from_log(path: &Path) -> Result<(Vec<EstimateFrame>, TiltSeries), SimError> {
    let file = std::fs::File::open(path).map_err(|e| SimError::Log(LogError::Io(e)))?;
    let mut reader = LogReader::new(std::io::BufReader::new(file))?;
    let scenario = Scenario::from_toml(&reader.header().toml)?;
    let mut estimates = Vec::new();
    let mut tilts = Vec::new();
    let mut last_seq = None;
    while let Some(item) = reader.next_item()? {
        let LogItem::Frame(raw) = item else { break };
        match raw.decode() {
            Ok(Frame::Estimate(e)) => estimates.push(e),
            Ok(Frame::Sensor(s)) if last_seq.is_none_or(|q| s.seq > q) => {
                last_seq = Some(s.seq);
                tilts.push((s.t_ns as f64 * 1e-9, measured_tilt_nrad(&s)));
            }
            _ => {}
        }
    }
    let two = scenario.truth.constellation.craft_count() > 2;
    Ok((estimates, measured(&tilts, two)))
}
