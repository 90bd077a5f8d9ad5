//! One validation before anything is simulated.
//!
//! Three layers, each naming the scenario field by its table path (for
//! example `truth.primary.thrusters[3].dir`) and the range it must lie in:
//! 1. the truth's own limits (what the physical models and the step
//!    counter can represent);
//! 2. the configuration frames of both spacecraft, checked by the very
//!    function the flight software runs when the frame arrives
//!    ([`protocol::ConfigFrame::validate`]), with each frame field mapped
//!    back to the scenario field it comes from;
//! 3. the flight software's configure step itself, run in process on both
//!    frames in the scenario's float type, so that whatever it would refuse
//!    (a plan it cannot allocate, an observer it cannot design) is refused
//!    here, with its reason, instead of every frame being rejected later.

use crate::scenario::{FswFloat, Scenario, ScenarioError};
use crate::truth::{
    SpacecraftConfig, World, MAX_THRUSTER_MISALIGNMENT_RAD, MAX_THRUSTER_SCALE_SIGMA,
};
use protocol::units::NS_PER_S;
use protocol::{validate::is_physical_inertia, ConfigError, Frame, Role, MAX_THRUSTERS};

/// Largest COM offset per axis the truth accepts, m. The onboard models are
/// linear in d and its prior is 1 cm; an offset of decimetres is a
/// different spacecraft, not a calibration.
pub const MAX_COM_OFFSET_M: f64 = 0.05;
/// Longest scenario, s (30 days).
pub const MAX_DURATION_S: f64 = 30.0 * 86400.0;
/// Smallest orbit radius, m (above the atmosphere).
pub const MIN_ORBIT_RADIUS_M: f64 = 7.0e6;
/// Largest orbit radius, m: ten times TianQin's, and still well inside
/// the Moon's sphere of influence that the truth does not model.
pub const MAX_ORBIT_RADIUS_M: f64 = 1.0e9;

fn bad(path: impl Into<String>, allowed: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        path: path.into(),
        allowed: allowed.into(),
        got: None,
    }
}

/// [`check`] with the value found in the message.
fn check_got(
    ok: bool,
    path: impl Into<String>,
    allowed: impl Into<String>,
    got: impl std::fmt::Display,
) -> Result<(), ScenarioError> {
    if ok {
        return Ok(());
    }
    Err(ScenarioError::Invalid {
        path: path.into(),
        allowed: allowed.into(),
        got: Some(got.to_string()),
    })
}

fn check(ok: bool, path: impl Into<String>, allowed: &str) -> Result<(), ScenarioError> {
    if ok {
        Ok(())
    } else {
        Err(bad(path, allowed))
    }
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn role_name(role: Role) -> &'static str {
    match role {
        Role::Primary => "primary",
        Role::Secondary => "secondary",
    }
}

impl Scenario {
    /// Checks everything before anything is simulated (see
    /// [`crate::validate`]): the first value out of range is named by its
    /// table path with the range it must lie in.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        validate(self)
    }
}

/// Check the whole scenario; the first value out of range is named.
pub fn validate(s: &Scenario) -> Result<(), ScenarioError> {
    validate_run(s)?;
    validate_spacecraft("truth.primary", &s.truth.primary)?;
    validate_spacecraft("truth.secondary", &s.truth.secondary)?;
    match (&s.truth.tertiary, s.truth.constellation.is_pair()) {
        (Some(_), true) => {
            return Err(bad(
                "truth.tertiary",
                "only in a triangle (truth.constellation = \"triangle\")",
            ))
        }
        (Some(t), false) => validate_spacecraft("truth.tertiary", t)?,
        (None, _) => {}
    }
    validate_environment(s)?;
    validate_faults(s)?;
    let world = World::new(&s.truth, s.seed).map_err(|e| ScenarioError::Truth(Box::new(e)))?;
    for which in 0..world.craft_count() {
        let frame = s.config_frame_for(which, &world)?;
        let role = frame.role;
        frame.validate().map_err(|e| {
            let path = scenario_path(role, &e);
            // The tertiary is configured as the secondary is, from its own
            // truth table.
            let path = if which == 2 {
                path.replace("truth.secondary", "truth.tertiary")
            } else {
                path
            };
            let path = if e.field == "beam2_azimuth_rad" {
                "truth.orbit.separation_rad (the second telescope's angle derived from it)".into()
            } else {
                path
            };
            bad(path, e.allowed)
        })?;
        dry_configure(s.onboard.float, role, frame)?;
    }
    Ok(())
}

fn validate_faults(s: &Scenario) -> Result<(), ScenarioError> {
    for (i, f) in s.truth.faults.iter().enumerate() {
        // A pair has no tertiary: a fault on it would fly nowhere.
        let Some(sc) = s.truth.spacecraft(f.spacecraft.index()) else {
            return Err(ScenarioError::Invalid {
                path: format!("truth.faults[{i}].spacecraft"),
                allowed: "primary or secondary: a pair has no tertiary (truth.constellation = \"triangle\" adds one)".into(),
                got: Some(f.spacecraft.name().into()),
            });
        };
        f.check(sc.thrusters.len())
            .map_err(|(key, allowed)| bad(format!("truth.faults[{i}].{key}"), allowed))?;
    }
    Ok(())
}

fn validate_run(s: &Scenario) -> Result<(), ScenarioError> {
    let dt = s.truth.dt_s;
    check(
        dt.is_finite() && (0.01..=0.2).contains(&dt),
        "truth.dt_s",
        "between 0.01 s and 0.2 s",
    )?;
    let dt_ns = (dt * NS_PER_S).round();
    check(
        (dt_ns * 1e-9 - dt).abs() <= 1e-15,
        "truth.dt_s",
        "a whole number of nanoseconds",
    )?;
    check(
        s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= MAX_DURATION_S,
        "duration_s",
        "finite, > 0 s and at most 30 days",
    )?;
    // Checked here, before the config frame clamps it to the run's
    // duration: NaN.min(duration) is the duration, and the frame's own
    // check would never see the NaN.
    let end = s.onboard.excitation_end_s;
    check_got(
        !end.is_nan() && end >= 0.0,
        "onboard.excitation_end_s",
        ">= 0 s (inf: to the end of the run)",
        end,
    )?;
    validate_onboard_scales(s)?;
    let steps = (s.duration_s / dt).round();
    let every = f64::from(s.onboard.estimate_every_steps.max(1));
    check(
        steps >= every,
        "duration_s",
        "long enough for one estimate (at least dt_s times onboard.estimate_every_steps)",
    )
}

/// Upper limits of onboard noise and prior scales that the frame's check
/// leaves open: at 1e300 the flight software's filter or observer design
/// fails on an overflow and names no key.
fn validate_onboard_scales(s: &Scenario) -> Result<(), ScenarioError> {
    let t = &s.onboard;
    for (name, v, max) in [
        (
            "accel_bias_walk_m_s2_rt_s",
            t.accel_bias_walk_m_s2_rt_s,
            1.0,
        ),
        ("disturbance_walk_rad_s2", t.disturbance_walk_rad_s2, 1.0),
        ("prior_sigma_bias_m_s2", t.prior_sigma_bias_m_s2, 1.0),
        ("prior_sigma_drift_m_s3", t.prior_sigma_drift_m_s3, 1.0),
    ] {
        check_got(
            v <= max || v.is_nan(),
            format!("onboard.{name}"),
            format!("at most {max} (in its units)"),
            v,
        )?;
    }
    Ok(())
}

fn validate_spacecraft(at: &str, sc: &SpacecraftConfig) -> Result<(), ScenarioError> {
    check(
        is_physical_inertia(&sc.inertia_kg_m2),
        format!("{at}.inertia_kg_m2"),
        "finite, symmetric, positive definite, its diagonal obeying the triangle inequality",
    )?;
    // The truth's rigid body is stricter about symmetry than the frame's
    // check: refused here by name rather than by the truth as a whole.
    let j = sc.inertia_kg_m2;
    let largest = j.iter().flatten().fold(0.0_f64, |m, x| m.max(x.abs()));
    let asym = (0..3)
        .flat_map(|r| (0..3).map(move |c| (r, c)))
        .fold(0.0_f64, |m, (r, c)| m.max((j[r][c] - j[c][r]).abs()));
    check_got(
        asym <= 1e-12 * largest,
        format!("{at}.inertia_kg_m2"),
        "symmetric to 1e-12 of its largest element",
        format!("an asymmetry of {asym:e} kg m^2"),
    )?;
    check(
        positive(sc.mass_kg) && sc.mass_kg <= 1e5,
        format!("{at}.mass_kg"),
        "finite, > 0 kg and at most 1e5 kg",
    )?;
    check(
        sc.com_offset_m
            .iter()
            .all(|d| d.is_finite() && d.abs() <= MAX_COM_OFFSET_M),
        format!("{at}.com_offset_m"),
        "finite and at most 0.05 m per axis",
    )?;
    check(
        sc.box_m.iter().all(|b| positive(*b) && *b <= 20.0),
        format!("{at}.box_m"),
        "finite, > 0 m and at most 20 m per edge",
    )?;
    check(
        (2..=MAX_THRUSTERS).contains(&sc.thrusters.len()),
        format!("{at}.thrusters"),
        "2 to 16 thrusters",
    )?;
    for (k, t) in sc.thrusters.iter().enumerate() {
        if let Err((member, allowed)) = protocol::validate::check_thruster(t) {
            return Err(bad(format!("{at}.thrusters[{k}].{member}"), allowed));
        }
        // The truth pushes along `dir` as written, so it holds it to a
        // tighter unit length than the frame's check does.
        let norm = t.dir.iter().map(|x| x * x).sum::<f64>().sqrt();
        check_got(
            (norm - 1.0).abs() <= 1e-9,
            format!("{at}.thrusters[{k}].dir"),
            "a unit vector, its length within 1e-9 of 1",
            format!("length {norm}"),
        )?;
    }
    check(
        protocol::validate::thrust_noise_ok(sc.thrust_noise_n, &sc.thrusters),
        format!("{at}.thrust_noise_n"),
        protocol::validate::THRUST_NOISE_RANGE,
    )?;
    let m = sc.thruster_misalignment_rad;
    check(
        m.is_finite() && (0.0..MAX_THRUSTER_MISALIGNMENT_RAD).contains(&m),
        format!("{at}.thruster_misalignment_rad"),
        "finite, >= 0 rad and below 0.1 rad",
    )?;
    let s = sc.thruster_scale_sigma;
    check(
        s.is_finite() && (0.0..MAX_THRUSTER_SCALE_SIGMA).contains(&s),
        format!("{at}.thruster_scale_sigma"),
        "finite, >= 0 and below 0.5",
    )
}

fn validate_environment(s: &Scenario) -> Result<(), ScenarioError> {
    let n = &s.truth.noise;
    use protocol::validate::{
        MAX_SENSOR_ACCEL_M_S2, MAX_SENSOR_ANG_ACCEL_RAD_S2, MAX_SENSOR_RATE_RAD_S,
        MAX_SENSOR_TILT_RAD,
    };
    // A noise level above the range of the sensor frame it rides on is no
    // sensor (and at 1e300 the flight software's observer design fails
    // without naming the key).
    for (name, v, max, unit) in [
        ("gyro_rad_s", n.gyro_rad_s, MAX_SENSOR_RATE_RAD_S, "rad/s"),
        (
            "ang_accel_rad_s2",
            n.ang_accel_rad_s2,
            MAX_SENSOR_ANG_ACCEL_RAD_S2,
            "rad/s^2",
        ),
        ("accel_m_s2", n.accel_m_s2, MAX_SENSOR_ACCEL_M_S2, "m/s^2"),
        ("tilt_rad", n.tilt_rad, MAX_SENSOR_TILT_RAD, "rad"),
        ("star_rad", n.star_rad, MAX_SENSOR_TILT_RAD, "rad"),
    ] {
        check_got(
            positive(v) && v <= max,
            format!("truth.noise.{name}"),
            format!("finite, > 0 and at most {max} {unit}"),
            v,
        )?;
    }
    check(
        (0.0..=1.0).contains(&n.accel_glitch_rate),
        "truth.noise.accel_glitch_rate",
        "a probability per sample in [0, 1]",
    )?;
    check(
        n.accel_glitch_m_s2.is_finite() && n.accel_glitch_m_s2 >= 0.0,
        "truth.noise.accel_glitch_m_s2",
        "finite and >= 0 m/s^2",
    )?;
    for (name, v) in [
        ("accel_bias_m_s2", n.accel_bias_m_s2),
        ("accel_bias_drift_m_s3", n.accel_bias_drift_m_s3),
        ("accel_bias_walk_m_s2_rt_s", n.accel_bias_walk_m_s2_rt_s),
    ] {
        check(
            v.is_finite() && v >= 0.0,
            format!("truth.noise.{name}"),
            "finite and >= 0",
        )?;
    }
    validate_orbit(s)?;
    validate_srp(&s.truth.srp)
}

/// Smallest angle of a triangle's spacecraft between its two lines of
/// sight, rad: the flight software's limit on the second telescope's angle.
const MIN_LOS_ANGLE_RAD: f64 = protocol::validate::MIN_BEAM2_ANGLE_RAD;

fn validate_orbit(s: &Scenario) -> Result<(), ScenarioError> {
    let o = &s.truth.orbit;
    check_got(
        o.radius_m.is_finite() && (MIN_ORBIT_RADIUS_M..=MAX_ORBIT_RADIUS_M).contains(&o.radius_m),
        "truth.orbit.radius_m",
        "finite, 7e6 m to 1e9 m",
        o.radius_m,
    )?;
    // Beyond a turn or two the sine and cosine of a finite angle lose
    // their digits (at 1e300 rad the plane normal is no unit vector).
    let tau = 2.0 * std::f64::consts::PI;
    for (name, v) in [
        ("inclination_rad", o.inclination_rad),
        ("raan_rad", o.raan_rad),
        ("arg_lat_primary_rad", o.arg_lat_primary_rad),
    ] {
        check_got(
            v.is_finite() && v.abs() <= tau,
            format!("truth.orbit.{name}"),
            "finite and within [-2 pi, 2 pi] rad",
            v,
        )?;
    }
    let sep = o.separation_rad;
    check_got(
        sep.is_finite() && sep > 0.0 && sep < tau && sep.sin().abs() > 1e-6,
        "truth.orbit.separation_rad",
        "in (0, 2 pi) rad and more than 1e-6 rad from pi (the line of sight would cross the orbit's centre)",
        sep,
    )?;
    if !s.truth.constellation.is_pair() {
        // On a circle, A and C see their two lines of sight at half the
        // separation apart and B at pi minus it (a separation past pi is
        // the mirror image of 2 pi minus it).
        let (lo, hi) = (
            2.0 * MIN_LOS_ANGLE_RAD,
            std::f64::consts::PI - MIN_LOS_ANGLE_RAD,
        );
        let folded = sep.min(tau - sep);
        check_got(
            (lo..=hi).contains(&folded),
            "truth.orbit.separation_rad",
            format!(
                "in a triangle, {lo:.4} to {hi:.4} rad or {:.4} to {:.4} rad (every spacecraft's two lines of sight at least asin(0.1) from parallel)",
                tau - hi,
                tau - lo
            ),
            sep,
        )?;
    }
    check_got(
        o.sh_degree <= 8,
        "truth.orbit.sh_degree",
        "0 to 8",
        o.sh_degree,
    )
}

fn validate_srp(srp: &crate::truth::SrpConfig) -> Result<(), ScenarioError> {
    check(
        srp.irradiance_w_m2.is_finite() && srp.irradiance_w_m2 >= 0.0,
        "truth.srp.irradiance_w_m2",
        "finite and >= 0 W/m^2",
    )?;
    let sun2: f64 = srp.sun_dir_inertial.iter().map(|x| x * x).sum();
    check(
        srp.sun_dir_inertial.iter().all(|x| x.is_finite()) && sun2 > 0.0 && sun2.is_finite(),
        "truth.srp.sun_dir_inertial",
        "finite and not zero (its squared length finite and > 0)",
    )?;
    let op = srp.optics;
    for (name, c) in [("ca", op.ca), ("cs", op.cs), ("cd", op.cd), ("ct", op.ct)] {
        check_got(
            c.is_finite() && c >= 0.0,
            format!("truth.srp.optics.{name}"),
            "finite and >= 0",
            c,
        )?;
    }
    let sum = op.ca + op.cs + op.cd + op.ct;
    check_got(
        (sum - 1.0).abs() <= 1e-9,
        "truth.srp.optics",
        "ca + cs + cd + ct = 1 to within 1e-9 (absorbed, reflected and transmitted fractions, eq. 37)",
        format!("a sum of {sum}"),
    )
}

/// The scenario field a configuration-frame field comes from.
pub fn scenario_path(role: Role, e: &ConfigError) -> String {
    let sc = format!("truth.{}", role_name(role));
    let element = |base: &str| {
        let mut p = base.to_string();
        if let Some(i) = e.index {
            p.push_str(&format!("[{i}]"));
        }
        if let Some(m) = e.member {
            p.push('.');
            p.push_str(m);
        }
        p
    };
    match e.field {
        "dt_ns" => "truth.dt_s".into(),
        "inertia_kg_m2" | "mass_kg" => format!("{sc}.{}", e.field),
        "thrusters" => element(&format!("{sc}.thrusters")),
        "thrust_noise_n" => format!("{sc}.thrust_noise_n"),
        f if f.starts_with("tuning.") => element(&format!("onboard.{}", &f["tuning.".len()..])),
        "plane_normal_inertial" | "orbit_rate_rad_s" | "disturbance_ff_nm" => {
            format!("truth.orbit (the {} derived from it)", e.field)
        }
        f if f.starts_with("sigma_") => {
            format!("truth.noise.{}", f.trim_start_matches("sigma_"))
        }
        f => format!("config frame field {f}"),
    }
}

fn dry_configure(
    float: FswFloat,
    role: Role,
    frame: protocol::ConfigFrame,
) -> Result<(), ScenarioError> {
    let frame = Frame::Config(frame);
    let result = match float {
        FswFloat::F32 => fsw::Onboard::<f32>::new().handle(&frame).map(drop),
        FswFloat::F64 => fsw::Onboard::<f64>::new().handle(&frame).map(drop),
    };
    result.map_err(|reason| ScenarioError::Refused {
        spacecraft: role_name(role),
        reason,
    })
}
