//! The findings of a replay and the checks that make them: the header,
//! the reply groups, the footer.

use super::report::{Damage, Problem, ProblemKind, MAX_LISTED};
use crate::scenario::Scenario;
use crate::sil::TruthFooter;
use crate::telemetry::{FramesSeen, LogFooter, LogHeader};
use crate::truth::World;
use protocol::{encode_to_array, ConfigFrame, Frame, FrameKind, Role};

/// The bytes of one frame in a reply group: a range into the group's arena.
#[derive(Debug, Clone, Copy)]
pub(super) struct Reply {
    pub(super) kind: FrameKind,
    pub(super) seq: Option<u32>,
    pub(super) frame: Option<u64>,
    pub(super) offset: Option<u64>,
    pub(super) at: usize,
    pub(super) len: usize,
    pub(super) used: bool,
}

/// Replies to one request: the re-run's, and the recorded ones not
/// byte-identical to any of them (matched by kind in order when the group
/// is settled). Buffers are reused from group to group.
#[derive(Debug, Default)]
pub(super) struct Group {
    pub(super) recorded: Vec<Reply>,
    pub(super) recorded_bytes: Vec<u8>,
    pub(super) produced: Vec<Reply>,
    pub(super) produced_bytes: Vec<u8>,
    /// Damaged frames since the request (recorded replies among them
    /// cannot be matched).
    pub(super) damaged: u64,
    /// Recorded replies seen since the group was last settled.
    pub(super) seen: u64,
}

impl Group {
    /// Mark the first unused re-run reply with exactly these bytes used.
    pub(super) fn match_bytes(&mut self, bytes: &[u8]) -> bool {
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

pub(super) fn seq_of(f: &Frame) -> Option<u32> {
    match f {
        Frame::Sensor(s) => Some(s.seq),
        Frame::Command(c) => Some(c.seq),
        Frame::Estimate(e) => Some(e.seq),
        Frame::Fault(f) => Some(f.seq),
        Frame::Config(_) => None,
    }
}

pub(super) fn t_ns_of(f: &Frame) -> Option<u64> {
    match f {
        Frame::Sensor(s) => Some(s.t_ns),
        Frame::Command(c) => Some(c.t_ns),
        Frame::Estimate(e) => Some(e.t_ns),
        Frame::Fault(f) => Some(f.t_ns),
        Frame::Config(_) => None,
    }
}

pub(super) fn seq_text(seq: Option<u32>) -> String {
    seq.map(|q| format!(" (seq {q})")).unwrap_or_default()
}

/// What a replay has found so far: the findings the report is made of,
/// apart from the state the replay needs only while reading.
#[derive(Debug, Default)]
pub(super) struct Checker {
    pub(super) problems: Vec<Problem>,
    pub(super) problem_count: u64,
    pub(super) compared: u64,
    pub(super) mismatches: u64,
    pub(super) first_mismatch_seq: Option<u32>,
    pub(super) damage: Vec<Damage>,
    pub(super) damaged_frames: u64,
    pub(super) recorded_replies: u64,
}

impl Checker {
    pub(super) fn problem(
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
    pub(super) fn check_header(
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
    pub(super) fn settle(&mut self, g: &mut Group) {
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
pub(super) fn expected_config(s: &Scenario) -> Result<(ConfigFrame, Vec<u8>), String> {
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
pub(super) fn differing_fields(recorded: &ConfigFrame, expected: &ConfigFrame) -> Vec<String> {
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

impl Checker {
    /// Check the footer against the frames seen, the header and the header
    /// scenario's true offset; the truth figures it records, if intact.
    pub(super) fn check_footer(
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
    pub(super) fn footer_truth(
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
