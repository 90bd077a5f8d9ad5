//! The telemetry CSV writer (`comcal run --export-telemetry`): fed with
//! what reached each flight software and what it answered, the same bytes
//! the telemetry log records for the primary.

use super::format::{columns, flown_name, mode_name, MAGIC, SCENARIO_PREFIX, TRUTH_PREFIX};
use crate::output::{AtomicFile, OutputError};
use crate::scenario::Scenario;
use crate::truth::craft_name;
use protocol::units::UM_PER_M;
use protocol::{CommandFrame, Frame, SensorFrame, StreamDecoder};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The telemetry CSV of a run, written as it goes and committed whole.
pub struct Export {
    file: AtomicFile,
    path: PathBuf,
    /// Per spacecraft, a decoder of each direction: the uplink's keeps the
    /// state its flight software's own decoder keeps (a frame may arrive
    /// in pieces over a bad link).
    dec_up: Vec<StreamDecoder>,
    dec_down: Vec<StreamDecoder>,
    thrusters: usize,
    /// Each spacecraft's last sensor frame taken, by number.
    last_seq: Vec<Option<u32>>,
}

impl std::fmt::Debug for Export {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Export").field("path", &self.path).finish()
    }
}

impl Export {
    /// Create the file at `path` and write its header: the magic line,
    /// the truth offset, the scenario as TOML, the column names.
    pub fn create(path: &Path, s: &Scenario) -> Result<Self, OutputError> {
        let mut file = AtomicFile::create(path)?;
        let craft = s.truth.constellation.craft_count();
        let thrusters = (0..craft)
            .filter_map(|i| s.truth.spacecraft(i).map(|c| c.thrusters.len()))
            .max()
            .unwrap_or(0);
        let toml = s.to_toml().map_err(|e| {
            OutputError::write(
                path,
                std::io::Error::other(format!("scenario as TOML: {e}")),
            )
        })?;
        let mut head = format!("{MAGIC}\n");
        let d_um = s.truth.primary.com_offset_m.map(|x| x * UM_PER_M);
        head.push_str(&format!(
            "{TRUTH_PREFIX}{:e},{:e},{:e}\n",
            d_um[0], d_um[1], d_um[2]
        ));
        for line in toml.lines() {
            head.push_str(SCENARIO_PREFIX);
            head.push_str(line);
            head.push('\n');
        }
        let names: Vec<String> = columns(thrusters).iter().map(|c| c.name()).collect();
        head.push_str(&names.join(","));
        head.push('\n');
        file.write_all(head.as_bytes())
            .map_err(|e| OutputError::write(path, e))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            dec_up: (0..craft).map(|_| StreamDecoder::new()).collect(),
            dec_down: (0..craft).map(|_| StreamDecoder::new()).collect(),
            thrusters,
            last_seq: vec![None; craft],
        })
    }

    /// One exchange of spacecraft `craft`: the bytes that reached its
    /// flight software (`up`) and what it answered (`down`). Each sensor
    /// frame among them that it took (numbered above the last one it took:
    /// a duplicate or an overtaken frame it refuses) is written as a row,
    /// with the command that answered it (or none).
    pub fn exchange(&mut self, craft: usize, up: &[u8], down: &[u8]) -> Result<(), OutputError> {
        let (Some(dec_up), Some(dec_down)) =
            (self.dec_up.get_mut(craft), self.dec_down.get_mut(craft))
        else {
            return Ok(());
        };
        let mut sensors = Vec::new();
        dec_up.push_each(up, |f| {
            if let Ok(Frame::Sensor(s)) = f {
                sensors.push(*s);
            }
        });
        if sensors.is_empty() {
            return Ok(());
        }
        let mut commands = Vec::new();
        dec_down.push_each(down, |f| {
            if let Ok(Frame::Command(c)) = f {
                commands.push(c.clone());
            }
        });
        for s in sensors {
            let Some(last) = self.last_seq.get_mut(craft) else {
                continue;
            };
            if last.is_some_and(|q| s.seq <= q) {
                continue;
            }
            *last = Some(s.seq);
            let command = commands.iter().find(|c| c.seq == s.seq);
            let row = row_text(craft, &s, command, self.thrusters);
            self.file
                .write_all(row.as_bytes())
                .map_err(|e| OutputError::write(&self.path, e))?;
        }
        Ok(())
    }

    /// Put the file at its path.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        self.file.commit()
    }
}

/// One row: the sensor frame's fields, then the command's (empty cells
/// when none came), in the order of [`columns`].
fn row_text(craft: usize, s: &SensorFrame, c: Option<&CommandFrame>, thrusters: usize) -> String {
    let mut cells: Vec<String> = vec![
        craft_name(craft).to_string(),
        s.seq.to_string(),
        s.t_ns.to_string(),
    ];
    let floats = s
        .gyro_rad_s
        .iter()
        .chain(&s.ang_accel_rad_s2)
        .chain(&s.accel_m_s2)
        .chain(&s.tilt_rad)
        .chain(&s.tilt2_rad)
        .chain(&s.star_q_bn);
    cells.extend(floats.map(|x| format!("{x:e}")));
    cells.push(s.valid.to_string());
    cells.extend(s.flown.iter().map(|f| flown_name(*f).to_string()));
    match c {
        Some(c) => {
            cells.push(mode_name(c.mode).into());
            cells.push(c.flags.to_string());
            cells.push(format!("{:e}", c.excitation_scale));
        }
        None => cells.extend(["", "", ""].map(String::from)),
    }
    for list in [c.map(|c| &c.thrust_n[..]), c.map(|c| &c.next_thrust_n[..])] {
        let list = list.unwrap_or(&[]);
        for k in 0..thrusters {
            cells.push(list.get(k).map_or_else(String::new, |x| format!("{x:e}")));
        }
    }
    // Single precision on the wire, written as such so that they read back
    // bit for bit.
    for list in [
        c.map(|c| &c.brake_thrust_n[..]),
        c.map(|c| &c.hold_thrust_n[..]),
    ] {
        let list = list.unwrap_or(&[]);
        for k in 0..thrusters {
            cells.push(list.get(k).map_or_else(String::new, |x| format!("{x:e}")));
        }
    }
    let mut line = cells.join(",");
    line.push('\n');
    line
}
