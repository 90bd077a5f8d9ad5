//! Closed-loop runs of `Maneuver` on a spacecraft with a second telescope
//! at 60 deg from the first about body +Z (the triangle constellation),
//! against the small rigid-body harness of `common` (exact
//! ZOH integration, thrust noise per firing thruster, the COM offset in the
//! torque, a gravity-gradient torque about Z) with both beams' tilt sensors.
//! Each beam's true tilt is the angle its rotated line of sight makes with
//! the unrotated one, independent of the small-angle model the flight
//! software inverts.

use fsw::{
    Channel, ExcitationPlan, Maneuver, ManeuverConfig, ManeuverError, ManeuverInput, Waveform,
};
use nalgebra::{RealField, UnitQuaternion, Vector3};
use protocol::units::NRAD_PER_RAD;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;

mod common;
use common::{attitude_sensors, plant_step, J};

const AZIMUTH_RAD: f64 = core::f64::consts::FRAC_PI_3;
const SIGMA_TILT_RAD: f64 = 0.5e-9;
const SIGMA_THRUST_N: f64 = 0.3e-6;

#[derive(Debug, Default)]
struct Stats {
    max_tilt1_rad: f64,
    max_tilt2_rad: f64,
    rms_tilt1_rad: f64,
    rms_tilt2_rad: f64,
    rms_roll_error_rad: f64,
    max_roll_rad: f64,
    min_roll_scale: f64,
    mean_roll_scale: f64,
    mean_pitch_scale: f64,
    mean_yaw_scale: f64,
    stopped_steps: usize,
}

/// The paper configuration frame with (or without) the second telescope,
/// translated as the flight software translates it, and `plan`.
fn config(beam2: Option<f64>, plan: ExcitationPlan) -> ManeuverConfig {
    let mut frame = protocol::ConfigFrame::paper(protocol::Role::Primary);
    frame.beam2_azimuth_rad = beam2;
    ManeuverConfig {
        plan,
        ..fsw::maneuver_config(&frame)
    }
}

/// A roll square couple of `amplitude_nm` and `period_s` from 10 s, ramped
/// over two whole periods (so it leaves no rate behind and oscillates about
/// the LOS).
fn roll_square(amplitude_nm: f64, period_s: f64) -> ExcitationPlan {
    let mut plan = ExcitationPlan::NONE;
    plan.torque[0] = Channel {
        waveform: Waveform::Square,
        amplitude: amplitude_nm,
        period_s,
        start_s: 10.0,
        ramp_s: 2.0 * period_s,
        ..Channel::OFF
    };
    plan
}

/// Run for `duration_s`; `tilt2_dropout_s` is a span in which the second
/// telescope's samples are invalid. Statistics over `t >= stats_from_s`.
fn run<T: RealField + Copy>(
    cfg: &ManeuverConfig,
    duration_s: f64,
    seed: u64,
    tilt2_dropout_s: (f64, f64),
    stats_from_s: f64,
) -> Result<Stats, ManeuverError> {
    let mut m = Maneuver::<T>::new(cfg)?;
    let mut rng = Pcg64::seed_from_u64(seed);
    let n01 = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    let (ca, sa) = (AZIMUTH_RAD.cos(), AZIMUTH_RAD.sin());
    let x2 = Vector3::new(ca, sa, 0.0);
    let (mut th, mut w) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
    let steps = (duration_s / cfg.dt_s).round() as usize;
    let mut st = Stats {
        min_roll_scale: f64::INFINITY,
        ..Stats::default()
    };
    let mut n_stats = 0usize;
    let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm().atan2(a.dot(b));
    for k in 0..steps {
        let t = k as f64 * cfg.dt_s;
        let q_rel = UnitQuaternion::from_scaled_axis(th);
        let tilt1 = angle(&q_rel.transform_vector(&Vector3::x()), &Vector3::x());
        let tilt2 = angle(&q_rel.transform_vector(&x2), &x2);
        let counted = t >= stats_from_s;
        if counted {
            st.max_tilt1_rad = st.max_tilt1_rad.max(tilt1);
            st.max_tilt2_rad = st.max_tilt2_rad.max(tilt2);
            st.rms_tilt1_rad += tilt1 * tilt1;
            st.rms_tilt2_rad += tilt2 * tilt2;
            st.max_roll_rad = st.max_roll_rad.max(th.x.abs());
        }
        let mut noise = || n01.sample(&mut rng);
        let tilt_rad = [
            th.y + SIGMA_TILT_RAD * noise(),
            th.z + SIGMA_TILT_RAD * noise(),
        ];
        let tilt2_rad = [
            -sa * th.x + ca * th.y + SIGMA_TILT_RAD * noise(),
            th.z + SIGMA_TILT_RAD * noise(),
        ];
        let (star_q_bn, gyro_rad_s) = attitude_sensors(cfg, t, &th, &w, &mut noise);
        let dropout = t >= tilt2_dropout_s.0 && t < tilt2_dropout_s.1;
        let input = ManeuverInput {
            t_s: t,
            t_ns: fsw::ns_from_s(t),
            gyro_rad_s,
            tilt_rad,
            star_q_bn,
            valid: true,
            star_valid: true,
            tilt2_rad,
            tilt2_valid: cfg.beam2_azimuth_rad.is_some() && !dropout,
            accel_m_s2: [0.0; 3],
            accel_valid: false,
            gyro_valid: true,
            flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
        };
        let out = m.step(&input)?;
        if counted {
            let roll_err = m.estimated_angles_rad()[0] - th.x;
            st.rms_roll_error_rad += roll_err * roll_err;
            let [sx, sy, sz] = out.axis_scale;
            st.min_roll_scale = st.min_roll_scale.min(sx);
            st.mean_roll_scale += sx;
            st.mean_pitch_scale += sy;
            st.mean_yaw_scale += sz;
            st.stopped_steps += usize::from(out.excitation_stopped);
            n_stats += 1;
        }
        plant_step(
            cfg,
            &out.thrust_n,
            SIGMA_THRUST_N,
            &mut noise,
            &mut th,
            &mut w,
        );
    }
    let n = n_stats.max(1) as f64;
    st.rms_tilt1_rad = (st.rms_tilt1_rad / n).sqrt();
    st.rms_tilt2_rad = (st.rms_tilt2_rad / n).sqrt();
    st.rms_roll_error_rad = (st.rms_roll_error_rad / n).sqrt();
    st.mean_roll_scale /= n;
    st.mean_pitch_scale /= n;
    st.mean_yaw_scale /= n;
    Ok(st)
}

/// The square's free roll, `a T^2 / 32`, tilts beam 2 by `sin a` times it.
fn free_beam2_tilt_rad(amplitude_nm: f64, period_s: f64) -> f64 {
    amplitude_nm / J[0] * period_s * period_s / 32.0 * AZIMUTH_RAD.sin()
}

#[test]
fn long_roll_square_is_cut_to_keep_both_beams_in_the_cone() -> Result<(), ManeuverError> {
    // 2e-4 N m at 4 s: 98 nrad of free roll, 85 nrad on beam 2.
    let (a, period) = (2e-4, 4.0);
    let free = free_beam2_tilt_rad(a, period);
    assert!(free > 80e-9, "{free}");
    let plan = roll_square(a, period);
    for (name, st) in [
        (
            "f64",
            run::<f64>(&config(Some(AZIMUTH_RAD), plan), 600.0, 31, (0.0, 0.0), 0.0)?,
        ),
        (
            "f32",
            run::<f32>(&config(Some(AZIMUTH_RAD), plan), 600.0, 32, (0.0, 0.0), 0.0)?,
        ),
    ] {
        println!("two beams, roll square 4 s, {name}: {st:?}");
        assert!(st.max_tilt1_rad <= 10e-9, "{name}: {st:?}");
        assert!(st.max_tilt2_rad <= 10e-9, "{name}: {st:?}");
        assert!(st.mean_roll_scale < 1.0, "{name}: {st:?}");
        // Cut, not switched off: the guard lets through what fits.
        assert!(st.mean_roll_scale > 0.02, "{name}: {st:?}");
    }
    // The control case: with the star tracker as roll sensor and roll
    // unguarded (one telescope as far as the flight software knows) the
    // same couple carries the second beam far out.
    let st = run::<f64>(&config(None, plan), 200.0, 33, (0.0, 0.0), 0.0)?;
    println!("one-beam guard, roll square 4 s: {st:?}");
    assert!(st.max_tilt2_rad > 0.7 * free, "{st:?} vs free {free}");
    Ok(())
}

#[test]
fn roll_cut_falls_on_roll_not_on_yaw() -> Result<(), ManeuverError> {
    // The roll square together with a yaw square well inside the cone
    // (1.1 nrad free): both beams stay in, roll is cut, and yaw keeps
    // several times roll's share. Not all of its own: yaw is raised first
    // with roll held at the joint scale, and the step that binds the joint
    // scale (beam 2 at the disc's edge) usually binds yaw too, so yaw
    // shares the cut at those steps; pitch, unexcited, keeps 1.
    let mut plan = roll_square(2e-4, 4.0);
    plan.torque[2] = Channel {
        waveform: Waveform::Square,
        amplitude: 1e-4,
        period_s: 0.6,
        start_s: 10.0,
        ramp_s: 1.2,
        ..Channel::OFF
    };
    let st = run::<f64>(
        &config(Some(AZIMUTH_RAD), plan),
        400.0,
        34,
        (0.0, 0.0),
        20.0,
    )?;
    println!("two beams, roll 4 s + yaw 0.6 s: {st:?}");
    assert!(
        st.max_tilt1_rad <= 10e-9 && st.max_tilt2_rad <= 10e-9,
        "{st:?}"
    );
    assert!(st.mean_roll_scale < 0.1, "{st:?}");
    assert!(st.mean_yaw_scale > 3.0 * st.mean_roll_scale, "{st:?}");
    Ok(())
}

#[test]
fn short_roll_square_keeps_full_scale() -> Result<(), ManeuverError> {
    // 2e-4 N m at 0.6 s: 2.2 nrad of free roll, 1.9 nrad on beam 2.
    let (a, period) = (2e-4, 0.6);
    assert!(free_beam2_tilt_rad(a, period) < 2e-9);
    let plan = roll_square(a, period);
    let st = run::<f64>(&config(Some(AZIMUTH_RAD), plan), 600.0, 35, (0.0, 0.0), 0.0)?;
    println!("two beams, roll square 0.6 s: {st:?}");
    assert_eq!(st.min_roll_scale, 1.0, "{st:?}");
    assert_eq!(st.stopped_steps, 0, "{st:?}");
    assert!(
        st.max_tilt1_rad <= 10e-9 && st.max_tilt2_rad <= 10e-9,
        "{st:?}"
    );
    Ok(())
}

#[test]
fn holding_with_two_telescopes_observes_roll_at_nrad() -> Result<(), ManeuverError> {
    let mut hold = config(Some(AZIMUTH_RAD), ExcitationPlan::NONE);
    hold.hold_only = true;
    let mut star = config(None, ExcitationPlan::NONE);
    star.hold_only = true;
    let (mut worst_tilt, mut worst_roll) = (0.0_f64, 0.0_f64);
    for seed in 40..44 {
        // Statistics after the first 20 s (the observers start from rest).
        let two = run::<f64>(&hold, 1000.0, seed, (0.0, 0.0), 20.0)?;
        println!("hold, two telescopes, seed {seed}: {two:?}");
        assert!(
            two.rms_tilt1_rad < 3e-9 && two.rms_tilt2_rad < 3e-9,
            "{two:?}"
        );
        assert!(two.max_tilt2_rad < 10e-9, "{two:?}");
        assert!(two.rms_roll_error_rad < 1e-9, "{two:?}");
        worst_tilt = worst_tilt.max(two.rms_tilt2_rad);
        worst_roll = worst_roll.max(two.rms_roll_error_rad);
        let one = run::<f64>(&star, 1000.0, seed, (0.0, 0.0), 20.0)?;
        println!("hold, star-tracker roll, seed {seed}: {one:?}");
        assert!(
            one.rms_tilt2_rad > 20.0 * two.rms_tilt2_rad,
            "{one:?} vs {two:?}"
        );
    }
    println!(
        "hold, two telescopes: worst RMS tilt of beam 2 {:.3} nrad, of the roll estimate error {:.3} nrad",
        worst_tilt * NRAD_PER_RAD,
        worst_roll * NRAD_PER_RAD
    );
    let f32_run = run::<f32>(&hold, 1000.0, 45, (0.0, 0.0), 20.0)?;
    println!("hold, two telescopes, f32: {f32_run:?}");
    assert!(f32_run.rms_tilt2_rad < 3e-9 && f32_run.rms_roll_error_rad < 1e-9);
    Ok(())
}

#[test]
fn second_telescope_dropout_propagates_roll_and_pauses() -> Result<(), ManeuverError> {
    // A 10 s dropout of the second telescope in the middle of a roll
    // square that the guard is cutting: roll runs open loop on the model
    // (no star-tracker fallback at nrad bandwidth), the excitation pauses,
    // and both beams stay in the cone.
    let plan = roll_square(2e-4, 4.0);
    let st = run::<f64>(
        &config(Some(AZIMUTH_RAD), plan),
        300.0,
        36,
        (100.0, 110.0),
        0.0,
    )?;
    println!("two beams, tilt2 dropout 100-110 s: {st:?}");
    assert!(
        st.max_tilt1_rad <= 10e-9 && st.max_tilt2_rad <= 10e-9,
        "{st:?}"
    );
    // Paused for the dropout and RESUME_SETTLE_S after it.
    assert!(st.stopped_steps >= 150, "{st:?}");
    assert!(st.rms_roll_error_rad < 2e-9, "{st:?}");
    Ok(())
}
