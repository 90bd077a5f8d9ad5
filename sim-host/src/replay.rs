//! Replay: re-run the flight software from a telemetry log and compare every
//! reply with the recorded one, byte for byte.

use crate::scenario::Scenario;
use crate::sil::{FswLink, InProcess, RunSummary, SimError, Tally, TruthFooter};
use crate::telemetry::{read_log, LogEntry};
use protocol::{encode_to_array, Frame, StreamDecoder};
use std::collections::VecDeque;
use std::time::Instant;

/// A frame-level problem found in the log, reported and skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    /// Byte offset in the file of the delimiter ending the damaged frame.
    pub offset: usize,
    /// What was wrong.
    pub what: String,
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
    /// Damaged frames, each reported and skipped.
    pub damage: Vec<Damage>,
    /// The log had no intact truth footer (truth-side figures are zero).
    pub footer_missing: bool,
    /// Bytes of an incomplete frame at the end of the log.
    pub trailing_partial_bytes: usize,
    /// Frames replayed into the flight software.
    pub frames_replayed: u64,
    /// Wall time, s.
    pub wall_s: f64,
}

fn bytes_of(frame: &Frame) -> Result<Vec<u8>, SimError> {
    let (buf, n) = encode_to_array(frame).map_err(|e| SimError::Link(e.to_string()))?;
    Ok(buf.get(..n).unwrap_or(&[]).to_vec())
}

fn seq_of(f: &Frame) -> Option<u32> {
    match f {
        Frame::Sensor(s) => Some(s.seq),
        Frame::Command(c) => Some(c.seq),
        Frame::Estimate(e) => Some(e.seq),
        Frame::Config(_) => None,
    }
}

/// Recorded replies against replayed ones, in order.
#[derive(Debug, Default)]
struct Comparison {
    expected: VecDeque<Vec<u8>>,
    produced: VecDeque<(Vec<u8>, Option<u32>)>,
    compared: u64,
    mismatches: u64,
    first_mismatch_seq: Option<u32>,
}

impl Comparison {
    /// Compare the pairs both sides have; a reply whose counterpart was lost
    /// to damage cannot be compared and is dropped.
    fn settle(&mut self) {
        while let (Some(e), Some((p, seq))) = (self.expected.front(), self.produced.front()) {
            self.compared += 1;
            if *e != *p {
                self.mismatches += 1;
                self.first_mismatch_seq = self.first_mismatch_seq.or(*seq);
            }
            self.expected.pop_front();
            self.produced.pop_front();
        }
        self.expected.clear();
        self.produced.clear();
    }
}

/// Replay a log held in memory.
pub fn replay_bytes(bytes: &[u8]) -> Result<ReplayReport, SimError> {
    let started = Instant::now();
    let log = read_log(bytes)?;
    let scenario = Scenario::from_toml(&log.header_toml)?;
    let footer: Option<TruthFooter> = log
        .footer_json
        .as_deref()
        .and_then(|j| serde_json::from_str(j).ok());
    let footer_missing = footer.is_none();
    let truth = footer.unwrap_or_else(|| TruthFooter {
        truth_um: scenario.truth.primary.com_offset_m.map(|x| x * 1e6),
        ..TruthFooter::default()
    });
    let mut link = InProcess::new(scenario.onboard.float);
    let mut tally = Tally::new(false);
    let mut cmp = Comparison::default();
    let mut damage = Vec::new();
    let mut frames_replayed = 0u64;
    let mut last_t_ns = 0u64;
    let mut reply = Vec::new();
    let mut dec = StreamDecoder::new();

    for entry in &log.entries {
        match entry {
            LogEntry::Bad { offset, error } => damage.push(Damage {
                offset: *offset,
                what: error.to_string(),
            }),
            LogEntry::Frame(f @ (Frame::Config(_) | Frame::Sensor(_))) => {
                if let Frame::Sensor(s) = f {
                    last_t_ns = s.t_ns;
                }
                // The replies to the previous request are all in by now.
                cmp.settle();
                let req = bytes_of(f)?;
                tally.frames_sent += 1;
                frames_replayed += 1;
                reply.clear();
                link.exchange(&req, &mut reply)?;
                let mut rest: &[u8] = &reply;
                while let (Some(r), tail) = dec.push(rest) {
                    rest = tail;
                    if let Ok(fr) = &r {
                        cmp.produced.push_back((bytes_of(fr)?, seq_of(fr)));
                    }
                    tally.received(r);
                }
            }
            LogEntry::Frame(f) => cmp.expected.push_back(bytes_of(f)?),
        }
    }
    cmp.settle();
    for d in &damage {
        tally.reject(&format!("log damage: {}", d.what));
    }
    let dt_ns = (scenario.truth.dt_s * 1e9).round() as u64;
    let sim_s = if frames_replayed > 0 {
        (last_t_ns + dt_ns) as f64 * 1e-9
    } else {
        0.0
    };
    let wall_s = started.elapsed().as_secs_f64();
    let summary = tally.summary(&scenario, &truth, sim_s, wall_s);
    Ok(ReplayReport {
        scenario,
        summary,
        compared: cmp.compared,
        mismatches: cmp.mismatches,
        first_mismatch_seq: cmp.first_mismatch_seq,
        damage,
        footer_missing,
        trailing_partial_bytes: log.trailing_partial_bytes,
        frames_replayed,
        wall_s,
    })
}
