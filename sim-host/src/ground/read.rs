//! The telemetry CSV reader (docs/telemetry-format.md): every value it
//! refuses is named by its line, its column and the column's unit, and
//! time that does not move forward on the control-step grid is refused.

use super::format::{
    columns, fixed_columns, flown_of, mode_of, Cell, Column, MAGIC, SCENARIO_PREFIX, TRUTH_PREFIX,
};
use crate::scenario::Scenario;
use protocol::{CommandFrame, SensorFrame};
use std::path::{Path, PathBuf};

/// One row: what reached a flight software, and what it answered.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// 0 primary, 1 secondary, 2 tertiary.
    pub craft: usize,
    /// The sensor frame it took.
    pub sensor: SensorFrame,
    /// The command that answered it (none: no command came).
    pub command: Option<CommandFrame>,
    /// Its line in the file (from 1).
    pub line: usize,
}

/// A telemetry CSV as read.
#[derive(Debug, Clone)]
pub struct Telemetry {
    /// The scenario it ran with (the header's TOML).
    pub scenario: Scenario,
    /// The true COM offset, um, when the file carries it.
    pub truth_um: Option<[f64; 3]>,
    /// Every row, in the file's order.
    pub rows: Vec<Row>,
}

/// Why a telemetry CSV was refused.
#[derive(Debug)]
pub enum TelemetryError {
    /// It cannot be read.
    Io(PathBuf, std::io::Error),
    /// What is wrong, and where (line from 1).
    Bad {
        /// The file.
        path: PathBuf,
        /// Its line.
        line: usize,
        /// What, naming the column and its unit.
        what: String,
    },
}

impl std::fmt::Display for TelemetryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "{}: cannot read: {e}", p.display()),
            Self::Bad { path, line, what } => write!(f, "{} line {line}: {what}", path.display()),
        }
    }
}

impl std::error::Error for TelemetryError {}

/// Read and check a telemetry CSV.
pub fn read_telemetry(path: &Path) -> Result<Telemetry, TelemetryError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| TelemetryError::Io(path.to_path_buf(), e))?;
    let bad = |line: usize, what: String| TelemetryError::Bad {
        path: path.to_path_buf(),
        line,
        what,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    if lines.next().map(|(_, l)| l.trim_end()) != Some(MAGIC) {
        return Err(bad(
            1,
            format!("not a comcal telemetry CSV (its first line must be `{MAGIC}`)"),
        ));
    }
    let mut toml = String::new();
    let mut truth_um = None;
    let mut header = None;
    for (n, l) in lines.by_ref() {
        if let Some(t) = l.strip_prefix(SCENARIO_PREFIX) {
            toml.push_str(t);
            toml.push('\n');
        } else if let Some(t) = l.strip_prefix(TRUTH_PREFIX) {
            truth_um = Some(truth_line(t).ok_or_else(|| {
                bad(
                    n,
                    "truth_com_offset_um: want three finite numbers, um, `x,y,z`".into(),
                )
            })?);
        } else if !l.starts_with('#') {
            header = Some((n, l));
            break;
        }
    }
    if toml.is_empty() {
        return Err(bad(
            1,
            format!("no scenario in the header (its TOML, each line after `{SCENARIO_PREFIX}`)"),
        ));
    }
    let scenario =
        Scenario::from_toml(&toml).map_err(|e| bad(2, format!("the header's scenario: {e}")))?;
    scenario
        .validate()
        .map_err(|e| bad(2, format!("the header's scenario: {e}")))?;
    let Some((hline, htext)) = header else {
        return Err(bad(
            text.lines().count(),
            "no column header and no rows".into(),
        ));
    };
    let cols = check_header(&scenario, htext).map_err(|w| bad(hline, w))?;
    let mut rows = Vec::new();
    for (n, l) in lines {
        if l.trim().is_empty() || l.starts_with('#') {
            continue;
        }
        rows.push(parse_row(&cols, l, n).map_err(|w| bad(n, w))?);
    }
    check_time(&scenario, &rows).map_err(|(n, w)| bad(n, w))?;
    if !rows.iter().any(|r| r.craft == 0) {
        return Err(bad(
            hline,
            "no row of the primary: nothing to estimate".into(),
        ));
    }
    Ok(Telemetry {
        scenario,
        truth_um,
        rows,
    })
}

fn truth_line(t: &str) -> Option<[f64; 3]> {
    let v: Vec<f64> = t.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    match v[..] {
        [x, y, z] if v.iter().all(|a| a.is_finite()) => Some([x, y, z]),
        _ => None,
    }
}

/// The columns the header must name, in order, for the scenario's layout:
/// a column missing, out of place or in another unit is named.
fn check_header(s: &Scenario, header: &str) -> Result<Vec<Column>, String> {
    let thrusters = (0..s.truth.constellation.craft_count())
        .filter_map(|i| s.truth.spacecraft(i).map(|c| c.thrusters.len()))
        .max()
        .unwrap_or(0);
    let want = columns(thrusters);
    let got: Vec<&str> = header.split(',').map(str::trim).collect();
    for (i, c) in want.iter().enumerate() {
        let name = c.name();
        let unit = c.unit_text();
        match got.get(i) {
            Some(g) if *g == name => {}
            Some(g) if !c.unit.is_empty() && g.starts_with(&format!("{}_", c.stem)) => {
                return Err(format!(
                    "column {} is `{g}`: wrong unit, the format has `{name}` ({unit})",
                    i + 1
                ))
            }
            Some(g) => {
                return Err(format!(
                    "column {} is `{g}`: missing column `{name}` ({unit}) there",
                    i + 1
                ))
            }
            None => {
                return Err(format!(
                    "missing column {} `{name}` ({unit}): the header has {} columns, the scenario's {thrusters} thrusters need {}",
                    i + 1,
                    got.len(),
                    want.len()
                ))
            }
        }
    }
    if got.len() > want.len() {
        return Err(format!(
            "{} columns, the format has {} for the scenario's {thrusters} thrusters (first extra: `{}`)",
            got.len(),
            want.len(),
            got.get(want.len()).unwrap_or(&"")
        ));
    }
    debug_assert!(want.len() >= fixed_columns());
    Ok(want)
}

/// The cells of one row, taken in column order; each refusal names the
/// column (number and name) and its unit.
struct Cells<'a> {
    cols: &'a [Column],
    cells: Vec<&'a str>,
    next: usize,
}

/// A cell's value.
enum Value<'a> {
    Text(&'a str),
    Number(f64),
    Empty,
}

impl<'a> Cells<'a> {
    fn where_(&self, i: usize) -> String {
        let c = self.cols.get(i);
        format!(
            "column {} `{}` ({})",
            i + 1,
            c.map(Column::name).unwrap_or_default(),
            c.map_or("", Column::unit_text)
        )
    }

    fn take(&mut self) -> Result<Value<'a>, String> {
        let i = self.next;
        self.next += 1;
        let (Some(col), Some(text)) = (self.cols.get(i), self.cells.get(i).copied()) else {
            return Err(format!("{}: missing", self.where_(i)));
        };
        let text = text.trim();
        let optional = matches!(
            col.cell,
            Cell::OptionalFloat | Cell::OptionalInteger | Cell::Mode
        );
        if text.is_empty() {
            return if optional {
                Ok(Value::Empty)
            } else {
                Err(format!("{}: empty", self.where_(i)))
            };
        }
        match col.cell {
            Cell::Craft | Cell::Flown | Cell::Mode => Ok(Value::Text(text)),
            Cell::Integer | Cell::OptionalInteger => text
                .parse::<u64>()
                .map(|v| Value::Number(v as f64))
                .map_err(|_| format!("{}: `{text}` is not an unsigned integer", self.where_(i))),
            Cell::Float | Cell::OptionalFloat => match text.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Value::Number(v)),
                Ok(_) => Err(format!("{}: `{text}` is not finite", self.where_(i))),
                Err(_) => Err(format!("{}: `{text}` is not a number", self.where_(i))),
            },
        }
    }

    fn float(&mut self) -> Result<f64, String> {
        match self.take()? {
            Value::Number(v) => Ok(v),
            _ => Err(format!("{}: empty", self.where_(self.next - 1))),
        }
    }

    fn text(&mut self) -> Result<&'a str, String> {
        match self.take()? {
            Value::Text(t) => Ok(t),
            _ => Ok(""),
        }
    }

    fn integer<N: TryFrom<u64>>(&mut self) -> Result<N, String> {
        let text = self.cells.get(self.next).copied().unwrap_or("").trim();
        self.take()?;
        text.parse::<u64>()
            .ok()
            .and_then(|v| N::try_from(v).ok())
            .ok_or_else(|| format!("{}: `{text}` is out of range", self.where_(self.next - 1)))
    }

    fn optional(&mut self) -> Result<Option<f64>, String> {
        match self.take()? {
            Value::Number(v) => Ok(Some(v)),
            _ => Ok(None),
        }
    }

    fn vec3(&mut self) -> Result<[f64; 3], String> {
        Ok([self.float()?, self.float()?, self.float()?])
    }

    fn vec2(&mut self) -> Result<[f64; 2], String> {
        Ok([self.float()?, self.float()?])
    }
}

fn parse_row(cols: &[Column], line: &str, n: usize) -> Result<Row, String> {
    let cells: Vec<&str> = line.split(',').collect();
    if cells.len() != cols.len() {
        return Err(format!(
            "{} cells, the header has {} columns",
            cells.len(),
            cols.len()
        ));
    }
    let mut c = Cells {
        cols,
        cells,
        next: 0,
    };
    let craft = match c.text()? {
        "primary" => 0,
        "secondary" => 1,
        "tertiary" => 2,
        other => {
            return Err(format!(
                "{}: `{other}` is not primary, secondary or tertiary",
                c.where_(0)
            ))
        }
    };
    let seq = c.integer::<u32>()?;
    let t_ns = c.integer::<u64>()?;
    let mut sensor = SensorFrame {
        seq,
        t_ns,
        gyro_rad_s: c.vec3()?,
        ang_accel_rad_s2: c.vec3()?,
        accel_m_s2: c.vec3()?,
        tilt_rad: c.vec2()?,
        tilt2_rad: c.vec2()?,
        star_q_bn: [c.float()?, c.float()?, c.float()?, c.float()?],
        valid: 0,
        flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
    };
    sensor.valid = c.integer::<u8>()?;
    for f in sensor.flown.iter_mut() {
        let text = c.text()?;
        *f = flown_of(text).ok_or_else(|| {
            format!(
                "{}: `{text}` is not command, next or nothing",
                c.where_(c.next - 1)
            )
        })?;
    }
    let command = parse_command(&mut c, &sensor)?;
    Ok(Row {
        craft,
        sensor,
        command,
        line: n,
    })
}

/// The command cells: all empty (no command came), or a mode, its flags
/// and scale, and the thrusts of the layout's first thrusters.
fn parse_command(c: &mut Cells<'_>, s: &SensorFrame) -> Result<Option<CommandFrame>, String> {
    let mode_text = c.text()?;
    let mode_col = c.next - 1;
    let flags = c.optional()?;
    let scale = c.optional()?;
    let thrusters = (c.cols.len() - fixed_columns()) / 4;
    let mut lists = [(); 4].map(|_| heapless::Vec::<f64, { protocol::MAX_THRUSTERS }>::new());
    for list in lists.iter_mut() {
        let mut ended = false;
        for _ in 0..thrusters {
            match c.optional()? {
                Some(v) if ended => {
                    return Err(format!(
                        "{}: {v:e} after an empty thrust (a command's thrusts are the first of the layout)",
                        c.where_(c.next - 1)
                    ))
                }
                Some(v) => {
                    list.push(v)
                        .map_err(|_| format!("{}: more thrusters than a frame carries", c.where_(c.next - 1)))?;
                }
                None => ended = true,
            }
        }
    }
    let [thrust_n, next_thrust_n, brake, hold] = lists;
    // Written from single precision ([`protocol::CommandFrame`]): the
    // nearest f32 is the one written.
    let single = |l: &heapless::Vec<f64, { protocol::MAX_THRUSTERS }>| {
        l.iter()
            .map(|v| *v as f32)
            .collect::<heapless::Vec<f32, { protocol::MAX_THRUSTERS }>>()
    };
    let (brake_thrust_n, hold_thrust_n) = (single(&brake), single(&hold));
    if mode_text.is_empty() {
        if flags.is_some()
            || scale.is_some()
            || [&thrust_n, &next_thrust_n, &brake, &hold]
                .iter()
                .any(|l| !l.is_empty())
        {
            return Err(format!(
                "{}: empty, but the row has command values (a row without a command leaves every command cell empty)",
                c.where_(mode_col)
            ));
        }
        return Ok(None);
    }
    let mode = mode_of(mode_text).ok_or_else(|| {
        format!(
            "{}: `{mode_text}` is not idle, hold, calibrate or excitation-stopped",
            c.where_(mode_col)
        )
    })?;
    let (Some(flags), Some(excitation_scale)) = (flags, scale) else {
        return Err(format!(
            "{}: a command needs its command_flags and excitation_scale",
            c.where_(mode_col)
        ));
    };
    let flags = u8::try_from(flags as u64).map_err(|_| {
        format!(
            "{}: {flags} is out of range (0..=255)",
            c.where_(mode_col + 1)
        )
    })?;
    Ok(Some(CommandFrame {
        seq: s.seq,
        t_ns: s.t_ns,
        mode,
        thrust_n,
        next_thrust_n,
        brake_thrust_n,
        hold_thrust_n,
        excitation_scale,
        flags,
    }))
}

/// Per spacecraft, time moves forward on the control-step grid: a
/// backward step or a repeat is refused; a gap of whole steps is frames
/// that never reached the flight software, which it handles as in flight.
fn check_time(s: &Scenario, rows: &[Row]) -> Result<(), (usize, String)> {
    let dt_ns = (s.truth.dt_s * protocol::units::NS_PER_S).round() as u64;
    let mut last: [Option<&Row>; 3] = [None; 3];
    for r in rows {
        let t = r.sensor.t_ns;
        if dt_ns > 0 && t % dt_ns != 0 {
            return Err((
                r.line,
                format!(
                    "column 3 `t_ns` (ns): {t} is not on the control-step grid (a whole number of dt_s = {} s)",
                    s.truth.dt_s
                ),
            ));
        }
        let Some(slot) = last.get_mut(r.craft) else {
            continue;
        };
        if let Some(prev) = slot {
            if t <= prev.sensor.t_ns {
                let how = if t == prev.sensor.t_ns {
                    "repeats"
                } else {
                    "goes backwards"
                };
                return Err((
                    r.line,
                    format!(
                        "column 3 `t_ns` (ns): time {how}: {t} after {} at line {} ({})",
                        prev.sensor.t_ns,
                        prev.line,
                        crate::truth::craft_name(r.craft)
                    ),
                ));
            }
            if r.sensor.seq <= prev.sensor.seq {
                return Err((
                    r.line,
                    format!(
                        "column 2 `seq`: {} after {} at line {}: sequence numbers must increase",
                        r.sensor.seq, prev.sensor.seq, prev.line
                    ),
                ));
            }
        }
        *slot = Some(r);
    }
    Ok(())
}
