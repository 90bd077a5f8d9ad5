//! Replay: re-run the flight software from a telemetry log, compare every
//! reply with the recorded one byte for byte, and check everything else the
//! log claims: its header and footer seals, that the recorded configuration
//! is the one the header's scenario gives, the order of the frames, and
//! that the footer's count and checksum of the frames match what was read.
//!
//! The log is streamed ([`LogReader`]): memory does not grow with its
//! length. Recorded requests are sent to the flight software as the bytes
//! recorded, and replies are compared as bytes, so no frame is re-encoded.
//!
//! A replay certifies a log only if [`ReplayReport::verified`]: any damage,
//! missing part, reordering, or reply unmatched either way is a
//! [`Problem`], named with its byte offset and frame index, while the
//! intact part is still replayed and summarised.
//!
//! With a seal key, the log's keyed seal (`crate::seal`) is checked over
//! every byte as it streams: a log edited and its CRCs recomputed, or one
//! without a seal, is refused.
//!
//! - `report`: what the report says;
//! - `checker`: the findings and the checks of the header, the reply
//!   groups and the footer;
//! - `replayer`: the replay of the frames in order;
//! - `noise`: what the header's link faults allow the frames to show;
//! - `figures`: the footer's truth figures against the header and the
//!   recorded sensor frames.

use crate::scenario::Scenario;
use crate::seal::{MacTee, SealKey, SealStatus};
use crate::sil::SimError;
use crate::telemetry::{LogError, LogItem, LogReader};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod checker;
mod figures;
mod noise;
mod replayer;
mod report;

pub use figures::RECORDED_NOT_VERIFIED;
use replayer::Replayer;
pub use report::{Damage, Problem, ProblemKind, ReplayReport, MAX_LISTED};

/// Why a log file could not be replayed at all.
#[derive(Debug)]
pub enum ReplayError {
    /// The file could not be opened.
    Open {
        /// The log file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is no readable v2 log, or its header is unusable.
    Read {
        /// The log file.
        path: PathBuf,
        /// The underlying error.
        source: SimError,
    },
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Open { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Read { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for ReplayError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Open { source, .. } => Some(source),
            Self::Read { source, .. } => Some(source),
        }
    }
}

/// Replay a log file, streaming it.
pub fn replay_file(path: &Path) -> Result<ReplayReport, ReplayError> {
    replay_file_sealed(path, None)
}

/// Replay a log file, streaming it; with `key`, its keyed seal must match.
pub fn replay_file_sealed(path: &Path, key: Option<&SealKey>) -> Result<ReplayReport, ReplayError> {
    let f = std::fs::File::open(path).map_err(|source| ReplayError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    replay_reader_sealed(std::io::BufReader::new(f), key).map_err(|source| ReplayError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Replay a log from any byte source; with `key`, its keyed seal must
/// match, computed over the bytes as they stream.
pub fn replay_reader_sealed<R: Read>(
    src: R,
    key: Option<&SealKey>,
) -> Result<ReplayReport, SimError> {
    let Some(key) = key else {
        return replay_reader(src);
    };
    let (mut report, tee) = replay_stream(MacTee::new(src, key))?;
    report.seal = tee.verdict().map_err(LogError::Io)?;
    match report.seal {
        SealStatus::Missing => report.add_problem(
            crate::replay::ProblemKind::SealMissing,
            "a seal key was given, but the log ends without a keyed seal (written without --seal-key, or the seal was removed)".into(),
        ),
        SealStatus::Mismatch => report.add_problem(
            crate::replay::ProblemKind::SealMismatch,
            "the HMAC-SHA256 over the log does not match its seal under this key: the log was edited after it was sealed, or was sealed with another key".into(),
        ),
        _ => {}
    }
    Ok(report)
}

/// Replay a log held in memory.
pub fn replay_bytes(bytes: &[u8]) -> Result<ReplayReport, SimError> {
    replay_reader(bytes)
}

/// Replay a log from any byte source, streaming it. Fails only if the
/// source is not a readable v2 log with a usable header; every other
/// problem is in the report.
pub fn replay_reader<R: Read>(src: R) -> Result<ReplayReport, SimError> {
    replay_stream(src).map(|(r, _)| r)
}

/// The replay, and the source as the replay left it (read to its end).
fn replay_stream<R: Read>(src: R) -> Result<(ReplayReport, R), SimError> {
    let started = Instant::now();
    let mut log = LogReader::new(src)?;
    let header = log.header().clone();
    let scenario = Scenario::from_toml(&header.toml)?;
    let mut rp = Replayer::new(&header, &scenario);
    // Each frame borrows the reader's buffer, so the reader stays here and
    // lends the replayer one frame at a time.
    let mut sealed = false;
    while let Some(item) = log.next_item()? {
        match item {
            LogItem::Frame(f) => rp.replay_frame(&f)?,
            end => {
                sealed = matches!(&end, LogItem::Footer(ft) if ft.sealed);
                rp.end_of_frames(end);
                break;
            }
        }
    }
    let mut report = rp.finish(log.frames_seen(), &header, scenario, started);
    if sealed {
        report.seal = SealStatus::NotChecked;
    }
    Ok((report, log.into_inner()))
}
