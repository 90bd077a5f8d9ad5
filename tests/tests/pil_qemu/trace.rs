//! An instruction count that does not come from the firmware's own meter:
//! QEMU's execution trace (`-d exec`, every translated block as it runs,
//! with `-d in_asm` giving each block's instructions when it is
//! translated), switched on over QMP for the control steps to be counted
//! only, so that the configuration's hundreds of millions of instructions
//! are not written out.
//!
//! Chaining is off from the start (`nochain`): a chained block jumps
//! straight into the next without passing the logger, so a trace switched
//! on later would miss the blocks already chained. `in_asm` is on from the
//! start too: a block translated before the trace was on would otherwise
//! have no instruction count.

use sim_host::qemu::QemuLink;
use sim_host::sil::{FswLink, InProcess, SimError};
use std::collections::HashMap;
use std::ffi::OsString;
use std::io::{BufRead, BufReader, Write};
use std::ops::RangeInclusive;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Logged from the start: translations and no chaining.
const LOG_UNTRACED: &str = "in_asm,nochain";
/// The same with every executed block.
const LOG_TRACED: &str = "in_asm,nochain,exec";
/// `CF_COUNT_MASK` of a block's cflags (QEMU's `exec/translation-block.h`):
/// when not zero, the block was translated with at most that many
/// instructions (after an I/O access or an expired instruction budget).
const CF_COUNT_MASK: u32 = 0x1ff;

/// A directory of its own under the temp directory, removed when dropped
/// (also when the test fails).
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> std::io::Result<Self> {
        let dir = std::env::temp_dir().join(format!("comcal-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// QEMU's arguments for a trace written to `log` and a QMP socket at `qmp`.
pub fn qemu_args(log: &Path, qmp: &Path) -> Vec<OsString> {
    let mut qmp_arg = OsString::from("unix:");
    qmp_arg.push(qmp);
    qmp_arg.push(",server=on,wait=off");
    vec![
        "-d".into(),
        LOG_UNTRACED.into(),
        "-D".into(),
        log.into(),
        "-qmp".into(),
        qmp_arg,
    ]
}

/// QEMU's machine protocol, only to pass monitor (HMP) commands.
#[derive(Debug)]
pub struct Qmp {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
}

impl Qmp {
    pub fn connect(path: &Path) -> Result<Self, String> {
        let started = Instant::now();
        let stream = loop {
            match UnixStream::connect(path) {
                Ok(s) => break s,
                Err(e) if started.elapsed() > Duration::from_secs(10) => {
                    return Err(format!("QMP socket {}: {e}", path.display()))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .map_err(|e| e.to_string())?;
        let writer = stream.try_clone().map_err(|e| e.to_string())?;
        let mut qmp = Self {
            reader: BufReader::new(stream),
            writer,
        };
        let greeting = qmp.line()?;
        if !greeting.contains("QMP") {
            return Err(format!("not a QMP greeting: {greeting}"));
        }
        qmp.execute(&serde_json::json!({ "execute": "qmp_capabilities" }))?;
        Ok(qmp)
    }

    fn line(&mut self) -> Result<String, String> {
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) => Err("QMP connection closed".into()),
            Ok(_) => Ok(line),
            Err(e) => Err(format!("QMP: {e}")),
        }
    }

    fn execute(&mut self, command: &serde_json::Value) -> Result<serde_json::Value, String> {
        writeln!(self.writer, "{command}").map_err(|e| format!("QMP: {e}"))?;
        loop {
            let line = self.line()?;
            let v: serde_json::Value =
                serde_json::from_str(&line).map_err(|e| format!("QMP reply {line:?}: {e}"))?;
            if let Some(r) = v.get("return") {
                return Ok(r.clone());
            }
            if let Some(e) = v.get("error") {
                return Err(format!("QMP {command}: {e}"));
            }
            // An asynchronous event: not the reply.
        }
    }

    /// A monitor command; its output is its error (`log` prints nothing
    /// when it succeeds).
    fn hmp(&mut self, command_line: &str) -> Result<(), String> {
        let out = self.execute(&serde_json::json!({
            "execute": "human-monitor-command",
            "arguments": { "command-line": command_line }
        }))?;
        match out.as_str().map(str::trim) {
            Some("") => Ok(()),
            _ => Err(format!("`{command_line}`: {out}")),
        }
    }

    fn trace(&mut self, on: bool) -> Result<(), String> {
        self.hmp(&format!(
            "log {}",
            if on { LOG_TRACED } else { LOG_UNTRACED }
        ))
    }
}

/// The primary's firmware under QEMU with the trace switched on around the
/// sensor frames in `traced` (1 is the first), or the secondary in process.
#[derive(Debug)]
pub enum TracedLink {
    Primary {
        link: Box<QemuLink>,
        qmp: Qmp,
        sensor_frames: u64,
        traced: RangeInclusive<u64>,
    },
    Secondary(InProcess),
}

impl FswLink for TracedLink {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let Self::Primary {
            link,
            qmp,
            sensor_frames,
            traced,
        } = self
        else {
            let Self::Secondary(l) = self else {
                return Err(SimError::Link("no link".into()));
            };
            return l.exchange(request, reply);
        };
        let sensors = request
            .split(|&b| b == 0)
            .filter(|f| matches!(protocol::decode(f), Ok(protocol::Frame::Sensor(_))))
            .count() as u64;
        // On before the frame is sent, off once its replies are in: the
        // firmware works on a frame only between the two.
        let on = sensors == 1 && traced.contains(&(*sensor_frames + 1));
        if on {
            qmp.trace(true).map_err(|e| SimError::Link(e.into()))?;
        }
        let r = link.exchange(request, reply);
        *sensor_frames += sensors;
        if on {
            qmp.trace(false).map_err(|e| SimError::Link(e.into()))?;
        }
        r
    }
}

/// Instructions of each translated block, by its first instruction's
/// address (more than one when a block was translated again shorter).
#[derive(Debug, Default)]
struct Blocks(HashMap<u32, Vec<u32>>);

impl Blocks {
    fn add(&mut self, pc: u32, instructions: u32) {
        let v = self.0.entry(pc).or_default();
        if !v.contains(&instructions) {
            v.push(instructions);
        }
    }

    /// The instructions of the block executed at `pc` with `cflags`.
    fn executed(&self, pc: u32, cflags: u32) -> Option<u32> {
        let counts = self.0.get(&pc)?;
        let limit = cflags & CF_COUNT_MASK;
        counts
            .iter()
            .copied()
            .filter(|&n| limit == 0 || n <= limit)
            .max()
    }
}

/// An exec line's pc and cflags: `Trace 0: 0x7f.. [cs_base/pc/flags/cflags] symbol`.
fn exec_line(line: &str) -> Option<(u32, u32, &str)> {
    let open = line.find('[')?;
    let close = open + line.get(open..)?.find(']')?;
    let mut fields = line.get(open + 1..close)?.split('/');
    let pc = u32::from_str_radix(fields.nth(1)?, 16).ok()?;
    let cflags = u32::from_str_radix(fields.nth(1)?, 16).ok()?;
    Some((pc, cflags, line.get(close + 1..)?.trim()))
}

/// An in_asm instruction line's address: `0x00012c06:  f244 2040  movw ...`.
fn instruction_address(line: &str) -> Option<u32> {
    let hex = line.strip_prefix("0x")?.split(':').next()?;
    u32::from_str_radix(hex, 16).ok()
}

/// The instructions executed between each pair of calls of the function
/// whose symbol contains `marker` (the meter's `now`, which reads the
/// SysTick at the start and at the end of a control step), in order.
pub fn instructions_between_calls(trace: &Path, marker: &str) -> Result<Vec<u64>, String> {
    let file = std::fs::File::open(trace).map_err(|e| format!("{}: {e}", trace.display()))?;
    let mut blocks = Blocks::default();
    // The block being read from in_asm: its first address and its length.
    let mut block: Option<(Option<u32>, u32)> = None;
    // Inside a measured interval: after its first call, before its second.
    let mut inside = false;
    let mut in_call = false;
    let mut between = 0u64;
    let mut counts = Vec::new();
    for line in BufReader::new(file).lines() {
        let line = line.map_err(|e| format!("{}: {e}", trace.display()))?;
        if line.starts_with("IN:") {
            block = Some((None, 0));
            continue;
        }
        if let Some((first, n)) = block.as_mut() {
            if let Some(pc) = instruction_address(&line) {
                first.get_or_insert(pc);
                *n += 1;
                continue;
            }
            if let (Some(pc), n) = (*first, *n) {
                blocks.add(pc, n);
            }
            block = None;
        }
        if !line.starts_with("Trace ") {
            continue;
        }
        let (pc, cflags, symbol) =
            exec_line(&line).ok_or_else(|| format!("unreadable exec line: {line}"))?;
        if symbol.contains(marker) {
            if !in_call {
                if inside {
                    counts.push(between);
                }
                inside = !inside;
                between = 0;
            }
            in_call = true;
            continue;
        }
        in_call = false;
        if inside {
            let n = blocks.executed(pc, cflags).ok_or_else(|| {
                format!("no translation logged for the block at {pc:#x} (cflags {cflags:#x})")
            })?;
            between += u64::from(n);
        }
    }
    if inside {
        return Err(format!(
            "the trace ends inside a measured interval (after {} whole ones)",
            counts.len()
        ));
    }
    Ok(counts)
}

#[test]
fn an_exec_line_gives_its_pc_cflags_and_symbol() {
    let l = "Trace 0: 0x7f622c000100 [00800408/00000400/00000110/ff020200] Reset";
    assert_eq!(exec_line(l), Some((0x400, 0xff02_0200, "Reset")));
    assert_eq!(
        instruction_address("0x0000040e:  c004       stm      r0!, {r2}"),
        Some(0x40e)
    );
    assert_eq!(instruction_address("IN: Reset"), None);
}

#[test]
fn the_instructions_between_two_calls_are_counted_from_the_translations() {
    let scratch = Scratch::new("trace-unit");
    assert!(scratch.is_ok(), "{:?}", scratch.as_ref().err());
    let Ok(scratch) = scratch else { return };
    let log = scratch.path().join("trace.log");
    // A 3-instruction block run twice between the calls, then once
    // again translated short (an I/O access ended it after 2), and a block
    // outside the calls that must not count.
    let text = "IN: work\n0x00000100:  4281  cmp r1, r0\n0x00000102:  4281  cmp r1, r0\n\
        0x00000104:  d001  beq #0x10a\n\nIN: now\n0x00000200:  b580  push {r7, lr}\n\n\
        Trace 0: 0x1 [0/00000100/0/ff020200] work\n\
        Trace 0: 0x2 [0/00000200/0/ff020200] now\n\
        Trace 0: 0x1 [0/00000100/0/ff020200] work\n\
        Trace 0: 0x1 [0/00000100/0/ff020200] work\n\
        IN: work\n0x00000100:  4281  cmp r1, r0\n0x00000102:  4281  cmp r1, r0\n\n\
        Trace 0: 0x3 [0/00000100/0/ff028202] work\n\
        Trace 0: 0x2 [0/00000200/0/ff020200] now\n\
        Trace 0: 0x2 [0/00000200/0/ff020200] now\n\
        Trace 0: 0x1 [0/00000100/0/ff020200] work\n";
    assert!(std::fs::write(&log, text).is_ok());
    assert_eq!(instructions_between_calls(&log, "now"), Ok(vec![3 + 3 + 2]));
    let unfinished = format!("{text}Trace 0: 0x2 [0/00000200/0/ff020200] now\n");
    assert!(std::fs::write(&log, unfinished).is_ok());
    assert!(instructions_between_calls(&log, "now").is_err());
}
