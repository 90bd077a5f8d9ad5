//! The telemetry CSV's columns (docs/telemetry-format.md): one row per
//! sensor frame a flight software took, with the command that answered it.
//!
//! Each column is a quantity and its unit, `stem_unit` (`accel_x_m_s2`);
//! a column without unit has the stem alone. Floats are written in Rust's
//! shortest round-trip form (`{:e}`), which parses back to the same bits.

use protocol::{Flown, Mode};

/// First line of every telemetry CSV (the version of this format).
pub const MAGIC: &str = "# comcal-telemetry v1";
/// Prefix of the comment lines that hold the scenario as TOML.
pub const SCENARIO_PREFIX: &str = "# scenario: ";
/// Prefix of the comment line with the true COM offset, um (simulator
/// exports only).
pub const TRUTH_PREFIX: &str = "# truth_com_offset_um: ";

/// How a column's cells are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    /// `primary`, `secondary` or `tertiary`.
    Craft,
    /// An unsigned integer.
    Integer,
    /// A finite float.
    Float,
    /// `command`, `next` or `nothing` ([`Flown`]).
    Flown,
    /// The command's mode, empty when no command answered the frame.
    Mode,
    /// A float, or empty: no command, or no thruster beyond.
    OptionalFloat,
    /// An unsigned integer, or empty: no command.
    OptionalInteger,
}

/// One column: its quantity, its unit token (empty: none) and its cells.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    /// What it is (`accel_x`).
    pub stem: String,
    /// Unit token of the name (`m_s2`); empty when dimensionless.
    pub unit: &'static str,
    /// How its cells are read.
    pub cell: Cell,
}

impl Column {
    fn new(stem: impl Into<String>, unit: &'static str, cell: Cell) -> Self {
        Self {
            stem: stem.into(),
            unit,
            cell,
        }
    }

    /// The header name, `stem_unit`.
    pub fn name(&self) -> String {
        if self.unit.is_empty() {
            self.stem.clone()
        } else {
            format!("{}_{}", self.stem, self.unit)
        }
    }

    /// The unit as a reader writes it (`m/s^2`).
    pub fn unit_text(&self) -> &'static str {
        match self.unit {
            "ns" => "ns",
            "rad_s" => "rad/s",
            "rad_s2" => "rad/s^2",
            "m_s2" => "m/s^2",
            "rad" => "rad",
            "n" => "N",
            _ => match self.cell {
                Cell::Craft => "a spacecraft name",
                Cell::Flown => "command|next|nothing",
                Cell::Mode => "a mode name or empty",
                _ => "dimensionless",
            },
        }
    }
}

/// Every column, in order, for a layout of `thrusters` thrusters.
pub fn columns(thrusters: usize) -> Vec<Column> {
    use Cell::{Craft, Float, Integer, Mode, OptionalFloat};
    let mut c = vec![
        Column::new("craft", "", Craft),
        Column::new("seq", "", Integer),
        Column::new("t", "ns", Integer),
    ];
    for (stem, unit) in [
        ("gyro", "rad_s"),
        ("ang_accel", "rad_s2"),
        ("accel", "m_s2"),
    ] {
        for axis in ["x", "y", "z"] {
            c.push(Column::new(format!("{stem}_{axis}"), unit, Float));
        }
    }
    for stem in ["tilt", "tilt2"] {
        for axis in ["y", "z"] {
            c.push(Column::new(format!("{stem}_{axis}"), "rad", Float));
        }
    }
    for k in 1..=4 {
        c.push(Column::new(format!("star_q{k}"), "", Float));
    }
    c.push(Column::new("valid", "", Integer));
    for k in 0..protocol::FLOWN_HISTORY {
        c.push(Column::new(format!("flown_{k}"), "", Cell::Flown));
    }
    c.push(Column::new("mode", "", Mode));
    c.push(Column::new("command_flags", "", Cell::OptionalInteger));
    c.push(Column::new("excitation_scale", "", OptionalFloat));
    for stem in ["thrust", "next_thrust", "brake_thrust", "hold_thrust"] {
        for k in 0..thrusters {
            c.push(Column::new(format!("{stem}_{k}"), "n", OptionalFloat));
        }
    }
    c
}

/// The columns before the thrusts (their count does not depend on the
/// layout).
pub fn fixed_columns() -> usize {
    columns(0).len()
}

/// A [`Flown`]'s cell.
pub fn flown_name(f: Flown) -> &'static str {
    match f {
        Flown::Command => "command",
        Flown::Next => "next",
        Flown::Nothing => "nothing",
        Flown::Brake => "brake",
        Flown::Hold => "hold",
    }
}

/// The [`Flown`] of a cell.
pub fn flown_of(text: &str) -> Option<Flown> {
    [
        Flown::Command,
        Flown::Next,
        Flown::Nothing,
        Flown::Brake,
        Flown::Hold,
    ]
    .into_iter()
    .find(|f| flown_name(*f) == text)
}

/// A [`Mode`]'s cell.
pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Idle => "idle",
        Mode::Hold => "hold",
        Mode::Calibrate => "calibrate",
        Mode::ExcitationStopped => "excitation-stopped",
    }
}

/// The [`Mode`] of a cell.
pub fn mode_of(text: &str) -> Option<Mode> {
    [
        Mode::Idle,
        Mode::Hold,
        Mode::Calibrate,
        Mode::ExcitationStopped,
    ]
    .into_iter()
    .find(|m| mode_name(*m) == text)
}
