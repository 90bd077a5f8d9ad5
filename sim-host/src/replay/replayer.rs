//! One replay in progress: the frames fed to the re-run flight software
//! and their replies compared.

use super::checker::{differing_fields, seq_of, seq_text, t_ns_of, Checker, Group, Reply};
use super::figures::{fault_contradictions, PointingWitness};
use super::noise::{inert_faults, Effect, LinkNoise};
use super::report::{Damage, ProblemKind, ReplayReport, MAX_LISTED};
use crate::scenario::Scenario;
use crate::sil::{FswLink, InProcess, SimError, Tally, TruthFooter};
use crate::telemetry::{FramesSeen, LogFooter, LogHeader, LogItem, RawFrame};
use crate::truth::faults::{restart_times_s, Spacecraft};
use protocol::units::{NS_PER_S, UM_PER_M};
use protocol::{ConfigFrame, DecodeError, Frame, FrameKind, SensorFrame};
use std::time::Instant;

/// One replay in progress: the findings, what the frames so far imply for
/// the ones to come, and the re-run flight software they are fed to.
pub(super) struct Replayer {
    pub(super) ck: Checker,
    /// What the recorded config frame must be; `None` when the header's
    /// scenario gives none (already a problem), so there is nothing to
    /// check it against.
    pub(super) expected: Option<(ConfigFrame, Vec<u8>)>,
    pub(super) link: InProcess,
    pub(super) tally: Tally,
    pub(super) group: Group,
    pub(super) frames_replayed: u64,
    /// Time of the last sensor frame, ns: where the replayed run ended.
    pub(super) last_t_ns: u64,
    /// The re-run's reply bytes, a buffer reused from request to request.
    pub(super) reply: Vec<u8>,
    pub(super) config_seen: bool,
    /// Sequence number and time of the last sensor frame: what the next
    /// one must follow and what a reply must answer.
    pub(super) last_sensor: Option<(u32, u64)>,
    pub(super) footer: Option<LogFooter>,
    pub(super) trailing_partial_bytes: u64,
    /// The header's scenario flies a noisy link on the primary: the log
    /// records the requests as they reached the flight software, so
    /// requests damaged, lost, repeated or overtaken on the link are part
    /// of the record where the link could do it (the footer's count and
    /// checksum still seal it), and the replies to a burst of requests
    /// follow the whole burst. Replies are recorded as the flight software
    /// sent them, before the link: one damaged is damage to the log.
    pub(super) noise: LinkNoise,
    /// Frames the link damaged, as recorded (with `noise` only).
    pub(super) link_damaged: u64,
    /// Damaged frames since the last sensor frame, not yet known to fall
    /// where the link could damage them: the time after which they came,
    /// s, the first one's place (offset, index, end offset) and what was
    /// wrong, and how many.
    pub(super) pending_damage: Option<(f64, [u64; 3], String, u64)>,
    /// When the replay restarted the flight software, s.
    pub(super) restarted_at_s: Vec<f64>,
    pub(super) pointing: PointingWitness,
    /// The primary's restarts the header's scenario flies, s, in order,
    /// still to come; and whether one came since the last config frame.
    pub(super) restarts_s: Vec<f64>,
    pub(super) restarted: bool,
}

impl Replayer {
    /// The header is checked before anything is replayed, so its problems
    /// lead the report.
    pub(super) fn new(header: &LogHeader, scenario: &Scenario) -> Self {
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
            noise: LinkNoise::of(&scenario.truth.faults, scenario.truth.dt_s),
            link_damaged: 0,
            pending_damage: None,
            restarted_at_s: Vec::new(),
            pointing: PointingWitness::new(scenario),
            restarts_s: restart_times_s(&scenario.truth.faults, Spacecraft::Primary),
            restarted: false,
        }
    }

    /// Only a footer lets the log's own figures be checked; any other end
    /// of the frames section is a problem, named where the log stops.
    pub(super) fn end_of_frames(&mut self, item: LogItem<'_>) {
        self.settle_damage(f64::INFINITY);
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
    pub(super) fn replay_frame(&mut self, f: &RawFrame<'_>) -> Result<(), SimError> {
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
    pub(super) fn matches_rerun_reply(&mut self, f: &RawFrame<'_>) -> bool {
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
    pub(super) fn damaged_frame(&mut self, f: &RawFrame<'_>, e: &DecodeError) {
        if self.noise.any() {
            // A request damaged on the link, and recorded so, if the link
            // could damage one then (known at the next sensor frame). The
            // group does not count it: no reply is lost to it, since the
            // log records replies before the link.
            self.link_damaged += 1;
            self.tally.reject(&format!("link damage: {e}"));
            let since_s = self.last_t_ns as f64 * 1e-9;
            match self.pending_damage.as_mut() {
                Some(p) => p.3 += 1,
                None => {
                    let at = [f.offset, f.index, f.end_offset()];
                    self.pending_damage = Some((since_s, at, format!("{e}"), 1));
                }
            }
            return;
        }
        self.group.damaged += 1;
        self.tally.reject(&format!("log damage: {e}"));
        self.log_damage(f.offset, f.index, f.end_offset(), e.to_string(), 1);
    }

    /// Damage to the log: `count` frames from the one at `offset`.
    fn log_damage(&mut self, offset: u64, index: u64, end: u64, what: String, count: u64) {
        self.ck.damaged_frames += count;
        if self.ck.damage.len() < MAX_LISTED {
            self.ck.damage.push(Damage {
                offset: end,
                what: what.clone(),
            });
        }
        let more = if count > 1 {
            format!(", and {} more damaged frames after it", count - 1)
        } else {
            String::new()
        };
        self.ck.problem(
            ProblemKind::DamagedFrame,
            Some(offset),
            Some(index),
            format!("{what} (frame ending at byte {end}){more}"),
        );
    }

    /// Damage held back as the link's is the log's if no `link_noise`
    /// of the header could flip a bit between the sensor frame before it
    /// and `until_s`.
    fn settle_damage(&mut self, until_s: f64) {
        let Some((since_s, [offset, index, end], what, count)) = self.pending_damage.take() else {
            return;
        };
        if self.noise.allows(Effect::Flip, since_s, until_s) {
            return;
        }
        self.link_damaged -= count;
        let what = format!(
            "{what}: after {since_s:.1} s, where the header's link_noise could not damage a frame, so the log was damaged"
        );
        self.log_damage(offset, index, end, what, count);
    }

    /// The config frame must open the log and be the one the header's
    /// scenario gives: otherwise the flight software is re-run in another
    /// configuration than the header claims.
    pub(super) fn check_config(&mut self, f: &RawFrame<'_>, c: &ConfigFrame) {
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
    pub(super) fn check_sensor_order(&mut self, f: &RawFrame<'_>, s: &SensorFrame) {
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
        if self.noise.any() && self.config_seen {
            self.check_noisy_order(f, s);
            return;
        }
        self.pointing.sensor(s);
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

    /// Lost, repeated and overtaken frames are the link's where it could
    /// lose, repeat or hold them back; the flight software refuses the
    /// stale ones itself.
    fn check_noisy_order(&mut self, f: &RawFrame<'_>, s: &SensorFrame) {
        let t_s = s.t_ns as f64 * 1e-9;
        let damaged_before = self.pending_damage.is_some();
        self.settle_damage(t_s);
        let (index, offset) = (Some(f.index), Some(f.offset));
        let (q, last_s) = match self.last_sensor {
            Some((q, t)) => (Some(q), t as f64 * 1e-9),
            None => (None, 0.0),
        };
        let expected = q.map_or(0, |q| q.saturating_add(1));
        let why = if q.is_some_and(|q| s.seq <= q) {
            (!self.noise.allows(Effect::Repeat, t_s, last_s)).then_some(
                "again or out of turn, where the header's link_noise can neither repeat nor hold back a frame",
            )
        } else if s.seq > expected {
            (!self.noise.allows(Effect::Loss, last_s, t_s) && !damaged_before)
                .then_some("after a gap, where the header's link_noise can lose no frame")
        } else {
            None
        };
        if let Some(why) = why {
            self.ck.problem(
                ProblemKind::OutOfOrder,
                offset,
                index,
                format!("sensor frame seq {} at {t_s:.1} s comes {why}", s.seq),
            );
        }
        if q.is_none_or(|q| s.seq > q) {
            self.pointing.sensor(s);
            self.last_sensor = Some((s.seq, s.t_ns));
            self.last_t_ns = s.t_ns;
        }
    }

    /// A recorded reply must answer the sensor frame before it. One that
    /// does not is out of order, unless damage just lost the request it
    /// answers: then it cannot be compared and is dropped.
    pub(super) fn record_reply(&mut self, f: &RawFrame<'_>, frame: &Frame) {
        let (index, offset) = (Some(f.index), Some(f.offset));
        self.ck.recorded_replies += 1;
        self.group.seen += 1;
        let seq = seq_of(frame);
        let req = self.last_sensor;
        let in_order = match req {
            // A burst's replies follow the whole burst.
            Some((q, _)) if self.noise.any() => seq.is_some_and(|r| r <= q),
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
    pub(super) fn rerun_request(
        &mut self,
        f: &RawFrame<'_>,
        frame: &Frame,
    ) -> Result<(), SimError> {
        // Over a noisy link the replies to a burst of requests come after
        // all of them: the group settles once some have been recorded.
        if !self.noise.any() || self.group.seen > 0 {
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
                self.restarted_at_s.push(sf.t_ns as f64 * 1e-9);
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
    pub(super) fn check_config_and_replies_present(&mut self) {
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
    pub(super) fn finish(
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
        if let (Some(t), Some(ft)) = (&truth, &self.footer) {
            let found = self
                .pointing
                .contradictions(t)
                .into_iter()
                .chain(fault_contradictions(t, &scenario, &self.restarted_at_s));
            for why in found {
                self.ck
                    .problem(ProblemKind::FooterMismatch, Some(ft.offset), None, why);
            }
        }
        let truth = truth.unwrap_or(truth_from_header);
        let dt_ns = (scenario.truth.dt_s * NS_PER_S).round() as u64;
        let sim_s = if self.frames_replayed > 0 {
            (self.last_t_ns + dt_ns) as f64 * 1e-9
        } else {
            0.0
        };
        self.check_duration(&scenario, sim_s);
        let wall_s = started.elapsed().as_secs_f64();
        let summary = self.tally.summary(&scenario, &truth, sim_s, wall_s);
        ReplayReport {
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
            header_duration_s: scenario.duration_s,
            inert_faults: inert_faults(&scenario.truth.faults, scenario.duration_s),
            scenario,
            seal: crate::seal::SealStatus::Unsealed,
        }
    }

    /// The log must cover its header's duration, step for step: a log cut
    /// and sealed again, or of a run that stopped early, is short. Over a
    /// noisy link the last requests may have been lost, where the link
    /// could lose them.
    fn check_duration(&mut self, s: &Scenario, sim_s: f64) {
        let steps = (s.duration_s / s.truth.dt_s).round() as u64;
        let covered = self.last_sensor.map_or(0, |(q, _)| u64::from(q) + 1);
        let last_s = self.last_t_ns as f64 * 1e-9;
        let lost_at_end = self.noise.allows(Effect::Loss, last_s, s.duration_s);
        if covered == steps || (covered < steps && lost_at_end) {
            return;
        }
        let (what, kind) = if covered < steps {
            ("short", ProblemKind::Truncated)
        } else {
            ("longer than its header", ProblemKind::OutOfOrder)
        };
        self.ck.problem(
            kind,
            None,
            None,
            format!(
                "the log is {what}: its sensor frames cover {sim_s:.1} s ({covered} steps), its header's scenario runs {:.1} s ({steps} steps)",
                s.duration_s
            ),
        );
    }
}
