//! Micro-newton thrusters: layout, clamping, noise, and the torque about the
//! true COM (eq. 23, lever arm r - d, physical cross-product order).

use nalgebra::Vector3;
use rand::RngExt;
use rand_distr::StandardNormal;

/// One thruster: position of its point of action from the nominal COM (body,
/// m), unit direction of the force it exerts on the spacecraft (body), and its
/// maximum thrust (N). The protocol's type, the one the configuration frame
/// carries, so the truth and the flight software share one definition.
pub use protocol::ThrusterSpec;

/// Maximum thrust of the default layout, N (100 uN).
pub const DEFAULT_MAX_THRUST_N: f64 = protocol::PAPER_MAX_THRUST_N;

/// The benchmark layout (docs/design.md, "Thrusters"), as the protocol's
/// presets write it ([`protocol::paper_thruster_layout`]): four clusters at
/// `c = (sx, sy, sx*sy/2)` m for `(sx, sy)` in `(+,+), (+,-), (-,+), (-,-)`,
/// each with three thrusters pushing inward along `(-sx,0,0)`, `(0,-sy,0)`,
/// `(0,0,-sx*sy)`; index `k = 3*cluster + axis`.
pub fn default_layout() -> Vec<ThrusterSpec> {
    protocol::paper_thruster_layout().to_vec()
}

/// What a set of thrusters delivered over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustOutput {
    /// Net force on the spacecraft, body axes, N.
    pub force_n: Vector3<f64>,
    /// Torque about the true COM, body axes, N m (eq. 23).
    pub torque_nm: Vector3<f64>,
    /// Number of commands outside [0, max] that were clamped.
    pub clamped: u32,
}

/// Torque of one force about the true COM, eq. 23, with the lever arm
/// `r - d` from the true COM: `tau = (r - d) x F`.
///
/// The paper prints eq. 23 as `F x (r - d)`, which is the negative of the
/// moment of F; the physical order is used here, so that for the default
/// layout the Z thrusters of clusters 2 and 3 give +tau_x as docs/design.md ("Thrusters")
/// states. In terms of the offset, `tau = tau_nominal - d x F_net =
/// tau_nominal + F_net x d`.
#[inline]
pub fn thruster_torque_nm(
    force_n: &Vector3<f64>,
    r_m: &Vector3<f64>,
    com_offset_m: &Vector3<f64>,
) -> Vector3<f64> {
    (r_m - com_offset_m).cross(force_n)
}

/// Apply commands `cmd_n` (one per thruster, finite) to `layout`: clamp each
/// to [0, max], add white noise of `sigma_n` to every firing thruster (the
/// noise is not clamped; a thruster commanded to 0 is off and silent), sum
/// the forces and their torques about the true COM (offset `com_offset_m`).
pub fn apply<R: rand::Rng>(
    layout: &[ThrusterSpec],
    cmd_n: &[f64],
    com_offset_m: &Vector3<f64>,
    sigma_n: f64,
    rng: &mut R,
) -> ThrustOutput {
    let mut force_n = Vector3::zeros();
    let mut torque_nm = Vector3::zeros();
    let mut clamped = 0;
    for (spec, &c) in layout.iter().zip(cmd_n) {
        let f = c.clamp(0.0, spec.max_n);
        if f != c {
            clamped += 1;
        }
        if f <= 0.0 {
            continue;
        }
        let noise: f64 = rng.sample(StandardNormal);
        let fk = Vector3::from(spec.dir) * (f + sigma_n * noise);
        force_n += fk;
        torque_nm += thruster_torque_nm(&fk, &Vector3::from(spec.r_m), com_offset_m);
    }
    ThrustOutput {
        force_n,
        torque_nm,
        clamped,
    }
}
