//! The two-spacecraft world the software-in-the-loop driver steps.
//!
//! Order inside one control step `[t, t + dt]` for each spacecraft:
//! 1. thruster commands clamped, noise drawn, net force and torque about the
//!    true COM (eq. 23), held over the step;
//! 2. attitude RK4 with that torque plus gravity-gradient and SRP torques
//!    evaluated at each RK4 stage attitude (the geocentric position is the
//!    one at the start of the step: it turns by 2e-6 rad per step);
//! 3. orbit RK4: the point-mass term at every stage; the EGM96 harmonics
//!    (degrees 2-8) evaluated once at the start of the step and held, with
//!    the SRP and thrust forces rotated to inertial with the attitude at the
//!    start of the step and divided by mass. At 1e8 m the harmonics are
//!    about 7e-6 of the central term and change by about 1e-5 of themselves
//!    over 0.1 s (orbital motion and Earth rotation), so holding them moves
//!    the spacecraft by under 1e-13 m per step; it saves three quarters of
//!    the cost of the step.
//!
//! Sensors (docs/design.md, "Sensors"): the gyro, tilt and star tracker are
//! instantaneous at t; the accelerometer and angular-acceleration outputs at
//! t are averages over the step that ended at t (before the first step they
//! are the instantaneous values with the thrusters off).

use super::attitude::{self, AttitudeState, RigidBody};
use super::gravity::{self, GravityModel};
use super::orbit::{self, OrbitState};
use super::pointing::{self, BeamTilt};
use super::srp::{self, Facet, Optics};
use super::thrusters::{self, ThrusterSpec};
use super::TruthError;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use std::io::Write;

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
}

impl Default for SpacecraftConfig {
    fn default() -> Self {
        Self {
            inertia_kg_m2: [[1020.0, 0.0, 0.0], [0.0, 1823.0, 0.0], [0.0, 0.0, 1018.0]],
            mass_kg: 600.0,
            com_offset_m: [200e-6; 3],
            box_m: [2.0, 2.0, 1.0],
            thrusters: thrusters::default_layout(),
            thrust_noise_n: 0.3e-6,
        }
    }
}

/// Sensor white-noise levels, 1 sigma per sample at the control rate.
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
    #[serde(default)]
    pub accel_glitch_rate: f64,
    /// 1-sigma of a glitch on each axis, m/s^2.
    #[serde(default)]
    pub accel_glitch_m_s2: f64,
    /// Accelerometer bias: 1-sigma per axis of its constant part, drawn
    /// once per run, m/s^2.
    #[serde(default = "default_accel_bias")]
    pub accel_bias_m_s2: f64,
    /// 1-sigma per axis of the bias's linear drift rate, drawn once per
    /// run, m/s^3.
    #[serde(default = "default_accel_bias_drift")]
    pub accel_bias_drift_m_s3: f64,
    /// Random-walk density of the bias, m/s^2 per sqrt(s): after a time T
    /// the walk has wandered by this times sqrt(T) on each axis.
    #[serde(default = "default_accel_bias_walk")]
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

fn default_accel_bias() -> f64 {
    DEFAULT_ACCEL_BIAS_M_S2
}
fn default_accel_bias_drift() -> f64 {
    DEFAULT_ACCEL_BIAS_DRIFT_M_S3
}
fn default_accel_bias_walk() -> f64 {
    DEFAULT_ACCEL_BIAS_WALK_M_S2_RT_S
}

impl Default for SensorNoise {
    fn default() -> Self {
        Self {
            gyro_rad_s: 1e-8,
            ang_accel_rad_s2: 1e-6,
            accel_m_s2: 1.85e-10 * 5.0_f64.sqrt(),
            tilt_rad: 0.5e-9,
            star_rad: 5e-6,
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

/// Everything the truth needs. `Default` is the paper scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthConfig {
    /// Control step, s.
    pub dt_s: f64,
    /// Primary spacecraft.
    pub primary: SpacecraftConfig,
    /// Secondary spacecraft.
    pub secondary: SpacecraftConfig,
    /// Sensor noise (both spacecraft).
    pub noise: SensorNoise,
    /// Orbit.
    pub orbit: OrbitConfig,
    /// Solar radiation pressure.
    pub srp: SrpConfig,
    /// Gravity-gradient torque on or off.
    pub gravity_gradient_torque: bool,
}

impl Default for TruthConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            primary: SpacecraftConfig::default(),
            secondary: SpacecraftConfig::default(),
            noise: SensorNoise::default(),
            orbit: OrbitConfig::default(),
            srp: SrpConfig::default(),
            gravity_gradient_torque: true,
        }
    }
}

/// One spacecraft's sensor sample at time `t_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorSample {
    /// Sample time, s.
    pub t_s: f64,
    /// Gyro, body, rad/s.
    pub gyro_rad_s: [f64; 3],
    /// Angular acceleration averaged over the last step, body, rad/s^2.
    pub ang_accel_rad_s2: [f64; 3],
    /// Accelerometer averaged over the last step, body, m/s^2.
    pub accel_m_s2: [f64; 3],
    /// Beam tilt [about Y, about Z], rad.
    pub tilt_rad: [f64; 2],
    /// Star tracker attitude, body to inertial, scalar last.
    pub star_q_bn: [f64; 4],
}

/// What one spacecraft received over one step (body axes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AppliedLoads {
    /// Thruster torque about the true COM, N m.
    pub thrust_torque_nm: [f64; 3],
    /// Thruster net force, N.
    pub thrust_force_n: [f64; 3],
    /// Total torque (thrusters + gravity gradient + SRP, the last two at the
    /// start of the step), N m.
    pub total_torque_nm: [f64; 3],
    /// Total non-gravitational force (thrusters + SRP), N.
    pub total_force_n: [f64; 3],
    /// Commands that were clamped to [0, max].
    pub clamped: u32,
}

/// Result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTruth {
    /// Time at the end of the step, s.
    pub t_s: f64,
    /// Primary loads.
    pub primary: AppliedLoads,
    /// Secondary loads.
    pub secondary: AppliedLoads,
    /// Clamped commands over both spacecraft.
    pub clamped: u32,
}

/// Pointing truth at the current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointingTruth {
    /// Primary beam from the LOS to the secondary.
    pub primary: BeamTilt,
    /// Secondary beam from the LOS to the primary.
    pub secondary: BeamTilt,
    /// Angle between the primary beam and the reversed secondary beam, rad
    /// (the paper's x^T y' = cos of it).
    pub relative_rad: f64,
}

/// One spacecraft's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Attitude and rate.
    pub attitude: AttitudeState,
    /// Orbit of the true COM.
    pub orbit: OrbitState,
}

/// A truth CSV row (see [`write_truth_csv_header`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Time, s.
    pub t_s: f64,
    /// Primary, then secondary: attitude (scalar last), rate (rad/s),
    /// total torque (N m) and force (N) of the step that ended at t, beam
    /// tilt (nrad).
    pub sc: [TruthRowSc; 2],
}

/// One spacecraft's part of a [`TruthRow`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRowSc {
    /// Body to inertial, scalar last.
    pub q: [f64; 4],
    /// Body rate, rad/s.
    pub w_rad_s: [f64; 3],
    /// Total torque about the true COM over the last step, body, N m.
    pub tau_nm: [f64; 3],
    /// Total non-gravitational force over the last step, body, N.
    pub f_n: [f64; 3],
    /// Beam angle from the LOS, nrad.
    pub tilt_nrad: f64,
}

const CSV_FIELDS: [&str; 15] = [
    "q1",
    "q2",
    "q3",
    "q4",
    "wx",
    "wy",
    "wz",
    "tau_x",
    "tau_y",
    "tau_z",
    "f_x",
    "f_y",
    "f_z",
    "tilt_nrad",
    "",
];

/// Write the truth CSV header row (column order: docs/design.md, "Truth CSV").
pub fn write_truth_csv_header<W: Write>(w: &mut W) -> std::io::Result<()> {
    let mut cols = vec!["t_s".to_string()];
    for prefix in ["", "s_"] {
        for f in CSV_FIELDS.iter().take(14) {
            cols.push(format!("{prefix}{f}"));
        }
    }
    writeln!(w, "{}", cols.join(","))
}

impl TruthRow {
    /// Write this row as CSV (full f64 precision, shortest round-trip form).
    pub fn write_csv<W: Write>(&self, w: &mut W) -> std::io::Result<()> {
        write!(w, "{:e}", self.t_s)?;
        for sc in &self.sc {
            for x in
                sc.q.iter()
                    .chain(&sc.w_rad_s)
                    .chain(&sc.tau_nm)
                    .chain(&sc.f_n)
            {
                write!(w, ",{x:e}")?;
            }
            write!(w, ",{:e}", sc.tilt_nrad)?;
        }
        writeln!(w)
    }
}

/// The accelerometer's bias on one spacecraft, m/s^2: `b0 + rate t + walk`.
#[derive(Debug, Clone)]
struct AccelBias {
    b0_m_s2: Vector3<f64>,
    rate_m_s3: Vector3<f64>,
    walk_m_s2: Vector3<f64>,
    rng_walk: Pcg64,
}

impl AccelBias {
    /// Draw the constant part and the drift rate from their own stream;
    /// the walk has a stream of its own so that its steps leave the others
    /// as they were.
    fn draw(n: &SensorNoise, mut rng_draw: Pcg64, rng_walk: Pcg64) -> Self {
        let mut g = |sigma: f64| -> Vector3<f64> {
            Vector3::from_fn(|_, _| sigma * rng_draw.sample::<f64, _>(StandardNormal))
        };
        Self {
            b0_m_s2: g(n.accel_bias_m_s2),
            rate_m_s3: g(n.accel_bias_drift_m_s3),
            walk_m_s2: Vector3::zeros(),
            rng_walk,
        }
    }

    /// The bias at `t_s`; advances the walk by one step of `dt_s`.
    fn sample(&mut self, t_s: f64, dt_s: f64, walk_m_s2_rt_s: f64) -> Vector3<f64> {
        let b = self.b0_m_s2 + self.rate_m_s3 * t_s + self.walk_m_s2;
        if walk_m_s2_rt_s > 0.0 {
            let step = walk_m_s2_rt_s * dt_s.sqrt();
            let rng = &mut self.rng_walk;
            self.walk_m_s2 += Vector3::from_fn(|_, _| step * rng.sample::<f64, _>(StandardNormal));
        }
        b
    }
}

/// Per-spacecraft runtime data.
#[derive(Debug, Clone)]
struct Craft {
    body: RigidBody,
    mass_kg: f64,
    d_m: Vector3<f64>,
    facets: [Facet; 6],
    layout: Vec<ThrusterSpec>,
    thrust_noise_n: f64,
    state: PlantState,
    /// Step averages for the integrating sensors.
    avg_omega_dot: Vector3<f64>,
    avg_accel: Vector3<f64>,
    loads: AppliedLoads,
    rng_thrust: Pcg64,
    rng_gyro: Pcg64,
    rng_ang_accel: Pcg64,
    rng_accel: Pcg64,
    rng_glitch: Pcg64,
    /// Accelerometer bias: constant part, drift rate and the walk so far.
    accel_bias: AccelBias,
    rng_tilt: Pcg64,
    rng_star: Pcg64,
}

/// The truth of both spacecraft.
#[derive(Debug, Clone)]
pub struct World {
    t_s: f64,
    dt_s: f64,
    gravity: GravityModel,
    gm: f64,
    srp_on: bool,
    p_srp: f64,
    optics: Optics,
    sun_i: Vector3<f64>,
    gg_on: bool,
    noise: SensorNoise,
    sc: [Craft; 2],
}

fn finite_pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn finite_nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

fn validate_sc(c: &SpacecraftConfig, which: &'static str) -> Result<RigidBody, TruthError> {
    let j = Matrix3::from_fn(|r, k| c.inertia_kg_m2[r][k]);
    let body = RigidBody::new(j).ok_or(TruthError::BadInertia(which))?;
    if !finite_pos(c.mass_kg) {
        return Err(TruthError::BadMass(which));
    }
    if !c.com_offset_m.iter().all(|x| x.is_finite()) || !c.box_m.iter().all(|x| finite_pos(*x)) {
        return Err(TruthError::BadGeometry(which));
    }
    if !finite_nonneg(c.thrust_noise_n) {
        return Err(TruthError::BadNoise);
    }
    for t in &c.thrusters {
        let n = Vector3::from(t.dir).norm();
        if !t.r_m.iter().all(|x| x.is_finite()) || !finite_nonneg(t.max_n) || (n - 1.0).abs() > 1e-9
        {
            return Err(TruthError::BadThruster(which));
        }
    }
    Ok(body)
}

/// Body-to-inertial attitude with +X along `x_dir` and +Z along `z_dir`.
fn frame_quaternion(x_dir: &Vector3<f64>, z_dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    let x = x_dir.normalize();
    let z = (z_dir - x * x.dot(z_dir)).normalize();
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

impl World {
    /// Build the world at t = 0 from a validated configuration.
    pub fn new(cfg: &TruthConfig, master_seed: u64) -> Result<World, TruthError> {
        if !finite_pos(cfg.dt_s) {
            return Err(TruthError::BadStep);
        }
        let n = &cfg.noise;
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
        let o = &cfg.orbit;
        let gravity = GravityModel::egm96(o.sh_degree).map_err(|_| TruthError::BadOrbit)?;
        let gm = gravity.gm_m3_s2();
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
        let s = &cfg.srp;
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
        let bodies = [
            validate_sc(&cfg.primary, "primary")?,
            validate_sc(&cfg.secondary, "secondary")?,
        ];
        let orbits = [
            orbit::circular_state(
                gm,
                o.radius_m,
                o.inclination_rad,
                o.raan_rad,
                o.arg_lat_primary_rad,
            ),
            orbit::circular_state(
                gm,
                o.radius_m,
                o.inclination_rad,
                o.raan_rad,
                o.arg_lat_primary_rad + o.separation_rad,
            ),
        ];
        let normal = orbit::orbit_normal(o.inclination_rad, o.raan_rad);
        let mean_motion = (gm / o.radius_m.powi(3)).sqrt();
        let los = orbits[1].r_m - orbits[0].r_m;
        let q0 = [
            frame_quaternion(&los, &normal),
            frame_quaternion(&-los, &normal),
        ];
        let cfgs = [&cfg.primary, &cfg.secondary];
        let names = ["primary", "secondary"];
        let mk = |i: usize| {
            let c = cfgs[i];
            let rng = |what: &str| crate::rng::stream(master_seed, &format!("{what}.{}", names[i]));
            // Z is along the orbit normal for both, so the LOS rate n is +Z.
            let attitude = AttitudeState {
                q_bn: q0[i],
                omega_rad_s: Vector3::new(0.0, 0.0, mean_motion),
            };
            Craft {
                body: bodies[i],
                mass_kg: c.mass_kg,
                d_m: Vector3::from(c.com_offset_m),
                facets: srp::box_facets(c.box_m[0], c.box_m[1], c.box_m[2]),
                layout: c.thrusters.clone(),
                thrust_noise_n: c.thrust_noise_n,
                state: PlantState {
                    attitude,
                    orbit: orbits[i],
                },
                avg_omega_dot: Vector3::zeros(),
                avg_accel: Vector3::zeros(),
                loads: AppliedLoads::default(),
                rng_thrust: rng("thrust"),
                rng_gyro: rng("gyro"),
                rng_ang_accel: rng("angaccel"),
                rng_accel: rng("accel"),
                rng_glitch: rng("accel_glitch"),
                accel_bias: AccelBias::draw(&cfg.noise, rng("accel_bias"), rng("accel_bias_walk")),
                rng_tilt: rng("tilt"),
                rng_star: rng("star"),
            }
        };
        let mut w = World {
            t_s: 0.0,
            dt_s: cfg.dt_s,
            gravity,
            gm,
            srp_on: s.enabled,
            p_srp: srp::solar_pressure_n_m2(s.irradiance_w_m2),
            optics: op,
            sun_i: sun.normalize(),
            gg_on: cfg.gravity_gradient_torque,
            noise: cfg.noise,
            sc: [mk(0), mk(1)],
        };
        // Integrating sensors before the first step: instantaneous values
        // with the thrusters off.
        for i in 0..2 {
            let st = w.sc[i].state;
            let (tau, f_srp) = w.disturbance(i, &st.attitude.q_bn, &st.orbit.r_m);
            let wd = attitude::euler_omega_dot(&w.sc[i].body, &st.attitude.omega_rad_s, &tau);
            w.sc[i].avg_omega_dot = wd;
            w.sc[i].avg_accel = w.accel_kinematic(i, &st, &wd) + f_srp / w.sc[i].mass_kg;
        }
        Ok(w)
    }

    /// Current time, s.
    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    /// Control step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// True state of the primary (0) or secondary (1); `None` otherwise.
    pub fn plant(&self, which: usize) -> Option<&PlantState> {
        self.sc.get(which).map(|c| &c.state)
    }

    /// Disturbance torque (gravity gradient + SRP about the true COM) and the
    /// SRP force, body axes, at attitude `q` and geocentric position `r_i`.
    #[inline]
    fn disturbance(
        &self,
        i: usize,
        q: &UnitQuaternion<f64>,
        r_i: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let c = &self.sc[i];
        let mut tau = Vector3::zeros();
        let mut f = Vector3::zeros();
        if self.gg_on {
            let r_b = q.inverse_transform_vector(r_i);
            tau += gravity::gravity_gradient_torque_nm(self.gm, &r_b, &c.body.inertia_kg_m2);
        }
        if self.srp_on {
            let s_b = q.inverse_transform_vector(&self.sun_i);
            let (fs, ts) = srp::srp_force_torque(self.p_srp, &c.facets, &self.optics, &s_b, &c.d_m);
            tau += ts;
            f += fs;
        }
        (tau, f)
    }

    /// omega_dot x l + omega x (omega x l) + a_gg with l = -d (body).
    fn accel_kinematic(&self, i: usize, st: &PlantState, omega_dot: &Vector3<f64>) -> Vector3<f64> {
        let l = -self.sc[i].d_m;
        let w = st.attitude.omega_rad_s;
        let q = st.attitude.q_bn;
        let r_b = q.inverse_transform_vector(&st.orbit.r_m);
        let a_gg = gravity::gravity_gradient_tensor(self.gm, &r_b) * l;
        omega_dot.cross(&l) + w.cross(&w.cross(&l)) + a_gg
    }

    /// Advance one control step with the commands held (N, one per thruster
    /// of each spacecraft, in layout order).
    pub fn step(
        &mut self,
        thrust_primary_n: &[f64],
        thrust_secondary_n: &[f64],
    ) -> Result<StepTruth, TruthError> {
        let cmds = [thrust_primary_n, thrust_secondary_n];
        for (i, c) in cmds.iter().enumerate() {
            if c.len() != self.sc[i].layout.len() {
                return Err(TruthError::ThrustLength {
                    expected: self.sc[i].layout.len(),
                    got: c.len(),
                });
            }
            if !c.iter().all(|x| x.is_finite()) {
                return Err(TruthError::NonFiniteCommand);
            }
        }
        let t0 = self.t_s;
        let dt = self.dt_s;
        for (i, cmd) in cmds.iter().enumerate() {
            let thrust = {
                let c = &mut self.sc[i];
                thrusters::apply(&c.layout, cmd, &c.d_m, c.thrust_noise_n, &mut c.rng_thrust)
            };
            let st0 = self.sc[i].state;
            let r0 = st0.orbit.r_m;
            let (tau_d0, f_srp0) = self.disturbance(i, &st0.attitude.q_bn, &r0);
            let att1 = attitude::rk4_step(&self.sc[i].body, &st0.attitude, t0, dt, |_, q, _| {
                thrust.torque_nm + self.disturbance(i, q, &r0).0
            });
            let f_body = thrust.force_n + f_srp0;
            let a_ng_i = st0.attitude.q_bn * (f_body / self.sc[i].mass_kg);
            // Harmonics once per step (see the module doc), central term at
            // every stage.
            let a_held = self.gravity.acceleration_nonspherical_eci(&r0, t0) + a_ng_i;
            let gm = self.gm;
            let orb1 = orbit::rk4_step(&st0.orbit, t0, dt, |_, r| {
                let r2 = r.norm_squared();
                -r * (gm / (r2 * r2.sqrt())) + a_held
            });
            let st1 = PlantState {
                attitude: att1,
                orbit: orb1,
            };
            let wd = (att1.omega_rad_s - st0.attitude.omega_rad_s) / dt;
            let (_, f_srp1) = self.disturbance(i, &att1.q_bn, &orb1.r_m);
            let kin =
                0.5 * (self.accel_kinematic(i, &st0, &wd) + self.accel_kinematic(i, &st1, &wd));
            let a_ng = (thrust.force_n + 0.5 * (f_srp0 + f_srp1)) / self.sc[i].mass_kg;
            let c = &mut self.sc[i];
            c.avg_omega_dot = wd;
            c.avg_accel = kin + a_ng;
            c.state = st1;
            c.loads = AppliedLoads {
                thrust_torque_nm: thrust.torque_nm.into(),
                thrust_force_n: thrust.force_n.into(),
                total_torque_nm: (thrust.torque_nm + tau_d0).into(),
                total_force_n: f_body.into(),
                clamped: thrust.clamped,
            };
        }
        self.t_s = t0 + dt;
        let (p, s) = (self.sc[0].loads, self.sc[1].loads);
        Ok(StepTruth {
            t_s: self.t_s,
            primary: p,
            secondary: s,
            clamped: p.clamped + s.clamped,
        })
    }

    /// Pointing truth now.
    pub fn pointing(&self) -> PointingTruth {
        let (a, b) = (&self.sc[0].state, &self.sc[1].state);
        let los = b.orbit.r_m - a.orbit.r_m;
        PointingTruth {
            primary: pointing::beam_tilt(&a.attitude.q_bn, &los),
            secondary: pointing::beam_tilt(&b.attitude.q_bn, &-los),
            relative_rad: pointing::relative_pointing_angle_rad(&a.attitude.q_bn, &b.attitude.q_bn),
        }
    }

    /// Sensor samples of both spacecraft at the current time (draws noise).
    pub fn sense(&mut self) -> [SensorSample; 2] {
        let pt = self.pointing();
        let tilts = [pt.primary, pt.secondary];
        let n = self.noise;
        let t_s = self.t_s;
        let dt_s = self.dt_s;
        let mut out = [0usize, 1].map(|i| {
            let c = &mut self.sc[i];
            let g = |rng: &mut Pcg64, sigma: f64| -> Vector3<f64> {
                Vector3::from_fn(|_, _| sigma * rng.sample::<f64, _>(StandardNormal))
            };
            let gyro = c.state.attitude.omega_rad_s + g(&mut c.rng_gyro, n.gyro_rad_s);
            let wd = c.avg_omega_dot + g(&mut c.rng_ang_accel, n.ang_accel_rad_s2);
            let mut acc = c.avg_accel + g(&mut c.rng_accel, n.accel_m_s2);
            // Its own stream, drawn only when glitches are on, so turning
            // them on leaves every other noise sample as it was.
            if n.accel_glitch_rate > 0.0 && c.rng_glitch.random::<f64>() < n.accel_glitch_rate {
                acc += g(&mut c.rng_glitch, n.accel_glitch_m_s2);
            }
            acc += c.accel_bias.sample(t_s, dt_s, n.accel_bias_walk_m_s2_rt_s);
            let tn = g(&mut c.rng_tilt, n.tilt_rad);
            let dth = g(&mut c.rng_star, n.star_rad);
            let q_star = c.state.attitude.q_bn * UnitQuaternion::from_scaled_axis(dth);
            let q = q_star.quaternion();
            SensorSample {
                t_s,
                gyro_rad_s: gyro.into(),
                ang_accel_rad_s2: wd.into(),
                accel_m_s2: acc.into(),
                tilt_rad: [tilts[i].about_y_rad + tn.x, tilts[i].about_z_rad + tn.y],
                star_q_bn: [q.i, q.j, q.k, q.w],
            }
        });
        // Keep the sign convention q4 >= 0 at the boundary.
        for s in &mut out {
            if s.star_q_bn[3] < 0.0 {
                s.star_q_bn = s.star_q_bn.map(|x| -x);
            }
        }
        out
    }

    /// The truth CSV row now (loads of the step that ended now).
    pub fn truth_row(&self) -> TruthRow {
        let pt = self.pointing();
        let tilt = [pt.primary.total_rad, pt.secondary.total_rad];
        TruthRow {
            t_s: self.t_s,
            sc: [0usize, 1].map(|i| {
                let c = &self.sc[i];
                let q = c.state.attitude.q_bn.quaternion();
                TruthRowSc {
                    q: [q.i, q.j, q.k, q.w],
                    w_rad_s: c.state.attitude.omega_rad_s.into(),
                    tau_nm: c.loads.total_torque_nm,
                    f_n: c.loads.total_force_n,
                    tilt_nrad: tilt[i] * 1e9,
                }
            }),
        }
    }
}
