//! The truth CSV: one row per control step, both spacecraft (column order:
//! docs/design.md, "Truth CSV").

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
}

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
        writeln!(w)
    }
}
