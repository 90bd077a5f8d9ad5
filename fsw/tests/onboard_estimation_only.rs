//! The estimation-only onboard loop: fed each sensor frame and then the
//! command the full loop answered it with, it sends the full loop's
//! estimate frames bit for bit (but for the pointing margin, which only
//! the maneuver predicts), and refuses a command that answers no sensor
//! frame just taken.

use fsw::{Onboard, OnboardError};
use protocol::{valid, ConfigFrame, Flown, Frame, Role, SensorFrame};

/// A sensor frame of step `k`: a slow rate and a deterministic wobble on
/// the accelerometer, every sensor valid.
fn sensor(k: u32) -> SensorFrame {
    let t = f64::from(k) * 0.1;
    SensorFrame {
        seq: k,
        t_ns: u64::from(k) * 100_000_000,
        gyro_rad_s: [1e-9 * (0.3 * t).sin(), 2e-9 * (0.2 * t).cos(), 2e-5],
        ang_accel_rad_s2: [1e-7 * (1.3 * t).sin(), 1e-7 * (0.7 * t).cos(), 0.0],
        accel_m_s2: [
            1e-9 * (1.7 * t).sin(),
            1e-9 * (2.3 * t).cos(),
            1e-9 * (0.9 * t).sin(),
        ],
        tilt_rad: [1e-10 * (0.5 * t).sin(), 1e-10 * (0.4 * t).cos()],
        tilt2_rad: [0.0; 2],
        star_q_bn: [0.0, 0.0, 0.0, 1.0],
        valid: valid::ALL,
        flown: [Flown::Command; protocol::FLOWN_HISTORY],
    }
}

fn configured(mut o: Onboard<f64>) -> Onboard<f64> {
    let mut c = ConfigFrame::paper(Role::Primary);
    c.tuning.float = protocol::FloatType::F64;
    assert_eq!(o.handle(&Frame::Config(c)).map(|_| ()), Ok(()));
    o
}

#[test]
fn estimation_only_sends_the_full_loops_estimates() {
    let mut full = configured(Onboard::new());
    let mut ground = configured(Onboard::estimation_only());
    let mut compared = 0;
    for k in 0..300 {
        let s = Frame::Sensor(sensor(k));
        let Ok(flight) = full.handle(&s) else {
            unreachable!("the full loop refused frame {k}")
        };
        assert_eq!(
            ground
                .handle(&s)
                .map(|r| r.command.is_none() && r.estimate.is_none()),
            Ok(true)
        );
        let Some(cmd) = flight.command else {
            unreachable!("no command for frame {k}")
        };
        let Ok(answer) = ground.handle(&Frame::Command(cmd)) else {
            unreachable!("the ground loop refused command {k}")
        };
        assert_eq!(answer.command, None);
        match (flight.estimate, answer.estimate) {
            (None, None) => {}
            (Some(mut f), Some(g)) => {
                assert_eq!(g.pointing_margin_rad, f64::INFINITY);
                f.pointing_margin_rad = f64::INFINITY;
                assert_eq!(f, g, "estimate of frame {k}");
                compared += 1;
            }
            (f, g) => unreachable!("frame {k}: flight {f:?}, ground {g:?}"),
        }
    }
    assert_eq!(compared, 30);
    assert!(ground.summary().is_some_and(|e| e.accel.accepted > 250));
}

#[test]
fn a_command_that_answers_no_sensor_frame_is_refused() {
    let mut full = configured(Onboard::new());
    let mut ground = configured(Onboard::estimation_only());
    let Ok(flight) = full.handle(&Frame::Sensor(sensor(0))) else {
        unreachable!("refused")
    };
    let Some(cmd) = flight.command else {
        unreachable!("no command")
    };
    // Before any sensor frame.
    let c = Frame::Command(cmd.clone());
    assert_eq!(ground.handle(&c), Err(OnboardError::CommandOutOfStep));
    assert!(ground.handle(&Frame::Sensor(sensor(0))).is_ok());
    assert!(ground.handle(&c).is_ok());
    // Twice for one sensor frame.
    assert_eq!(ground.handle(&c), Err(OnboardError::CommandOutOfStep));
    // Another frame's number.
    assert!(ground.handle(&Frame::Sensor(sensor(1))).is_ok());
    assert_eq!(ground.handle(&c), Err(OnboardError::CommandOutOfStep));
    // The full loop still refuses commands.
    assert!(matches!(
        full.handle(&c),
        Err(OnboardError::UnexpectedFrame(_))
    ));
}
