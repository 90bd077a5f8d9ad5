//! The truth's configuration: both spacecraft, the sensor noise, the orbit
//! and solar radiation pressure (the scenario TOML's `[truth]` tables), their
//! defaults (the paper scenario) and the checks the truth makes of them.

use super::attitude::RigidBody;
use super::error::TruthError;
use super::gravity;
use super::srp::Optics;
use super::thrusters::{self, ThrusterSpec};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Physical description of one spacecraft.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpacecraftConfig {
    /// Inertia about the true COM, body axes, kg m^2 (row-major).
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Mass, kg.
    pub mass_kg: f64,
    /// COM offset d from the nominal to the true COM, body, m.
    pub com_offset_m: [f64; 3],
    /// Box edges (X, Y, Z), m; the SRP facets are its faces.
    pub box_m: [f64; 3],
    /// Thruster layout.
    pub thrusters: Vec<ThrusterSpec>,
    /// Thrust noise per firing thruster per sample, N (1 sigma).
    pub thrust_noise_n: f64,
    /// 1-sigma of each thruster's direction error, rad: the truth pushes
    /// along the catalogued `dir` turned by a small rotation about an axis
    /// perpendicular to it (two perpendicular components, each N(0, sigma)),
    /// drawn once per run. The flight software keeps allocating with the
    /// catalogued layout. 0 (the default, and every built-in) is a perfect
    /// thruster; omitted from a written scenario when 0 so that existing
    /// scenario files and telemetry headers are unchanged.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub thruster_misalignment_rad: f64,
    /// 1-sigma of each thruster's relative thrust-scale error: it delivers
    /// `(1 + s_k)` times the (clamped) command, before the thrust noise, with
    /// `s_k ~ N(0, sigma)` drawn once per run. 0 by default, as above.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub thruster_scale_sigma: f64,
}

/// Upper limit of [`SpacecraftConfig::thruster_misalignment_rad`], rad: the
/// small-rotation picture (and any sane thruster) ends well below it.
pub const MAX_THRUSTER_MISALIGNMENT_RAD: f64 = 0.1;
/// Upper limit of [`SpacecraftConfig::thruster_scale_sigma`]: at 0.5 the
/// scale `1 + s` would fall below 0 (clamped: the thruster is dead) one
/// draw in 44; sane values are orders of magnitude below.
pub const MAX_THRUSTER_SCALE_SIGMA: f64 = 0.5;

thread_local! {
    /// Set while [`with_every_key`] runs: the keys written only when they
    /// differ from their default are written anyway.
    static EVERY_KEY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` (a serialization) with every optional key written, defaults
/// included, for `comcal scenarios show`. The ordinary form leaves them
/// out at their defaults, so that the telemetry log headers and Monte
/// Carlo shards written before those keys existed stay byte for byte
/// what they were.
pub fn with_every_key<T>(f: impl FnOnce() -> T) -> T {
    struct Reset(bool);
    impl Drop for Reset {
        fn drop(&mut self) {
            EVERY_KEY.with(|k| k.set(self.0));
        }
    }
    let _reset = Reset(EVERY_KEY.with(|k| k.replace(true)));
    f()
}

fn every_key() -> bool {
    EVERY_KEY.with(std::cell::Cell::get)
}

// By reference: serde's `skip_serializing_if` passes one.
fn is_zero(x: &f64) -> bool {
    *x == 0.0 && !every_key()
}

fn omit_pair(c: &Constellation) -> bool {
    c.is_pair() && !every_key()
}

fn omit_tracking(t: &SecondTelescope) -> bool {
    t.is_tracking() && !every_key()
}

impl Default for SpacecraftConfig {
    fn default() -> Self {
        Self {
            inertia_kg_m2: protocol::PAPER_INERTIA_KG_M2,
            mass_kg: protocol::PAPER_MASS_KG,
            com_offset_m: [200e-6; 3],
            box_m: [2.0, 2.0, 1.0],
            thrusters: thrusters::default_layout(),
            thrust_noise_n: protocol::presets::PAPER_THRUST_NOISE_N,
            thruster_misalignment_rad: 0.0,
            thruster_scale_sigma: 0.0,
        }
    }
}

/// Sensor white-noise levels, 1 sigma per sample at the control rate.
/// Every key is required: each is the truth's physics, and a key left out
/// of an edited file must not fly as a default nobody chose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Gyro, rad/s.
    pub gyro_rad_s: f64,
    /// Angular-acceleration output, rad/s^2.
    pub ang_accel_rad_s2: f64,
    /// Accelerometer, m/s^2 (ASD times sqrt(f_s / 2)).
    pub accel_m_s2: f64,
    /// Beam tilt sensor, each axis, rad.
    pub tilt_rad: f64,
    /// Star tracker, each body axis, rad.
    pub star_rad: f64,
    /// Probability per sample of an accelerometer glitch (a single-sample
    /// spike on top of the white noise, the outliers of the paper's
    /// figure 13); 0 for none.
    pub accel_glitch_rate: f64,
    /// 1-sigma of a glitch on each axis, m/s^2.
    pub accel_glitch_m_s2: f64,
    /// Accelerometer bias: 1-sigma per axis of its constant part, drawn
    /// once per run, m/s^2.
    pub accel_bias_m_s2: f64,
    /// 1-sigma per axis of the bias's linear drift rate, drawn once per
    /// run, m/s^3.
    pub accel_bias_drift_m_s3: f64,
    /// Random-walk density of the bias, m/s^2 per sqrt(s): after a time T
    /// the walk has wandered by this times sqrt(T) on each axis.
    pub accel_bias_walk_m_s2_rt_s: f64,
}

/// Default constant bias of an electrostatic accelerometer, 1-sigma per
/// axis, m/s^2 (a bias far above the white noise is what such sensors
/// have; its size does not matter to the estimate, which carries a bias
/// state per axis).
pub const DEFAULT_ACCEL_BIAS_M_S2: f64 = 1e-7;
/// Default linear bias drift, 1-sigma per axis, m/s^3 (about 1e-8 m/s^2
/// per day; absorbed by the onboard drift state).
pub const DEFAULT_ACCEL_BIAS_DRIFT_M_S3: f64 = 1e-13;
/// Default bias random walk, m/s^2/sqrt(s): 3e-11 m/s^2 after a day, a
/// tenth of the white noise of one sample, but enough over hours that a
/// bias-plus-linear-drift model stops fitting.
pub const DEFAULT_ACCEL_BIAS_WALK_M_S2_RT_S: f64 = 1e-13;

impl Default for SensorNoise {
    fn default() -> Self {
        Self {
            gyro_rad_s: protocol::presets::PAPER_SIGMA_GYRO_RAD_S,
            ang_accel_rad_s2: protocol::presets::PAPER_SIGMA_ANG_ACCEL_RAD_S2,
            accel_m_s2: protocol::presets::PAPER_SIGMA_ACCEL_M_S2,
            tilt_rad: protocol::presets::PAPER_SIGMA_TILT_RAD,
            star_rad: protocol::presets::PAPER_SIGMA_STAR_RAD,
            accel_glitch_rate: 0.0,
            accel_glitch_m_s2: 0.0,
            accel_bias_m_s2: DEFAULT_ACCEL_BIAS_M_S2,
            accel_bias_drift_m_s3: DEFAULT_ACCEL_BIAS_DRIFT_M_S3,
            accel_bias_walk_m_s2_rt_s: DEFAULT_ACCEL_BIAS_WALK_M_S2_RT_S,
        }
    }
}

/// The constellation orbit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitConfig {
    /// Circular radius, m.
    pub radius_m: f64,
    /// Inclination to the equator, rad. Default 74.5 deg and RAAN 211.6 deg
    /// put the orbit normal on RX J0806.3+1527 (RA 121.6 deg, Dec 15.5 deg,
    /// equatorial J2000), as TianQin's is.
    pub inclination_rad: f64,
    /// Right ascension of the ascending node, rad.
    pub raan_rad: f64,
    /// Argument of latitude of the primary at t = 0, rad.
    pub arg_lat_primary_rad: f64,
    /// Separation, secondary ahead of the primary, rad.
    pub separation_rad: f64,
    /// Degree and order of the EGM96 expansion (0..=8).
    pub sh_degree: usize,
}

impl Default for OrbitConfig {
    fn default() -> Self {
        Self {
            radius_m: 1.0e8,
            inclination_rad: 74.5_f64.to_radians(),
            raan_rad: 211.6_f64.to_radians(),
            arg_lat_primary_rad: 0.0,
            separation_rad: 120.0_f64.to_radians(),
            sh_degree: 8,
        }
    }
}

/// Solar radiation pressure settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SrpConfig {
    /// Off: no SRP force or torque.
    pub enabled: bool,
    /// Solar irradiance Phi, W/m^2.
    pub irradiance_w_m2: f64,
    /// Direction towards the Sun, inertial, fixed (normalised on use).
    pub sun_dir_inertial: [f64; 3],
    /// Optical coefficients of every face.
    pub optics: Optics,
}

impl Default for SrpConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            irradiance_w_m2: 1371.0,
            // A fixed oblique direction that lights three faces of each body.
            sun_dir_inertial: [0.8, 0.5, 0.33],
            optics: Optics::default(),
        }
    }
}

/// Which spacecraft fly and which laser links they keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Constellation {
    /// The paper's reduction: the primary (A) and the secondary (B), one
    /// link, one telescope each.
    #[default]
    Pair,
    /// The whole detector: A, B and the tertiary (C) on the orbit, C as far
    /// ahead of B as B of A (`orbit.separation_rad`; 120 degrees makes the
    /// triangle equilateral), three links, and on each spacecraft two
    /// telescopes in the constellation plane, the first (+X, body-fixed)
    /// towards A (A's towards B), the second towards the other one (held as
    /// [`SecondTelescope`] says).
    Triangle,
}

impl Constellation {
    /// The paper's pair (the default, not written out).
    pub fn is_pair(&self) -> bool {
        *self == Self::Pair
    }

    /// Spacecraft flown.
    pub fn craft_count(&self) -> usize {
        match self {
            Self::Pair => 2,
            Self::Triangle => 3,
        }
    }
}

/// How a second telescope is held in the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SecondTelescope {
    /// Its in-plane angle from the first follows the angle between the two
    /// lines of sight (the "breathing" mechanism a triangle detector
    /// carries; modelled as exact), its out-of-plane direction body-fixed.
    /// The triangle's angles change by 6.9 nrad in the first 3600 s of
    /// this orbit under the harmonics and SRP, so without it the two beams
    /// of one spacecraft could not both stay in a 10 nrad cone for an hour
    /// whatever the attitude.
    #[default]
    Tracking,
    /// Fixed in the body along its initial line of sight.
    BodyFixed,
}

impl SecondTelescope {
    /// The default, not written out.
    pub fn is_tracking(&self) -> bool {
        *self == Self::Tracking
    }
}

/// Everything the truth needs. `Default` is the paper scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthConfig {
    /// Two spacecraft or three (see [`Constellation`]).
    #[serde(default, skip_serializing_if = "omit_pair")]
    pub constellation: Constellation,
    /// How the second telescopes of a triangle are held.
    #[serde(default, skip_serializing_if = "omit_tracking")]
    pub second_telescope: SecondTelescope,
    /// Control step, s.
    pub dt_s: f64,
    /// Primary spacecraft.
    pub primary: SpacecraftConfig,
    /// Secondary spacecraft.
    pub secondary: SpacecraftConfig,
    /// The third spacecraft of a triangle (C); when not given it is built
    /// as the secondary is. Refused in a pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tertiary: Option<SpacecraftConfig>,
    /// Sensor noise (every spacecraft).
    pub noise: SensorNoise,
    /// Orbit.
    pub orbit: OrbitConfig,
    /// Solar radiation pressure.
    pub srp: SrpConfig,
    /// Gravity-gradient torque on or off.
    pub gravity_gradient_torque: bool,
    /// Faults flown (none by default; see [`super::faults`]).
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        deserialize_with = "super::faults::deserialize_faults"
    )]
    pub faults: Vec<super::faults::FaultSpec>,
}

impl Default for TruthConfig {
    fn default() -> Self {
        Self {
            constellation: Constellation::Pair,
            second_telescope: SecondTelescope::Tracking,
            dt_s: 0.1,
            primary: SpacecraftConfig::default(),
            secondary: SpacecraftConfig::default(),
            tertiary: None,
            noise: SensorNoise::default(),
            orbit: OrbitConfig::default(),
            srp: SrpConfig::default(),
            gravity_gradient_torque: true,
            faults: Vec::new(),
        }
    }
}

pub(super) fn finite_pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

pub(super) fn finite_nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl SpacecraftConfig {
    /// The rigid body, after checking the mass, geometry, thrust noise and
    /// thrusters (`which` names the spacecraft in the error).
    pub(super) fn rigid_body(&self, which: &'static str) -> Result<RigidBody, TruthError> {
        let c = self;
        let j = Matrix3::from_fn(|r, k| c.inertia_kg_m2[r][k]);
        let body = RigidBody::new(j).ok_or(TruthError::BadInertia(which))?;
        if !finite_pos(c.mass_kg) {
            return Err(TruthError::BadMass(which));
        }
        if !c.com_offset_m.iter().all(|x| x.is_finite()) || !c.box_m.iter().all(|x| finite_pos(*x))
        {
            return Err(TruthError::BadGeometry(which));
        }
        if !finite_nonneg(c.thrust_noise_n) {
            return Err(TruthError::BadNoise);
        }
        if !(finite_nonneg(c.thruster_misalignment_rad)
            && c.thruster_misalignment_rad < MAX_THRUSTER_MISALIGNMENT_RAD
            && finite_nonneg(c.thruster_scale_sigma)
            && c.thruster_scale_sigma < MAX_THRUSTER_SCALE_SIGMA)
        {
            return Err(TruthError::BadThrusterError(which));
        }
        for t in &c.thrusters {
            let n = Vector3::from(t.dir).norm();
            if !t.r_m.iter().all(|x| x.is_finite())
                || !finite_nonneg(t.max_n)
                || (n - 1.0).abs() > 1e-9
            {
                return Err(TruthError::BadThruster(which));
            }
        }
        Ok(body)
    }
}

impl SensorNoise {
    /// Every level finite and non-negative, the glitch rate a probability.
    pub(super) fn check(&self) -> Result<(), TruthError> {
        let n = self;
        if ![
            n.gyro_rad_s,
            n.ang_accel_rad_s2,
            n.accel_m_s2,
            n.tilt_rad,
            n.star_rad,
            n.accel_glitch_m_s2,
            n.accel_bias_m_s2,
            n.accel_bias_drift_m_s3,
            n.accel_bias_walk_m_s2_rt_s,
        ]
        .iter()
        .all(|x| finite_nonneg(*x))
            || !(0.0..=1.0).contains(&n.accel_glitch_rate)
        {
            return Err(TruthError::BadNoise);
        }
        Ok(())
    }
}

/// Spacecraft `which`'s name in scenario paths and reports (0 the
/// primary, 1 the secondary, 2 the tertiary of a triangle).
pub fn craft_name(which: usize) -> &'static str {
    match which {
        0 => "primary",
        1 => "secondary",
        _ => "tertiary",
    }
}

impl TruthConfig {
    /// Spacecraft `which` (0 A, 1 B, 2 C of a triangle), `None` beyond the
    /// constellation.
    pub fn spacecraft(&self, which: usize) -> Option<&SpacecraftConfig> {
        match which {
            0 => Some(&self.primary),
            1 => Some(&self.secondary),
            2 if !self.constellation.is_pair() => {
                Some(self.tertiary.as_ref().unwrap_or(&self.secondary))
            }
            _ => None,
        }
    }
}

impl OrbitConfig {
    /// Above the Earth, finite angles, a separation that is not zero (the
    /// harmonic degree is checked by the gravity model).
    pub(super) fn check(&self) -> Result<(), TruthError> {
        let o = self;
        let sep_ok = (o.separation_rad.sin().abs() > 1e-6) && o.separation_rad.is_finite();
        let orbit_ok = finite_pos(o.radius_m)
            && o.radius_m > gravity::EGM96_RADIUS_M
            && o.inclination_rad.is_finite()
            && o.raan_rad.is_finite()
            && o.arg_lat_primary_rad.is_finite()
            && sep_ok;
        if !orbit_ok {
            return Err(TruthError::BadOrbit);
        }
        Ok(())
    }
}

impl SrpConfig {
    /// Irradiance, Sun direction and optical coefficients usable (eq. 37).
    pub(super) fn check(&self) -> Result<(), TruthError> {
        let s = self;
        let sun = Vector3::from(s.sun_dir_inertial);
        let op = s.optics;
        let coeffs = [op.ca, op.cs, op.cd, op.ct];
        if !finite_nonneg(s.irradiance_w_m2)
            || !sun.iter().all(|x| x.is_finite())
            || sun.norm() == 0.0
            || !coeffs.iter().all(|x| finite_nonneg(*x))
            || (coeffs.iter().sum::<f64>() - 1.0).abs() > 1e-9
        {
            return Err(TruthError::BadSrp);
        }
        Ok(())
    }
}
