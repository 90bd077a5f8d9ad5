//! Host-side comparison estimators of the COM offset on recorded telemetry
//! (analysis tools for the methods table, not flight software).
//!
//! Both methods fit the same accelerometer model (the flight software's
//! eqs. 32-35, written here again on purpose):
//!
//! `a_k - F_k / m = A_k l + beta + alpha t_k + n_k`,
//! `A_k = [w_dot_k x] + [w_k x]^2`, `l = -d`,
//!
//! where `d` is the offset from the nominal to the true COM (body, m). The
//! test mass sits at the nominal COM, so seen from the true COM it is at
//! `l = -d` (the truth's `World::accel_kinematic`, `bound.rs`, and
//! `fsw/src/estimation/accel_model.rs` use the same sign). The thrusters'
//! net force `F_k` accelerates the whole spacecraft, so the accelerometer
//! sees `F_k / m` too; it is removed with the commanded force.
//!
//! - [`batch_ls`]: a GRACE-style batch weighted least squares over all
//!   samples at once;
//! - [`ekf_rts`]: a Taiji-1-style forward Kalman filter, Rauch-Tung-Striebel
//!   smoother and chi-square innovation elimination.
//!
//! [`samples_from_log`] rebuilds the per-step samples from a telemetry log;
//! the torque and force of each step are recomputed from the commanded
//! thrusts and the layout here, not by the flight software's code, so that
//! a bug shared with it cannot hide itself.
//!
//! Internal units (as in `bound.rs`, so the normal matrix is well scaled):
//! `l` in um, accelerations in 1e-10 m/s^2 (the accelerometer's white noise
//! is of order one there), time in ks from the first sample.

pub mod batch_ls;
pub mod ekf_rts;

use crate::scenario::{Scenario, ScenarioError};
use crate::telemetry::{LogError, LogItem, LogReader};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use protocol::units::UM_PER_M;
use protocol::{Frame, ThrusterSpec};
use std::path::Path;

/// Significance of the batch least squares' residual rejection (the
/// 3-sigma equivalent of 3 dof).
pub const BATCH_REJECTION_SIGNIFICANCE: f64 = 0.0027;

/// Internal acceleration units per m/s^2 (unit 1e-10 m/s^2).
pub const ACC_UNITS_PER_M_S2: f64 = 1e10;
/// Seconds per internal time unit (ks).
pub const S_PER_TIME_UNIT: f64 = 1e3;
/// `A` [1/s^2] times this maps `l` [um] to internal acceleration units.
pub const REGRESSOR_UNITS: f64 = ACC_UNITS_PER_M_S2 / UM_PER_M;

/// The state `[l (um), beta (1e-10 m/s^2), alpha (1e-10 m/s^2 per ks)]`.
pub type State = SVector<f64, 9>;
/// Its covariance (or an information matrix over it).
pub type Cov = SMatrix<f64, 9, 9>;

/// One control step as the estimators take it (body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodSample {
    /// Sample time (the end of the step the averages cover), s.
    pub t_s: f64,
    /// Gyro rate at `t_s`, rad/s.
    pub gyro_rad_s: [f64; 3],
    /// Gyro rate at the start of the step (the previous sensor frame's);
    /// equal to `gyro_rad_s` for the first sample. The accelerometer
    /// averages `[w x]^2` over the step, so the regressor takes the mean of
    /// the two ends, as the truth's sample does (`World::step`).
    pub gyro_start_rad_s: [f64; 3],
    /// Angular-acceleration output, mean over the step just ended, rad/s^2.
    pub ang_accel_rad_s2: [f64; 3],
    /// Accelerometer output, mean over the step just ended, m/s^2.
    pub accel_m_s2: [f64; 3],
    /// Commanded thruster torque about the NOMINAL COM over the step the
    /// accelerometer sample averages, N m.
    pub torque_cmd_nm: [f64; 3],
    /// Commanded net thruster force over the same step, N.
    pub force_cmd_n: [f64; 3],
    /// Sum over the firing thrusters of their squared direction cosines,
    /// per axis (the thrust-noise variance on axis i is
    /// `sigma_thrust^2 * firing_axes[i]`).
    pub firing_axes: [f64; 3],
}

impl MethodSample {
    fn is_finite(&self) -> bool {
        self.t_s.is_finite()
            && [
                self.gyro_rad_s,
                self.gyro_start_rad_s,
                self.ang_accel_rad_s2,
                self.accel_m_s2,
                self.torque_cmd_nm,
                self.force_cmd_n,
                self.firing_axes,
            ]
            .iter()
            .flatten()
            .all(|x| x.is_finite())
    }
}

/// What the estimators assume of the vehicle and its sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodModel {
    /// Inertia about the COM, body, kg m^2 (for the Euler regressor).
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Mass, kg.
    pub mass_kg: f64,
    /// Accelerometer white noise per sample, m/s^2.
    pub sigma_accel_m_s2: f64,
    /// Angular-acceleration output white noise per sample, rad/s^2.
    pub sigma_ang_accel_rad_s2: f64,
    /// Thrust noise per firing thruster per sample, N.
    pub thrust_noise_n: f64,
    /// Random-walk density of the accelerometer bias, m/s^2 per sqrt(s).
    pub bias_walk_m_s2_rt_s: f64,
}

impl MethodModel {
    /// The primary's values from a scenario (what a ground segment would
    /// know from the vehicle's data sheet).
    pub fn from_scenario(s: &Scenario) -> Self {
        let p = &s.truth.primary;
        let n = &s.truth.noise;
        Self {
            inertia_kg_m2: p.inertia_kg_m2,
            mass_kg: p.mass_kg,
            sigma_accel_m_s2: n.accel_m_s2,
            sigma_ang_accel_rad_s2: n.ang_accel_rad_s2,
            thrust_noise_n: p.thrust_noise_n,
            bias_walk_m_s2_rt_s: n.accel_bias_walk_m_s2_rt_s,
        }
    }

    fn check(&self) -> Result<(), MethodError> {
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        let fields = [
            (self.mass_kg.is_finite() && self.mass_kg > 0.0, "mass_kg"),
            (
                self.sigma_accel_m_s2.is_finite() && self.sigma_accel_m_s2 > 0.0,
                "sigma_accel_m_s2",
            ),
            (
                nonneg(self.sigma_ang_accel_rad_s2),
                "sigma_ang_accel_rad_s2",
            ),
            // As in `bound`: a model built by hand, not from a validated
            // scenario, reaches the solvers through this check only.
            (nonneg(self.thrust_noise_n), "thrust_noise_n"),
            (nonneg(self.bias_walk_m_s2_rt_s), "bias_walk_m_s2_rt_s"),
            (
                self.inertia_kg_m2.iter().flatten().all(|x| x.is_finite()),
                "inertia_kg_m2",
            ),
        ];
        match fields.iter().find(|(ok, _)| !ok) {
            Some((_, field)) => Err(MethodError::InvalidModel(field)),
            None => Ok(()),
        }
    }
}

/// Where the `w_dot` of the regressor comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OmegaDotSource {
    /// The angular-acceleration output, as GRACE-style ground processing
    /// has it. Its noise enters the regressor (errors in variables): it
    /// adds `sigma_wd^2 (l_j^2 + l_k^2)` to axis i's variance, which the
    /// weights carry, and it attenuates the estimate towards zero by about
    /// `var(w_dot) / (var(w_dot) + sigma_wd^2)` per axis, which no weight
    /// can undo. On the paper's maneuver (`w_dot` of order 1e-7 rad/s^2
    /// against 1e-6 of output noise) the attenuation dominates.
    #[default]
    Measured,
    /// Euler's equation from the commanded torque about the nominal COM:
    /// `J^-1 (tau - w x J w)`, `w` the step's mean gyro rate. Noise-free
    /// but blind to the thrust noise and disturbance torques (and to the
    /// `F x d` torque of the offset itself).
    EulerFromTorque,
}

/// A COM offset estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodEstimate {
    /// Offset from the nominal to the true COM, body, um (`d = -l`).
    pub d_um: [f64; 3],
    /// 1-sigma of each component, um (formal).
    pub sigma_um: [f64; 3],
    /// Covariance of `d`, um^2 (formal).
    pub cov_um2: [[f64; 3]; 3],
    /// Samples that entered the estimate.
    pub samples_used: usize,
    /// Samples eliminated as outliers.
    pub samples_rejected: usize,
}

impl MethodEstimate {
    /// From the state `x` (whose first three entries are `l` in um) and its
    /// covariance.
    fn from_state(x: &State, p: &Cov, used: usize, rejected: usize) -> Self {
        let cov = p.fixed_view::<3, 3>(0, 0).into_owned();
        Self {
            d_um: [-x[0], -x[1], -x[2]],
            sigma_um: [0, 1, 2].map(|i| cov[(i, i)].max(0.0).sqrt()),
            cov_um2: [0, 1, 2].map(|r| [0, 1, 2].map(|c| cov[(r, c)])),
            samples_used: used,
            samples_rejected: rejected,
        }
    }
}

/// Why an estimate or a log read failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum MethodError {
    /// A sample holds a NaN or an infinity.
    NonFiniteSample {
        /// Its index.
        index: usize,
    },
    /// A sample's time is not after the previous one's.
    TimeNotIncreasing {
        /// Its index.
        index: usize,
    },
    /// Fewer samples than the estimator needs.
    TooFewSamples {
        /// Samples given (or left after rejection).
        got: usize,
        /// Samples needed.
        need: usize,
    },
    /// The normal matrix (or a covariance) is singular or not positive
    /// definite: the maneuver does not observe every state.
    Singular,
    /// The result went non-finite.
    NonFiniteResult,
    /// A model or option value is out of range (the field is named).
    InvalidModel(&'static str),
    /// The log cannot be read.
    Log(LogError),
    /// The log's header is not a scenario.
    Scenario(ScenarioError),
    /// The log is damaged, truncated or not what a run writes.
    BadLog(String),
}

impl std::fmt::Display for MethodError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFiniteSample { index } => write!(f, "methods: sample {index} is not finite"),
            Self::TimeNotIncreasing { index } => {
                write!(f, "methods: sample {index}: time not increasing")
            }
            Self::TooFewSamples { got, need } => {
                write!(f, "methods: {got} samples, at least {need} needed")
            }
            Self::Singular => f.write_str(
                "methods: normal matrix singular (the maneuver does not observe every state)",
            ),
            Self::NonFiniteResult => f.write_str("methods: result not finite"),
            Self::InvalidModel(field) => write!(f, "methods: {field} out of range"),
            Self::Log(e) => write!(f, "methods: {e}"),
            Self::Scenario(e) => write!(f, "methods: log header: {e}"),
            Self::BadLog(why) => write!(f, "methods: telemetry log: {why}"),
        }
    }
}

impl std::error::Error for MethodError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Log(e) => Some(e),
            Self::Scenario(e) => Some(e),
            _ => None,
        }
    }
}

impl From<LogError> for MethodError {
    fn from(e: LogError) -> Self {
        Self::Log(e)
    }
}

/// Prior 1-sigma of the states, SI units (a diagonal Gaussian at zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// Each component of `l`, m.
    pub sigma_l_m: f64,
    /// Each component of the bias `beta`, m/s^2.
    pub sigma_beta_m_s2: f64,
    /// Each component of the drift rate `alpha`, m/s^3.
    pub sigma_alpha_m_s3: f64,
}

impl Prior {
    /// Wide enough that the estimate is the data's: 1 cm on `l` (50 times
    /// the paper's offset), 1e-5 m/s^2 on the bias (100 times the truth's
    /// default), 1e-8 m/s^3 on its drift rate.
    pub const DIFFUSE: Self = Self {
        sigma_l_m: 1e-2,
        sigma_beta_m_s2: 1e-5,
        sigma_alpha_m_s3: 1e-8,
    };

    /// Its variances in internal units, state order `[l, beta, alpha]`.
    fn variances(&self) -> Result<State, MethodError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(ok(self.sigma_l_m) && ok(self.sigma_beta_m_s2) && ok(self.sigma_alpha_m_s3)) {
            return Err(MethodError::InvalidModel("prior"));
        }
        let sl = self.sigma_l_m * UM_PER_M;
        let sb = self.sigma_beta_m_s2 * ACC_UNITS_PER_M_S2;
        let sa = self.sigma_alpha_m_s3 * ACC_UNITS_PER_M_S2 * S_PER_TIME_UNIT;
        Ok(State::from_fn(|i, _| match i {
            0..=2 => sl * sl,
            3..=5 => sb * sb,
            _ => sa * sa,
        }))
    }
}

/// The step's mean gyro rate, rad/s.
fn mean_rate(s: &MethodSample) -> Vector3<f64> {
    (Vector3::from(s.gyro_start_rad_s) + Vector3::from(s.gyro_rad_s)) * 0.5
}

/// `w_dot` of the regressor, rad/s^2 (see [`OmegaDotSource`]).
fn regressor_omega_dot(
    s: &MethodSample,
    model: &MethodModel,
    source: OmegaDotSource,
) -> Result<Vector3<f64>, MethodError> {
    match source {
        OmegaDotSource::Measured => Ok(Vector3::from(s.ang_accel_rad_s2)),
        OmegaDotSource::EulerFromTorque => {
            let j = Matrix3::from_fn(|r, c| model.inertia_kg_m2[r][c]);
            let w = mean_rate(s);
            let rhs = Vector3::from(s.torque_cmd_nm) - w.cross(&(j * w));
            j.cholesky()
                .map(|c| c.solve(&rhs))
                .ok_or(MethodError::InvalidModel("inertia_kg_m2"))
        }
    }
}

/// `A_k = [w_dot x] + ([w_0 x]^2 + [w_1 x]^2) / 2`, 1/s^2 (eq. 34 as it
/// should read; the mean of the squares over the step's two gyro samples).
pub fn regressor(
    s: &MethodSample,
    model: &MethodModel,
    source: OmegaDotSource,
) -> Result<Matrix3<f64>, MethodError> {
    let wd = regressor_omega_dot(s, model, source)?;
    Ok(crate::bound::averaged_regressor(
        &wd,
        &Vector3::from(s.gyro_start_rad_s),
        &Vector3::from(s.gyro_rad_s),
    ))
}

/// The measurement `a_k - F_k / m` in internal units (1e-10 m/s^2).
fn measurement_units(s: &MethodSample, model: &MethodModel) -> Vector3<f64> {
    (Vector3::from(s.accel_m_s2) - Vector3::from(s.force_cmd_n) / model.mass_kg)
        * ACC_UNITS_PER_M_S2
}

/// Per-axis noise variance of a sample, internal units: the accelerometer's
/// white noise, the thrust noise of the firing thrusters over the mass
/// (`sigma_thrust^2 firing_axes[i] / m^2`), and, for the measured `w_dot`,
/// its noise through the lever arm `l_guess_um` (`[n x] l` has variance
/// `sigma_wd^2 (l_j^2 + l_k^2)` on axis i).
fn noise_variance_units(
    s: &MethodSample,
    model: &MethodModel,
    source: OmegaDotSource,
    l_guess_um: &Vector3<f64>,
) -> Vector3<f64> {
    let u2 = ACC_UNITS_PER_M_S2 * ACC_UNITS_PER_M_S2;
    let thrust = (model.thrust_noise_n / model.mass_kg).powi(2);
    let wd2 = match source {
        OmegaDotSource::Measured => model.sigma_ang_accel_rad_s2.powi(2),
        OmegaDotSource::EulerFromTorque => 0.0,
    };
    let l_m = l_guess_um / UM_PER_M;
    let l2 = l_m.component_mul(&l_m);
    let lever = Vector3::new(l2.y + l2.z, l2.x + l2.z, l2.x + l2.y);
    Vector3::from_fn(|i, _| {
        (model.sigma_accel_m_s2.powi(2) + thrust * s.firing_axes[i] + wd2 * lever[i]) * u2
    })
}

/// Row `axis` of `H_k = [A_k, I, t_k I]` (internal units, state order
/// `[l, beta, alpha]`).
fn h_row(a_units: &Matrix3<f64>, t_units: f64, axis: usize) -> State {
    let mut h = State::zeros();
    for j in 0..3 {
        h[j] = a_units[(axis, j)];
    }
    h[3 + axis] = 1.0;
    h[6 + axis] = t_units;
    h
}

/// One sample in internal units: `H_k` (3 x 9) and `z_k`.
struct Linearised {
    h: SMatrix<f64, 3, 9>,
    z: Vector3<f64>,
}

fn linearise(
    s: &MethodSample,
    model: &MethodModel,
    source: OmegaDotSource,
    t0_s: f64,
) -> Result<Linearised, MethodError> {
    let a = regressor(s, model, source)? * REGRESSOR_UNITS;
    let t_units = (s.t_s - t0_s) / S_PER_TIME_UNIT;
    let mut h = SMatrix::<f64, 3, 9>::zeros();
    for axis in 0..3 {
        h.set_row(axis, &h_row(&a, t_units, axis).transpose());
    }
    Ok(Linearised {
        h,
        z: measurement_units(s, model),
    })
}

/// Refuse non-finite samples, times that do not increase, and fewer than
/// `need` samples, before anything is computed.
fn check_samples(samples: &[MethodSample], need: usize) -> Result<(), MethodError> {
    if samples.len() < need {
        return Err(MethodError::TooFewSamples {
            got: samples.len(),
            need,
        });
    }
    let mut last = f64::NEG_INFINITY;
    for (index, s) in samples.iter().enumerate() {
        if !s.is_finite() {
            return Err(MethodError::NonFiniteSample { index });
        }
        if s.t_s <= last {
            return Err(MethodError::TimeNotIncreasing { index });
        }
        last = s.t_s;
    }
    Ok(())
}

/// The upper `significance` point of the chi-square distribution with 3
/// degrees of freedom (the gate on a 3-axis normalised residual), by
/// bisection on its closed-form survival function
/// `Q(x) = erfc(sqrt(x/2)) + sqrt(2x/pi) exp(-x/2)`.
pub fn chi2_3dof_critical(significance: f64) -> Result<f64, MethodError> {
    if !(significance > 0.0 && significance < 1.0) {
        return Err(MethodError::InvalidModel("significance"));
    }
    let q = |x: f64| {
        erfc((x / 2.0).sqrt()) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()
    };
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while q(hi) > significance {
        hi *= 2.0;
        if hi > 1e4 {
            return Err(MethodError::InvalidModel("significance"));
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if q(mid) > significance {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// Complementary error function, fractional error below 1.2e-7 everywhere
/// (the Chebyshev fit of Numerical Recipes' `erfcc`): a threshold needs no
/// more, and its relative accuracy holds in the far tail where small
/// significances put the gate.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// The true offset of the primary, um (what the estimates are scored on).
pub fn truth_offset_um(s: &Scenario) -> [f64; 3] {
    s.truth.primary.com_offset_m.map(|x| x * UM_PER_M)
}

/// Net force and torque about the NOMINAL COM of commanded thrusts on a
/// layout (`F = sum f_i u_i`, `tau = sum r_i x f_i u_i`, the physical
/// order of `truth::thrusters`), and the per-axis firing count
/// `sum u_i^2` over the thrusters that fire. Commands are clamped to
/// `[0, max]` first, as the truth clamps them; a thruster at zero is off.
pub fn thrust_loads(layout: &[ThrusterSpec], thrust_n: &[f64]) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let mut force = Vector3::zeros();
    let mut torque = Vector3::zeros();
    let mut firing = [0.0; 3];
    for (spec, &c) in layout.iter().zip(thrust_n) {
        let f = c.clamp(0.0, spec.max_n);
        if f <= 0.0 {
            continue;
        }
        let u = Vector3::from(spec.dir);
        let fk = u * f;
        force += fk;
        torque += Vector3::from(spec.r_m).cross(&fk);
        for (acc, d) in firing.iter_mut().zip(spec.dir) {
            *acc += d * d;
        }
    }
    (force.into(), torque.into(), firing)
}

/// The host methods' samples as a run's sensor and command frames come:
/// each sensor frame a sample under the command in force over the step it
/// averages (the one answering the frame before), each command the loads of
/// the steps after it (`samples_from_log`, and `comcal estimate` on a
/// telemetry CSV).
#[derive(Debug)]
pub struct SampleSeries {
    layout: Vec<ThrusterSpec>,
    held_n: Vec<f64>,
    loads: ([f64; 3], [f64; 3], [f64; 3]),
    prev_gyro: Option<[f64; 3]>,
    /// The samples so far, in frame order.
    pub samples: Vec<MethodSample>,
}

impl SampleSeries {
    /// No command yet: every thruster off.
    pub fn new(layout: Vec<ThrusterSpec>) -> Self {
        let held_n = vec![0.0; layout.len()];
        let loads = thrust_loads(&layout, &held_n);
        Self {
            layout,
            held_n,
            loads,
            prev_gyro: None,
            samples: Vec::new(),
        }
    }

    /// A sensor frame: one sample.
    pub fn sensor(&mut self, sf: &protocol::SensorFrame) {
        let (force, torque, firing) = self.loads;
        self.samples.push(MethodSample {
            t_s: sf.t_ns as f64 * 1e-9,
            gyro_rad_s: sf.gyro_rad_s,
            gyro_start_rad_s: self.prev_gyro.unwrap_or(sf.gyro_rad_s),
            ang_accel_rad_s2: sf.ang_accel_rad_s2,
            accel_m_s2: sf.accel_m_s2,
            torque_cmd_nm: torque,
            force_cmd_n: force,
            firing_axes: firing,
        });
        self.prev_gyro = Some(sf.gyro_rad_s);
    }

    /// A command (per-thruster thrust, N): in force from the next sample on.
    pub fn command(&mut self, thrust_n: &[f64]) {
        for (i, h) in self.held_n.iter_mut().enumerate() {
            *h = thrust_n.get(i).copied().unwrap_or(0.0);
        }
        self.loads = thrust_loads(&self.layout, &self.held_n);
    }
}

/// Read a comcal telemetry log and rebuild one [`MethodSample`] per sensor
/// frame of the primary.
///
/// Timing (`sil.rs`): at step k the driver sends sensor frame k (whose
/// accelerometer and angular-acceleration outputs average step k-1), takes
/// the command that answers it and holds it over step k; sensor frame k+1
/// then averages step k. So sample k pairs with the command held after the
/// replies to frame k-1: the latest command received in a reply to a
/// sensor frame before frame k (a reply without a command leaves the
/// previous one held). Sample 0 averages nothing yet (the truth gives the
/// instantaneous values with the thrusters off) and pairs with zero
/// thrust. Replies to the configuration frame are not applied by the
/// driver and are not here either.
///
/// Refuses a log whose header CRC fails, with a frame that does not
/// decode, or without an intact footer: a sample paired with the wrong
/// command would bias the estimate silently.
pub fn samples_from_log(path: &Path) -> Result<(Scenario, Vec<MethodSample>), MethodError> {
    let file = std::fs::File::open(path).map_err(|e| MethodError::Log(LogError::Io(e)))?;
    let mut reader = LogReader::new(std::io::BufReader::new(file))?;
    if !reader.header().intact() {
        return Err(MethodError::BadLog("header CRC fails".into()));
    }
    let scenario = Scenario::from_toml(&reader.header().toml).map_err(MethodError::Scenario)?;
    let mut series = SampleSeries::new(scenario.truth.primary.thrusters.clone());
    let mut after_sensor = false;
    let mut footer_ok = false;
    while let Some(item) = reader.next_item()? {
        match item {
            LogItem::Frame(raw) => {
                let frame = raw.decode().map_err(|e| {
                    MethodError::BadLog(format!("frame {} does not decode: {e}", raw.index))
                })?;
                match frame {
                    Frame::Sensor(sf) => {
                        series.sensor(&sf);
                        after_sensor = true;
                    }
                    Frame::Command(c) if after_sensor => series.command(&c.thrust_n),
                    Frame::Command(_) | Frame::Estimate(_) | Frame::Config(_) | Frame::Fault(_) => {
                    }
                }
            }
            LogItem::Footer(f) => {
                if !f.intact() {
                    return Err(MethodError::BadLog("footer CRC fails".into()));
                }
                let seen = reader.frames_seen();
                if (f.frame_count, f.frames_len, f.frames_crc) != (seen.count, seen.len, seen.crc) {
                    return Err(MethodError::BadLog(
                        "frames section does not match the footer".into(),
                    ));
                }
                footer_ok = true;
            }
            LogItem::FooterDamaged { why, .. } => {
                return Err(MethodError::BadLog(format!("footer damaged: {why}")))
            }
            LogItem::Truncated { offset, .. } => {
                return Err(MethodError::BadLog(format!("truncated at byte {offset}")))
            }
            LogItem::NoFooter { .. } => {
                return Err(MethodError::BadLog("no footer (the run died)".into()))
            }
        }
    }
    if !footer_ok {
        return Err(MethodError::BadLog("no footer".into()));
    }
    Ok((scenario, series.samples))
}

/// Synthetic samples with a known answer, for the tests of both methods.
#[cfg(test)]
pub(crate) mod synth {
    use super::{MethodModel, MethodSample};
    use nalgebra::Vector3;
    use rand::RngExt;
    use rand_distr::StandardNormal;

    /// What the synthetic run is made of.
    #[derive(Debug, Clone, Copy)]
    pub struct Synth {
        /// Samples.
        pub n: usize,
        /// Step, s.
        pub dt_s: f64,
        /// Time of the first sample, s (not zero, so the time origin of the
        /// drift is exercised).
        pub t0_s: f64,
        /// True offset, um (`l = -d`).
        pub d_um: [f64; 3],
        /// Bias at the first sample, m/s^2.
        pub beta_m_s2: [f64; 3],
        /// Bias drift, m/s^3.
        pub alpha_m_s3: [f64; 3],
        /// Random-walk density of the bias, m/s^2 per sqrt(s).
        pub walk_m_s2_rt_s: f64,
        /// Accelerometer white noise, m/s^2.
        pub sigma_accel_m_s2: f64,
        /// Thrust noise per firing thruster, N.
        pub thrust_noise_n: f64,
        /// Angular-acceleration output white noise, rad/s^2.
        pub sigma_ang_accel_rad_s2: f64,
        /// A spike of this many noise sigmas on every axis of one sample.
        pub outlier: Option<(usize, f64)>,
    }

    impl Default for Synth {
        fn default() -> Self {
            Self {
                n: 3000,
                dt_s: 0.1,
                t0_s: 100.0,
                d_um: [200.0, -150.0, 250.0],
                beta_m_s2: [1e-7, -2e-7, 5e-8],
                alpha_m_s3: [1e-12, -3e-12, 2e-12],
                walk_m_s2_rt_s: 0.0,
                sigma_accel_m_s2: 4e-10,
                thrust_noise_n: 0.3e-6,
                sigma_ang_accel_rad_s2: 0.0,
                outlier: None,
            }
        }
    }

    const MASS_KG: f64 = 600.0;

    /// Body rate, rad/s: a slow spin about Z plus a sinusoid of 2e-6
    /// rad/s^2 angular-acceleration amplitude on each axis, at periods
    /// 7, 11 and 13 s.
    fn rate(t: f64) -> Vector3<f64> {
        let periods = [7.0, 11.0, 13.0];
        let phase = [0.3, 1.1, 2.0];
        let spin = [0.0, 0.0, 2e-4];
        Vector3::from_fn(|i, _| {
            let w = 2.0 * std::f64::consts::PI / periods[i];
            spin[i] + 2e-6 / w * (w * t + phase[i]).sin()
        })
    }

    /// The samples and the model that generated them; `seed` `None` for no
    /// noise at all. Odd samples fire two X thrusters and one Y thruster
    /// (a net force the estimator must remove, and thrust noise it must
    /// weight).
    pub fn generate(cfg: &Synth, seed: Option<u64>) -> (Vec<MethodSample>, MethodModel) {
        let model = MethodModel {
            inertia_kg_m2: protocol::PAPER_INERTIA_KG_M2,
            mass_kg: MASS_KG,
            sigma_accel_m_s2: cfg.sigma_accel_m_s2,
            sigma_ang_accel_rad_s2: cfg.sigma_ang_accel_rad_s2,
            thrust_noise_n: cfg.thrust_noise_n,
            bias_walk_m_s2_rt_s: cfg.walk_m_s2_rt_s,
        };
        let mut rng = seed.map(|s| crate::rng::stream(s, "methods.synth"));
        let mut gauss = move || -> f64 {
            rng.as_mut()
                .map_or(0.0, |r| r.sample::<f64, _>(StandardNormal))
        };
        let l_m = -Vector3::from(cfg.d_um) * 1e-6;
        let mut walk = Vector3::zeros();
        let mut out = Vec::with_capacity(cfg.n);
        for k in 0..cfg.n {
            let t = cfg.t0_s + k as f64 * cfg.dt_s;
            let (w0, w1) = (rate(t - cfg.dt_s), rate(t));
            let wd = (w1 - w0) / cfg.dt_s;
            let kin =
                wd.cross(&l_m) + 0.5 * (w0.cross(&w0.cross(&l_m)) + w1.cross(&w1.cross(&l_m)));
            let firing = k % 2 == 1;
            let firing_axes = if firing { [2.0, 1.0, 0.0] } else { [0.0; 3] };
            let force_n = if firing {
                Vector3::new(3e-5, -1e-5, 0.0)
            } else {
                Vector3::zeros()
            };
            let tsince = t - cfg.t0_s;
            let bias = Vector3::from(cfg.beta_m_s2) + Vector3::from(cfg.alpha_m_s3) * tsince + walk;
            let noise = Vector3::from_fn(|i, _| {
                let var = cfg.sigma_accel_m_s2.powi(2)
                    + (cfg.thrust_noise_n / MASS_KG).powi(2) * firing_axes[i];
                var.sqrt() * gauss()
            });
            let spike = match cfg.outlier {
                Some((at, n_sigma)) if at == k => Vector3::repeat(n_sigma * cfg.sigma_accel_m_s2),
                _ => Vector3::zeros(),
            };
            let acc = kin + force_n / MASS_KG + bias + noise + spike;
            let step = cfg.walk_m_s2_rt_s * cfg.dt_s.sqrt();
            walk += Vector3::from_fn(|_, _| step * gauss());
            let wd_out = wd + Vector3::from_fn(|_, _| cfg.sigma_ang_accel_rad_s2 * gauss());
            // The torque Euler's equation turns back into exactly `wd` at
            // the step's mean rate.
            let j = nalgebra::Matrix3::from_fn(|r, c| protocol::PAPER_INERTIA_KG_M2[r][c]);
            let w_mid = (w0 + w1) * 0.5;
            let torque = j * wd + w_mid.cross(&(j * w_mid));
            out.push(MethodSample {
                t_s: t,
                gyro_rad_s: w1.into(),
                gyro_start_rad_s: w0.into(),
                ang_accel_rad_s2: wd_out.into(),
                accel_m_s2: acc.into(),
                torque_cmd_nm: torque.into(),
                force_cmd_n: force_n.into(),
                firing_axes,
            });
        }
        (out, model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sil::{run, RunOptions};

    #[test]
    fn chi2_critical_values_match_the_tables() {
        for (alpha, want) in [(0.05, 7.814_728), (0.01, 11.344_867), (0.001, 16.266_236)] {
            let Ok(got) = chi2_3dof_critical(alpha) else {
                unreachable!("valid significance")
            };
            assert!((got - want).abs() < 1e-4, "{alpha}: {got} vs {want}");
        }
        assert!(chi2_3dof_critical(0.0).is_err());
        assert!(chi2_3dof_critical(1.0).is_err());
        assert!(chi2_3dof_critical(f64::NAN).is_err());
    }

    #[test]
    fn the_regressor_is_the_two_cross_products() {
        let s = MethodSample {
            t_s: 0.0,
            gyro_rad_s: [1e-3, -2e-3, 3e-3],
            gyro_start_rad_s: [1.2e-3, -1.0e-3, 2e-3],
            ang_accel_rad_s2: [4e-6, 5e-6, -6e-6],
            accel_m_s2: [0.0; 3],
            torque_cmd_nm: [0.0; 3],
            force_cmd_n: [0.0; 3],
            firing_axes: [0.0; 3],
        };
        let model = MethodModel {
            inertia_kg_m2: protocol::PAPER_INERTIA_KG_M2,
            mass_kg: 600.0,
            sigma_accel_m_s2: 1e-10,
            sigma_ang_accel_rad_s2: 0.0,
            thrust_noise_n: 0.0,
            bias_walk_m_s2_rt_s: 0.0,
        };
        let l = Vector3::new(1e-4, -2e-4, 3e-4);
        let (w0, w1) = (
            Vector3::from(s.gyro_start_rad_s),
            Vector3::from(s.gyro_rad_s),
        );
        let want = Vector3::from(s.ang_accel_rad_s2).cross(&l)
            + 0.5 * (w0.cross(&w0.cross(&l)) + w1.cross(&w1.cross(&l)));
        let Ok(a) = regressor(&s, &model, OmegaDotSource::Measured) else {
            unreachable!("measured source cannot fail")
        };
        assert!((a * l - want).norm() < 1e-22, "{}", (a * l - want).norm());
        // Euler: J^-1 (tau - w x J w), w the step's mean rate.
        let mut e = s;
        e.torque_cmd_nm = [2e-4, -1e-4, 5e-5];
        let Ok(a_e) = regressor(&e, &model, OmegaDotSource::EulerFromTorque) else {
            unreachable!("the paper inertia is positive definite")
        };
        let j = Matrix3::from_fn(|r, c| model.inertia_kg_m2[r][c]);
        let w = (w0 + w1) * 0.5;
        let wd = j.try_inverse().unwrap_or_else(Matrix3::zeros)
            * (Vector3::from(e.torque_cmd_nm) - w.cross(&(j * w)));
        let want_e = wd.cross(&l) + 0.5 * (w0.cross(&w0.cross(&l)) + w1.cross(&w1.cross(&l)));
        assert!((a_e * l - want_e).norm() < 1e-22);
    }

    #[test]
    fn thrust_loads_take_the_moment_in_the_physical_order() {
        let layout = [
            // At +X pushing +Y: torque +Z (r x F = x cross y = z).
            ThrusterSpec {
                r_m: [1.0, 0.0, 0.0],
                dir: [0.0, 1.0, 0.0],
                max_n: 1e-4,
            },
            ThrusterSpec {
                r_m: [0.0, 0.0, 0.5],
                dir: [0.6, 0.8, 0.0],
                max_n: 1e-4,
            },
            ThrusterSpec {
                r_m: [0.0, 1.0, 0.0],
                dir: [0.0, 0.0, 1.0],
                max_n: 1e-4,
            },
        ];
        // The second is commanded over its maximum and is clamped, the
        // third below zero and is off.
        let (f, tau, firing) = thrust_loads(&layout, &[2e-5, 3e-4, -1e-6]);
        let want_f = [1e-4 * 0.6, 2e-5 + 1e-4 * 0.8, 0.0];
        // (0,0,0.5) x (0.6,0.8,0)e-4 = (-0.4, 0.3, 0)e-4.
        let want_tau = [-0.4e-4, 0.3e-4, 2e-5];
        for i in 0..3 {
            assert!((f[i] - want_f[i]).abs() < 1e-18, "{f:?}");
            assert!((tau[i] - want_tau[i]).abs() < 1e-18, "{tau:?}");
        }
        let want_firing = [0.36, 1.64, 0.0];
        for i in 0..3 {
            assert!((firing[i] - want_firing[i]).abs() < 1e-15, "{firing:?}");
        }
    }

    /// A short real run of the paper scenario, logged, read back.
    #[test]
    fn samples_from_a_real_log_pair_each_frame_with_the_command_held_over_its_step() {
        let dir = crate::output::TestDir::new("methods");
        let log = dir.join("run.tlm");
        let csv = dir.join("truth.csv");
        let mut s = crate::scenario::paper();
        s.duration_s = 60.0;
        let opts = RunOptions {
            log: Some(log.clone()),
            truth_csv: Some(csv.clone()),
            ..RunOptions::default()
        };
        assert!(run(&s, &opts).is_ok());
        let read = samples_from_log(&log);
        let Ok((scenario, samples)) = read else {
            unreachable!("the log reads back: {:?}", read.err())
        };
        assert_eq!(scenario, s);

        // One sample per sensor frame, counted independently.
        let sensor_frames = count_sensor_frames(&log);
        let steps = (s.duration_s / s.truth.dt_s).round() as usize;
        assert_eq!(samples.len(), sensor_frames);
        assert_eq!(samples.len(), steps);
        assert_eq!(samples[0].force_cmd_n, [0.0; 3]);

        // The truth's torque about the TRUE COM over the step ending at t
        // (row t) is tau_nominal - d x F plus the thrust noise and the
        // disturbances; the sample at t must carry the command of that step.
        let rows = truth_rows(&csv);
        let d = Vector3::from(s.truth.primary.com_offset_m);
        let mismatch = |shift: usize| -> f64 {
            let mut sum = 0.0;
            let mut n = 0.0;
            for (k, smp) in samples.iter().enumerate().skip(1 + shift) {
                let Some((t, tau_true)) = rows.get(k - 1 - shift) else {
                    continue;
                };
                if shift == 0 {
                    assert!((t - smp.t_s).abs() < 1e-6, "row {t} vs sample {}", smp.t_s);
                }
                let tau =
                    Vector3::from(smp.torque_cmd_nm) - d.cross(&Vector3::from(smp.force_cmd_n));
                sum += (tau - tau_true).norm_squared();
                n += 1.0;
            }
            (sum / n).sqrt()
        };
        let (aligned, shifted) = (mismatch(0), mismatch(1));
        // Twelve thrusters of 0.3 uN noise at arms of about 1.5 m give a
        // few 1e-6 N m; a one-step error costs tens of times that.
        assert!(aligned < 5e-6, "aligned RMS {aligned} N m");
        assert!(
            shifted > 5.0 * aligned,
            "shifted {shifted} vs aligned {aligned}"
        );

        // The batch on it: finite, with a finite formal sigma.
        let model = MethodModel::from_scenario(&scenario);
        let opts = batch_ls::BatchOptions {
            source: OmegaDotSource::EulerFromTorque,
            ..batch_ls::BatchOptions::default()
        };
        let est = batch_ls::estimate(&samples, &model, &opts);
        let Ok(est) = est else {
            unreachable!("60 s of the paper maneuver is observable: {:?}", est.err())
        };
        assert!(est.d_um.iter().chain(&est.sigma_um).all(|x| x.is_finite()));
        assert!(est.sigma_um.iter().all(|&x| x > 0.0));

        // The same log cut short, or with one frame byte flipped, is
        // refused rather than paired wrongly.
        let bytes = std::fs::read(&log).unwrap_or_default();
        let cut = dir.join("cut.tlm");
        assert!(std::fs::write(&cut, &bytes[..bytes.len() / 2]).is_ok());
        assert!(matches!(
            samples_from_log(&cut),
            Err(MethodError::BadLog(_))
        ));
        let mut flipped = bytes.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x10;
        let bad = dir.join("flipped.tlm");
        assert!(std::fs::write(&bad, &flipped).is_ok());
        assert!(matches!(
            samples_from_log(&bad),
            Err(MethodError::BadLog(_))
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn count_sensor_frames(path: &Path) -> usize {
        let Ok(f) = std::fs::File::open(path) else {
            return 0;
        };
        let Ok(mut r) = LogReader::new(std::io::BufReader::new(f)) else {
            return 0;
        };
        let mut n = 0;
        while let Ok(Some(item)) = r.next_item() {
            if let LogItem::Frame(raw) = item {
                n += usize::from(matches!(raw.decode(), Ok(Frame::Sensor(_))));
            }
        }
        n
    }

    /// `(t, primary total torque)` of each truth CSV row.
    fn truth_rows(path: &Path) -> Vec<(f64, Vector3<f64>)> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        text.lines()
            .skip(1)
            .filter_map(|line| {
                let v: Vec<f64> = line.split(',').filter_map(|x| x.parse().ok()).collect();
                // t, q1..q4, wx..wz, tau_x..tau_z, ...
                Some((
                    *v.first()?,
                    Vector3::new(*v.get(8)?, *v.get(9)?, *v.get(10)?),
                ))
            })
            .collect()
    }

    #[test]
    fn a_damaged_or_missing_log_is_a_typed_error() {
        assert!(matches!(
            samples_from_log(Path::new("/nonexistent/comcal.tlm")),
            Err(MethodError::Log(_))
        ));
    }
}
