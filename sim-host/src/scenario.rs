//! Scenarios: one file configures both the truth and the flight software.
//!
//! A scenario is TOML (`comcal scenarios show NAME` prints one; `--scenario
//! FILE.toml` reads one back). The onboard configuration frame is derived
//! from it, so the two sides cannot disagree about the layout, the inertia or
//! the noise the onboard filters assume.

use crate::truth::faults::{FaultKind, FaultSpec, Sensor, Spacecraft};
use crate::truth::TruthConfig;
use protocol::units::{UM_PER_M, UN_PER_N};
use protocol::{
    AxisExcitation, DynOmegaDotSource, ExcitationChannel, ExcitationWindow, FusionWeights,
    OmegaDotSource, Waveform,
};
use serde::{Deserialize, Serialize};

pub mod text;
pub mod twins;

/// Float type the flight software runs in: the wire's type.
pub use protocol::FloatType as FswFloat;

/// The onboard tuning a scenario sets: the very type the config frame
/// carries (its `[onboard]` table).
pub use protocol::OnboardTuning as OnboardSettings;

/// A complete scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name (built-in or from the file).
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// Master seed of every random stream.
    pub seed: u64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Truth models.
    pub truth: TruthConfig,
    /// Flight software settings (what the config frame carries besides the
    /// vehicle, its ephemeris and its sensors' noise, which follow from the
    /// truth).
    pub onboard: OnboardSettings,
}

/// Why a scenario cannot be used.
#[derive(Debug)]
pub enum ScenarioError {
    /// No built-in scenario has this name.
    Unknown(String),
    /// The scenario file could not be read.
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the schema.
    Parse(toml::de::Error),
    /// The scenario could not be written as TOML.
    Write(toml::ser::Error),
    /// A value is out of range: its table path and the allowed range.
    Invalid {
        /// Table path, e.g. `truth.primary.thrusters[3].dir`.
        path: String,
        /// The range it must lie in.
        allowed: String,
        /// The value found, when it helps to see it.
        got: Option<String>,
    },
    /// The truth models refused their configuration.
    Truth(Box<crate::truth::TruthError>),
    /// A spacecraft's flight software refused its configuration.
    Refused {
        /// Which spacecraft (`primary`, `secondary`).
        spacecraft: &'static str,
        /// The flight software's reason.
        reason: fsw::OnboardError,
    },
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unknown(n) => {
                let names: Vec<String> = builtins().into_iter().map(|s| s.name).collect();
                let hint = crate::suggest::suggestion(n, names.iter().map(String::as_str));
                write!(
                    f,
                    "no built-in scenario '{n}' (see `comcal scenarios`; a file must end in .toml){hint}"
                )
            }
            Self::Read { path, .. } => write!(f, "scenario file {path}: cannot read it"),
            Self::Parse(_) => f.write_str("scenario file does not match the scenario schema"),
            Self::Write(_) => f.write_str("scenario cannot be written as TOML"),
            Self::Invalid { path, allowed, got } => {
                write!(f, "scenario: {path}: must be {allowed}")?;
                match got {
                    Some(g) => write!(f, ", got {g}"),
                    None => Ok(()),
                }
            }
            Self::Truth(_) => f.write_str("scenario refused by the truth models"),
            Self::Refused { spacecraft, .. } => {
                write!(f, "scenario refused by the {spacecraft}'s flight software")
            }
        }
    }
}

impl std::error::Error for ScenarioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Read { source, .. } => Some(source),
            Self::Parse(e) => Some(e),
            Self::Write(e) => Some(e),
            Self::Truth(e) => Some(e.as_ref()),
            Self::Refused { reason, .. } => Some(reason),
            Self::Unknown(_) | Self::Invalid { .. } => None,
        }
    }
}

const fn axis(waveform: Waveform, amplitude: f64, period_s: f64, start_s: f64) -> AxisExcitation {
    AxisExcitation {
        waveform,
        amplitude,
        period_s,
        phase_rad: 0.0,
        start_s,
        ramp_s: 0.0,
    }
}

/// Torque amplitude of a cosine that, applied from rest, swings the axis
/// between 0 and `peak_rad`: theta = (tau/J)/Omega^2 (1 - cos Omega t), so
/// the peak is 2 tau / (J Omega^2).
pub fn cosine_torque_for_peak_nm(peak_rad: f64, inertia_kg_m2: f64, period_s: f64) -> f64 {
    let omega = 2.0 * std::f64::consts::PI / period_s;
    0.5 * peak_rad * inertia_kg_m2 * omega * omega
}

/// The paper-consistent default (docs/design.md, "Scenarios").
pub fn paper() -> Scenario {
    let truth = TruthConfig::default();
    let j = truth.primary.inertia_kg_m2;
    let pitch = cosine_torque_for_peak_nm(5e-9, j[1][1], 1.70);
    let yaw = cosine_torque_for_peak_nm(5e-9, j[2][2], 1.27);
    Scenario {
        name: "paper".into(),
        description: "Paper-consistent: roll cosine 2e-4 N m at 16 s, pitch and yaw cosines at 1.70 s and 1.27 s (5 nrad peak each), 0.3 uN thrust noise, d = 200 um".into(),
        seed: 1,
        duration_s: 3600.0,
        truth,
        onboard: OnboardSettings {
            excitation: [
                axis(Waveform::Cosine, 2.0e-4, 16.0, 20.0),
                axis(Waveform::Cosine, pitch, 1.70, 30.0),
                axis(Waveform::Cosine, yaw, 1.27, 40.0),
            ],
            ..OnboardSettings::paper()
        },
    }
}

fn variant(name: &str, description: impl Into<String>, f: impl FnOnce(&mut Scenario)) -> Scenario {
    let mut s = paper();
    s.name = name.into();
    s.description = description.into();
    f(&mut s);
    s
}

fn table1(waveform: Waveform, name: &str) -> Scenario {
    variant(
        name,
        format!("Table 1: u = 100 uN {waveform:?} on a pitch couple (2e-4 N m), period 16 s, MPC on; no roll or yaw"),
        |s| {
            s.onboard.excitation = [
                axis(Waveform::Off, 0.0, 16.0, 0.0),
                axis(waveform, 2.0e-4, 16.0, 20.0),
                axis(Waveform::Off, 0.0, 16.0, 0.0),
            ];
            s.duration_s = 600.0;
        },
    )
}

/// Beyond the paper: pitch and yaw in quadrature at one period, so the beam
/// cones at a constant tilt `radius_rad` instead of peaking at the vector
/// sum of two offset cosines. Both channels are sines with a linear ramp
/// (a ramped sine leaves no mean rate, a ramped cosine would drift), the
/// yaw one started a quarter period later.
pub fn coning(radius_rad: f64, period_s: f64) -> Scenario {
    let mut s = paper();
    let j = s.truth.primary.inertia_kg_m2;
    let omega = 2.0 * std::f64::consts::PI / period_s;
    let a = radius_rad * omega * omega;
    let ramp = |mut x: AxisExcitation| {
        x.ramp_s = 30.0;
        x
    };
    s.onboard.excitation[1] = ramp(axis(Waveform::Sine, a * j[1][1], period_s, 30.0));
    s.onboard.excitation[2] = ramp(axis(
        Waveform::Sine,
        a * j[2][2],
        period_s,
        30.0 + 0.25 * period_s,
    ));
    s
}

/// Every built-in scenario.
pub fn builtins() -> Vec<Scenario> {
    let mut v = vec![
        paper(),
        variant(
            "paper-literal",
            "The paper at its word: u = 100 cos(2 pi t/16) uN couples on all axes, measured omega_dot, per-sample inversion, fixed s1/s2 fusion",
            |s| {
                s.onboard.excitation = [
                    axis(Waveform::Cosine, 2.0e-4, 16.0, 20.0),
                    axis(Waveform::Cosine, 2.0e-4, 16.0, 30.0),
                    axis(Waveform::Cosine, 2.0e-4, 16.0, 40.0),
                ];
                s.onboard.omega_dot_source = OmegaDotSource::Measured;
                s.onboard.per_sample_inversion = true;
                s.onboard.fusion = FusionWeights::Fixed {
                    s1_m: 1e-6,
                    s2_m: 1e-5,
                };
            },
        ),
        {
            let mut s = coning(7e-9, 0.8);
            s.name = "coning".into();
            s.description = "Beyond the paper: pitch/yaw coning at 7 nrad constant tilt, 0.8 s period, roll as in paper".into();
            s
        },
        variant(
            "glitches",
            "Paper scenario plus accelerometer glitches: 1 sample in 1000 carries a 300-sigma spike (the outliers of figure 13)",
            |s| {
                s.truth.noise.accel_glitch_rate = 1e-3;
                s.truth.noise.accel_glitch_m_s2 = 300.0 * s.truth.noise.accel_m_s2;
            },
        ),
        variant(
            "paper-triangle",
            "The paper's maneuver flown in the three-spacecraft triangle: every spacecraft keeps two links, and the primary's roll cosine tilts its second beam (the MPC must cut it)",
            |s| s.truth.constellation = crate::truth::Constellation::Triangle,
        ),
        table1(Waveform::Cosine, "table1-cosine"),
        table1(Waveform::Sine, "table1-sine"),
        table1(Waveform::Square, "table1-square"),
    ];
    v.extend(table3());
    v.extend(table4());
    let designed = designed();
    let faults = faults(&designed);
    let dual = dual_channel(&designed);
    let twins = twins(&designed);
    v.extend(designed);
    v.extend(twins);
    v.extend(faults);
    v.extend(dual);
    let derived = experiment_variants(&v);
    v.extend(derived);
    v
}

/// The cells of the result tables that are not one of the scenarios above
/// (table 4's designed maneuver at each offset, table 5's variants of
/// `glitches`), built in so that the command each table row gives runs
/// as it reads. A base that is missing leaves its variants out.
fn experiment_variants(all: &[Scenario]) -> Vec<Scenario> {
    let find = |name: &str| all.iter().find(|s| s.name == name).cloned();
    let mut v = Vec::new();
    if let Some(optimal) = find("optimal") {
        for name in ["table4-neg150", "table4-250", "table4-mixed"] {
            let Some(paper) = find(name) else { continue };
            let mut s = optimal.clone();
            s.truth.primary.com_offset_m = paper.truth.primary.com_offset_m;
            s.name = format!("optimal-{}", name.trim_start_matches("table4-"));
            s.description = format!("Table 4: optimal with the COM offset of {name}");
            v.push(s);
        }
    }
    let (Some(base), Some(literal), Some(optimal)) =
        (find("glitches"), find("paper-literal"), find("optimal"))
    else {
        return v;
    };
    v.extend(glitches_variants(&base, &literal, &optimal));
    v
}

/// Table 5's variants of its base (`glitches`): the paper's algorithm on
/// it, without outlier removal, without drift removal, the large
/// GRACE-style maneuver with no pointing limit, and the designed maneuver
/// on its glitches.
fn glitches_variants(
    base: &Scenario,
    paper_literal: &Scenario,
    optimal: &Scenario,
) -> [Scenario; 5] {
    let b = &base.name;
    let mut literal = base.clone();
    literal.name = format!("{b}-paper-algorithm");
    literal.description = format!("Table 5: {b} estimated with the paper's algorithm (measured omega_dot, per-sample inversion, fixed s1/s2 fusion)");
    {
        let p = &paper_literal.onboard;
        let o = &mut literal.onboard;
        o.omega_dot_source = p.omega_dot_source;
        o.dyn_omega_dot_source = p.dyn_omega_dot_source;
        o.per_sample_inversion = p.per_sample_inversion;
        o.fusion = p.fusion;
    }
    let mut no_outlier = base.clone();
    no_outlier.name = format!("{b}-no-outlier-removal");
    no_outlier.description = format!("Table 5: {b} without outlier removal");
    no_outlier.onboard.outlier_significance = 0.0;
    let mut no_drift = base.clone();
    no_drift.name = format!("{b}-no-drift-removal");
    no_drift.description =
        format!("Table 5: {b} without drift removal (no alpha t, constant bias)");
    // Eq. 49 without its `alpha t`: the drift state pinned at zero and the
    // bias held constant (a walking bias would follow a drift).
    no_drift.onboard.prior_sigma_drift_m_s3 = 1e-20;
    no_drift.onboard.accel_bias_walk_m_s2_rt_s = 0.0;
    let mut designed = optimal.clone();
    designed.name = format!("optimal-{b}");
    designed.description = format!("Table 5: optimal with the accelerometer glitches of {b}");
    designed.truth.noise.accel_glitch_rate = base.truth.noise.accel_glitch_rate;
    designed.truth.noise.accel_glitch_m_s2 = base.truth.noise.accel_glitch_m_s2;
    [literal, no_outlier, no_drift, grace_large(base), designed]
}

/// The excitation of the GRACE-style row: every axis driven at the
/// thrusters' couple authority with a long period, the pointing limit and
/// the MPC off. What the 10 nrad limit costs is this row against the
/// designed maneuver; its tilt is what the accuracy would take.
fn grace_large(base: &Scenario) -> Scenario {
    let mut s = base.clone();
    s.name = format!("{}-grace-large", base.name);
    s.description = "Table 5: large maneuver with no pointing limit: 2e-4 N m square couples on every axis at once, 60/70/80 s periods started a quarter period in, MPC off".into();
    for (k, x) in s.onboard.excitation.iter_mut().enumerate() {
        x.waveform = Waveform::Square;
        x.amplitude = 2.0e-4;
        x.period_s = 60.0 + 10.0 * k as f64;
        // A quarter period in: the square starts with half a swing, so the
        // rate it builds has zero mean and the angle stays bounded (from
        // phase 0 the body would drift by tau T / (4 J) per second).
        x.phase_rad = std::f64::consts::FRAC_PI_2;
        x.start_s = 20.0;
        x.ramp_s = 0.0;
    }
    s.onboard.windows.clear();
    s.onboard.mpc_enabled = false;
    // The cone is the pointing limit the loop and the figures use; the
    // maneuver is allowed to leave it by orders of magnitude.
    s.onboard.theta_max_rad = 1e-3;
    s
}

/// The 1e-5 twin of each designed built-in (`scenario/twins.rs`).
fn twins(designed: &[Scenario]) -> Vec<Scenario> {
    let twin = |d: &Scenario| {
        let mut s = d.clone();
        s.name = twins::name(&d.name);
        s.description = twins::description(&d.name);
        twins::thrusters_at_twin_level(&mut s.truth, &mut s.onboard);
        s
    };
    designed.iter().map(twin).collect()
}

/// Where the dual-channel maneuvers hand the thrusters from the rotation
/// windows to the net-force windows, s: the last 600 s go to a net force,
/// 300 s along X (which shows `d_y` and `d_z`), then 300 s along Y (`d_x`).
pub const DUAL_CHANNEL_SPLIT_S: f64 = 3000.0;
/// The two channels time-shared (docs/design.md, "The net-force
/// channel"): the default maneuver's rotation windows compressed into
/// `20..DUAL_CHANNEL_SPLIT_S`, then net-force square waves, with the
/// attitude-response dynamics model on and the thrusters' errors drawn and
/// known to the level each scenario states.
fn dual_channel(designed: &[Scenario]) -> Vec<Scenario> {
    let Some(optimal) = designed.iter().find(|s| s.name == "optimal") else {
        return Vec::new();
    };
    [
        (
            "dual-channel",
            1e-5,
            1e-5,
            "thrusters aligned to 1e-5 rad and scaled to 1e-5, and known so",
        ),
        (
            "dual-channel-misaligned",
            1e-3,
            1e-2,
            "thrusters misaligned by 1e-3 rad and scaled by 1e-2 (1-sigma), known only to that level",
        ),
    ]
    .into_iter()
    .map(|(name, mis, scale, what)| {
        let mut s = optimal.clone();
        s.name = name.into();
        s.description = format!(
            "Both channels, time-shared: the optimal rotation windows over {a:.0}-{split:.0} s, then {f:.0} uN net-force square waves ({p:.0} s) along X and Y; attitude-response dynamics model; {what}",
            a = EXCITATION_START_S,
            split = DUAL_CHANNEL_SPLIT_S,
            f = NET_FORCE_N * UN_PER_N,
            p = NET_FORCE_PERIOD_S,
        );
        for sc in [&mut s.truth.primary, &mut s.truth.secondary] {
            sc.thruster_misalignment_rad = mis;
            sc.thruster_scale_sigma = scale;
        }
        s.onboard.thruster_misalignment_known_rad = mis;
        s.onboard.thruster_scale_known = scale;
        s.onboard.dyn_omega_dot_source = DynOmegaDotSource::AttitudeResponse;
        time_share(&mut s.onboard.windows, DUAL_CHANNEL_SPLIT_S, s.duration_s);
        s
    })
    .chain(std::iter::once({
        let mut s = optimal.clone();
        s.name = "net-force".into();
        s.description = format!(
            "The net-force channel alone: {f:.0} uN square waves ({p:.0} s) along X over {a:.0}-{m:.0} s, then along Y, no rotation; attitude-response dynamics model; exact thrusters",
            f = NET_FORCE_N * UN_PER_N,
            p = NET_FORCE_PERIOD_S,
            a = EXCITATION_START_S,
            m = 0.5 * (EXCITATION_START_S + s.duration_s),
        );
        s.onboard.dyn_omega_dot_source = DynOmegaDotSource::AttitudeResponse;
        s.onboard.windows.clear();
        for w in net_force_windows(EXCITATION_START_S, s.duration_s) {
            let _ = s.onboard.windows.push(w);
        }
        s
    }))
    .collect()
}

/// Time the excitation starts, s: the attitude loop and its integral
/// action settle first.
pub const EXCITATION_START_S: f64 = 20.0;
/// Net-force square-wave amplitude of the net-force channel, N: two of the
/// benchmark layout's 100 uN thrusters pushing together.
pub const NET_FORCE_N: f64 = 2e-4;
/// Its period, s: slow against the attitude loop (0.4 rad/s) so that the
/// tilt sees `d x F_net` as a torque step the loop holds to under a
/// nanoradian, fast enough for five periods in 300 s.
pub const NET_FORCE_PERIOD_S: f64 = 60.0;
/// The net-force windows over `start_s..stop_s`: half along X (which shows
/// `d_y` and `d_z` in pitch and yaw), then half along Y (`d_x` in yaw), as
/// square waves with no ramp (a step of `d x F_net` is what the tilt must
/// see, and the loop holds it to under a nanoradian).
pub fn net_force_windows(start_s: f64, stop_s: f64) -> [ExcitationWindow; 2] {
    let mid = 0.5 * (start_s + stop_s);
    [
        (ExcitationChannel::ForceX, start_s, mid),
        (ExcitationChannel::ForceY, mid, stop_s),
    ]
    .map(|(channel, a, b)| ExcitationWindow {
        channel,
        waveform: Waveform::Square,
        amplitude: NET_FORCE_N,
        period_s: NET_FORCE_PERIOD_S,
        phase_rad: 0.0,
        start_s: a,
        stop_s: b,
        ramp_periods: 0,
        noise_weights: [0.0; 3],
    })
}

/// Compress the windows' schedule from `20..end` into `20..split_s` (an
/// open end closes at `split_s`), then give the rest of `duration_s` to
/// the net-force windows, half along X and half along Y.
fn time_share(
    windows: &mut heapless::Vec<ExcitationWindow, { protocol::MAX_WINDOWS }>,
    split_s: f64,
    duration_s: f64,
) {
    let end_s = windows
        .iter()
        .flat_map(|w| [w.start_s, w.stop_s])
        .filter(|t| t.is_finite())
        .fold(split_s, f64::max);
    let k = (split_s - EXCITATION_START_S) / (end_s.max(split_s) - EXCITATION_START_S);
    let squeeze = |t: f64| EXCITATION_START_S + (t - EXCITATION_START_S) * k;
    for w in windows.iter_mut() {
        w.start_s = squeeze(w.start_s);
        w.stop_s = if w.stop_s.is_finite() {
            squeeze(w.stop_s)
        } else {
            split_s
        };
    }
    for w in net_force_windows(split_s, duration_s) {
        // Room for both is checked by the unit test on the built-ins.
        let _ = windows.push(w);
    }
}

/// When the built-in faults start, s: mid-maneuver.
pub const FAULT_START_S: f64 = 1800.0;

/// A fault on the primary.
fn on_primary(kind: FaultKind, start_s: f64, duration_s: Option<f64>) -> FaultSpec {
    FaultSpec {
        kind,
        spacecraft: Spacecraft::Primary,
        start_s,
        duration_s,
    }
}

/// 10 s dropouts of the primary's gyro, accelerometer, tilt sensor and
/// star tracker, 100 s apart from `t0`.
fn primary_dropouts(t0: f64) -> Vec<FaultSpec> {
    [Sensor::Gyro, Sensor::Accel, Sensor::Tilt, Sensor::Star]
        .iter()
        .enumerate()
        .map(|(i, &sensor)| {
            on_primary(
                FaultKind::SensorDropout { sensor },
                t0 + 100.0 * i as f64,
                Some(10.0),
            )
        })
        .collect()
}

/// A bad link on both spacecraft, both ways, over the whole run.
fn link_noise_everywhere() -> Vec<FaultSpec> {
    [Spacecraft::Primary, Spacecraft::Secondary]
        .into_iter()
        .map(|spacecraft| FaultSpec {
            kind: FaultKind::LinkNoise {
                loss: 0.01,
                bit_flip_per_byte: 1e-4,
                duplicate: 0.005,
                reorder: 0.005,
            },
            spacecraft,
            start_s: 0.0,
            duration_s: None,
        })
        .collect()
}

/// Fault scenarios on the default maneuver (one of `designed`).
fn faults(designed: &[Scenario]) -> Vec<Scenario> {
    let Some(optimal) = designed.iter().find(|s| s.name == "optimal") else {
        return Vec::new();
    };
    let with = |name: &str, description: String, faults: Vec<FaultSpec>| {
        let mut s = optimal.clone();
        s.name = name.into();
        s.description = description;
        s.truth.faults = faults;
        s
    };
    let t0 = FAULT_START_S;
    let more = crate::fault_builtins::fault_builtins(t0, optimal.truth.dt_s)
        .into_iter()
        .filter_map(|b| {
            let mut s = designed.iter().find(|s| s.name == b.base)?.clone();
            s.name = b.name.into();
            s.description = b.description;
            s.truth.faults = b.faults;
            Some(s)
        });
    let mut spikes = with(
        "fault-accel-spikes",
        "optimal with accelerometer spikes: 1% of samples carry a 50-sigma spike on each axis"
            .into(),
        Vec::new(),
    );
    spikes.truth.noise.accel_glitch_rate = 0.01;
    spikes.truth.noise.accel_glitch_m_s2 = 50.0 * spikes.truth.noise.accel_m_s2;
    vec![
        spikes,
        with(
            "fault-thruster-stuck-on",
            format!("optimal with the primary's thruster 0 stuck on at its maximum from {t0} s"),
            vec![on_primary(FaultKind::ThrusterStuckOn { thruster: 0 }, t0, None)],
        ),
        with(
            "fault-thruster-stuck-off",
            format!("optimal with the primary's thruster 0 stuck off from {t0} s"),
            vec![on_primary(FaultKind::ThrusterStuckOff { thruster: 0 }, t0, None)],
        ),
        with(
            "fault-thrust-noise-burst",
            format!("optimal with the primary's thruster 0 five times noisier over {t0}-{} s", t0 + 60.0),
            vec![on_primary(
                FaultKind::ThrustNoiseBurst {
                    thruster: 0,
                    factor: 5.0,
                },
                t0,
                Some(60.0),
            )],
        ),
        with(
            "fault-sensor-dropouts",
            format!(
                "optimal with 10 s dropouts of the primary's gyro, accelerometer, tilt sensor and star tracker from {t0}, {}, {} and {} s",
                t0 + 100.0,
                t0 + 200.0,
                t0 + 300.0
            ),
            primary_dropouts(t0),
        ),
        with(
            "fault-link-noise",
            "optimal over a bad link, both spacecraft, both ways, all run: 1% of frames lost, bit flips at 1e-4 per byte, 0.5% duplicated, 0.5% overtaken".into(),
            link_noise_everywhere(),
        ),
        with(
            "fault-fsw-restart",
            format!("optimal with the primary's flight software restarted at {t0} s (its state lost)"),
            vec![on_primary(FaultKind::FswRestart, t0, None)],
        ),
    ]
    .into_iter()
    .chain(more)
    .collect()
}

/// The designed maneuvers, as `comcal design` wrote them (CI regenerates
/// them and fails on any difference): `comcal design --thrust-noise-un X
/// --name NAME --out sim-host/scenarios/NAME.toml`, and for the triangle
/// `comcal design --triangle --thrust-noise-un 0.3 --name
/// optimal-triangle`.
const DESIGNED: [&str; 4] = [
    include_str!("../scenarios/optimal.toml"),
    include_str!("../scenarios/optimal-0.8un.toml"),
    include_str!("../scenarios/optimal-1.5un.toml"),
    include_str!("../scenarios/optimal-triangle.toml"),
];

/// The designed built-ins (a unit test checks every one parses and
/// validates, so none is dropped here in a build that passed its tests).
fn designed() -> Vec<Scenario> {
    DESIGNED
        .iter()
        .filter_map(|t| Scenario::from_toml(t).ok())
        .collect()
}

/// Table 3: the paper scenario at three thrust-noise levels.
fn table3() -> Vec<Scenario> {
    [
        ("table3-0.3un", 0.3e-6),
        ("table3-0.8un", 0.8e-6),
        ("table3-1.5un", 1.5e-6),
    ]
    .into_iter()
    .map(|(name, sigma)| {
        variant(
            name,
            format!(
                "Table 3: paper scenario at {:.1} uN thrust noise per thruster",
                sigma * UN_PER_N
            ),
            |s| {
                s.truth.primary.thrust_noise_n = sigma;
                s.truth.secondary.thrust_noise_n = sigma;
                // The loop is designed for its actuators: thrust-noise
                // jitter of a loop at natural frequency w goes as
                // sigma^2 / w^3, so a noisier actuator wants a faster loop
                // and a wider margin (measured at 1.5 uN: 0.4 rad/s and
                // 1.5 nrad let the holding secondary reach 9.9 nrad).
                let k = (sigma / 0.3e-6).sqrt();
                s.onboard.control_bandwidth_rad_s *= k;
                s.onboard.mpc_margin_rad *= k;
            },
        )
    })
    .collect()
}

/// Table 4: the paper scenario at three COM offsets.
fn table4() -> Vec<Scenario> {
    [
        ("table4-neg150", [-150e-6; 3]),
        ("table4-250", [250e-6; 3]),
        ("table4-mixed", [150e-6, 200e-6, 250e-6]),
    ]
    .into_iter()
    .map(|(name, d)| {
        variant(
            name,
            format!(
                "Table 4: paper scenario with d = [{:.0}, {:.0}, {:.0}] um",
                d[0] * UM_PER_M,
                d[1] * UM_PER_M,
                d[2] * UM_PER_M
            ),
            |s| {
                s.truth.primary.com_offset_m = d;
            },
        )
    })
    .collect()
}

/// The refusal of a file with more excitation windows than the flight
/// software holds, if that is why `text` did not parse: serde's own error
/// ("invalid length 7, expected a sequence") does not say the limit.
fn too_many_windows(text: &str) -> Option<ScenarioError> {
    let table: toml::Table = toml::from_str(text).ok()?;
    let n = table.get("onboard")?.get("windows")?.as_array()?.len();
    (n > protocol::MAX_WINDOWS).then(|| ScenarioError::Invalid {
        path: "onboard.windows".into(),
        allowed: format!("at most {} windows", protocol::MAX_WINDOWS),
        got: Some(n.to_string()),
    })
}

impl Scenario {
    /// Parse TOML.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| too_many_windows(text).unwrap_or(ScenarioError::Parse(e)))
    }

    /// Print as TOML. Infinite times are written as `inf`, which TOML allows.
    pub fn to_toml(&self) -> Result<String, ScenarioError> {
        toml::to_string(self).map_err(ScenarioError::Write)
    }

    /// Print as TOML with every key, defaults included (`comcal scenarios
    /// show`); reads back as the same scenario. TOML has no empty value, so
    /// the optional keys that are absent (no value at all) are named in a
    /// comment at the top with what their absence means.
    pub fn to_toml_every_key(&self) -> Result<String, ScenarioError> {
        let text = crate::truth::config::with_every_key(|| toml::to_string(self))
            .map_err(ScenarioError::Write)?;
        let mut absent = Vec::new();
        if self.truth.tertiary.is_none() {
            absent.push(
                "truth.tertiary: a triangle builds its third spacecraft as the secondary"
                    .to_string(),
            );
        }
        // Not `faults = []`: a `[[truth.faults]]` table appended to the
        // printed file would then be a duplicate key.
        if self.truth.faults.is_empty() {
            absent.push("truth.faults: no faults ([[truth.faults]] tables add them)".to_string());
        }
        for (i, f) in self.truth.faults.iter().enumerate() {
            if f.duration_s.is_none() {
                absent.push(format!(
                    "truth.faults[{i}].duration_s: the fault lasts to the end of the run"
                ));
            }
        }
        let mut out = String::new();
        for a in &absent {
            out.push_str(&format!("# absent: {a}\n"));
        }
        out.push_str(&text);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn designed_builtins_parse_and_validate() {
        let d = designed();
        assert_eq!(d.len(), DESIGNED.len());
        for s in &d {
            assert!(s.validate().is_ok(), "{}", s.name);
            assert!(!s.onboard.windows.is_empty(), "{}", s.name);
        }
        let names: Vec<&str> = d.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "optimal",
                "optimal-0.8un",
                "optimal-1.5un",
                "optimal-triangle"
            ]
        );
    }

    #[test]
    fn the_net_force_built_ins_fly_both_channels() {
        let all = builtins();
        for (name, rotation_windows) in [
            ("dual-channel", 4),
            ("dual-channel-misaligned", 4),
            ("net-force", 0),
        ] {
            let found = all.iter().find(|s| s.name == name);
            assert!(found.is_some(), "{name} is not built in");
            let Some(s) = found else { continue };
            assert!(s.validate().is_ok(), "{name}");
            assert_eq!(
                s.onboard.dyn_omega_dot_source,
                DynOmegaDotSource::AttitudeResponse
            );
            let w = &s.onboard.windows;
            assert_eq!(
                w.len(),
                rotation_windows + 2,
                "{name}: both force windows fit"
            );
            let force: Vec<_> = w.iter().filter(|w| w.channel.index() >= 3).collect();
            assert_eq!(force.len(), 2, "{name}");
            // The channels share time: no rotation window runs past the
            // first net-force window's start.
            let split = force[0].start_s;
            assert!(
                w.iter()
                    .filter(|w| w.channel.index() < 3)
                    .all(|w| w.stop_s <= split),
                "{name}"
            );
        }
    }

    #[test]
    fn every_builtin_round_trips_through_toml() {
        for s in builtins() {
            let text = s.to_toml().unwrap_or_default();
            let back = Scenario::from_toml(&text);
            assert_eq!(back.as_ref().ok(), Some(&s), "{}: {text}", s.name);
            assert!(s.validate().is_ok(), "{}: {:?}", s.name, s.validate());
        }
    }

    #[test]
    fn cosine_peak_matches_the_free_body_response() {
        // theta(t) = a/W^2 (1 - cos W t) peaks at 2 a / W^2 with a = tau / J.
        let tau = cosine_torque_for_peak_nm(5e-9, 1823.0, 1.7);
        let w = 2.0 * std::f64::consts::PI / 1.7;
        assert!((2.0 * tau / 1823.0 / (w * w) - 5e-9).abs() < 1e-20);
    }

    #[test]
    fn unknown_names_and_bad_files_are_clear_errors() {
        assert!(matches!(
            Scenario::load("nope"),
            Err(ScenarioError::Unknown(_))
        ));
        assert!(matches!(
            Scenario::load("/nonexistent.toml"),
            Err(ScenarioError::Read { .. })
        ));
        assert!(matches!(
            Scenario::from_toml("name = 3"),
            Err(ScenarioError::Parse(_))
        ));
        let mut s = paper();
        s.duration_s = -1.0;
        assert!(matches!(s.validate(), Err(ScenarioError::Invalid { .. })));
    }
}
