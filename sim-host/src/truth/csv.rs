//! The truth CSV: one row per control step, both spacecraft (column order:
//! docs/design.md, "Truth CSV").
//!
//! Positions and velocities are of each spacecraft's true COM in the
//! truth's inertial frame: origin at the Earth's centre, axes those of the
//! equatorial frame the orbit elements are given in (`OrbitConfig`; the
//! Earth-fixed frame turns about its Z at `EARTH_ROTATION_RAD_S` from
//! GMST = 0 at t = 0, with no precession or nutation), so that an
//! independent propagator can fly the same orbit from any row.

use std::io::Write;

/// A truth CSV row (see [`write_truth_csv_header`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Time, s.
    pub t_s: f64,
    /// Primary, then secondary: attitude (scalar last), rate (rad/s),
    /// total torque (N m) and force (N) of the step that ended at t, beam
    /// tilt (nrad).
    pub sc: [TruthRowSc; 2],
}

/// One spacecraft's part of a [`TruthRow`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRowSc {
    /// Body to inertial, scalar last.
    pub q: [f64; 4],
    /// Body rate, rad/s.
    pub w_rad_s: [f64; 3],
    /// Total torque about the true COM over the last step, body, N m.
    pub tau_nm: [f64; 3],
    /// Total non-gravitational force over the last step, body, N.
    pub f_n: [f64; 3],
    /// Beam angle from the LOS, nrad.
    pub tilt_nrad: f64,
    /// Position of the true COM, inertial (module doc), m.
    pub r_m: [f64; 3],
    /// Its velocity, inertial, m/s.
    pub v_m_s: [f64; 3],
}

/// The orbit columns, per spacecraft, after every attitude column (so
/// that a reader of the earlier 29 columns by position still reads them).
const ORBIT_FIELDS: [&str; 6] = ["x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s"];

const CSV_FIELDS: [&str; 15] = [
    "q1",
    "q2",
    "q3",
    "q4",
    "wx",
    "wy",
    "wz",
    "tau_x",
    "tau_y",
    "tau_z",
    "f_x",
    "f_y",
    "f_z",
    "tilt_nrad",
    "",
];

/// Write the truth CSV header row (column order: docs/design.md, "Truth CSV").
pub fn write_truth_csv_header<W: Write>(w: &mut W) -> std::io::Result<()> {
    let mut cols = vec!["t_s".to_string()];
    for prefix in ["", "s_"] {
        for f in CSV_FIELDS.iter().take(14) {
            cols.push(format!("{prefix}{f}"));
        }
    }
    for prefix in ["", "s_"] {
        for f in ORBIT_FIELDS {
            cols.push(format!("{prefix}{f}"));
        }
    }
    writeln!(w, "{}", cols.join(","))
}

impl TruthRow {
    /// Write this row as CSV (full f64 precision, shortest round-trip form).
    pub fn write_csv<W: Write>(&self, w: &mut W) -> std::io::Result<()> {
        write!(w, "{:e}", self.t_s)?;
        for sc in &self.sc {
            for x in
                sc.q.iter()
                    .chain(&sc.w_rad_s)
                    .chain(&sc.tau_nm)
                    .chain(&sc.f_n)
            {
                write!(w, ",{x:e}")?;
            }
            write!(w, ",{:e}", sc.tilt_nrad)?;
        }
        for sc in &self.sc {
            for x in sc.r_m.iter().chain(&sc.v_m_s) {
                write!(w, ",{x:e}")?;
            }
        }
        writeln!(w)
    }
}
