//! Laser pointing truth (docs/design.md, "Pointing truth"; paper eqs. 13-15).
//!
//! The beam is body +X. The line of sight is geometric and instantaneous
//! (no light time, no point-ahead). Angles are formed with atan2 of a cross
//! and a dot product, so nrad angles keep full precision (cos(10 nrad)
//! rounds to 1 in f64).

use nalgebra::{UnitQuaternion, Vector3};

/// Tilt of a beam from its line of sight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamTilt {
    /// Rotation from the LOS to the beam about body Y, rad (a body rotation
    /// of +theta about Y from perfect pointing gives +theta).
    pub about_y_rad: f64,
    /// Same about body Z, rad.
    pub about_z_rad: f64,
    /// Total angle between beam and LOS, rad.
    pub total_rad: f64,
}

/// Tilt of the body +X beam of attitude `q_bn` from the inertial direction
/// `los_inertial` (need not be unit).
#[inline]
pub fn beam_tilt(q_bn: &UnitQuaternion<f64>, los_inertial: &Vector3<f64>) -> BeamTilt {
    let l = q_bn.inverse_transform_vector(los_inertial);
    BeamTilt {
        about_y_rad: l.z.atan2(l.x),
        about_z_rad: (-l.y).atan2(l.x),
        total_rad: l.y.hypot(l.z).atan2(l.x),
    }
}

/// Angle between two directions, rad, `atan2(|a x b|, a . b)`.
#[inline]
pub fn angle_between_rad(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The paper's relative measure (eqs. 13-14) oriented so that perfect
/// pointing is zero: x is the primary beam (inertial), y' the secondary beam
/// (inertial) reversed, and the result is the angle between them, rad;
/// eq. 13 reads `angle <= theta_max`, i.e. `x^T y' >= cos(theta_max)`.
#[inline]
pub fn relative_pointing_angle_rad(
    q_bn_primary: &UnitQuaternion<f64>,
    q_bn_secondary: &UnitQuaternion<f64>,
) -> f64 {
    let x = q_bn_primary * Vector3::x();
    let y_rev = -(q_bn_secondary * Vector3::x());
    angle_between_rad(&x, &y_rev)
}
