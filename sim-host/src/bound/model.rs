//! What the executed bound assumes (the truth's noise, mass, layout, bias
//! walk and tilt noise) and why it can fail.

use crate::truth::{ThrusterSpec, TruthConfig};

/// Why the bound cannot be computed or extended.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum BoundError {
    /// A model value is out of range (the field is named).
    InvalidModel(&'static str),
    /// A step carries a NaN or an infinity (nothing was changed).
    NonFiniteInput,
    /// A step's time is not after the previous one's (nothing was changed).
    TimeNotIncreasing,
    /// A thrust vector whose length is not the layout's.
    ThrustLength {
        /// Thrusters in the layout.
        expected: usize,
        /// Commands given.
        got: usize,
    },
    /// The covariance went non-finite at this sample time, s (nothing was
    /// changed).
    NonFiniteCovariance {
        /// Sample time, s.
        t_s: f64,
    },
    /// A channel's covariance of `l` is not positive definite, so the two
    /// cannot be fused.
    NotPositiveDefinite,
}

impl std::fmt::Display for BoundError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::InvalidModel(field) => write!(f, "bound model: {field} out of range"),
            Self::NonFiniteInput => f.write_str("bound: a step input is not finite"),
            Self::TimeNotIncreasing => f.write_str("bound: sample time not increasing"),
            Self::ThrustLength { expected, got } => {
                write!(f, "bound: {got} thrust commands for {expected} thrusters")
            }
            Self::NonFiniteCovariance { t_s } => {
                write!(f, "bound: covariance not finite at t = {t_s:.1} s")
            }
            Self::NotPositiveDefinite => {
                f.write_str("bound: a channel's covariance of l is not positive definite")
            }
        }
    }
}

impl std::error::Error for BoundError {}

/// Prior 1-sigma of the states (SI units). It only has to be wide enough
/// that the bound is the data's, not the prior's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundPrior {
    /// Each component of `l`, m.
    pub sigma_l_m: f64,
    /// Each component of the drift rate `alpha`, m/s^3.
    pub sigma_alpha_m_s3: f64,
    /// Each component of the bias `beta`, m/s^2.
    pub sigma_beta_m_s2: f64,
}

impl BoundPrior {
    /// Diffuse: 1 m on `l` (5000 times the paper's offset), 1e-3 m/s^2 on
    /// the bias (1e4 times the truth's), 1e-6 m/s^3 on its drift rate.
    pub const DIFFUSE: Self = Self {
        sigma_l_m: 1.0,
        sigma_alpha_m_s3: 1e-6,
        sigma_beta_m_s2: 1e-3,
    };
}

/// What the bound assumes: the truth's noise, mass, layout and bias walk.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundModel {
    /// Accelerometer white noise per sample, m/s^2.
    pub sigma_accel_m_s2: f64,
    /// Thrust noise of one firing thruster per sample, N.
    pub thrust_noise_n: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Thruster layout (direction and maximum of each).
    pub thrusters: Vec<ThrusterSpec>,
    /// Random-walk density of the accelerometer bias, m/s^2 per sqrt(s).
    pub bias_walk_m_s2_rt_s: f64,
    /// Inertia about the COM, body, kg m^2 (the attitude-response channel).
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Tilt-sensor white noise per sample, rad (0: the tilts carry
    /// nothing and the attitude-response channel learns nothing).
    pub sigma_tilt_rad: f64,
    /// Random-walk density of the attitude disturbance's rate, rad/s^3 per
    /// sqrt(s): a model choice, since the truth's disturbances are smooth
    /// torques, not a walk (0 from the truth).
    pub attitude_disturbance_walk_rad_s3_rt_s: f64,
    /// The primary's second line of sight, its angle from body +X about
    /// body +Z, rad (the triangle): its tilt measures roll, which the
    /// attitude-response channel then counts. `None`: one telescope.
    pub beam2_azimuth_rad: Option<f64>,
    /// Prior.
    pub prior: BoundPrior,
}

impl BoundModel {
    /// The truth's own values for the primary, with the diffuse prior, and
    /// its second telescope as the world flies it
    /// (`World::beam2_azimuth_rad`; the configuration does not state it).
    pub fn primary(truth: &TruthConfig, beam2_azimuth_rad: Option<f64>) -> Self {
        Self {
            sigma_accel_m_s2: truth.noise.accel_m_s2,
            thrust_noise_n: truth.primary.thrust_noise_n,
            mass_kg: truth.primary.mass_kg,
            thrusters: truth.primary.thrusters.clone(),
            bias_walk_m_s2_rt_s: truth.noise.accel_bias_walk_m_s2_rt_s,
            inertia_kg_m2: truth.primary.inertia_kg_m2,
            sigma_tilt_rad: truth.noise.tilt_rad,
            attitude_disturbance_walk_rad_s3_rt_s: 0.0,
            beam2_azimuth_rad,
            prior: BoundPrior::DIFFUSE,
        }
    }

    pub(super) fn check(&self) -> Result<(), BoundError> {
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        let pos = |x: f64| x.is_finite() && x > 0.0;
        let fields = [
            (nonneg(self.sigma_accel_m_s2), "sigma_accel_m_s2"),
            // Scenario validation has already checked the noise against the
            // layout when the model comes from a scenario; a model built by
            // hand for `CrBound::new` has not been, and NaN would poison it.
            (nonneg(self.thrust_noise_n), "thrust_noise_n"),
            (pos(self.mass_kg), "mass_kg"),
            (nonneg(self.bias_walk_m_s2_rt_s), "bias_walk_m_s2_rt_s"),
            (nonneg(self.sigma_tilt_rad), "sigma_tilt_rad"),
            (
                nonneg(self.attitude_disturbance_walk_rad_s3_rt_s),
                "attitude_disturbance_walk_rad_s3_rt_s",
            ),
            (pos(self.prior.sigma_l_m), "prior.sigma_l_m"),
            (pos(self.prior.sigma_alpha_m_s3), "prior.sigma_alpha_m_s3"),
            (pos(self.prior.sigma_beta_m_s2), "prior.sigma_beta_m_s2"),
        ];
        if let Some((_, field)) = fields.iter().find(|(ok, _)| !ok) {
            return Err(BoundError::InvalidModel(field));
        }
        let dirs_ok = self
            .thrusters
            .iter()
            .all(|t| t.dir.iter().chain(&t.r_m).all(|x| x.is_finite()) && t.max_n.is_finite());
        if !dirs_ok {
            return Err(BoundError::InvalidModel("thrusters"));
        }
        Ok(())
    }

    /// Per-axis noise variance of the sample over a step with these
    /// commands, (m/s^2)^2: the accelerometer's, plus each firing
    /// thruster's noise along its direction over the mass. A thruster fires
    /// when its command clamped to `[0, max]` is positive, as the truth
    /// decides (`truth::thrusters::apply`); one commanded to 0 is silent.
    pub fn noise_variance_m2_s4(&self, thrust_n: &[f64]) -> Result<[f64; 3], BoundError> {
        if thrust_n.len() != self.thrusters.len() {
            return Err(BoundError::ThrustLength {
                expected: self.thrusters.len(),
                got: thrust_n.len(),
            });
        }
        let per_thruster = (self.thrust_noise_n / self.mass_kg).powi(2);
        let mut r = [self.sigma_accel_m_s2 * self.sigma_accel_m_s2; 3];
        for (spec, &c) in self.thrusters.iter().zip(thrust_n) {
            if c.clamp(0.0, spec.max_n) > 0.0 {
                for (ri, d) in r.iter_mut().zip(spec.dir) {
                    *ri += per_thruster * d * d;
                }
            }
        }
        Ok(r)
    }
}
