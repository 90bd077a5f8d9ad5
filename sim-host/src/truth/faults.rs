//! Faults the truth can fly: thrusters that stick or turn noisy, sensors
//! that drop out. Each is a scenario option (`[[truth.faults]]`), none is
//! on by default, and the one that draws noise draws it from its own
//! stream (`fault.<index in the list>`), so that adding a fault shifts no
//! other noise source.
//!
//! ```toml
//! [[truth.faults]]
//! kind = "thruster_stuck_on"   # or thruster_stuck_off, thrust_noise_burst, sensor_dropout
//! spacecraft = "primary"       # or secondary, or tertiary in a triangle
//! thruster = 0                 # layout index (thruster kinds)
//! start_s = 1800.0
//! duration_s = 60.0            # optional: to the end of the run
//! # factor = 5.0               # thrust_noise_burst: noise times this
//! # sensor = "tilt"            # sensor_dropout: gyro, accel, tilt or star
//! ```
//!
//! The link and the flight software can fail too:
//!
//! ```toml
//! [[truth.faults]]
//! kind = "link_noise"          # both ways, each frame on its own draw
//! spacecraft = "primary"
//! start_s = 0.0
//! loss = 0.01                  # chance a frame is lost
//! bit_flip_per_byte = 1e-4     # chance per byte that a bit flips
//! duplicate = 0.005            # chance a frame arrives twice
//! reorder = 0.005              # chance a frame arrives after the next one
//!
//! [[truth.faults]]
//! kind = "command_loss"        # every reply of the flight software lost
//! spacecraft = "primary"
//! start_s = 1800.0
//! duration_s = 1.0             # 10 commands in a row at 0.1 s steps
//!
//! [[truth.faults]]
//! kind = "fsw_restart"         # the state lost, as after a reset
//! spacecraft = "primary"
//! start_s = 1800.0
//! ```

use rand_distr::StandardNormal;
use serde::{Deserialize, Deserializer, Serialize};

use rand::RngExt;

/// Which spacecraft a fault is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacecraft {
    /// The calibrating spacecraft.
    Primary,
    /// The one that holds its pointing.
    Secondary,
    /// The third spacecraft of a triangle (it holds its pointing too).
    Tertiary,
}

impl Spacecraft {
    /// Index in the world (0 primary, 1 secondary, 2 tertiary).
    pub fn index(self) -> usize {
        match self {
            Self::Primary => 0,
            Self::Secondary => 1,
            Self::Tertiary => 2,
        }
    }

    /// The spacecraft of world index `i`, if there is one.
    pub fn of_index(i: usize) -> Option<Self> {
        match i {
            0 => Some(Self::Primary),
            1 => Some(Self::Secondary),
            2 => Some(Self::Tertiary),
            _ => None,
        }
    }

    /// Its name in the scenario and the reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Primary => "primary",
            Self::Secondary => "secondary",
            Self::Tertiary => "tertiary",
        }
    }
}

/// A sensor that can drop out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    /// Gyro.
    Gyro,
    /// Accelerometer.
    Accel,
    /// Beam-tilt sensor.
    Tilt,
    /// Star tracker.
    Star,
}

impl Sensor {
    /// Its validity bit in the sensor frame.
    pub fn valid_bit(self) -> u8 {
        match self {
            Self::Gyro => protocol::valid::GYRO,
            Self::Accel => protocol::valid::ACCEL,
            Self::Tilt => protocol::valid::TILT,
            Self::Star => protocol::valid::STAR,
        }
    }

    /// Its name in the scenario and the reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gyro => "gyro",
            Self::Accel => "accel",
            Self::Tilt => "tilt",
            Self::Star => "star",
        }
    }
}

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultKind {
    /// The thruster gives its maximum whatever it is commanded.
    ThrusterStuckOn {
        /// Layout index.
        thruster: usize,
    },
    /// The thruster gives nothing whatever it is commanded.
    ThrusterStuckOff {
        /// Layout index.
        thruster: usize,
    },
    /// The thruster's noise is `factor` times its nominal level while it
    /// fires.
    ThrustNoiseBurst {
        /// Layout index.
        thruster: usize,
        /// Noise over the nominal, at least 1.
        factor: f64,
    },
    /// The sensor's samples are flagged invalid; each holds the last valid
    /// value (a stale sample, which the flight software must not use).
    SensorDropout {
        /// Which sensor.
        sensor: Sensor,
    },
    /// The link between the spacecraft's flight software and the rest of
    /// the spacecraft misbehaves, both ways, each frame on its own draw
    /// (see `crate::link_faults`).
    LinkNoise {
        /// Chance that a frame is lost.
        #[serde(default)]
        loss: f64,
        /// Chance per byte that one of its bits flips.
        #[serde(default)]
        bit_flip_per_byte: f64,
        /// Chance that a frame arrives twice.
        #[serde(default)]
        duplicate: f64,
        /// Chance that a frame is held back and arrives after the next one.
        #[serde(default)]
        reorder: f64,
    },
    /// Every reply of the flight software (command, estimate, fault
    /// report) is lost on its way down while the fault lasts; the sensor
    /// frames still arrive. What flies over those steps is what the link
    /// gives after a lost command (the last command's plan for the step
    /// after it, then nothing). Nothing is drawn.
    CommandLoss,
    /// The flight software restarts at `start_s`: its state is lost, as
    /// after a reset, and it comes back unconfigured.
    FswRestart,
}

impl FaultKind {
    /// The kind's name, as the scenario writes it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ThrusterStuckOn { .. } => "thruster_stuck_on",
            Self::ThrusterStuckOff { .. } => "thruster_stuck_off",
            Self::ThrustNoiseBurst { .. } => "thrust_noise_burst",
            Self::SensorDropout { .. } => "sensor_dropout",
            Self::LinkNoise { .. } => "link_noise",
            Self::CommandLoss => "command_loss",
            Self::FswRestart => "fsw_restart",
        }
    }

    /// The thruster it is on, if any.
    pub fn thruster(&self) -> Option<usize> {
        match self {
            Self::ThrusterStuckOn { thruster }
            | Self::ThrusterStuckOff { thruster }
            | Self::ThrustNoiseBurst { thruster, .. } => Some(*thruster),
            Self::SensorDropout { .. }
            | Self::LinkNoise { .. }
            | Self::CommandLoss
            | Self::FswRestart => None,
        }
    }
}

/// One fault of the scenario. Its keys are checked against its kind's
/// before it is read ([`FaultSpec::from_table`]): serde's
/// `deny_unknown_fields` does not work on an internally tagged, flattened
/// enum, and a misspelt `duraton_s` would otherwise fly a fault to the end
/// of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultSpec {
    /// What goes wrong (the `kind` key and its own keys).
    #[serde(flatten)]
    pub kind: FaultKind,
    /// Where.
    pub spacecraft: Spacecraft,
    /// When it starts, s.
    pub start_s: f64,
    /// How long it lasts, s (none: to the end of the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// What serde reads once the keys are known to be the kind's own.
#[derive(Deserialize)]
struct FaultFields {
    #[serde(flatten)]
    kind: FaultKind,
    spacecraft: Spacecraft,
    start_s: f64,
    #[serde(default)]
    duration_s: Option<f64>,
}

/// Every fault kind, as the scenario writes it.
pub const FAULT_KINDS: [&str; 7] = [
    "thruster_stuck_on",
    "thruster_stuck_off",
    "thrust_noise_burst",
    "sensor_dropout",
    "link_noise",
    "command_loss",
    "fsw_restart",
];

/// The keys a fault of `kind` may carry, `kind` itself first; `None` for
/// a kind that does not exist.
pub fn fault_keys(kind: &str) -> Option<Vec<&'static str>> {
    let own: &[&'static str] = match kind {
        "thruster_stuck_on" | "thruster_stuck_off" => &["thruster"],
        "thrust_noise_burst" => &["thruster", "factor"],
        "sensor_dropout" => &["sensor"],
        "link_noise" => &["loss", "bit_flip_per_byte", "duplicate", "reorder"],
        "command_loss" | "fsw_restart" => &[],
        _ => return None,
    };
    let mut keys = vec!["kind", "spacecraft"];
    keys.extend_from_slice(own);
    keys.extend_from_slice(&["start_s", "duration_s"]);
    Some(keys)
}

impl FaultSpec {
    /// Read one `[[truth.faults]]` table, refusing a key its kind does not
    /// have (the message names the key, the kind and the keys it has).
    pub fn from_table(table: toml::Table) -> Result<Self, String> {
        let kind = match table.get("kind") {
            Some(toml::Value::String(k)) => k.clone(),
            Some(other) => return Err(format!("kind = {other}: must be a string")),
            None => {
                return Err(format!(
                    "missing key 'kind' (expected one of: {})",
                    FAULT_KINDS.join(", ")
                ))
            }
        };
        let keys = fault_keys(&kind).ok_or_else(|| {
            format!(
                "unknown kind '{kind}' (expected one of: {})",
                FAULT_KINDS.join(", ")
            )
        })?;
        if let Some(k) = table.keys().find(|k| !keys.contains(&k.as_str())) {
            return Err(format!(
                "unknown key '{k}' for kind '{kind}' (expected one of: {})",
                keys.join(", ")
            ));
        }
        let f: FaultFields = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| format!("kind '{kind}': {}", e.message()))?;
        Ok(Self {
            kind: f.kind,
            spacecraft: f.spacecraft,
            start_s: f.start_s,
            duration_s: f.duration_s,
        })
    }

    /// Whether it acts over the step that starts at `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        t_s >= self.start_s && self.duration_s.is_none_or(|d| t_s < self.start_s + d)
    }

    /// When it ends, s (none: it does not).
    pub fn end_s(&self) -> Option<f64> {
        self.duration_s.map(|d| self.start_s + d)
    }

    /// What is wrong with it, for a spacecraft with `n_thrusters`
    /// thrusters: the key and the range it must lie in.
    pub fn check(&self, n_thrusters: usize) -> Result<(), (&'static str, String)> {
        if !(self.start_s.is_finite() && self.start_s >= 0.0) {
            return Err(("start_s", "finite, >= 0 s".into()));
        }
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(("duration_s", "finite, > 0 s".into()));
            }
        }
        if let Some(k) = self.kind.thruster() {
            if k >= n_thrusters {
                return Err((
                    "thruster",
                    format!("a layout index, 0 to {}", n_thrusters.saturating_sub(1)),
                ));
            }
        }
        if let FaultKind::ThrustNoiseBurst { factor, .. } = self.kind {
            if !(factor.is_finite() && (1.0..=1e3).contains(&factor)) {
                return Err(("factor", "1 to 1000".into()));
            }
        }
        if let FaultKind::LinkNoise {
            loss,
            bit_flip_per_byte,
            duplicate,
            reorder,
        } = self.kind
        {
            for (key, p) in [
                ("loss", loss),
                ("bit_flip_per_byte", bit_flip_per_byte),
                ("duplicate", duplicate),
                ("reorder", reorder),
            ] {
                if !(p.is_finite() && (0.0..=0.5).contains(&p)) {
                    return Err((key, "a probability, 0 to 0.5".into()));
                }
            }
        }
        if self.kind == FaultKind::FswRestart && self.duration_s.is_some() {
            return Err((
                "duration_s",
                "none: a restart is an instant (leave the key out)".into(),
            ));
        }
        Ok(())
    }
}

impl<'de> Deserialize<'de> for FaultSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = toml::Table::deserialize(d)?;
        Self::from_table(table).map_err(serde::de::Error::custom)
    }
}

/// `[[truth.faults]]` as serde reads it: each table by
/// [`FaultSpec::from_table`], its error prefixed with its path
/// (`truth.faults[2]`), which serde's own errors inside a list do not give.
pub fn deserialize_faults<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<FaultSpec>, D::Error> {
    let tables = Vec::<toml::Table>::deserialize(d)?;
    tables
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            FaultSpec::from_table(t)
                .map_err(|e| serde::de::Error::custom(format!("truth.faults[{i}]: {e}")))
        })
        .collect()
}

/// When spacecraft `which`'s flight software restarts (`fsw_restart`), s,
/// in order.
pub fn restart_times_s(all: &[FaultSpec], which: Spacecraft) -> Vec<f64> {
    let mut t: Vec<f64> = all
        .iter()
        .filter(|f| f.spacecraft == which && f.kind == FaultKind::FswRestart)
        .map(|f| f.start_s)
        .collect();
    t.sort_by(f64::total_cmp);
    t
}

/// Whether spacecraft `which`'s link is ever noisy (`link_noise`).
pub fn has_link_noise(all: &[FaultSpec], which: Spacecraft) -> bool {
    all.iter()
        .any(|f| f.spacecraft == which && matches!(f.kind, FaultKind::LinkNoise { .. }))
}

/// The first fault on spacecraft `which` that acts on its link rather
/// than its truth (`link_noise`, `command_loss`, `fsw_restart`), if any.
pub fn link_fault(all: &[FaultSpec], which: Spacecraft) -> Option<&FaultSpec> {
    all.iter().find(|f| {
        f.spacecraft == which
            && matches!(
                f.kind,
                FaultKind::LinkNoise { .. } | FaultKind::CommandLoss | FaultKind::FswRestart
            )
    })
}

/// The thruster faults of one spacecraft as its truth flies them.
#[derive(Debug, Clone, Default)]
pub(crate) struct ThrusterFaults {
    /// (fault, its noise stream) for every thruster fault on this
    /// spacecraft.
    faults: Vec<(FaultSpec, rand_pcg::Pcg64)>,
    /// The commands after the faults, reused from step to step.
    cmd_n: Vec<f64>,
}

impl ThrusterFaults {
    /// The thruster faults on spacecraft `which` of `all`, each with its
    /// stream `rng(i)` for its index `i` in the list.
    pub(crate) fn new(
        all: &[FaultSpec],
        which: Spacecraft,
        rng: impl Fn(usize) -> rand_pcg::Pcg64,
    ) -> Self {
        Self {
            faults: all
                .iter()
                .enumerate()
                .filter(|(_, f)| f.spacecraft == which && f.kind.thruster().is_some())
                .map(|(i, f)| (*f, rng(i)))
                .collect(),
            cmd_n: Vec::new(),
        }
    }

    /// Whether there are none (the step then flies the commands as given).
    pub(crate) fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The commands as the faulty thrusters take them over the step that
    /// starts at `t_s`: stuck on at its maximum in `layout`, stuck off at 0.
    pub(crate) fn commands(
        &mut self,
        t_s: f64,
        cmd_n: &[f64],
        layout: &[protocol::ThrusterSpec],
    ) -> &[f64] {
        self.cmd_n.clear();
        self.cmd_n.extend_from_slice(cmd_n);
        for (f, _) in &self.faults {
            if !f.active(t_s) {
                continue;
            }
            match f.kind {
                FaultKind::ThrusterStuckOn { thruster } => {
                    if let (Some(c), Some(spec)) =
                        (self.cmd_n.get_mut(thruster), layout.get(thruster))
                    {
                        *c = spec.max_n;
                    }
                }
                FaultKind::ThrusterStuckOff { thruster } => {
                    if let Some(c) = self.cmd_n.get_mut(thruster) {
                        *c = 0.0;
                    }
                }
                _ => {}
            }
        }
        &self.cmd_n
    }

    /// The extra noise of the noise bursts acting over the step that
    /// starts at `t_s`, for the commands [`ThrusterFaults::commands`] gave
    /// last (a thruster that does not fire is silent): `(thruster, N along
    /// its direction)` pairs in `out`. Every burst draws one number per
    /// step while it is active, firing or not, so that its stream does not
    /// depend on the commands.
    pub(crate) fn burst_noise(&mut self, t_s: f64, sigma_n: f64, out: &mut Vec<(usize, f64)>) {
        out.clear();
        for (f, rng) in &mut self.faults {
            let FaultKind::ThrustNoiseBurst { thruster, factor } = f.kind else {
                continue;
            };
            if !f.active(t_s) {
                continue;
            }
            let z: f64 = rng.sample(StandardNormal);
            if self.cmd_n.get(thruster).is_some_and(|c| *c > 0.0) {
                out.push((thruster, sigma_n * (factor * factor - 1.0).sqrt() * z));
            }
        }
    }
}
