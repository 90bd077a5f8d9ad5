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

use crate::scenario::Scenario;
use crate::sil::{FswLink, InProcess, RunSummary, SimError, Tally, TruthFooter};
use crate::telemetry::{FramesSeen, LogFooter, LogHeader, LogItem, LogReader, RawFrame};
use crate::truth::faults::{has_link_noise, restart_times_s, Spacecraft};
use crate::truth::World;
use protocol::units::{NS_PER_S, UM_PER_M};
use protocol::{encode_to_array, ConfigFrame, DecodeError, Frame, FrameKind, Role, SensorFrame};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
}

impl ReplayReport {
    /// Whether the log is certified: intact, complete, in order, with at
    /// least one reply, every one reproduced bit for bit.
    pub fn verified(&self) -> bool {
        self.problem_count == 0 && self.mismatches == 0 && self.compared > 0
    }
}

/// The bytes of one frame in a reply group: a range into the group's arena.
#[derive(Debug, Clone, Copy)]
struct Reply {
    kind: FrameKind,
    seq: Option<u32>,
    frame: Option<u64>,
    offset: Option<u64>,
    at: usize,
    len: usize,
    used: bool,
}

/// Replies to one request: the re-run's, and the recorded ones not
/// byte-identical to any of them (matched by kind in order when the group
/// is settled). Buffers are reused from group to group.
#[derive(Debug, Default)]
struct Group {
    recorded: Vec<Reply>,
    recorded_bytes: Vec<u8>,
    produced: Vec<Reply>,
    produced_bytes: Vec<u8>,
    /// Damaged frames since the request (recorded replies among them
    /// cannot be matched).
    damaged: u64,
    /// Recorded replies seen since the group was last settled.
    seen: u64,
}

impl Group {
    /// Mark the first unused re-run reply with exactly these bytes used.
    fn match_bytes(&mut self, bytes: &[u8]) -> bool {
        let arena = &self.produced_bytes;
        match self
            .produced
            .iter_mut()
            .find(|p| !p.used && arena.get(p.at..p.at + p.len) == Some(bytes))
        {
            Some(p) => {
                p.used = true;
                true
            }
            None => false,
        }
    }
}

fn seq_of(f: &Frame) -> Option<u32> {
    match f {
        Frame::Sensor(s) => Some(s.seq),
        Frame::Command(c) => Some(c.seq),
        Frame::Estimate(e) => Some(e.seq),
        Frame::Fault(f) => Some(f.seq),
        Frame::Config(_) => None,
    }
}

fn t_ns_of(f: &Frame) -> Option<u64> {
    match f {
        Frame::Sensor(s) => Some(s.t_ns),
        Frame::Command(c) => Some(c.t_ns),
        Frame::Estimate(e) => Some(e.t_ns),
        Frame::Fault(f) => Some(f.t_ns),
        Frame::Config(_) => None,
    }
}

fn seq_text(seq: Option<u32>) -> String {
    seq.map(|q| format!(" (seq {q})")).unwrap_or_default()
}

/// What a replay has found so far: the findings the report is made of,
/// apart from the state the replay needs only while reading.
#[derive(Debug, Default)]
struct Checker {
    problems: Vec<Problem>,
    problem_count: u64,
    compared: u64,
    mismatches: u64,
    first_mismatch_seq: Option<u32>,
    damage: Vec<Damage>,
    damaged_frames: u64,
    recorded_replies: u64,
}

impl Checker {
    fn problem(
        &mut self,
        kind: ProblemKind,
        offset: Option<u64>,
        frame: Option<u64>,
        detail: String,
    ) {
        self.problem_count += 1;
        if self.problems.len() < MAX_LISTED {
            self.problems.push(Problem {
                kind,
                offset,
                frame,
                detail,
            });
        }
    }

    /// A header that fails its seal is still replayed, the report saying
    /// so. The config frame its scenario gives is what the recorded one is
    /// checked against; a scenario that gives none is a problem too.
    fn check_header(
        &mut self,
        header: &LogHeader,
        scenario: &Scenario,
    ) -> Option<(ConfigFrame, Vec<u8>)> {
        if !header.intact() {
            self.problem(
                ProblemKind::HeaderChecksum,
                Some(header.crc_offset),
                None,
                format!(
                    "stored {:08x}, header bytes give {:08x}: the header was edited or damaged",
                    header.stored_crc, header.computed_crc
                ),
            );
        }
        match expected_config(scenario) {
            Ok(x) => Some(x),
            Err(e) => {
                self.problem(ProblemKind::HeaderScenario, None, None, e);
                None
            }
        }
    }

    /// Pair the re-run's replies not yet matched with the recorded ones of
    /// the same kind (which differ: identical ones were matched on arrival);
    /// what is left over on either side is unmatched.
    fn settle(&mut self, g: &mut Group) {
        let mut lost_to_damage = g.damaged;
        for p in g.produced.iter_mut().filter(|p| !p.used) {
            let Some(r) = g.recorded.iter_mut().find(|r| !r.used && r.kind == p.kind) else {
                if lost_to_damage > 0 {
                    // Its recorded counterpart is among the damaged frames.
                    lost_to_damage -= 1;
                    continue;
                }
                self.problem_count += 1;
                if self.problems.len() < MAX_LISTED {
                    self.problems.push(Problem {
                        kind: ProblemKind::UnmatchedReply,
                        offset: None,
                        frame: None,
                        detail: format!(
                            "the re-run flight software sent a {:?} frame{} that the log does not record",
                            p.kind,
                            seq_text(p.seq)
                        ),
                    });
                }
                continue;
            };
            r.used = true;
            p.used = true;
            self.compared += 1;
            let rec = g.recorded_bytes.get(r.at..r.at + r.len);
            let got = g.produced_bytes.get(p.at..p.at + p.len);
            if rec != got {
                self.mismatches += 1;
                self.first_mismatch_seq = self.first_mismatch_seq.or(r.seq);
                self.problem_count += 1;
                if self.problems.len() < MAX_LISTED {
                    self.problems.push(Problem {
                        kind: ProblemKind::ReplyDiffers,
                        offset: r.offset,
                        frame: r.frame,
                        detail: format!(
                            "recorded {:?} frame{} is not the re-run flight software's (not bit-identical)",
                            r.kind,
                            seq_text(r.seq)
                        ),
                    });
                }
            }
        }
        for r in g.recorded.iter().filter(|r| !r.used) {
            self.problem_count += 1;
            if self.problems.len() < MAX_LISTED {
                self.problems.push(Problem {
                    kind: ProblemKind::MissingReply,
                    offset: r.offset,
                    frame: r.frame,
                    detail: format!(
                        "recorded {:?} frame{} has no counterpart from the re-run flight software",
                        r.kind,
                        seq_text(r.seq)
                    ),
                });
            }
        }
        g.recorded.clear();
        g.recorded_bytes.clear();
        g.produced.clear();
        g.produced_bytes.clear();
        g.damaged = 0;
        g.seen = 0;
    }
}

/// The primary's config frame as the run builds it from a scenario, and
/// its encoding.
fn expected_config(s: &Scenario) -> Result<(ConfigFrame, Vec<u8>), String> {
    let world =
        World::new(&s.truth, s.seed).map_err(|e| format!("no truth can be built from it: {e}"))?;
    let c = s
        .config_frame(Role::Primary, &world)
        .map_err(|e| format!("no config frame can be built from it: {e}"))?;
    let (buf, n) = encode_to_array(&Frame::Config(c.clone()))
        .map_err(|e| format!("its config frame does not encode: {e}"))?;
    Ok((c, buf.get(..n).unwrap_or(&[]).to_vec()))
}

/// Names of the config fields that differ, as far as serde can tell.
fn differing_fields(recorded: &ConfigFrame, expected: &ConfigFrame) -> Vec<String> {
    let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) = (
        serde_json::to_value(recorded),
        serde_json::to_value(expected),
    ) else {
        return Vec::new();
    };
    a.iter()
        .filter(|(k, v)| b.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            let want = b.get(k.as_str()).cloned().unwrap_or_default();
            format!("{k} (recorded {v}, header scenario gives {want})")
        })
        .collect()
}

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
    let f = std::fs::File::open(path).map_err(|source| ReplayError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    replay_reader(f).map_err(|source| ReplayError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Replay a log held in memory.
pub fn replay_bytes(bytes: &[u8]) -> Result<ReplayReport, SimError> {
    replay_reader(bytes)
}

/// Replay a log from any byte source, streaming it. Fails only if the
/// source is not a readable v2 log with a usable header; every other
/// problem is in the report.
pub fn replay_reader<R: Read>(src: R) -> Result<ReplayReport, SimError> {
    let started = Instant::now();
    let mut log = LogReader::new(src)?;
    let header = log.header().clone();
    let scenario = Scenario::from_toml(&header.toml)?;
    let mut rp = Replayer::new(&header, &scenario);
    // Each frame borrows the reader's buffer, so the reader stays here and
    // lends the replayer one frame at a time.
    while let Some(item) = log.next_item()? {
        match item {
            LogItem::Frame(f) => rp.replay_frame(&f)?,
            end => {
                rp.end_of_frames(end);
                break;
            }
        }
    }
    Ok(rp.finish(log.frames_seen(), &header, scenario, started))
}

/// One replay in progress: the findings, what the frames so far imply for
/// the ones to come, and the re-run flight software they are fed to.
struct Replayer {
    ck: Checker,
    /// What the recorded config frame must be; `None` when the header's
    /// scenario gives none (already a problem), so there is nothing to
    /// check it against.
    expected: Option<(ConfigFrame, Vec<u8>)>,
    link: InProcess,
    tally: Tally,
    group: Group,
    frames_replayed: u64,
    /// Time of the last sensor frame, ns: where the replayed run ended.
    last_t_ns: u64,
    /// The re-run's reply bytes, a buffer reused from request to request.
    reply: Vec<u8>,
    config_seen: bool,
    /// Sequence number and time of the last sensor frame: what the next
    /// one must follow and what a reply must answer.
    last_sensor: Option<(u32, u64)>,
    footer: Option<LogFooter>,
    trailing_partial_bytes: u64,
    /// The header's scenario flies a noisy link on the primary: the log
    /// records what crossed the flight software's side of it, so frames
    /// damaged, lost, repeated or overtaken on the link are part of the
    /// record (the footer's count and checksum still seal it), and the
    /// replies to a burst of requests follow the whole burst.
    link_noise: bool,
    /// Frames the link damaged, as recorded (with `link_noise` only).
    link_damaged: u64,
    /// The primary's restarts the header's scenario flies, s, in order,
    /// still to come; and whether one came since the last config frame.
    restarts_s: Vec<f64>,
    restarted: bool,
}

impl Replayer {
    /// The header is checked before anything is replayed, so its problems
    /// lead the report.
    fn new(header: &LogHeader, scenario: &Scenario) -> Self {
        let mut ck = Checker::default();
        let expected = ck.check_header(header, scenario);
        Self {
            ck,
            expected,
            link: InProcess::new(scenario.onboard.float),
            tally: Tally::new(false),
            group: Group::default(),
            frames_replayed: 0,
            last_t_ns: 0,
            reply: Vec::new(),
            config_seen: false,
            last_sensor: None,
            footer: None,
            trailing_partial_bytes: 0,
            link_noise: has_link_noise(&scenario.truth.faults, Spacecraft::Primary),
            link_damaged: 0,
            restarts_s: restart_times_s(&scenario.truth.faults, Spacecraft::Primary),
            restarted: false,
        }
    }

    /// Only a footer lets the log's own figures be checked; any other end
    /// of the frames section is a problem, named where the log stops.
    fn end_of_frames(&mut self, item: LogItem<'_>) {
        match item {
            // Frames are `replay_frame`'s; they do not end the section.
            LogItem::Frame(_) => {}
            LogItem::Footer(ft) => self.footer = Some(ft),
            LogItem::FooterDamaged { offset, why } => {
                self.ck
                    .problem(ProblemKind::FooterDamaged, Some(offset), None, why.into());
            }
            LogItem::Truncated {
                offset,
                partial_bytes,
            } => {
                self.trailing_partial_bytes = partial_bytes;
                self.ck.problem(
                    ProblemKind::Truncated,
                    Some(offset),
                    None,
                    format!("the log ends {partial_bytes} bytes into a frame, with no footer"),
                );
            }
            LogItem::NoFooter { offset } => {
                self.ck.problem(
                    ProblemKind::FooterMissing,
                    Some(offset),
                    None,
                    "the log ends after a whole frame but without its footer (the run did not finish)"
                        .into(),
                );
            }
        }
    }

    /// Requests (config and sensor frames) are checked and re-run at once;
    /// replies wait in the group until the next request settles it, since
    /// only then are all the re-run's and the log's replies to one request
    /// in.
    fn replay_frame(&mut self, f: &RawFrame<'_>) -> Result<(), SimError> {
        if self.matches_rerun_reply(f) {
            return Ok(());
        }
        let frame = match f.decode() {
            Ok(fr) => fr,
            Err(e) => {
                self.damaged_frame(f, &e);
                return Ok(());
            }
        };
        match &frame {
            Frame::Config(c) => self.check_config(f, c),
            Frame::Sensor(s) => self.check_sensor_order(f, s),
            Frame::Command(_) | Frame::Estimate(_) | Frame::Fault(_) => {
                self.record_reply(f, &frame);
                return Ok(());
            }
        }
        self.rerun_request(f, &frame)
    }

    /// A recorded reply byte-identical to one the re-run just gave to the
    /// request before it is that frame, in its place: compared, with
    /// nothing to decode.
    fn matches_rerun_reply(&mut self, f: &RawFrame<'_>) -> bool {
        let matched = matches!(
            f.kind_hint(),
            Some(FrameKind::Command | FrameKind::Estimate | FrameKind::Fault)
        ) && self.group.match_bytes(f.bytes);
        if matched {
            self.ck.recorded_replies += 1;
            self.ck.compared += 1;
            self.group.seen += 1;
        }
        matched
    }

    /// A frame that does not decode is reported and skipped; the group
    /// counts it, since a recorded reply lost to it cannot be matched.
    fn damaged_frame(&mut self, f: &RawFrame<'_>, e: &DecodeError) {
        if self.link_noise {
            // Damaged on the link, and recorded so: what the flight
            // software got (the footer's seal says the log is as written).
            self.link_damaged += 1;
            self.group.damaged += 1;
            self.tally.reject(&format!("link damage: {e}"));
            return;
        }
        self.ck.damaged_frames += 1;
        self.group.damaged += 1;
        if self.ck.damage.len() < MAX_LISTED {
            self.ck.damage.push(Damage {
                offset: f.end_offset(),
                what: e.to_string(),
            });
        }
        self.tally.reject(&format!("log damage: {e}"));
        self.ck.problem(
            ProblemKind::DamagedFrame,
            Some(f.offset),
            Some(f.index),
            format!("{e} (frame ending at byte {})", f.end_offset()),
        );
    }

    /// The config frame must open the log and be the one the header's
    /// scenario gives: otherwise the flight software is re-run in another
    /// configuration than the header claims.
    fn check_config(&mut self, f: &RawFrame<'_>, c: &ConfigFrame) {
        let (index, offset) = (Some(f.index), Some(f.offset));
        let again_after_restart = self.config_seen && self.restarted;
        self.restarted = false;
        if !again_after_restart && (self.config_seen || f.index != 0) {
            self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                "a config frame that is not the log's first frame".into(),
            );
        }
        self.config_seen = true;
        if let Some((exp, want)) = &self.expected {
            if f.bytes != want.as_slice() {
                let fields = differing_fields(c, exp);
                let detail = if fields.is_empty() {
                    "recorded bytes differ from the frame the header scenario gives".into()
                } else {
                    format!("differing fields: {}", fields.join("; "))
                };
                self.ck
                    .problem(ProblemKind::ConfigMismatch, offset, index, detail);
            }
        }
    }

    /// Sensor frames must come after the config frame, numbered up from 0
    /// with time increasing: a gap means frames lost, unless damage just
    /// reported accounts for it.
    fn check_sensor_order(&mut self, f: &RawFrame<'_>, s: &SensorFrame) {
        let (index, offset) = (Some(f.index), Some(f.offset));
        if !self.config_seen {
            self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!("sensor frame (seq {}) before any config frame", s.seq),
            );
            self.config_seen = true;
        }
        if self.link_noise && self.config_seen {
            // Lost, repeated and overtaken frames are the link's; the
            // flight software refuses the stale ones itself.
            if self.last_sensor.is_none_or(|(q, _)| s.seq > q) {
                self.last_sensor = Some((s.seq, s.t_ns));
                self.last_t_ns = s.t_ns;
            }
            return;
        }
        match self.last_sensor {
            Some((q, t)) if s.seq <= q || s.t_ns <= t => self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!(
                    "sensor frame seq {} at t {} ns follows seq {q} at t {t} ns",
                    s.seq, s.t_ns
                ),
            ),
            Some((q, _)) if s.seq != q + 1 && self.group.damaged == 0 => self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!("sensor frame seq {} follows seq {q}: frames missing", s.seq),
            ),
            None if s.seq != 0 => self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!("first sensor frame has seq {}, not 0", s.seq),
            ),
            _ => {}
        }
        self.last_sensor = Some((s.seq, s.t_ns));
        self.last_t_ns = s.t_ns;
    }

    /// A recorded reply must answer the sensor frame before it. One that
    /// does not is out of order, unless damage just lost the request it
    /// answers: then it cannot be compared and is dropped.
    fn record_reply(&mut self, f: &RawFrame<'_>, frame: &Frame) {
        let (index, offset) = (Some(f.index), Some(f.offset));
        self.ck.recorded_replies += 1;
        self.group.seen += 1;
        let seq = seq_of(frame);
        let req = self.last_sensor;
        let in_order = match req {
            // A burst's replies follow the whole burst.
            Some((q, _)) if self.link_noise => seq.is_some_and(|r| r <= q),
            Some((q, t)) => seq == Some(q) && t_ns_of(frame) == Some(t),
            None => false,
        };
        if !in_order && self.group.damaged > 0 {
            return;
        }
        if !in_order {
            self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!(
                    "{:?} reply{} does not answer the sensor frame before it{}",
                    frame.kind(),
                    seq_text(seq),
                    req.map(|(q, _)| format!(" (seq {q})")).unwrap_or_default()
                ),
            );
        }
        let at = self.group.recorded_bytes.len();
        self.group.recorded_bytes.extend_from_slice(f.bytes);
        self.group.recorded.push(Reply {
            kind: frame.kind(),
            seq,
            frame: index,
            offset,
            at,
            len: f.bytes.len(),
            used: false,
        });
    }

    /// The request goes to the re-run flight software as the bytes
    /// recorded, so nothing is re-encoded. The replies to the previous
    /// request are all in by now, so that group is settled first.
    fn rerun_request(&mut self, f: &RawFrame<'_>, frame: &Frame) -> Result<(), SimError> {
        // Over a noisy link the replies to a burst of requests come after
        // all of them: the group settles once some have been recorded.
        if !self.link_noise || self.group.seen > 0 {
            self.ck.settle(&mut self.group);
        }
        if let Frame::Sensor(sf) = frame {
            // The run restarted the flight software before the first
            // sensor frame at or after the restart's time.
            if self
                .restarts_s
                .first()
                .is_some_and(|t| sf.t_ns as f64 * 1e-9 >= *t - 1e-9)
            {
                self.restarts_s.remove(0);
                self.link.restart()?;
                self.restarted = true;
            }
        }
        self.tally.frames_sent += 1;
        self.frames_replayed += 1;
        self.reply.clear();
        self.link.exchange(f.bytes, &mut self.reply)?;
        let mut got_command = false;
        for piece in self.reply.split_inclusive(|&b| b == 0) {
            let decoded = protocol::decode(piece);
            if let Ok(fr) = &decoded {
                got_command |= matches!(fr, Frame::Command(_));
                let at = self.group.produced_bytes.len();
                self.group.produced_bytes.extend_from_slice(piece);
                self.group.produced.push(Reply {
                    kind: fr.kind(),
                    seq: seq_of(fr),
                    frame: None,
                    offset: None,
                    at,
                    len: piece.len(),
                    used: false,
                });
            }
            self.tally.received(&decoded);
        }
        if matches!(frame, Frame::Sensor(_)) && !got_command {
            self.tally.reject(
                "no command in reply (the step flew the plan of the one before, or nothing)",
            );
        }
        Ok(())
    }

    /// A log without a config frame or without replies certifies nothing,
    /// however intact: there was no configuration to re-run, or nothing to
    /// compare.
    fn check_config_and_replies_present(&mut self) {
        if !self.config_seen {
            self.ck.problem(
                ProblemKind::OutOfOrder,
                None,
                None,
                "the log has no config frame".into(),
            );
        }
        if self.ck.recorded_replies == 0 {
            self.ck.problem(
                ProblemKind::NoReplies,
                None,
                None,
                "the log records no reply of the flight software: nothing could be compared".into(),
            );
        }
    }

    /// The last group has no next request to settle it, so it is settled
    /// here. The summary's truth side comes from an intact footer, or else
    /// from the header scenario, with `footer_missing` saying so.
    fn finish(
        mut self,
        seen: FramesSeen,
        header: &LogHeader,
        scenario: Scenario,
        started: Instant,
    ) -> ReplayReport {
        self.ck.settle(&mut self.group);
        self.check_config_and_replies_present();
        let truth_from_header = TruthFooter {
            truth_um: scenario.truth.primary.com_offset_m.map(|x| x * UM_PER_M),
            ..TruthFooter::default()
        };
        let ck = &mut self.ck;
        let truth = self
            .footer
            .as_ref()
            .and_then(|ft| ck.check_footer(ft, &seen, header, &truth_from_header));
        let footer_missing = truth.is_none();
        let truth = truth.unwrap_or(truth_from_header);
        let dt_ns = (scenario.truth.dt_s * NS_PER_S).round() as u64;
        let sim_s = if self.frames_replayed > 0 {
            (self.last_t_ns + dt_ns) as f64 * 1e-9
        } else {
            0.0
        };
        let wall_s = started.elapsed().as_secs_f64();
        let summary = self.tally.summary(&scenario, &truth, sim_s, wall_s);
        ReplayReport {
            scenario,
            summary,
            compared: self.ck.compared,
            mismatches: self.ck.mismatches,
            first_mismatch_seq: self.ck.first_mismatch_seq,
            damage: self.ck.damage,
            damaged_frames: self.ck.damaged_frames,
            link_damaged_frames: self.link_damaged,
            footer_missing,
            trailing_partial_bytes: self.trailing_partial_bytes,
            frames_replayed: self.frames_replayed,
            frames_read: seen.count,
            problems: self.ck.problems,
            problem_count: self.ck.problem_count,
            wall_s,
        }
    }
}

impl Checker {
    /// Check the footer against the frames seen, the header and the header
    /// scenario's true offset; the truth figures it records, if intact.
    fn check_footer(
        &mut self,
        ft: &LogFooter,
        seen: &FramesSeen,
        header: &LogHeader,
        truth_from_header: &TruthFooter,
    ) -> Option<TruthFooter> {
        let at = Some(ft.offset);
        if !ft.intact() {
            self.problem(
                ProblemKind::FooterChecksum,
                at,
                None,
                format!(
                    "stored {:08x}, footer bytes give {:08x}: the footer was edited or damaged",
                    ft.stored_crc, ft.computed_crc
                ),
            );
        }
        if ft.frame_count != seen.count {
            self.problem(
                ProblemKind::FooterMismatch,
                at,
                None,
                format!(
                    "the footer records {} frames, the log has {}",
                    ft.frame_count, seen.count
                ),
            );
        }
        if ft.frames_len != seen.len || ft.frames_crc != seen.crc {
            self.problem(
            ProblemKind::FooterMismatch,
            at,
            None,
            format!(
                "frames section is {} bytes with checksum {:08x}, the footer records {} bytes with {:08x}: frames edited, reordered, added or lost",
                seen.len, seen.crc, ft.frames_len, ft.frames_crc
            ),
        );
        }
        if ft.header_crc != header.computed_crc {
            self.problem(
                ProblemKind::FooterMismatch,
                at,
                None,
                format!(
                "the footer was written for a header with checksum {:08x}, this header's is {:08x}",
                ft.header_crc, header.computed_crc
            ),
            );
        }
        let truth = self.footer_truth(ft, truth_from_header);
        if ft.trailing_bytes > 0 {
            self.problem(
                ProblemKind::TrailingBytes,
                at,
                None,
                format!("{} bytes after the footer", ft.trailing_bytes),
            );
        }
        truth
    }

    /// The truth figures of the footer's JSON, if it parses; its true
    /// offset must be the header scenario's.
    fn footer_truth(
        &mut self,
        ft: &LogFooter,
        truth_from_header: &TruthFooter,
    ) -> Option<TruthFooter> {
        let at = Some(ft.offset);
        let mut truth = None;
        match ft.json.as_deref().map(serde_json::from_str::<TruthFooter>) {
            Some(Ok(t)) => {
                if t.truth_um != truth_from_header.truth_um {
                    self.problem(
                        ProblemKind::FooterMismatch,
                        at,
                        None,
                        format!(
                            "the footer's true offset {:?} um is not the header scenario's {:?} um",
                            t.truth_um, truth_from_header.truth_um
                        ),
                    );
                }
                truth = Some(t);
            }
            Some(Err(e)) => self.problem(
                ProblemKind::FooterDamaged,
                at,
                None,
                format!("footer JSON: {e}"),
            ),
            None => self.problem(
                ProblemKind::FooterDamaged,
                at,
                None,
                "footer is not UTF-8".into(),
            ),
        }
        truth
    }
}
