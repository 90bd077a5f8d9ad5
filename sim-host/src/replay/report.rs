//! What a replay reports: its problems, the damaged frames, the figures.

use crate::scenario::Scenario;
use crate::seal::SealStatus;
use crate::sil::RunSummary;

/// Problems and damaged frames kept in full in a report (all are counted).
pub const MAX_LISTED: usize = 64;

/// A frame-level problem found in the log, reported and skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    /// Byte offset in the file of the delimiter ending the damaged frame.
    pub offset: u64,
    /// What was wrong.
    pub what: String,
}

/// What kind of thing a replay found wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    /// The header bytes fail their checksum.
    HeaderChecksum,
    /// The header's scenario cannot be used (no truth can be built from it).
    HeaderScenario,
    /// The recorded config frame is not the one the header's scenario gives.
    ConfigMismatch,
    /// A frame does not decode.
    DamagedFrame,
    /// Frames out of order: config not first, sequence or time not
    /// increasing, a sensor frame missing, a reply to another request.
    OutOfOrder,
    /// A recorded reply differs from the re-run flight software's.
    ReplyDiffers,
    /// The re-run flight software replied with a frame the log lacks.
    UnmatchedReply,
    /// The log records a reply the re-run flight software did not give.
    MissingReply,
    /// Nothing was compared: the log records no replies.
    NoReplies,
    /// The log ends inside a frame.
    Truncated,
    /// The log has no footer.
    FooterMissing,
    /// The footer is cut short or unreadable.
    FooterDamaged,
    /// The footer bytes fail their checksum.
    FooterChecksum,
    /// The footer's figures disagree with what was read and replayed.
    FooterMismatch,
    /// Bytes after the footer.
    TrailingBytes,
    /// A seal key was given but the log carries no keyed seal.
    SealMissing,
    /// The keyed seal does not match under the key given.
    SealMismatch,
}

impl ProblemKind {
    fn label(self) -> &'static str {
        match self {
            Self::HeaderChecksum => "header checksum mismatch",
            Self::HeaderScenario => "header scenario unusable",
            Self::ConfigMismatch => "config frame does not match the header scenario",
            Self::DamagedFrame => "damaged frame",
            Self::OutOfOrder => "frame out of order",
            Self::ReplyDiffers => "reply differs",
            Self::UnmatchedReply => "unmatched reply",
            Self::MissingReply => "missing reply",
            Self::NoReplies => "no replies",
            Self::Truncated => "truncated log",
            Self::FooterMissing => "no footer",
            Self::FooterDamaged => "footer damaged",
            Self::FooterChecksum => "footer checksum mismatch",
            Self::FooterMismatch => "footer disagrees with the log",
            Self::TrailingBytes => "trailing bytes",
            Self::SealMissing => "no keyed seal",
            Self::SealMismatch => "keyed seal mismatch",
        }
    }
}

/// One thing a replay found wrong, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// What kind.
    pub kind: ProblemKind,
    /// Byte offset in the file, where it has one.
    pub offset: Option<u64>,
    /// Index of the frame in the frames section, where it has one.
    pub frame: Option<u64>,
    /// Details.
    pub detail: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.kind.label())?;
        match (self.offset, self.frame) {
            (Some(o), Some(i)) => write!(f, " at byte {o} (frame {i})")?,
            (Some(o), None) => write!(f, " at byte {o}")?,
            (None, Some(i)) => write!(f, " at frame {i}")?,
            (None, None) => {}
        }
        if !self.detail.is_empty() {
            write!(f, ": {}", self.detail)?;
        }
        Ok(())
    }
}

/// What a replay found.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    /// The scenario from the log header.
    pub scenario: Scenario,
    /// The summary, from the replayed estimates and the log's truth footer.
    pub summary: RunSummary,
    /// Replies compared with the recorded ones.
    pub compared: u64,
    /// Replies that differed from the recorded ones (bit for bit).
    pub mismatches: u64,
    /// Sequence number of the first mismatch.
    pub first_mismatch_seq: Option<u32>,
    /// Damaged frames, each reported and skipped (the first [`MAX_LISTED`]).
    pub damage: Vec<Damage>,
    /// Damaged frames, all of them.
    pub damaged_frames: u64,
    /// Frames damaged on a noisy link and recorded so (the header's
    /// scenario flies one on the primary): part of the record, not damage
    /// to the log.
    pub link_damaged_frames: u64,
    /// The log had no intact truth footer (truth-side figures are zero).
    pub footer_missing: bool,
    /// Bytes of an incomplete frame at the end of the log.
    pub trailing_partial_bytes: u64,
    /// Frames replayed into the flight software (config and sensor frames).
    pub frames_replayed: u64,
    /// Frames read from the log (every kind, damaged ones included).
    pub frames_read: u64,
    /// Everything found wrong (the first [`MAX_LISTED`]).
    pub problems: Vec<Problem>,
    /// Problems found, all of them.
    pub problem_count: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// The duration the header's scenario runs, s (the summary's `sim_s`
    /// is what the frames cover).
    pub header_duration_s: f64,
    /// The primary's link faults of the header that no log of its
    /// duration can show, described: the log is checked as if they were
    /// absent.
    pub inert_faults: Vec<String>,
    /// What the keyed seal says.
    pub seal: SealStatus,
}

impl ReplayReport {
    /// Whether the log is certified: intact, complete, in order, with at
    /// least one reply, every one reproduced bit for bit.
    pub fn verified(&self) -> bool {
        self.problem_count == 0 && self.mismatches == 0 && self.compared > 0
    }

    /// Add a problem found after the frames were replayed.
    pub(super) fn add_problem(&mut self, kind: ProblemKind, detail: String) {
        self.problem_count += 1;
        if self.problems.len() < MAX_LISTED {
            self.problems.push(Problem {
                kind,
                offset: None,
                frame: None,
                detail,
            });
        }
    }

    /// The report's own part of `--json`: the verdict, the seal, how much
    /// of the header's run the log covers, and which summary figures are
    /// the footer's alone (recorded by the run, not verified).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "verified": self.verified(),
            "problems": self.problem_count,
            "replies_compared": self.compared,
            "replies_differing": self.mismatches,
            "frames_read": self.frames_read,
            "frames_replayed": self.frames_replayed,
            "header_duration_s": self.header_duration_s,
            "seal": self.seal.name(),
            "inert_faults": self.inert_faults,
            "recorded_not_verified": super::figures::RECORDED_NOT_VERIFIED,
        })
    }
}
