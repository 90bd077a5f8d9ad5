//! Laser pointing truth (docs/design.md, "Pointing truth"; paper eqs. 13-15).
//!
//! The beam is body +X. The line of sight is geometric and instantaneous
//! (no light time, no point-ahead). Angles are formed with atan2 of a cross
//! and a dot product, so nrad angles keep full precision (cos(10 nrad)
//! rounds to 1 in f64).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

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

impl BeamTilt {
    /// Perfect pointing.
    pub const ZERO: Self = Self {
        about_y_rad: 0.0,
        about_z_rad: 0.0,
        total_rad: 0.0,
    };
}

/// Tilt of the body +X beam of attitude `q_bn` from the inertial direction
/// `los_inertial` (need not be unit).
#[inline]
pub fn beam_tilt(q_bn: &UnitQuaternion<f64>, los_inertial: &Vector3<f64>) -> BeamTilt {
    tilt_of_los(&q_bn.inverse_transform_vector(los_inertial))
}

/// Tilt of a telescope whose line of sight is its frame's +x from the
/// direction `l` given in that frame (need not be unit): about its y and z.
#[inline]
fn tilt_of_los(l: &Vector3<f64>) -> BeamTilt {
    BeamTilt {
        about_y_rad: l.z.atan2(l.x),
        about_z_rad: (-l.y).atan2(l.x),
        total_rad: l.y.hypot(l.z).atan2(l.x),
    }
}

/// A body-fixed telescope other than the first: its axes in body axes, as
/// the rows of `axes` (x its line of sight, z the plane normal, y = z x x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telescope {
    /// Rows x, y, z of the telescope frame in body axes.
    pub axes: Matrix3<f64>,
}

impl Telescope {
    /// The telescope whose line of sight is `los_b` (body axes, need not be
    /// unit), projected onto the plane normal to body Z, with its z along
    /// body Z; `None` if `los_b` is along Z.
    pub fn in_plane(los_b: &Vector3<f64>) -> Option<Self> {
        let x = Vector3::new(los_b.x, los_b.y, 0.0).try_normalize(0.0)?;
        let z = Vector3::z();
        let y = z.cross(&x);
        Some(Self {
            axes: Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]),
        })
    }

    /// The telescope at `azimuth_rad` from body +X about body +Z.
    pub fn at_azimuth(azimuth_rad: f64) -> Self {
        let (s, c) = azimuth_rad.sin_cos();
        Self {
            axes: Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0),
        }
    }

    /// Its line of sight in body axes (unit).
    pub fn los_b(&self) -> Vector3<f64> {
        self.axes.row(0).transpose()
    }

    /// Its line of sight's angle from body +X about body +Z, rad.
    pub fn azimuth_rad(&self) -> f64 {
        self.axes.m12.atan2(self.axes.m11)
    }

    /// Tilt of this telescope's beam from the inertial direction
    /// `los_inertial` (need not be unit), about its own y and z: what
    /// [`beam_tilt`] gives for the first telescope, in this one's frame.
    #[inline]
    pub fn tilt(&self, q_bn: &UnitQuaternion<f64>, los_inertial: &Vector3<f64>) -> BeamTilt {
        tilt_of_los(&(self.axes * q_bn.inverse_transform_vector(los_inertial)))
    }
}

/// The angle from `a` to `b` about `n` (unit), rad, in (-pi, pi].
#[inline]
pub fn signed_angle_about_rad(a: &Vector3<f64>, b: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    a.cross(b).dot(n).atan2(a.dot(b))
}

/// The relative measure (eqs. 13-14) of any link: the angle between the
/// beam of one end, body direction `x_b` at attitude `q_a`, and the
/// reversed beam of the other, `y_b` at `q_b`, rad.
#[inline]
pub fn relative_angle_of_beams_rad(
    q_a: &UnitQuaternion<f64>,
    x_b: &Vector3<f64>,
    q_b: &UnitQuaternion<f64>,
    y_b: &Vector3<f64>,
) -> f64 {
    angle_between_rad(&(q_a * x_b), &-(q_b * y_b))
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
