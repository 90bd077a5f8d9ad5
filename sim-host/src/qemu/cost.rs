//! The cost figures a firmware built with the `cost` feature measures on
//! itself, and the run that has it measure them.

use super::{firmware_float, AnyLink, QemuError, QemuLink, QemuOptions};
use crate::error::SimError;
use crate::link::InProcess;
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions};
use std::path::Path;
use std::time::{Duration, Instant};

/// What a firmware built with the `cost` feature measured on itself under
/// `-icount` (instructions, not cycles: QEMU models no pipeline).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CostFigures {
    /// Control steps (sensor frames answered) measured.
    pub steps: u64,
    /// Instructions per control step (decode, onboard loop, encode), mean.
    pub instructions_mean: u64,
    /// The same, largest.
    pub instructions_max: u64,
    /// The same, smallest.
    pub instructions_min: u64,
    /// Stack high-water mark by painting, bytes.
    pub stack_bytes: u64,
    /// The stack used the whole painted window: `stack_bytes` is a lower bound.
    pub stack_clipped: bool,
}

/// The last report line of a `cost` build's semihosting output.
pub fn parse_cost(console: &str) -> Option<CostFigures> {
    let line = console
        .lines()
        .rev()
        .find(|l| l.starts_with("cost: steps "))?;
    let words: Vec<&str> = line.split_whitespace().collect();
    let after = |key: &str| -> Option<&str> {
        let i = words.iter().position(|w| *w == key)?;
        words.get(i + 1).copied()
    };
    let num = |key: &str| after(key).and_then(|w| w.parse::<u64>().ok());
    let stack = after("high-water")?;
    let clipped = stack.starts_with(">=");
    Some(CostFigures {
        steps: num("steps")?,
        instructions_mean: num("mean")?,
        instructions_max: num("max")?,
        instructions_min: num("min")?,
        stack_bytes: stack.trim_start_matches(">=").parse().ok()?,
        stack_clipped: clipped,
    })
}

/// Run `scenario` with the primary on a `cost` firmware build under
/// `-icount` (the secondary in process) and return what the firmware
/// measured. The firmware reports every 100 control steps, so the figures
/// cover the run up to its last full hundred.
pub fn measure_cost(elf: &Path, scenario: &Scenario) -> Result<CostFigures, SimError> {
    let float = firmware_float(elf)?;
    if float != Some(scenario.onboard.float) {
        return Err(QemuError::Firmware {
            path: elf.to_path_buf(),
            reason: format!(
                "built for {}, the scenario runs {}",
                float.map_or("an unknown float type".to_string(), |f| f.to_string()),
                scenario.onboard.float
            ),
        }
        .into());
    }
    // CI runs this beside the test builds on two cores; on a machine that
    // busy (measured: two Monte Carlo threads beside it) the f64
    // firmware's first answer (its configuration, in software double) took
    // over 10 s. The count does not depend on speed, so only a dead
    // firmware should time out.
    let opts = QemuOptions {
        icount: true,
        reply_timeout: std::time::Duration::from_secs(60),
        ..QemuOptions::default()
    };
    let link = QemuLink::start_with(elf, &opts)?;
    let mut links = [
        AnyLink::Qemu(Box::new(link)),
        AnyLink::InProcess(InProcess::new(scenario.onboard.float)),
    ];
    let run = sil::run_with(scenario, &RunOptions::default(), &mut links)?;
    let steps = run.summary.frames_sent.saturating_sub(1);
    let expected = steps - steps % 100;
    let [AnyLink::Qemu(link), _] = links else {
        return Err(SimError::Link("no QEMU link".into()));
    };
    // The report is written before the reply that closes its step; give the
    // console reader a moment to pass it on.
    let waited = Instant::now();
    loop {
        let text = String::from_utf8_lossy(&link.console()).into_owned();
        match parse_cost(&text) {
            Some(c) if c.steps >= expected => return Ok(c),
            _ if waited.elapsed() > Duration::from_secs(5) => {
                return Err(SimError::Link(
                    format!(
                        "no cost report for {expected} steps from the firmware (is it a `cost` build?); it wrote: {}",
                        text.trim()
                    )
                    .into(),
                ))
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}
