//! One spacecraft as the truth flies it: its state, the loads it received,
//! its thrusters as flown (faults included) and its sensors (dropouts
//! included). [`super::world`] steps every craft.

use super::attitude::{AttitudeState, RigidBody};
use super::config::{SensorNoise, SpacecraftConfig};
use super::faults::{FaultKind, FaultSpec, Spacecraft, ThrusterFaults};
use super::orbit::OrbitState;
use super::sensors::{SensorSample, Sensors};
use super::srp::{self, Facet};
use super::thrusters::{self, FlownThruster, ThrusterSpec};
use nalgebra::Vector3;
use rand_pcg::Pcg64;

/// What one spacecraft received over one step (body axes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AppliedLoads {
    /// Thruster torque about the true COM, N m.
    pub thrust_torque_nm: [f64; 3],
    /// Thruster net force, N.
    pub thrust_force_n: [f64; 3],
    /// Total torque (thrusters + gravity gradient + SRP, the last two at the
    /// start of the step), N m.
    pub total_torque_nm: [f64; 3],
    /// Total non-gravitational force (thrusters + SRP), N.
    pub total_force_n: [f64; 3],
    /// Commands that were clamped to [0, max].
    pub clamped: u32,
}

/// One spacecraft's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Attitude and rate.
    pub attitude: AttitudeState,
    /// Orbit of the true COM.
    pub orbit: OrbitState,
}

/// Per-spacecraft runtime data.
#[derive(Debug, Clone)]
pub(super) struct Craft {
    pub(super) body: RigidBody,
    pub(super) mass_kg: f64,
    pub(super) d_m: Vector3<f64>,
    pub(super) facets: [Facet; 6],
    pub(super) layout: Vec<ThrusterSpec>,
    /// The layout as the truth flies it (drawn direction and scale errors).
    pub(super) flown: Vec<FlownThruster>,
    pub(super) thrust_noise_n: f64,
    pub(super) state: PlantState,
    /// Step averages for the integrating sensors.
    pub(super) avg_omega_dot: Vector3<f64>,
    pub(super) avg_accel: Vector3<f64>,
    pub(super) loads: AppliedLoads,
    pub(super) rng_thrust: Pcg64,
    /// Sensor noise streams and the accelerometer bias.
    pub(super) sensors: Sensors,
    /// Thruster faults on this spacecraft, and the extra noise of the
    /// bursts (reused from step to step).
    pub(super) faults: ThrusterFaults,
    pub(super) burst_n: Vec<(usize, f64)>,
    /// Sensor dropouts on this spacecraft.
    pub(super) dropouts: Vec<FaultSpec>,
    /// The last sample, whose values a dropped-out sensor holds.
    pub(super) last_sample: Option<SensorSample>,
}

impl Craft {
    /// One spacecraft at `state`, `rng(what)` giving its stream named `what`.
    pub(super) fn new(
        c: &SpacecraftConfig,
        body: RigidBody,
        state: PlantState,
        noise: &SensorNoise,
        rng: impl Fn(&str) -> Pcg64,
        faults: (ThrusterFaults, Vec<FaultSpec>),
    ) -> Self {
        Craft {
            body,
            mass_kg: c.mass_kg,
            d_m: Vector3::from(c.com_offset_m),
            facets: srp::box_facets(c.box_m[0], c.box_m[1], c.box_m[2]),
            layout: c.thrusters.clone(),
            // Their own streams, drawn before anything else and only here,
            // so that turning them on shifts no other noise source.
            flown: thrusters::draw_flown(
                &c.thrusters,
                c.thruster_misalignment_rad,
                c.thruster_scale_sigma,
                &mut rng("thruster_misalignment"),
                &mut rng("thruster_scale"),
            ),
            thrust_noise_n: c.thrust_noise_n,
            state,
            avg_omega_dot: Vector3::zeros(),
            avg_accel: Vector3::zeros(),
            loads: AppliedLoads::default(),
            rng_thrust: rng("thrust"),
            sensors: Sensors::new(noise, &rng),
            faults: faults.0,
            burst_n: Vec::new(),
            dropouts: faults.1,
            last_sample: None,
        }
    }

    /// The commands `cmd_n` flown over the step that starts at `t_s` by
    /// thrusters of which some are faulty (see [`super::faults`]).
    pub(super) fn fly_faulty(&mut self, t_s: f64, cmd_n: &[f64]) -> thrusters::ThrustOutput {
        let cmd = self.faults.commands(t_s, cmd_n, &self.layout);
        let mut out = thrusters::apply_flown(
            &self.layout,
            &self.flown,
            cmd,
            &self.d_m,
            self.thrust_noise_n,
            &mut self.rng_thrust,
        );
        self.faults
            .burst_noise(t_s, self.thrust_noise_n, &mut self.burst_n);
        for &(k, amount_n) in &self.burst_n {
            if let (Some(spec), Some(real)) = (self.layout.get(k), self.flown.get(k)) {
                let fk = Vector3::from(real.dir) * amount_n;
                out.force_n += fk;
                out.torque_nm +=
                    thrusters::thruster_torque_nm(&fk, &Vector3::from(spec.r_m), &self.d_m);
            }
        }
        out
    }

    /// The sample with every sensor that is dropped out at `t_s` flagged
    /// invalid and holding its last value; kept as the next last sample.
    pub(super) fn with_dropouts(&mut self, t_s: f64, mut s: SensorSample) -> SensorSample {
        let last = self.last_sample.unwrap_or(s);
        for f in &self.dropouts {
            let FaultKind::SensorDropout { sensor } = f.kind else {
                continue;
            };
            if !f.active(t_s) {
                continue;
            }
            s.valid &= !sensor.valid_bit();
            match sensor {
                super::faults::Sensor::Gyro => s.gyro_rad_s = last.gyro_rad_s,
                super::faults::Sensor::Accel => s.accel_m_s2 = last.accel_m_s2,
                super::faults::Sensor::Tilt => {
                    s.tilt_rad = last.tilt_rad;
                    s.tilt2_rad = last.tilt2_rad;
                    s.valid &= !protocol::valid::TILT2;
                }
                super::faults::Sensor::Star => s.star_q_bn = last.star_q_bn,
            }
        }
        self.last_sample = Some(s);
        s
    }
}

/// Spacecraft `which`'s share of the scenario's faults: its thruster faults
/// (each with its stream `fault.<index>`) and its sensor dropouts.
pub(super) fn faults_of(
    all: &[FaultSpec],
    which: Spacecraft,
    master_seed: u64,
) -> (ThrusterFaults, Vec<FaultSpec>) {
    let thr = ThrusterFaults::new(all, which, |i| {
        crate::rng::stream(master_seed, &format!("fault.{i}"))
    });
    let dropouts = all
        .iter()
        .filter(|f| f.spacecraft == which && matches!(f.kind, FaultKind::SensorDropout { .. }))
        .copied()
        .collect();
    (thr, dropouts)
}
