//! Building the estimator: every configuration value checked, then the
//! estimator written where it stays and its large models filled there.

use nalgebra::{Cholesky, Matrix3, RealField};

use super::accel_model::{AccelModel, AccelPrior};
use super::attitude_response::{AnyResponse, AttitudeResponseConfig, ResponseGates};
use super::chi2;
use super::dyn_model::{DirectFilter, DynModel};
use super::interface::{EstimatorConfig, EstimatorError, FusionWeights};
use super::outlier::OutlierFilter;
use super::summary::mat3_to_f64;
use super::{health, Consistency, Estimator, InversionPath, StepNoise};
use crate::math::lit;
use protocol::MAX_THRUSTERS;

fn positive(x: f64, name: &'static str) -> Result<(), EstimatorError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(EstimatorError::InvalidConfig(name))
    }
}

fn non_negative(x: f64, name: &'static str) -> Result<(), EstimatorError> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(EstimatorError::InvalidConfig(name))
    }
}

fn mat3_from_f64<T: RealField + Copy>(m: &[[f64; 3]; 3]) -> Matrix3<T> {
    Matrix3::from_fn(|i, j| lit(m.get(i).and_then(|r| r.get(j)).copied().unwrap_or(f64::NAN)))
}

/// Every value of the configuration in its range, the first one out named.
/// The onboard loop builds its configuration from a frame that
/// `protocol::ConfigFrame::validate` passed, but [`Estimator::new`] also
/// takes one written directly (fsw's tests and benches), so the estimator
/// keeps its own typed refusal.
fn check_ranges(cfg: &EstimatorConfig) -> Result<(), EstimatorError> {
    positive(cfg.mass_kg, "mass_kg")?;
    positive(cfg.sigma_accel_m_s2, "sigma_accel_m_s2")?;
    positive(cfg.sigma_ang_accel_rad_s2, "sigma_ang_accel_rad_s2")?;
    positive(cfg.sigma_gyro_rad_s, "sigma_gyro_rad_s")?;
    non_negative(cfg.thrust_noise_n, "thrust_noise_n")?;
    non_negative(cfg.thrust_noise_axis_fraction, "thrust_noise_axis_fraction")?;
    non_negative(cfg.thruster_arm_m, "thruster_arm_m")?;
    non_negative(cfg.process_noise_d_m2_s, "process_noise_d_m2_s")?;
    non_negative(cfg.process_noise_bias_m2_s5, "process_noise_bias_m2_s5")?;
    positive(cfg.initial_sigma_d_m, "initial_sigma_d_m")?;
    positive(cfg.initial_sigma_bias_m_s2, "initial_sigma_bias_m_s2")?;
    positive(cfg.initial_sigma_drift_m_s3, "initial_sigma_drift_m_s3")?;
    non_negative(cfg.min_net_force_n, "min_net_force_n")?;
    non_negative(
        cfg.thruster_misalignment_known_rad,
        "thruster_misalignment_known_rad",
    )?;
    non_negative(cfg.thruster_scale_known, "thruster_scale_known")?;
    if cfg.n_thrusters > MAX_THRUSTERS {
        return Err(EstimatorError::InvalidConfig("n_thrusters"));
    }
    positive(cfg.paper_sigma_accel_m, "paper_sigma_accel_m")?;
    positive(cfg.paper_sigma_dyn_m, "paper_sigma_dyn_m")?;
    if let FusionWeights::Fixed { s1_m, s2_m } = cfg.fusion {
        positive(s1_m, "fusion.s1_m")?;
        positive(s2_m, "fusion.s2_m")?;
    }
    Ok(())
}

/// The inertia (kg m^2) and its inverse, in f64: refused unless symmetric
/// positive definite.
fn inertia(cfg: &EstimatorConfig) -> Result<(Matrix3<f64>, Matrix3<f64>), EstimatorError> {
    let j64 = mat3_from_f64::<f64>(&cfg.inertia_kg_m2);
    if !j64.iter().all(|v| v.is_finite()) || (j64 - j64.transpose()).norm() > 1e-9 * j64.norm() {
        return Err(EstimatorError::InvalidInertia);
    }
    let j_inv64 = Cholesky::new(j64)
        .ok_or(EstimatorError::InvalidInertia)?
        .inverse();
    Ok((j64, j_inv64))
}

/// The innovation gates of the accelerometer model (3 degrees of freedom)
/// and the attitude response (2, and 3 with roll), `None` without a gate,
/// and the outlier test's threshold (3).
fn gates<T: RealField + Copy>(
    cfg: &EstimatorConfig,
) -> Result<(Option<T>, ResponseGates<T>, f64), EstimatorError> {
    let at = |dof: u32| -> Result<Option<T>, EstimatorError> {
        match cfg.gate_significance {
            Some(s) => Ok(Some(lit::<T>(
                chi2::chi2_critical(s, dof).map_err(EstimatorError::Chi2)?,
            ))),
            None => Ok(None),
        }
    };
    let gate = at(3)?;
    let attitude_gates = ResponseGates {
        tilts: at(2)?,
        with_roll: at(3)?,
    };
    let outlier_threshold =
        chi2::chi2_critical(cfg.outlier_significance, 3).map_err(EstimatorError::Chi2)?;
    Ok((gate, attitude_gates, outlier_threshold))
}

impl<T: RealField + Copy> Estimator<T> {
    /// Build an estimator; every configuration value is checked.
    pub fn new(cfg: &EstimatorConfig) -> Result<Self, EstimatorError> {
        let mut slot = None;
        Self::new_in(&mut slot, cfg)?;
        slot.ok_or(EstimatorError::InvalidConfig("estimator"))
    }

    /// [`Estimator::new`] built in `slot`: filled when this returns `Ok`;
    /// after an error, left as it was by a refused configuration value and
    /// `None` otherwise. The estimator is written where it stays and its
    /// two large models are filled there: built by value and returned, it
    /// (11 KB in f32) and each model were temporaries on the stack of the
    /// configuration, which is the flight software's RAM high-water mark.
    pub fn new_in(slot: &mut Option<Self>, cfg: &EstimatorConfig) -> Result<(), EstimatorError> {
        check_ranges(cfg)?;
        let (j64, j_inv64) = inertia(cfg)?;
        let (gate, attitude_gates, outlier_threshold) = gates::<T>(cfg)?;
        let prior = AccelPrior {
            sigma_l_m: cfg.initial_sigma_d_m,
            sigma_alpha_m_s3: cfg.initial_sigma_drift_m_s3,
            sigma_beta_m_s2: cfg.initial_sigma_bias_m_s2,
        };
        let filt = EstimatorError::Filter;
        // Small parts first: a `?` inside the literal would make all of it
        // a temporary again.
        let dynamics = DynModel::new(cfg.initial_sigma_d_m).map_err(filt)?;
        let inv_accel =
            DirectFilter::new(cfg.initial_sigma_d_m, cfg.paper_sigma_accel_m).map_err(filt)?;
        let inv_dyn =
            DirectFilter::new(cfg.initial_sigma_d_m, cfg.paper_sigma_dyn_m).map_err(filt)?;
        let est = slot.insert(Self {
            cfg: *cfg,
            j: j64.map(lit),
            j_inv: j_inv64.map(lit),
            gate,
            accel: AccelModel::blank(),
            dynamics,
            attitude: AnyResponse::blank(),
            attitude_gates,
            noise: StepNoise::of(cfg),
            fit_accel: Consistency::new(),
            fit_dyn: Consistency::new(),
            inv_accel: InversionPath {
                filter: inv_accel,
                rejected_outlier: 0,
                errors: 0,
            },
            inv_dyn: InversionPath {
                filter: inv_dyn,
                rejected_outlier: 0,
                errors: 0,
            },
            outliers: OutlierFilter::new(
                lit(outlier_threshold),
                cfg.outlier_window,
                cfg.outlier_min_samples,
            ),
            last: None,
            prev_gyro: None,
            health: health::NO_ACCEL_DATA,
            frames: 0,
            invalid_frames: 0,
        });
        // The two large models are filled where they stay.
        let filled = Self::init_accel_model(&mut est.accel, cfg, &prior).and_then(|()| {
            est.attitude
                .init(&Self::attitude_config(cfg, &j_inv64)?)
                .map_err(filt)
        });
        if filled.is_err() {
            *slot = None;
        }
        filled
    }

    /// The accelerometer model in place, carrying the thrusters' errors
    /// when the configuration does not take the catalogue as exact.
    fn init_accel_model(
        m: &mut AccelModel<T>,
        cfg: &EstimatorConfig,
        prior: &AccelPrior,
    ) -> Result<(), EstimatorError> {
        m.init(prior).map_err(EstimatorError::Filter)?;
        let dirs = cfg
            .thruster_dirs
            .get(..cfg.n_thrusters)
            .ok_or(EstimatorError::InvalidConfig("n_thrusters"))?;
        let sd = cfg.thruster_misalignment_known_rad;
        let ss = cfg.thruster_scale_known;
        if (sd > 0.0 || ss > 0.0) && !m.consider_thrusters(dirs, sd, ss, cfg.mass_kg) {
            return Err(EstimatorError::InvalidConfig("thruster_dirs"));
        }
        Ok(())
    }

    /// What the attitude-response model needs, the inverse inertia among
    /// it. Built (and checked) whatever the dynamics source, so that a
    /// configuration cannot be refused only when the model is switched on.
    fn attitude_config(
        cfg: &EstimatorConfig,
        j_inv64: &Matrix3<f64>,
    ) -> Result<AttitudeResponseConfig, EstimatorError> {
        positive(cfg.sigma_tilt_rad, "sigma_tilt_rad")?;
        non_negative(
            cfg.attitude_disturbance_walk_rad_s3_rt_s,
            "attitude_disturbance_walk_rad_s3_rt_s",
        )?;
        // The model refuses a non-finite torque arm as a filter error; a
        // configuration names its field.
        let finite = cfg
            .thruster_pos_m
            .iter()
            .take(cfg.n_thrusters)
            .all(|r| crate::math::all_finite(r));
        if !finite {
            return Err(EstimatorError::InvalidConfig("thruster_pos_m"));
        }
        Ok(AttitudeResponseConfig {
            inertia_inv: mat3_to_f64(j_inv64),
            n_thrusters: cfg.n_thrusters,
            thrust_noise_n: cfg.thrust_noise_n,
            sigma_tilt_rad: cfg.sigma_tilt_rad,
            disturbance_walk_rad_s3_rt_s: cfg.attitude_disturbance_walk_rad_s3_rt_s,
            prior_sigma_d_m: cfg.initial_sigma_d_m,
            thruster_dir: cfg.thruster_dirs,
            thruster_pos_m: cfg.thruster_pos_m,
            misalignment_known_rad: cfg.thruster_misalignment_known_rad,
            scale_known: cfg.thruster_scale_known,
            beam2_azimuth_rad: cfg.beam2_azimuth_rad,
        })
    }
}
