//! The cost figures a firmware built with the `cost` feature measures on
//! itself, and the run that has it measure them.

use super::elf::firmware_float;
use super::error::QemuError;
use super::framing::AnyLink;
use super::options::QemuOptions;
use super::process::QemuLink;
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
    /// The high-water mark while configuring (the frames before the first
    /// control step) and over the control steps alone, bytes (`None` from
    /// a firmware that reports only the overall mark); `stack_bytes` is the
    /// larger.
    pub stack_configuring_bytes: Option<u64>,
    /// See `stack_configuring_bytes`.
    pub stack_stepping_bytes: Option<u64>,
    /// Instructions of the frames before the first control step (the
    /// configuration, and so a restart's recovery); `None` from a firmware
    /// that does not report it.
    pub configure_instructions: Option<u64>,
    /// The control step (from 1) that took `instructions_max`; `None` from
    /// a firmware that does not report it.
    pub max_step: Option<u64>,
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
    let part = |key: &str| after(key).and_then(|w| w.trim_start_matches(">=").parse::<u64>().ok());
    Some(CostFigures {
        steps: num("steps")?,
        instructions_mean: num("mean")?,
        instructions_max: num("max")?,
        instructions_min: num("min")?,
        stack_bytes: stack.trim_start_matches(">=").parse().ok()?,
        stack_clipped: clipped,
        stack_configuring_bytes: part("configuring"),
        stack_stepping_bytes: part("stepping"),
        configure_instructions: num("configure-instructions"),
        max_step: num("max-step"),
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

#[cfg(test)]
mod tests {
    use super::parse_cost;

    #[test]
    fn the_last_report_is_read_with_its_parts_of_the_stack() {
        let console = "cost: calibration 50000 ticks per 1000002 instructions\n\
            cost: steps 100 instructions/step mean 5 max 9 min 1 stack high-water 700 bytes configuring 700 stepping 400\n\
            cost: steps 200 instructions/step mean 6 max 10 min 1 stack high-water 800 bytes configuring 700 stepping >=800 configure-instructions 123456789 max-step 137\n";
        let c = parse_cost(console);
        assert!(c.is_some());
        let Some(c) = c else { return };
        assert_eq!(
            (c.steps, c.instructions_mean, c.instructions_max),
            (200, 6, 10)
        );
        assert_eq!((c.stack_bytes, c.stack_clipped), (800, false));
        assert_eq!(c.stack_configuring_bytes, Some(700));
        assert_eq!(c.stack_stepping_bytes, Some(800));
        assert_eq!(c.configure_instructions, Some(123_456_789));
        assert_eq!(c.max_step, Some(137));
        // An older firmware's report has no step of the maximum.
        let old = parse_cost(
            "cost: steps 100 instructions/step mean 5 max 9 min 1 stack high-water 700 bytes",
        );
        assert_eq!(old.map(|c| c.max_step), Some(None));
    }

    #[test]
    fn a_report_without_the_parts_still_gives_the_overall_mark() {
        let c = parse_cost(
            "cost: steps 100 instructions/step mean 5 max 9 min 1 stack high-water >=262144 bytes\n",
        );
        assert!(c.is_some());
        let Some(c) = c else { return };
        assert_eq!((c.stack_bytes, c.stack_clipped), (262_144, true));
        assert_eq!(
            (c.stack_configuring_bytes, c.stack_stepping_bytes),
            (None, None)
        );
        assert_eq!(c.configure_instructions, None);
    }
}
