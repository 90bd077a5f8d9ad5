//! A scenario's configuration frames: what each spacecraft's flight
//! software is configured with, derived from the scenario and the truth's
//! initial state. Apart from the scenario's own module, which never calls
//! it, so that the catalogue does not import the frame's builders.

use crate::scenario::OnboardSettings;
use crate::scenario::{Scenario, ScenarioError};
use crate::truth::World;
use protocol::units::NS_PER_S;
use protocol::{ConfigFrame, Role};

impl Scenario {
    /// The configuration frame for one spacecraft. The constellation normal
    /// and the line-of-sight rate are read from the truth's initial state
    /// (body +Z and the body rate about it), which is what an onboard
    /// ephemeris would give.
    pub fn config_frame(&self, role: Role, world: &World) -> Result<ConfigFrame, ScenarioError> {
        self.config_frame_for(usize::from(role != Role::Primary), world)
    }

    /// [`Scenario::config_frame`] for spacecraft `which` (0 the primary, 1
    /// the secondary, 2 the tertiary of a triangle, which holds as the
    /// secondary does).
    pub fn config_frame_for(
        &self,
        which: usize,
        world: &World,
    ) -> Result<ConfigFrame, ScenarioError> {
        let role = if which == 0 {
            Role::Primary
        } else {
            Role::Secondary
        };
        let missing = || ScenarioError::Invalid {
            path: "truth".into(),
            allowed: format!("a spacecraft {which} in the constellation"),
            got: None,
        };
        let sc = self.truth.spacecraft(which).ok_or_else(missing)?;
        let plant = world.plant(which).ok_or_else(missing)?;
        let q = plant.attitude.q_bn;
        let z_b = nalgebra::Vector3::z();
        let normal_n = q * z_b;
        let rate = plant.attitude.omega_rad_s.dot(&z_b);
        // What an onboard ephemeris gives: the gravity-gradient torque at
        // the start, nearly constant in the body frame since the body turns
        // with the line of sight.
        let r_b = q.inverse_transform_vector(&plant.orbit.r_m);
        let j = nalgebra::Matrix3::from_fn(|r, c| sc.inertia_kg_m2[r][c]);
        let gg = crate::truth::gravity::gravity_gradient_torque_nm(
            crate::truth::gravity::EGM96_GM_M3_S2,
            &r_b,
            &j,
        );
        // The truth's layout is the wire's type: the onboard knows it exactly.
        let thrusters =
            heapless::Vec::from_slice(&sc.thrusters).map_err(|_| ScenarioError::Invalid {
                path: format!("truth.{}.thrusters", crate::truth::craft_name(which)),
                allowed: "at most 16 thrusters".into(),
                got: Some(sc.thrusters.len().to_string()),
            })?;
        let tuning = match role {
            Role::Primary => self.onboard.clone(),
            Role::Secondary => self.onboard.clone().hold_only(),
        };
        let n = &self.truth.noise;
        Ok(ConfigFrame {
            role,
            dt_ns: (self.truth.dt_s * NS_PER_S).round() as u64,
            inertia_kg_m2: sc.inertia_kg_m2,
            mass_kg: sc.mass_kg,
            thrusters,
            plane_normal_inertial: [normal_n.x, normal_n.y, normal_n.z],
            orbit_rate_rad_s: rate,
            beam2_azimuth_rad: world.beam2_azimuth_rad(which),
            disturbance_ff_nm: if self.truth.gravity_gradient_torque {
                [gg.x, gg.y, gg.z]
            } else {
                [0.0; 3]
            },
            sigma_accel_m_s2: n.accel_m_s2,
            sigma_ang_accel_rad_s2: n.ang_accel_rad_s2,
            sigma_gyro_rad_s: n.gyro_rad_s,
            sigma_tilt_rad: n.tilt_rad,
            sigma_star_rad: n.star_rad,
            thrust_noise_n: sc.thrust_noise_n,
            tuning: OnboardSettings {
                excitation_end_s: tuning.excitation_end_s.min(self.duration_s),
                ..tuning
            },
        })
    }
}
