//! Software-in-the-loop: the truth drives the flight software only through
//! encoded protocol frames, the same bytes a UART would carry.
//!
//! Each control step: sample every spacecraft's sensors, send each its
//! sensor frame, read back its command (and estimate) frames, apply the
//! commands over the step. Every frame of the primary's link is recorded to
//! the telemetry log; the others (the secondary, and the tertiary of a
//! triangle) only hold their pointing, so their frames are counted but not
//! logged (they carry no estimate).

use crate::bound::{BoundModel, CrBound, ExecutedStep};
use crate::link::Wire;
use crate::link_faults::LinkChannel;
use crate::output::{check_distinct, AtomicFile, OutputError};
use crate::report::{BeamReport, LinkRelative};
use crate::scenario::Scenario;
use crate::status::RunStatus;
use crate::telemetry::LogWriter;
use crate::truth::faults::{restart_times_s, Spacecraft};
use crate::truth::{craft_name, write_truth_csv_header, PointingTruth, SensorSample, World};
use protocol::units::{NRAD_PER_RAD, NS_PER_S, UM_PER_M};
use protocol::{command_flags, Flown, Frame, Mode, SensorFrame, StreamDecoder};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use crate::error::SimError;
pub use crate::link::{FswLink, InProcess};
pub use crate::report::{
    health_names, DetectedFault, InjectedFault, LinkReport, LinkSide, ModelSummary, RunResult,
    RunSeries, RunSummary, Tally, TiltPair, TruthFooter, GATE_WINDOW_ESTIMATES, MISFIT_FACTOR,
};

/// Least time between two configuration frames sent to a flight software
/// that asks for one, s: the first is sent at once, and one lost on the
/// link is sent again this much later if it still asks.
pub const CONFIG_RETRY_S: f64 = 1.0;

/// Where a run writes what it records.
#[derive(Debug, Default, Clone)]
pub struct RunOptions {
    /// Telemetry log file.
    pub log: Option<PathBuf>,
    /// Truth CSV file.
    pub truth_csv: Option<PathBuf>,
    /// Keep time series for plots.
    pub record_series: bool,
    /// Called with the fraction done, now and then.
    pub progress: Option<fn(f64)>,
    /// Close the log with a keyed seal under this key (`crate::seal`).
    pub seal_key: Option<crate::seal::SealKey>,
    /// Telemetry CSV of what every flight software took and commanded
    /// (`crate::ground`).
    pub export_telemetry: Option<PathBuf>,
}

/// Run a scenario with the in-process flight software.
pub fn run(s: &Scenario, opts: &RunOptions) -> Result<RunResult, SimError> {
    let mut links: Vec<InProcess> = (0..s.truth.constellation.craft_count())
        .map(|_| InProcess::new(s.onboard.float))
        .collect();
    run_with(s, opts, &mut links)
}

/// Run a scenario against one flight-software link per spacecraft
/// (primary, secondary, and the tertiary of a triangle), after validating
/// it.
pub fn run_with<L: FswLink>(
    s: &Scenario,
    opts: &RunOptions,
    links: &mut [L],
) -> Result<RunResult, SimError> {
    s.validate()?;
    simulate(s, opts, links)
}

/// The telemetry log of a run, written as it goes.
type Log = LogWriter<AtomicFile>;

/// The links of the spacecraft that only hold their pointing: their frames
/// are counted, not logged.
#[derive(Debug, Default)]
struct SecondaryCount {
    /// Frames refused, undecodable or unanswered.
    rejected: u64,
    /// Commands in mode `Idle`, per spacecraft (index 0 unused).
    idle: [u64; 3],
}

/// One spacecraft's side of its link, as the simulator keeps it: the link
/// itself, the configuration frame as first sent, the restarts still to
/// fly (s, in order), whether the flight software asked for its
/// configuration and when one was last sent, the number of the last
/// command applied and its plan for the step after it, and what flew over
/// the steps the next sensor frame tells of (newest first).
struct Side {
    channel: LinkChannel,
    config_bytes: Vec<u8>,
    restarts_s: Vec<f64>,
    config_due: bool,
    config_sent_s: Option<f64>,
    last_command_seq: Option<u32>,
    next_thrust_n: Vec<f64>,
    brake_thrust_n: Vec<f64>,
    hold_thrust_n: Vec<f64>,
    flown: [Flown; protocol::FLOWN_HISTORY],
}

impl Side {
    /// The side of spacecraft `which`.
    fn new(s: &Scenario, which: Spacecraft, config_bytes: Vec<u8>) -> Self {
        let faults = s.truth.faults.as_slice();
        Self {
            channel: LinkChannel::new(faults, which, |i| {
                crate::rng::stream(s.seed, &format!("fault.{i}"))
            }),
            config_bytes,
            restarts_s: restart_times_s(faults, which),
            config_due: false,
            config_sent_s: None,
            last_command_seq: None,
            next_thrust_n: Vec::new(),
            brake_thrust_n: Vec::new(),
            hold_thrust_n: Vec::new(),
            flown: [Flown::Command; protocol::FLOWN_HISTORY],
        }
    }
}

/// What a run carries from step to step: the encoder, the reply buffer and
/// its decoder, the primary's tally and log, the secondary's count, the
/// held commands, what the truth records and the bound of what was
/// executed.
struct RunState {
    wire: Wire,
    reply: Vec<u8>,
    /// Each spacecraft's side of its link (primary, secondary, tertiary),
    /// and the bytes a noisy one delivered and was answered with.
    sides: Vec<Side>,
    delivered: Vec<u8>,
    raw_reply: Vec<u8>,
    dec: StreamDecoder,
    tally: Tally,
    log: Option<Log>,
    csv: Option<AtomicFile>,
    sec: SecondaryCount,
    thrust: Vec<Vec<f64>>,
    /// Which spacecraft sends each beam (0 the primary).
    beam_owner: Vec<usize>,
    truth: TruthFooter,
    /// Every beam's tilts, for the Monte Carlo's pointing report.
    tilts: Vec<crate::tilt_histogram::TiltHistogram>,
    series: Option<RunSeries>,
    non_finite: Option<String>,
    bound: CrBound,
    export: Option<crate::ground::export::Export>,
}

/// Run a scenario that has NOT been validated: what the run's own checks
/// (truth non-finite, flight software idle, no estimate) catch when
/// validation is bypassed. Use [`run_with`].
pub fn simulate<L: FswLink>(
    s: &Scenario,
    opts: &RunOptions,
    links: &mut [L],
) -> Result<RunResult, SimError> {
    let started = Instant::now();
    let mut world = World::new(&s.truth, s.seed)?;
    let craft = world.craft_count();
    if links.len() != craft {
        return Err(SimError::Link(
            format!(
                "the scenario flies {craft} spacecraft and {} flight-software links were given",
                links.len()
            )
            .into(),
        ));
    }
    let (mut log, csv) = open_outputs(s, opts)?;
    let dt_ns = (s.truth.dt_s * NS_PER_S).round() as u64;
    let steps = (s.duration_s / s.truth.dt_s).round() as u64;
    let mut tally = Tally::new(opts.record_series);
    let mut reply = Vec::with_capacity(2 * protocol::MAX_ENCODED);

    let mut wire = Wire::new();
    let config_bytes = send_configs(
        s, &world, links, &mut wire, &mut reply, &mut tally, &mut log,
    )?;
    let mut st = RunState::new(
        s,
        &world,
        opts,
        (wire, reply, tally),
        config_bytes,
        (log, csv),
    )?;
    if let Some(p) = &opts.export_telemetry {
        st.export = Some(crate::ground::export::Export::create(p, s)?);
    }
    let progress_every = (steps / 200).max(1);
    // The pointing now: computed once per step, after it, for the footer
    // and for the next step's sensors.
    let mut pointing = world.pointing();
    let mut samples = Vec::with_capacity(craft);
    for k in 0..steps {
        world.sense_into(&pointing, &mut samples);
        for (i, smp) in samples.iter().enumerate() {
            st.sensor_exchange(links, i, k, k * dt_ns, smp)?;
        }
        let omega_start = primary_rate_rad_s(&world);
        let step = world.step_all(&st.thrust)?;
        st.truth.clamped_commands += u64::from(step.clamped);
        let Some(p) = st.record_truth(&world, s.onboard.theta_max_rad)? else {
            break;
        };
        pointing = p;
        // No sensor frame follows the last step, so the flight software
        // never sees its sample; the bound leaves it out too.
        if k + 1 < steps {
            st.add_to_bound(&world, omega_start)?;
        }
        if let Some(cb) = opts.progress {
            if k % progress_every == 0 {
                cb(k as f64 / steps as f64);
            }
        }
    }
    let sim_s = (steps * dt_ns) as f64 * 1e-9;
    st.finish(s, steps, sim_s, started)
}

/// Send each spacecraft its config frame (the primary's exchange is
/// logged and counted); the encoded frames, for the restarts to resend.
fn send_configs<L: FswLink>(
    s: &Scenario,
    world: &World,
    links: &mut [L],
    wire: &mut Wire,
    reply: &mut Vec<u8>,
    tally: &mut Tally,
    log: &mut Option<Log>,
) -> Result<Vec<Vec<u8>>, SimError> {
    let craft = world.craft_count();
    let mut config_bytes: Vec<Vec<u8>> = vec![Vec::new(); craft];
    for i in 0..craft {
        let bytes = wire.encode(&Frame::Config(s.config_frame_for(i, world)?))?;
        if let Some(c) = config_bytes.get_mut(i) {
            c.extend_from_slice(bytes);
        }
        reply.clear();
        let link = links
            .get_mut(i)
            .ok_or_else(|| SimError::Link("no link".into()))?;
        link.exchange(bytes, reply)?;
        if i == 0 {
            tally.frames_sent += 1;
            if let Some(l) = log.as_mut() {
                l.frames(bytes)?;
                l.frames(reply)?;
            }
        }
    }
    Ok(config_bytes)
}

impl RunState {
    /// The state of a run whose config frames `config_bytes` went out over
    /// `wire`: every side, the zero commands, the truth footer and the
    /// bound at their start.
    fn new(
        s: &Scenario,
        world: &World,
        opts: &RunOptions,
        (wire, reply, tally): (Wire, Vec<u8>, Tally),
        config_bytes: Vec<Vec<u8>>,
        (log, csv): (Option<Log>, Option<AtomicFile>),
    ) -> Result<Self, SimError> {
        let craft = world.craft_count();
        let which = [
            Spacecraft::Primary,
            Spacecraft::Secondary,
            Spacecraft::Tertiary,
        ];
        let sides = config_bytes
            .into_iter()
            .zip(which)
            .map(|(bytes, w)| Side::new(s, w, bytes))
            .collect();
        let thrust = (0..craft)
            .map(|i| vec![0.0; s.truth.spacecraft(i).map_or(0, |c| c.thrusters.len())])
            .collect();
        let names = world.beam_names();
        let beam_owner: Vec<usize> = (0..names.len())
            .map(|k| world.beam_owner(k).unwrap_or(0))
            .collect();
        Ok(RunState {
            wire,
            reply,
            sides,
            delivered: Vec::with_capacity(2 * protocol::MAX_ENCODED),
            raw_reply: Vec::with_capacity(2 * protocol::MAX_ENCODED),
            dec: StreamDecoder::new(),
            tally,
            log,
            csv,
            sec: SecondaryCount::default(),
            thrust,
            beam_owner,
            truth: TruthFooter {
                truth_um: s.truth.primary.com_offset_m.map(|x| x * UM_PER_M),
                beams: names.iter().map(|n| BeamReport::named(n)).collect(),
                links_relative: world
                    .link_names()
                    .iter()
                    .map(|n| LinkRelative {
                        link: (*n).into(),
                        max_relative_nrad: 0.0,
                    })
                    .collect(),
                faults: crate::report::FaultReport {
                    injected: s.truth.faults.iter().map(InjectedFault::of).collect(),
                    detected: Vec::new(),
                },
                ..TruthFooter::default()
            },
            tilts: vec![Default::default(); names.len()],
            series: opts.record_series.then(|| RunSeries {
                beam_names: names.iter().map(|n| (*n).into()).collect(),
                ..RunSeries::default()
            }),
            non_finite: None,
            bound: CrBound::new(BoundModel::primary(&s.truth, world.beam2_azimuth_rad(0)))?,
            export: None,
        })
    }
}

/// The telemetry log (its header written) and the truth CSV (its header
/// row written); they appear at their paths only when complete (see
/// `output`).
fn open_outputs(
    s: &Scenario,
    opts: &RunOptions,
) -> Result<(Option<Log>, Option<AtomicFile>), SimError> {
    let header = s.to_toml()?;
    let outputs: Vec<&Path> = opts
        .log
        .iter()
        .chain(&opts.truth_csv)
        .chain(&opts.export_telemetry)
        .map(|p| p.as_path())
        .collect();
    check_distinct(&[], &outputs)?;
    let log = match &opts.log {
        Some(p) => Some(LogWriter::sealed(
            AtomicFile::create(p)?,
            &header,
            opts.seal_key.as_ref(),
        )?),
        None => None,
    };
    let csv = match &opts.truth_csv {
        Some(p) => {
            let mut w = AtomicFile::create(p)?;
            write_truth_csv_header(&mut w).map_err(|e| OutputError::write(p, e))?;
            Some(w)
        }
        None => None,
    };
    Ok((log, csv))
}

impl RunState {
    /// After a step: stop (`None`) on a truth gone non-finite; else fold the
    /// pointing into the footer, write the truth CSV row, keep the series,
    /// and return the pointing now.
    fn record_truth(
        &mut self,
        world: &World,
        theta_max: f64,
    ) -> Result<Option<PointingTruth>, SimError> {
        let p = world.pointing();
        if let Some(what) = non_finite_truth(world, &p) {
            self.non_finite = Some(format!("{what} at t = {:.1} s", world.t_s()));
            return Ok(None);
        }
        let tilts = record_pointing(
            &mut self.truth,
            &self.beam_owner,
            &p,
            theta_max,
            world.t_s(),
        );
        for (h, b) in self.tilts.iter_mut().zip(p.beams()) {
            h.add(b.total_rad * NRAD_PER_RAD);
        }
        if let Some(w) = self.csv.as_mut() {
            world
                .truth_row()
                .write_csv(w)
                .map_err(|source| SimError::Io {
                    what: format!("truth CSV row at t = {:.1} s", world.t_s()),
                    source,
                })?;
        }
        if let Some(sr) = self.series.as_mut() {
            sr.t_s.push(world.t_s());
            sr.tilt_nrad.push(tilts);
            sr.beam_tilt_nrad
                .push(p.beam.map(|b| b.total_rad * NRAD_PER_RAD));
        }
        Ok(Some(p))
    }

    /// Fold the step that just ended into the bound: its sample is the
    /// one the next sensor frame carries, averaging `avg_omega_dot` and the
    /// noise of the thrusters `thrust[0]` fired over it.
    fn add_to_bound(&mut self, world: &World, omega_start_rad_s: [f64; 3]) -> Result<(), SimError> {
        self.bound.add(&ExecutedStep {
            t_s: world.t_s(),
            omega_dot_rad_s2: world.primary_avg_omega_dot_rad_s2(),
            omega_start_rad_s,
            omega_end_rad_s: primary_rate_rad_s(world),
            thrust_n: &self.thrust[0],
        })?;
        Ok(())
    }

    /// Seal the log with the truth footer, commit the outputs, and say how
    /// the run ended.
    fn finish(
        mut self,
        s: &Scenario,
        steps: u64,
        sim_s: f64,
        started: Instant,
    ) -> Result<RunResult, SimError> {
        self.truth.secondary_frames_rejected = self.sec.rejected;
        for (i, side) in self.sides.iter().enumerate() {
            self.truth.link.side_mut(i).link = side.channel.counts();
        }
        self.truth.bound_um = self.bound.sigma_l_um()?;
        if let Some(l) = self.log.take() {
            let footer = serde_json::to_string(&self.truth).map_err(SimError::Footer)?;
            l.finish(&footer)?.commit()?;
        }
        if let Some(w) = self.csv.take() {
            w.commit()?;
        }
        if let Some(x) = self.export.take() {
            x.commit()?;
        }
        let wall_s = started.elapsed().as_secs_f64();
        let mut summary = self.tally.summary(s, &self.truth, sim_s, wall_s);
        if let Some(why) = self.non_finite.take() {
            summary.status = RunStatus::TruthNonFinite(why);
        } else if summary.status.is_ok() && steps > 0 {
            let mut idle = self.sec.idle.iter().skip(1).take(self.sides.len() - 1);
            if let Some(i) = idle.position(|n| *n >= steps) {
                summary.status = RunStatus::ConfigRefused(format!(
                    "the {}'s flight software answered every frame idle: it did not take its configuration",
                    craft_name(i + 1)
                ));
            }
        }
        let mut series = self.series.take();
        if let Some(sr) = series.as_mut() {
            sr.estimates = self.tally.estimates.take().unwrap_or_default();
        }
        Ok(RunResult {
            summary,
            series,
            tilt_histograms: std::mem::take(&mut self.tilts),
        })
    }

    /// Send spacecraft `i` its sensor frame of step `k` (a restart due
    /// first, and its configuration again if it asked), take its command
    /// (when none comes, the last one's plan for this step flies, or
    /// nothing: see [`Flown`]), count and log.
    fn sensor_exchange<L: FswLink>(
        &mut self,
        links: &mut [L],
        i: usize,
        k: u64,
        t_ns: u64,
        smp: &SensorSample,
    ) -> Result<(), SimError> {
        let t_s = t_ns as f64 * 1e-9;
        let link = links
            .get_mut(i)
            .ok_or_else(|| SimError::Link("no link".into()))?;
        self.restart_if_due(link, i, t_s)?;
        let seq = u32::try_from(k).unwrap_or(u32::MAX);
        let early_command = self.send_config_if_asked(link, i, t_s, seq)?;
        // The link's clock and numbering, not the truth's float time.
        let flown = self.sides.get(i).map_or_else(Default::default, |d| d.flown);
        let frame = Frame::Sensor(SensorFrame {
            seq,
            t_ns,
            flown,
            ..*smp
        });
        self.wire.encode(&frame)?;
        self.carry(link, i, t_s)?;
        let got_command = self.take_replies(i, seq) || early_command;
        self.fly_without_command(i, seq, got_command);
        if i == 0 {
            self.tally.frames_sent += 1;
            if !got_command {
                self.tally.reject(
                    "no command in reply (the step flew the plan of the one before, or nothing)",
                );
            }
        } else if !got_command {
            self.sec.rejected += 1;
        }
        Ok(())
    }

    /// The burst in `self.wire` through spacecraft `i`'s link to its flight
    /// software and its reply back into `self.reply`; the primary's log
    /// gets what reached the flight software and what it answered.
    fn carry<L: FswLink>(&mut self, link: &mut L, i: usize, t_s: f64) -> Result<(), SimError> {
        self.reply.clear();
        let Some(ch) = self.sides.get_mut(i).map(|d| &mut d.channel) else {
            return Err(SimError::Link("no link".into()));
        };
        if ch.is_clean() {
            link.exchange(self.wire.bytes(), &mut self.reply)?;
            if let Some(x) = self.export.as_mut() {
                x.exchange(i, self.wire.bytes(), &self.reply)?;
            }
            if i == 0 {
                if let Some(l) = self.log.as_mut() {
                    l.frames(self.wire.bytes())?;
                    l.frames(&self.reply)?;
                }
            }
            return Ok(());
        }
        self.delivered.clear();
        ch.uplink(t_s, self.wire.bytes(), &mut self.delivered);
        self.raw_reply.clear();
        if !self.delivered.is_empty() {
            link.exchange(&self.delivered, &mut self.raw_reply)?;
        }
        ch.downlink(t_s, &self.raw_reply, &mut self.reply);
        if let Some(x) = self.export.as_mut() {
            x.exchange(i, &self.delivered, &self.raw_reply)?;
        }
        if i == 0 {
            if let Some(l) = self.log.as_mut() {
                l.frames(&self.delivered)?;
                l.frames(&self.raw_reply)?;
            }
        }
        Ok(())
    }

    /// A restart due by `t_s` loses the flight software's state.
    fn restart_if_due<L: FswLink>(
        &mut self,
        link: &mut L,
        i: usize,
        t_s: f64,
    ) -> Result<(), SimError> {
        let Some(due) = self.sides.get_mut(i).map(|d| &mut d.restarts_s) else {
            return Ok(());
        };
        if due.first().is_some_and(|t| *t <= t_s) {
            due.remove(0);
            link.restart()?;
            self.truth.link.side_mut(i).restarts_s.push(t_s);
        }
        Ok(())
    }

    /// A flight software that asked for its configuration
    /// (`CONFIG_NEEDED`) gets the one it was first given, again at most
    /// every [`CONFIG_RETRY_S`] while it keeps asking. Whether a command
    /// came back with it (one held back on the link comes out behind any
    /// burst).
    fn send_config_if_asked<L: FswLink>(
        &mut self,
        link: &mut L,
        i: usize,
        t_s: f64,
        seq: u32,
    ) -> Result<bool, SimError> {
        let Some(side) = self.sides.get_mut(i) else {
            return Ok(false);
        };
        let last = side.config_sent_s;
        if !side.config_due || last.is_some_and(|t| t_s - t < CONFIG_RETRY_S - 1e-9) {
            return Ok(false);
        }
        self.wire.load(&side.config_bytes);
        side.config_due = false;
        side.config_sent_s = Some(t_s);
        self.carry(link, i, t_s)?;
        if i == 0 {
            self.tally.frames_sent += 1;
        }
        self.truth.link.side_mut(i).configs_resent_s.push(t_s);
        Ok(self.take_replies(i, seq))
    }

    /// A step whose command did not come flies the fallback of the last
    /// command taken by the steps since it (see [`Flown`]): its plan for
    /// the step after it, its brake the [`protocol::BRAKE_STEPS`] steps
    /// after that, its hold up to
    /// [`protocol::FALLBACK_STEPS`] after it, then nothing; the next
    /// sensor frame says which.
    fn fly_without_command(&mut self, i: usize, seq: u32, got_command: bool) {
        let (Some(side), Some(thrust)) = (self.sides.get_mut(i), self.thrust.get_mut(i)) else {
            return;
        };
        // The newest first: the next sensor frame closes this step.
        side.flown.rotate_right(1);
        let now = &mut side.flown[0];
        if got_command {
            *now = Flown::Command;
            return;
        }
        let report = self.truth.link.side_mut(i);
        let age = side.last_command_seq.and_then(|q| seq.checked_sub(q));
        let (brake_end, hold_end) = (protocol::BRAKE_STEPS + 1, protocol::FALLBACK_STEPS);
        let fallback = match age {
            Some(1) => Some((&side.next_thrust_n, Flown::Next)),
            Some(a) if (2..=brake_end).contains(&a) => Some((&side.brake_thrust_n, Flown::Brake)),
            Some(a) if (brake_end + 1..=hold_end).contains(&a) => {
                Some((&side.hold_thrust_n, Flown::Hold))
            }
            _ => None,
        };
        if let Some((t, flew)) = fallback.filter(|(t, _)| !t.is_empty()) {
            apply(thrust, t);
            *now = flew;
            if flew == Flown::Next {
                report.steps_on_next += 1;
            } else {
                report.steps_on_hold += 1;
            }
        } else {
            apply(thrust, &[]);
            *now = Flown::Nothing;
            report.steps_without_thrust += 1;
        }
    }

    /// Decode the reply of spacecraft `i` to its sensor frame `seq`, apply
    /// its command; whether one came. Only the command answering `seq` is
    /// applied, once: a duplicate, or one for an earlier step that the link
    /// held back, is counted and not applied, nor are the frames after it.
    fn take_replies(&mut self, i: usize, seq: u32) -> bool {
        let mut got_command = false;
        // The estimate and fault frames that follow an ignored command are
        // its, and are ignored with it.
        let mut ignoring = false;
        if self.sides.get(i).is_none() {
            return false;
        }
        // Each frame by reference where it was decoded
        // (`StreamDecoder::push_each`): a `Frame` returned by value moved
        // its 2 KiB twice per reply.
        self.dec.push_each(&self.reply, |f| {
            let Some(side) = self.sides.get_mut(i) else {
                return;
            };
            if let Ok(Frame::Command(c)) = f {
                ignoring = c.seq != seq || side.last_command_seq == Some(seq);
            }
            if ignoring && f.is_ok() {
                if matches!(f, Ok(Frame::Command(_))) {
                    self.truth.link.side_mut(i).commands_ignored += 1;
                }
                return;
            }
            if let Ok(Frame::Command(c)) = f {
                side.last_command_seq = Some(c.seq);
                side.next_thrust_n.clear();
                side.next_thrust_n.extend_from_slice(&c.next_thrust_n);
                let widen = |t: &[f32]| t.iter().map(|f| f64::from(*f)).collect();
                side.brake_thrust_n = widen(&c.brake_thrust_n);
                side.hold_thrust_n = widen(&c.hold_thrust_n);
                side.config_due |= c.flags & command_flags::CONFIG_NEEDED != 0;
            }
            if f.is_err() && !side.channel.is_clean() {
                self.truth.link.side_mut(i).replies_undecodable += 1;
            }
            if i == 0 {
                if let Some(t) = self.tally.received(f) {
                    got_command = true;
                    apply(&mut self.thrust[0], t);
                }
            } else {
                match f {
                    Ok(Frame::Fault(fault)) => {
                        self.truth
                            .faults
                            .detected
                            .push(DetectedFault::of(craft_name(i), fault));
                    }
                    Ok(Frame::Command(c)) => {
                        got_command = true;
                        if let Some(n) = self.sec.idle.get_mut(i) {
                            *n += u64::from(c.mode == Mode::Idle);
                        }
                        if c.flags & command_flags::INPUT_REJECTED != 0 {
                            self.sec.rejected += 1;
                        }
                        if let Some(t) = self.thrust.get_mut(i) {
                            apply(t, &c.thrust_n);
                        }
                    }
                    Ok(_) => {}
                    Err(_) => self.sec.rejected += 1,
                }
            }
        });
        got_command
    }
}

/// Fold the pointing of one step into the footer's maxima, per beam
/// (`beam_owner[k]` the spacecraft of beam `k`) and per spacecraft class:
/// the primary's beams, and those of the spacecraft that only hold. The
/// worst tilt of each class, nrad.
fn record_pointing(
    truth: &mut TruthFooter,
    beam_owner: &[usize],
    p: &PointingTruth,
    theta_max: f64,
    t_s: f64,
) -> TiltPair {
    let mut tilts = TiltPair::default();
    for ((b, report), owner) in p.beams().iter().zip(&mut truth.beams).zip(beam_owner) {
        let nrad = b.total_rad * NRAD_PER_RAD;
        let class = if *owner == 0 {
            &mut tilts.primary
        } else {
            &mut tilts.secondary
        };
        *class = class.max(nrad);
        report.max_tilt_nrad = report.max_tilt_nrad.max(nrad);
        if b.total_rad > theta_max {
            report.samples_over_limit += 1;
            report.over_limit_s = Some(report.over_limit_s.map_or([t_s, t_s], |[f, _]| [f, t_s]));
            truth.samples_over_limit += 1;
            truth.over_limit_s.note(usize::from(*owner != 0), t_s);
        }
    }
    truth.max_tilt_nrad.primary = truth.max_tilt_nrad.primary.max(tilts.primary);
    truth.max_tilt_nrad.secondary = truth.max_tilt_nrad.secondary.max(tilts.secondary);
    truth.max_relative_nrad = truth.max_relative_nrad.max(p.relative_rad * NRAD_PER_RAD);
    for (r, link) in p.links_relative_rad().iter().zip(&mut truth.links_relative) {
        link.max_relative_nrad = link.max_relative_nrad.max(r * NRAD_PER_RAD);
    }
    tilts
}

/// The primary's true body rate, rad/s (NaN, which the bound refuses, if
/// there were no primary).
fn primary_rate_rad_s(world: &World) -> [f64; 3] {
    world
        .plant(0)
        .map_or([f64::NAN; 3], |p| p.attitude.omega_rad_s.into())
}

/// What part of the truth went non-finite, if any.
fn non_finite_truth(world: &World, p: &PointingTruth) -> Option<String> {
    if !p.beams().iter().all(|b| b.total_rad.is_finite()) {
        return Some("beam tilt".into());
    }
    for which in 0..world.craft_count() {
        let plant = world.plant(which)?;
        let a = &plant.attitude;
        if !(a.q_bn.coords.iter().all(|x| x.is_finite())
            && a.omega_rad_s.iter().all(|x| x.is_finite()))
        {
            return Some(format!("{} attitude", craft_name(which)));
        }
        if !(plant.orbit.r_m.iter().all(|x| x.is_finite())
            && plant.orbit.v_m_s.iter().all(|x| x.is_finite()))
        {
            return Some(format!("{} orbit", craft_name(which)));
        }
    }
    None
}

/// Copy a command's thrusts into the held command; a short (idle) command
/// leaves the thrusters it does not name off.
fn apply(held: &mut [f64], thrust_n: &[f64]) {
    for (i, h) in held.iter_mut().enumerate() {
        *h = thrust_n.get(i).copied().unwrap_or(0.0);
    }
}
