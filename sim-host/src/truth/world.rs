//! The world the software-in-the-loop driver steps: two spacecraft (the
//! paper's pair) or three (the triangle; see [`Constellation`]).
//!
//! Order inside one control step `[t, t + dt]` for each spacecraft:
//! 1. thruster commands clamped, scaled by each thruster's drawn scale
//!    error, noise drawn, pushed along each thruster's drawn direction, net
//!    force and torque about the true COM (eq. 23), held over the step;
//! 2. attitude RK4 with that torque plus gravity-gradient and SRP torques
//!    evaluated at each RK4 stage attitude (the geocentric position is the
//!    one at the start of the step: it turns by 2e-6 rad per step);
//! 3. orbit RK4: the point-mass term at every stage; the EGM96 harmonics
//!    (degrees 2-8) evaluated once at the start of the step and held, with
//!    the SRP and thrust forces rotated to inertial with the attitude at the
//!    start of the step and divided by mass. At 1e8 m the harmonics are
//!    about 7e-6 of the central term and change by about 1e-5 of themselves
//!    over 0.1 s (orbital motion and Earth rotation), so holding them moves
//!    the spacecraft by under 1e-13 m per step; it saves three quarters of
//!    the cost of the step.
//!
//! The configuration and its checks are in [`super::config`], the sensors
//! in [`super::sensors`], the truth CSV in [`super::csv`].

use super::attitude::{self, AttitudeState};
use super::config::{finite_pos, Constellation, SecondTelescope, SensorNoise, TruthConfig};
use super::craft::{faults_of, AppliedLoads, Craft, PlantState};
use super::csv::{TruthRow, TruthRowSc};
use super::error::TruthError;
use super::faults::Spacecraft;
use super::gravity::{self, GravityModel};
use super::orbit::{self, OrbitState};
use super::pointing::{self, BeamTilt, Telescope};
use super::sensors::{SensorInput, SensorSample};
use super::srp::{self, Optics};
use super::thrusters::{self, FlownThruster};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use protocol::units::NRAD_PER_RAD;

/// Result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTruth {
    /// Time at the end of the step, s.
    pub t_s: f64,
    /// Primary loads.
    pub primary: AppliedLoads,
    /// Secondary loads.
    pub secondary: AppliedLoads,
    /// Clamped commands over every spacecraft.
    pub clamped: u32,
}

/// Most beams a constellation has: a triangle's two per spacecraft.
pub const MAX_BEAMS: usize = 6;
/// Most links: a triangle's three.
pub const MAX_LINKS: usize = 3;

const BEAM_NAMES_PAIR: [&str; 2] = ["A->B", "B->A"];
const BEAM_NAMES_TRIANGLE: [&str; MAX_BEAMS] = ["A->B", "B->A", "A->C", "B->C", "C->A", "C->B"];
const LINK_NAMES_PAIR: [&str; 1] = ["A-B"];
const LINK_NAMES_TRIANGLE: [&str; MAX_LINKS] = ["A-B", "A-C", "B-C"];

/// Pointing truth at the current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointingTruth {
    /// Primary beam from the LOS to the secondary.
    pub primary: BeamTilt,
    /// Secondary beam from the LOS to the primary.
    pub secondary: BeamTilt,
    /// Angle between the primary beam and the reversed secondary beam, rad
    /// (the paper's x^T y' = cos of it).
    pub relative_rad: f64,
    /// Every beam's tilt, in the order of [`World::beam_names`]: `primary`
    /// and `secondary` first; [`PointingTruth::beams`] gives those there are.
    pub beam: [BeamTilt; MAX_BEAMS],
    /// Every link's relative measure, rad, in the order of
    /// [`World::link_names`] (`relative_rad` first).
    pub link_relative: [f64; MAX_LINKS],
    n_beams: usize,
    n_links: usize,
}

impl PointingTruth {
    /// The beams there are.
    pub fn beams(&self) -> &[BeamTilt] {
        self.beam.get(..self.n_beams).unwrap_or(&[])
    }

    /// The links' relative measures there are, rad.
    pub fn links_relative_rad(&self) -> &[f64] {
        self.link_relative.get(..self.n_links).unwrap_or(&[])
    }
}

/// One beam of the constellation: the spacecraft whose telescope sends it,
/// the one it points at, and the telescope (`None`: the first, body +X).
#[derive(Debug, Clone, Copy)]
struct BeamSpec {
    owner: usize,
    target: usize,
    telescope: Option<Telescope>,
}

/// The truth of every spacecraft.
#[derive(Debug, Clone)]
pub struct World {
    constellation: Constellation,
    second_telescope: SecondTelescope,
    /// The orbit normal, inertial: what a tracking second telescope turns
    /// about.
    normal_i: Vector3<f64>,
    t_s: f64,
    dt_s: f64,
    gravity: GravityModel,
    gm: f64,
    srp_on: bool,
    p_srp: f64,
    optics: Optics,
    sun_i: Vector3<f64>,
    gg_on: bool,
    noise: SensorNoise,
    sc: Vec<Craft>,
    /// Every beam, in the order of [`World::beam_names`].
    beams: Vec<BeamSpec>,
    /// Per spacecraft: its first beam and its second (indices into
    /// `beams`), what its two tilt sensors see.
    sensed_beams: Vec<(usize, Option<usize>)>,
    /// Per link: the beams of its two ends.
    links: Vec<(usize, usize)>,
}

/// Body-to-inertial attitude with +X along `x_dir` and +Z along `z_dir`.
fn frame_quaternion(x_dir: &Vector3<f64>, z_dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    let x = x_dir.normalize();
    let z = (z_dir - x * x.dot(z_dir)).normalize();
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Every spacecraft's initial state: on the circular orbit, each the
/// separation ahead of the one before, Z along the orbit normal, X along
/// the line of sight of its first telescope (A towards B, B and C towards
/// A), and turning with the lines of sight.
fn initial_states(cfg: &TruthConfig, gm: f64) -> Vec<PlantState> {
    let o = &cfg.orbit;
    let n = cfg.constellation.craft_count();
    let orbits: Vec<OrbitState> = (0..n)
        .map(|i| {
            orbit::circular_state(
                gm,
                o.radius_m,
                o.inclination_rad,
                o.raan_rad,
                o.arg_lat_primary_rad + o.separation_rad * i as f64,
            )
        })
        .collect();
    let normal = orbit::orbit_normal(o.inclination_rad, o.raan_rad);
    let mean_motion = (gm / o.radius_m.powi(3)).sqrt();
    let los = orbits[1].r_m - orbits[0].r_m;
    orbits
        .iter()
        .enumerate()
        .map(|(i, orb)| {
            let x = match i {
                0 => los,
                1 => -los,
                _ => orbits[0].r_m - orb.r_m,
            };
            PlantState {
                // Z is along the orbit normal for all, so the LOS rate n is +Z.
                attitude: AttitudeState {
                    q_bn: frame_quaternion(&x, &normal),
                    omega_rad_s: Vector3::new(0.0, 0.0, mean_motion),
                },
                orbit: *orb,
            }
        })
        .collect()
}

/// The beams, which spacecraft senses which, and the links of a
/// constellation flown from `states`. A second telescope is fixed in the
/// body along its initial line of sight (projected into the plane, which
/// it lies in but for rounding).
#[allow(clippy::type_complexity)]
fn beam_geometry(
    constellation: Constellation,
    states: &[PlantState],
) -> (
    Vec<BeamSpec>,
    Vec<(usize, Option<usize>)>,
    Vec<(usize, usize)>,
) {
    let first = |owner, target| BeamSpec {
        owner,
        target,
        telescope: None,
    };
    let second = |owner: usize, target: usize| {
        let (a, b) = (&states[owner], &states[target]);
        let los_b = a
            .attitude
            .q_bn
            .inverse_transform_vector(&(b.orbit.r_m - a.orbit.r_m));
        BeamSpec {
            owner,
            target,
            telescope: Telescope::in_plane(&los_b),
        }
    };
    match constellation {
        Constellation::Pair => (
            vec![first(0, 1), first(1, 0)],
            vec![(0, None), (1, None)],
            vec![(0, 1)],
        ),
        Constellation::Triangle => (
            vec![
                first(0, 1),
                first(1, 0),
                second(0, 2),
                second(1, 2),
                first(2, 0),
                second(2, 1),
            ],
            vec![(0, Some(2)), (1, Some(3)), (4, Some(5))],
            vec![(0, 1), (2, 4), (3, 5)],
        ),
    }
}

impl World {
    /// Build the world at t = 0 from a validated configuration.
    pub fn new(cfg: &TruthConfig, master_seed: u64) -> Result<World, TruthError> {
        if !finite_pos(cfg.dt_s) {
            return Err(TruthError::BadStep);
        }
        cfg.noise.check()?;
        let gravity = GravityModel::egm96(cfg.orbit.sh_degree).map_err(|_| TruthError::BadOrbit)?;
        cfg.orbit.check()?;
        let s = &cfg.srp;
        s.check()?;
        if cfg.constellation.is_pair() && cfg.tertiary.is_some() {
            return Err(TruthError::BadGeometry("tertiary"));
        }
        let gm = gravity.gm_m3_s2();
        let states = initial_states(cfg, gm);
        let mut sc = Vec::with_capacity(states.len());
        for (i, state) in states.iter().enumerate() {
            let name = super::config::craft_name(i);
            let Some(c) = cfg.spacecraft(i) else {
                return Err(TruthError::BadGeometry("tertiary"));
            };
            let body = c.rigid_body(name)?;
            let rng = |what: &str| crate::rng::stream(master_seed, &format!("{what}.{name}"));
            let Some(which) = Spacecraft::of_index(i) else {
                return Err(TruthError::BadGeometry("tertiary"));
            };
            let faults = faults_of(&cfg.faults, which, master_seed);
            sc.push(Craft::new(c, body, *state, &cfg.noise, rng, faults));
        }
        let (beams, sensed_beams, links) = beam_geometry(cfg.constellation, &states);
        // A second telescope whose line of sight has no part in the plane
        // could not be built (`Telescope::in_plane`), and its beam would be
        // read as the first's.
        let second_missing = sensed_beams
            .iter()
            .filter_map(|(_, second)| *second)
            .any(|k| beams.get(k).is_none_or(|b| b.telescope.is_none()));
        if second_missing {
            return Err(TruthError::BadOrbit);
        }
        let mut w = World {
            constellation: cfg.constellation,
            second_telescope: cfg.second_telescope,
            normal_i: orbit::orbit_normal(cfg.orbit.inclination_rad, cfg.orbit.raan_rad),
            t_s: 0.0,
            dt_s: cfg.dt_s,
            gravity,
            gm,
            srp_on: s.enabled,
            p_srp: srp::solar_pressure_n_m2(s.irradiance_w_m2),
            optics: s.optics,
            sun_i: Vector3::from(s.sun_dir_inertial).normalize(),
            gg_on: cfg.gravity_gradient_torque,
            noise: cfg.noise,
            sc,
            beams,
            sensed_beams,
            links,
        };
        w.prime_sensors();
        Ok(w)
    }

    /// Integrating sensors before the first step: instantaneous values
    /// with the thrusters off.
    fn prime_sensors(&mut self) {
        let w = self;
        for i in 0..w.sc.len() {
            let st = w.sc[i].state;
            let (tau, f_srp) = w.disturbance(i, &st.attitude.q_bn, &st.orbit.r_m);
            let wd = attitude::euler_omega_dot(&w.sc[i].body, &st.attitude.omega_rad_s, &tau);
            w.sc[i].avg_omega_dot = wd;
            w.sc[i].avg_accel = w.accel_kinematic(i, &st, &wd) + f_srp / w.sc[i].mass_kg;
        }
    }

    /// Current time, s.
    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    /// Control step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Two spacecraft or three.
    pub fn constellation(&self) -> Constellation {
        self.constellation
    }

    /// Spacecraft flown.
    pub fn craft_count(&self) -> usize {
        self.sc.len()
    }

    /// Every beam's name (`A->B`: A's telescope towards B), in the order of
    /// [`PointingTruth::beams`].
    pub fn beam_names(&self) -> &'static [&'static str] {
        match self.constellation {
            Constellation::Pair => &BEAM_NAMES_PAIR,
            Constellation::Triangle => &BEAM_NAMES_TRIANGLE,
        }
    }

    /// The spacecraft (0 A, 1 B, 2 C) whose telescope sends beam `k`.
    pub fn beam_owner(&self, k: usize) -> Option<usize> {
        self.beams.get(k).map(|b| b.owner)
    }

    /// Every link's name (`A-B`), in the order of
    /// [`PointingTruth::links_relative_rad`].
    pub fn link_names(&self) -> &'static [&'static str] {
        match self.constellation {
            Constellation::Pair => &LINK_NAMES_PAIR,
            Constellation::Triangle => &LINK_NAMES_TRIANGLE,
        }
    }

    /// The second telescope of spacecraft `which`: its line of sight's
    /// angle from body +X about body +Z, rad (`None`: it has one).
    pub fn beam2_azimuth_rad(&self, which: usize) -> Option<f64> {
        let (_, second) = self.sensed_beams.get(which)?;
        let t = self.beams.get((*second)?)?.telescope?;
        Some(t.azimuth_rad())
    }

    /// True state of spacecraft `which` (0 primary, 1 secondary, 2 the
    /// tertiary of a triangle); `None` otherwise.
    pub fn plant(&self, which: usize) -> Option<&PlantState> {
        self.sc.get(which).map(|c| &c.state)
    }

    /// The thrusters of the primary (0) or secondary (1) as the truth flies
    /// them this run: per thruster in layout order, its real direction and
    /// thrust scale (the catalogued ones when both error sigmas are 0);
    /// `None` for another index.
    pub fn flown_thrusters(&self, which: usize) -> Option<&[FlownThruster]> {
        self.sc.get(which).map(|c| c.flown.as_slice())
    }

    /// The primary's angular acceleration averaged over the step that
    /// ended now (before the first step: the instantaneous one), rad/s^2:
    /// what its next accelerometer sample averages over, noise-free.
    pub fn primary_avg_omega_dot_rad_s2(&self) -> [f64; 3] {
        self.sc[0].avg_omega_dot.into()
    }

    /// Disturbance torque (gravity gradient + SRP about the true COM) and the
    /// SRP force, body axes, at attitude `q` and geocentric position `r_i`.
    #[inline]
    fn disturbance(
        &self,
        i: usize,
        q: &UnitQuaternion<f64>,
        r_i: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let c = &self.sc[i];
        let mut tau = Vector3::zeros();
        let mut f = Vector3::zeros();
        if self.gg_on {
            let r_b = q.inverse_transform_vector(r_i);
            tau += gravity::gravity_gradient_torque_nm(self.gm, &r_b, &c.body.inertia_kg_m2);
        }
        if self.srp_on {
            let s_b = q.inverse_transform_vector(&self.sun_i);
            let (fs, ts) = srp::srp_force_torque(self.p_srp, &c.facets, &self.optics, &s_b, &c.d_m);
            tau += ts;
            f += fs;
        }
        (tau, f)
    }

    /// omega_dot x l + omega x (omega x l) + a_gg with l = -d (body).
    fn accel_kinematic(&self, i: usize, st: &PlantState, omega_dot: &Vector3<f64>) -> Vector3<f64> {
        let l = -self.sc[i].d_m;
        let w = st.attitude.omega_rad_s;
        let q = st.attitude.q_bn;
        let r_b = q.inverse_transform_vector(&st.orbit.r_m);
        let a_gg = gravity::gravity_gradient_tensor(self.gm, &r_b) * l;
        omega_dot.cross(&l) + w.cross(&w.cross(&l)) + a_gg
    }

    /// Advance one control step of a pair with the commands held (N, one
    /// per thruster of each spacecraft, in layout order); see
    /// [`World::step_all`].
    pub fn step(
        &mut self,
        thrust_primary_n: &[f64],
        thrust_secondary_n: &[f64],
    ) -> Result<StepTruth, TruthError> {
        self.step_all(&[thrust_primary_n, thrust_secondary_n])
    }

    /// Advance one control step with the commands held, one list per
    /// spacecraft (N, one per thruster, in layout order).
    pub fn step_all<C: AsRef<[f64]>>(&mut self, cmds: &[C]) -> Result<StepTruth, TruthError> {
        self.check_commands(cmds)?;
        let t0 = self.t_s;
        let dt = self.dt_s;
        for (i, cmd) in cmds.iter().map(AsRef::as_ref).enumerate() {
            self.step_craft(i, cmd, t0, dt);
        }
        self.t_s = t0 + dt;
        let (p, s) = (self.sc[0].loads, self.sc[1].loads);
        Ok(StepTruth {
            t_s: self.t_s,
            primary: p,
            secondary: s,
            clamped: self.sc.iter().map(|c| c.loads.clamped).sum(),
        })
    }

    /// One list of commands per spacecraft, each as long as its layout and
    /// finite.
    fn check_commands<C: AsRef<[f64]>>(&self, cmds: &[C]) -> Result<(), TruthError> {
        if cmds.len() != self.sc.len() {
            return Err(TruthError::ThrustLength {
                expected: self.sc.len(),
                got: cmds.len(),
            });
        }
        for (i, c) in cmds.iter().map(AsRef::as_ref).enumerate() {
            if c.len() != self.sc[i].layout.len() {
                return Err(TruthError::ThrustLength {
                    expected: self.sc[i].layout.len(),
                    got: c.len(),
                });
            }
            if !c.iter().all(|x| x.is_finite()) {
                return Err(TruthError::NonFiniteCommand);
            }
        }
        Ok(())
    }

    /// Spacecraft `i` over the step `t0..t0 + dt` with `cmd` held: its
    /// thrust, attitude and orbit, the step averages its integrating sensors
    /// read, and the loads it received.
    fn step_craft(&mut self, i: usize, cmd: &[f64], t0: f64, dt: f64) {
        let thrust = {
            let c = &mut self.sc[i];
            if c.faults.is_empty() {
                thrusters::apply_flown(
                    &c.layout,
                    &c.flown,
                    cmd,
                    &c.d_m,
                    c.thrust_noise_n,
                    &mut c.rng_thrust,
                )
            } else {
                c.fly_faulty(t0, cmd)
            }
        };
        let st0 = self.sc[i].state;
        let r0 = st0.orbit.r_m;
        let (tau_d0, f_srp0) = self.disturbance(i, &st0.attitude.q_bn, &r0);
        let att1 = attitude::rk4_step(&self.sc[i].body, &st0.attitude, t0, dt, |_, q, _| {
            thrust.torque_nm + self.disturbance(i, q, &r0).0
        });
        let f_body = thrust.force_n + f_srp0;
        let a_ng_i = st0.attitude.q_bn * (f_body / self.sc[i].mass_kg);
        // Harmonics once per step (see the module doc), central term at
        // every stage.
        let a_held = self.gravity.acceleration_nonspherical_eci(&r0, t0) + a_ng_i;
        let gm = self.gm;
        let orb1 = orbit::rk4_step(&st0.orbit, t0, dt, |_, r| {
            let r2 = r.norm_squared();
            -r * (gm / (r2 * r2.sqrt())) + a_held
        });
        let st1 = PlantState {
            attitude: att1,
            orbit: orb1,
        };
        let wd = (att1.omega_rad_s - st0.attitude.omega_rad_s) / dt;
        let (_, f_srp1) = self.disturbance(i, &att1.q_bn, &orb1.r_m);
        let kin = 0.5 * (self.accel_kinematic(i, &st0, &wd) + self.accel_kinematic(i, &st1, &wd));
        let a_ng = (thrust.force_n + 0.5 * (f_srp0 + f_srp1)) / self.sc[i].mass_kg;
        let c = &mut self.sc[i];
        c.avg_omega_dot = wd;
        c.avg_accel = kin + a_ng;
        c.state = st1;
        c.loads = AppliedLoads {
            thrust_torque_nm: thrust.torque_nm.into(),
            thrust_force_n: thrust.force_n.into(),
            total_torque_nm: (thrust.torque_nm + tau_d0).into(),
            total_force_n: f_body.into(),
            clamped: thrust.clamped,
        };
    }

    /// Pointing truth now.
    pub fn pointing(&self) -> PointingTruth {
        let (a, b) = (&self.sc[0].state, &self.sc[1].state);
        let los = b.orbit.r_m - a.orbit.r_m;
        let primary = pointing::beam_tilt(&a.attitude.q_bn, &los);
        let secondary = pointing::beam_tilt(&b.attitude.q_bn, &-los);
        let relative_rad =
            pointing::relative_pointing_angle_rad(&a.attitude.q_bn, &b.attitude.q_bn);
        let mut beam = [BeamTilt::ZERO; MAX_BEAMS];
        let mut link_relative = [0.0; MAX_LINKS];
        beam[0] = primary;
        beam[1] = secondary;
        link_relative[0] = relative_rad;
        // The pair's own beams and link are the ones above; the rest only
        // in a triangle. Each beam's telescope now, once: its tilt and its
        // links' relative measures both need it.
        let mut los_b = [Vector3::x(); MAX_BEAMS];
        for ((slot, los_slot), spec) in beam.iter_mut().zip(&mut los_b).zip(&self.beams).skip(2) {
            let (from, to) = (&self.sc[spec.owner].state, &self.sc[spec.target].state);
            let los = to.orbit.r_m - from.orbit.r_m;
            let telescope = match (spec.telescope, self.second_telescope) {
                (None, _) => None,
                (Some(t), SecondTelescope::BodyFixed) => Some(t),
                (Some(_), SecondTelescope::Tracking) => Some(self.tracking_telescope(spec)),
            };
            *slot = match &telescope {
                None => pointing::beam_tilt(&from.attitude.q_bn, &los),
                Some(t) => t.tilt(&from.attitude.q_bn, &los),
            };
            if let Some(t) = &telescope {
                *los_slot = t.los_b();
            }
        }
        for (slot, &(x, y)) in link_relative.iter_mut().zip(&self.links).skip(1) {
            let (bx, by) = (&self.beams[x], &self.beams[y]);
            *slot = pointing::relative_angle_of_beams_rad(
                &self.sc[bx.owner].state.attitude.q_bn,
                &los_b[x],
                &self.sc[by.owner].state.attitude.q_bn,
                &los_b[y],
            );
        }
        PointingTruth {
            primary,
            secondary,
            relative_rad,
            beam,
            link_relative,
            n_beams: self.beams.len().min(MAX_BEAMS),
            n_links: self.links.len().min(MAX_LINKS),
        }
    }

    /// A tracking second telescope now: at the angle, about the orbit
    /// normal, from its spacecraft's first line of sight to its own.
    fn tracking_telescope(&self, spec: &BeamSpec) -> Telescope {
        let from = &self.sc[spec.owner].state.orbit.r_m;
        let first = self
            .sensed_beams
            .get(spec.owner)
            .and_then(|(k, _)| self.beams.get(*k))
            .map_or(spec.target, |b| b.target);
        let l1 = self.sc[first].state.orbit.r_m - from;
        let l2 = self.sc[spec.target].state.orbit.r_m - from;
        Telescope::at_azimuth(pointing::signed_angle_about_rad(&l1, &l2, &self.normal_i))
    }

    /// Sensor samples of every spacecraft at the current time (draws
    /// noise).
    pub fn sense(&mut self) -> Vec<SensorSample> {
        let pt = self.pointing();
        let mut out = Vec::with_capacity(self.sc.len());
        self.sense_into(&pt, &mut out);
        out
    }

    /// [`World::sense`] into `out` (cleared first) with the pointing of the
    /// current time given (what [`World::pointing`] returns now): the
    /// driver has it from recording the step that just ended, and
    /// computing it twice per step was a few percent of a run.
    pub fn sense_into(&mut self, pt: &PointingTruth, out: &mut Vec<SensorSample>) {
        out.clear();
        let n = self.noise;
        let (t_s, dt_s) = (self.t_s, self.dt_s);
        for (c, &(first, second)) in self.sc.iter_mut().zip(&self.sensed_beams) {
            let input = SensorInput {
                t_s,
                dt_s,
                omega_rad_s: c.state.attitude.omega_rad_s,
                avg_omega_dot: c.avg_omega_dot,
                avg_accel: c.avg_accel,
                q_bn: c.state.attitude.q_bn,
                tilt: pt.beam.get(first).copied().unwrap_or(BeamTilt::ZERO),
                tilt2: second.and_then(|k| pt.beam.get(k).copied()),
            };
            let smp = c.sensors.sample(&n, &input);
            out.push(if c.dropouts.is_empty() {
                smp
            } else {
                c.with_dropouts(t_s, smp)
            });
        }
    }

    /// The truth CSV row now (loads of the step that ended now).
    pub fn truth_row(&self) -> TruthRow {
        let pt = self.pointing();
        let tilt = [pt.primary.total_rad, pt.secondary.total_rad];
        TruthRow {
            t_s: self.t_s,
            sc: [0usize, 1].map(|i| {
                let c = &self.sc[i];
                let q = c.state.attitude.q_bn.quaternion();
                TruthRowSc {
                    q: [q.i, q.j, q.k, q.w],
                    w_rad_s: c.state.attitude.omega_rad_s.into(),
                    tau_nm: c.loads.total_torque_nm,
                    f_n: c.loads.total_force_n,
                    tilt_nrad: tilt[i] * NRAD_PER_RAD,
                    r_m: c.state.orbit.r_m.into(),
                    v_m_s: c.state.orbit.v_m_s.into(),
                }
            }),
        }
    }
}
