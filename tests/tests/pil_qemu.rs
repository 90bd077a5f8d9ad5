//! Processor-in-the-loop against software-in-the-loop: the paper scenario
//! run once with the flight software in process and once with the primary's
//! flight software as firmware on an emulated Cortex-M4F (QEMU
//! `mps2-an386`), over its UART. Same scenario, seed and float type, so the
//! two telemetry logs (every frame of the primary's link, both ways, and the
//! truth footer) must be byte-identical: the host takes its math from libm
//! as the target does, so any difference is a real divergence between the
//! host build and the target build of the flight software.
//!
//! Needs `qemu-system-arm` and a firmware ELF built beforehand (`.ci/pil`
//! does both): `COMCAL_FIRMWARE_ELF` for the f32 build, optionally
//! `COMCAL_FIRMWARE_ELF_F64` for the f64 build. Without them the tests are
//! compiled as ignored (`build.rs`), so `cargo test` reports them as not
//! run; with them, or with `CI` set, they run and fail if QEMU or the ELF
//! is missing.

use sim_host::qemu::{self, AnyLink, QemuLink};
use sim_host::scenario::{self, FswFloat, Scenario};
use sim_host::sil::{self, InProcess, RunOptions, RunSummary};
use std::path::{Path, PathBuf};

#[path = "pil_qemu/trace.rs"]
mod trace;

/// Simulated time of the comparison, s (200 control steps, 20 estimates);
/// `COMCAL_PIL_DURATION_S` asks for a longer one (e.g. the full 3600 s).
const DURATION_S: f64 = 20.0;

fn duration_s() -> f64 {
    std::env::var("COMCAL_PIL_DURATION_S")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|d| d.is_finite() && *d > 0.0)
        .unwrap_or(DURATION_S)
}

/// The firmware ELF named by `var`. The tests that ask for it run only
/// where it was given (or under CI), so a missing QEMU or ELF fails them.
fn firmware(var: &str) -> Option<PathBuf> {
    require_qemu();
    let elf = std::env::var_os(var).map(PathBuf::from);
    assert!(
        elf.as_ref().is_some_and(|e| e.is_file()),
        "{var}={elf:?} is not a file: build the firmware first and point {var} at the ELF (see .ci/pil)"
    );
    elf
}

fn require_qemu() {
    assert!(
        qemu::qemu_available(Path::new(qemu::QEMU_PROGRAM)),
        "{} not found on PATH: install it (apt-get install -y qemu-system-arm, see .ci/pil)",
        qemu::QEMU_PROGRAM
    );
}

fn short_paper(float: FswFloat) -> Scenario {
    let mut s = scenario::paper();
    s.duration_s = duration_s();
    s.onboard.float = float;
    s
}

fn log_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("comcal-pil-{}-{tag}.log", std::process::id()))
}

/// The index of the first differing byte, if any.
fn first_difference(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or((a.len() != b.len()).then(|| a.len().min(b.len())))
}

fn run_logged(
    s: &Scenario,
    log: &Path,
    links: &mut [AnyLink; 2],
) -> Result<RunSummary, sil::SimError> {
    let opts = RunOptions {
        log: Some(log.to_path_buf()),
        ..RunOptions::default()
    };
    sil::run_with(s, &opts, links).map(|r| r.summary)
}

fn in_process_and_qemu_logs_identical(elf: &Path, float: FswFloat) {
    logs_identical(elf, float, &short_paper(float));
}

/// The in-process and the QEMU flight software give the same log for `s`.
fn logs_identical(elf: &Path, float: FswFloat, s: &Scenario) {
    // QemuError keeps its I/O source, so it is not PartialEq: match instead.
    let found = qemu::firmware_float(elf);
    assert!(
        matches!(found, Ok(Some(f)) if f == float),
        "{} is not an {float} firmware build: {found:?}",
        elf.display()
    );
    let sil_log = log_path(&format!("{float}-{}-sil", s.name));
    let pil_log = log_path(&format!("{float}-{}-pil", s.name));

    let mut in_process = [
        AnyLink::InProcess(InProcess::new(float)),
        AnyLink::InProcess(InProcess::new(float)),
    ];
    let sil = run_logged(s, &sil_log, &mut in_process);
    assert!(
        sil.is_ok(),
        "in-process run failed: {:?}",
        sil.as_ref().err()
    );

    let qemu = QemuLink::start(elf);
    assert!(
        qemu.is_ok(),
        "QEMU did not start: {:?}",
        qemu.as_ref().err()
    );
    let Ok(qemu) = qemu else { return };
    let mut mixed = [
        AnyLink::Qemu(Box::new(qemu)),
        AnyLink::InProcess(InProcess::new(float)),
    ];
    let pil = run_logged(s, &pil_log, &mut mixed);
    // Stops QEMU before the assertions, whatever they find.
    drop(mixed);
    assert!(pil.is_ok(), "QEMU run failed: {:?}", pil.as_ref().err());
    let (Ok(sil), Ok(pil)) = (sil, pil) else {
        return;
    };

    // The comparison means something only if the firmware did the work:
    // every sensor frame answered, estimates flowing, none refused.
    let steps = (s.duration_s / s.truth.dt_s).round() as u64;
    let estimates = steps / u64::from(s.onboard.estimate_every_steps);
    assert_eq!(
        pil.frames_sent,
        steps + 1,
        "config plus one sensor frame per step"
    );
    let faults = pil
        .faults
        .detected
        .iter()
        .filter(|d| d.spacecraft == "primary")
        .count() as u64;
    assert_eq!(
        pil.frames_received,
        steps + estimates + faults,
        "a command per step plus the estimates and the fault reports"
    );
    assert_eq!(
        pil.frames_rejected, 0,
        "rejections: {:?}",
        pil.rejected_by_reason
    );
    assert!(pil.estimate_um.iter().all(|x| x.is_finite()));

    let (a, b) = (std::fs::read(&sil_log), std::fs::read(&pil_log));
    assert!(
        a.is_ok() && b.is_ok(),
        "telemetry logs not written: {:?} {:?}",
        a.as_ref().err(),
        b.as_ref().err()
    );
    let (Ok(a), Ok(b)) = (a, b) else { return };
    let diff = first_difference(&a, &b);
    assert!(
        diff.is_none(),
        "{float}: in-process log ({} bytes, {}) and QEMU log ({} bytes, {}) differ first at byte {diff:?}",
        a.len(),
        sil_log.display(),
        b.len(),
        pil_log.display()
    );
    // Bit-identical estimates follow from identical logs; said plainly.
    assert_eq!(
        sil.estimate_um.map(f64::to_bits),
        pil.estimate_um.map(f64::to_bits)
    );
    let _ = std::fs::remove_file(&sil_log);
    let _ = std::fs::remove_file(&pil_log);
}

#[test]
#[cfg_attr(
    not(pil),
    ignore = "needs the firmware ELF and QEMU: set COMCAL_FIRMWARE_ELF (see .ci/pil)"
)]
fn paper_f32_in_process_and_qemu_logs_are_byte_identical() {
    if let Some(elf) = firmware("COMCAL_FIRMWARE_ELF") {
        in_process_and_qemu_logs_identical(&elf, FswFloat::F32);
    }
}

#[test]
#[cfg_attr(
    not(pil_f64),
    ignore = "needs the f64 firmware ELF and QEMU: set COMCAL_FIRMWARE_ELF_F64 (see .ci/pil)"
)]
fn paper_f64_in_process_and_qemu_logs_are_byte_identical() {
    if let Some(elf) = firmware("COMCAL_FIRMWARE_ELF_F64") {
        in_process_and_qemu_logs_identical(&elf, FswFloat::F64);
    }
}

/// A stuck thruster under QEMU: the fault report, the flags that announce
/// it and the flight without the thruster are the same bytes as in
/// process (the f32 firmware; 300 steps, the fault at 22 s of the designed
/// maneuver).
#[test]
#[cfg_attr(
    not(pil),
    ignore = "needs the firmware ELF and QEMU: set COMCAL_FIRMWARE_ELF (see .ci/pil)"
)]
fn a_thruster_fault_in_process_and_under_qemu_gives_the_same_log() {
    if let Some(elf) = firmware("COMCAL_FIRMWARE_ELF") {
        let s = Scenario::load("fault-thruster-stuck-on");
        assert!(s.is_ok(), "{:?}", s.as_ref().err());
        let Ok(mut s) = s else { return };
        for f in &mut s.truth.faults {
            f.start_s = 22.0;
        }
        s.duration_s = 30.0;
        s.onboard.float = FswFloat::F32;
        let mut sil_only = [
            AnyLink::InProcess(InProcess::new(FswFloat::F32)),
            AnyLink::InProcess(InProcess::new(FswFloat::F32)),
        ];
        let r = sil::run_with(&s, &RunOptions::default(), &mut sil_only);
        assert!(
            r.as_ref()
                .is_ok_and(|r| r.summary.faults.detected.len() == 1),
            "the fault must be found within the run for the comparison to mean something: {:?}",
            r.map(|r| r.summary.faults)
        );
        logs_identical(&elf, FswFloat::F32, &s);
    }
}

#[test]
fn a_missing_firmware_is_a_typed_error_and_no_qemu_is_started() {
    let missing = std::env::temp_dir().join("comcal-no-such-firmware.elf");
    assert!(matches!(
        QemuLink::start(&missing),
        Err(qemu::QemuError::Firmware { .. })
    ));
}

/// Simulated time of the f32 cost measurement, s: the whole run, so that
/// the maximum is the run's (the first 200 steps cost 40% less than the
/// run's mean: 30,140 against 52,460 instructions). About 5 minutes under
/// QEMU.
const COST_DURATION_F32_S: f64 = 3600.0;
/// Simulated time of the f64 cost measurement, s: software double makes a
/// whole run take about 7 minutes more, so CI measures the first 200 steps
/// only (docs/firmware.md gives the whole run, measured once).
const COST_DURATION_F64_S: f64 = 20.0;

/// The cost run's duration: `var` if set (e.g. `COMCAL_COST_DURATION_S=20`
/// for a quick look), else `default`.
fn cost_duration_s(var: &str, default: f64) -> f64 {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|d| d.is_finite() && *d > 0.0)
        .unwrap_or(default)
}

/// Not a check: the measurement behind `.ci/fsw-cost`, which builds the
/// `cost` firmware and compares the figures printed here with the
/// snapshots. Instruction counts under `-icount` are deterministic. A
/// float whose ELF is not given is not measured (and `.ci/fsw-cost` says
/// so); without QEMU nothing can be, and the run fails.
#[test]
#[ignore = "cost figures for .ci/fsw-cost (COMCAL_COST_ELF, COMCAL_COST_ELF_F64)"]
fn fsw_cost_figures() {
    for (var, float, duration) in [
        (
            "COMCAL_COST_ELF",
            FswFloat::F32,
            cost_duration_s("COMCAL_COST_DURATION_S", COST_DURATION_F32_S),
        ),
        (
            "COMCAL_COST_ELF_F64",
            FswFloat::F64,
            cost_duration_s("COMCAL_COST_DURATION_S_F64", COST_DURATION_F64_S),
        ),
    ] {
        require_qemu();
        if std::env::var_os(var).is_none() {
            eprintln!("note: {var} not set, {float} not measured");
            continue;
        }
        let Some(elf) = firmware(var) else {
            continue;
        };
        let mut s = short_paper(float);
        s.duration_s = duration;
        let cost = qemu::measure_cost(&elf, &s);
        assert!(cost.is_ok(), "{float}: {:?}", cost.as_ref().err());
        let Ok(c) = cost else { continue };
        let part = |b: Option<u64>| b.map_or("unknown".to_string(), |b| b.to_string());
        println!(
            "FSW-COST {float} steps {} instructions_per_step_mean {} instructions_per_step_max {} \
             instructions_per_step_min {} stack_high_water_bytes {}{} \
             stack_high_water_configuring_bytes {} stack_high_water_stepping_bytes {} \
             configure_instructions {} instructions_per_step_max_at_step {}",
            c.steps,
            c.instructions_mean,
            c.instructions_max,
            c.instructions_min,
            if c.stack_clipped { ">=" } else { "" },
            c.stack_bytes,
            part(c.stack_configuring_bytes),
            part(c.stack_stepping_bytes),
            part(c.configure_instructions),
            part(c.max_step)
        );
    }
}

#[test]
#[cfg_attr(
    not(pil),
    ignore = "needs QEMU, as the firmware tests do: set COMCAL_FIRMWARE_ELF (see .ci/pil)"
)]
fn a_firmware_that_does_not_answer_is_a_typed_error_not_a_hang() {
    require_qemu();
    // Not a firmware: QEMU loads it as a raw image and the core locks up
    // at reset (QEMU 7.2 then aborts).
    let junk = std::env::temp_dir().join(format!("comcal-junk-{}.bin", std::process::id()));
    assert!(std::fs::write(&junk, [0xffu8; 64]).is_ok());
    let opts = qemu::QemuOptions {
        reply_timeout: std::time::Duration::from_millis(500),
        ..qemu::QemuOptions::default()
    };
    let link = QemuLink::start_with(&junk, &opts);
    assert!(
        link.is_ok(),
        "QEMU did not start: {:?}",
        link.as_ref().err()
    );
    let Ok(link) = link else { return };
    let s = short_paper(FswFloat::F32);
    let mut links = [
        AnyLink::Qemu(Box::new(link)),
        AnyLink::InProcess(InProcess::new(FswFloat::F32)),
    ];
    let run = sil::run_with(&s, &RunOptions::default(), &mut links);
    let _ = std::fs::remove_file(&junk);
    let Err(sil::SimError::Link(why)) = run else {
        assert!(run.is_err(), "a run against a dead core succeeded");
        return;
    };
    // The link's own error is the source; its message says why.
    let why = why.to_string();
    // QEMU either aborts on the lockup or leaves the core stuck; if it is
    // still being torn down when the line drops, the reset line is named.
    assert!(
        why.contains("QEMU exited")
            || why.contains("no complete reply")
            || why.starts_with("serial line: "),
        "unexpected error: {why}"
    );
}

/// Control steps of the meter check, and the ones traced: the second
/// hundred, as the firmware reports every hundred steps (the issue that
/// found the meter reading half measured the same steps).
const METER_STEPS: u64 = 200;
const METER_TRACED: std::ops::RangeInclusive<u64> = 101..=200;
/// How far the meter may be from the trace, relative. The two intervals
/// differ by the handful of instructions around the SysTick reads and the
/// meter by a tick (40 instructions), against about 86,000 per step over
/// these steps (0.02% apart, measured).
const METER_TOLERANCE: f64 = 0.01;

/// The instruction meter of the `cost` firmware against an execution trace
/// of the same control steps under QEMU: the mean per step of steps
/// 101-200 from the meter's reports at 100 and 200 steps, against the
/// instructions the trace counts between the meter's two SysTick reads of
/// each step. The meter read half until its calibration loop was counted
/// right.
#[test]
#[cfg_attr(
    not(pil_cost),
    ignore = "needs the cost firmware ELF and QEMU: set COMCAL_COST_ELF (see .ci/fsw-cost)"
)]
fn the_meter_counts_the_instructions_an_execution_trace_counts() {
    let Some(elf) = firmware("COMCAL_COST_ELF") else {
        return;
    };
    let scratch = trace::Scratch::new("meter");
    assert!(scratch.is_ok(), "{:?}", scratch.as_ref().err());
    let Ok(scratch) = scratch else { return };
    let (log, qmp_socket) = (scratch.path().join("trace.log"), scratch.path().join("qmp"));
    let console = run_traced(&elf, &log, &qmp_socket);
    let report = |steps: u64| {
        let line = console
            .lines()
            .find(|l| l.starts_with(&format!("cost: steps {steps} ")));
        line.and_then(qemu::parse_cost)
    };
    let (first, both) = (report(*METER_TRACED.start() - 1), report(METER_STEPS));
    assert!(
        first.is_some() && both.is_some(),
        "no meter reports at 100 and 200 steps: {console}"
    );
    let (Some(first), Some(both)) = (first, both) else {
        return;
    };
    let traced_steps = METER_TRACED.count() as f64;
    let meter_mean = (both.instructions_mean * both.steps - first.instructions_mean * first.steps)
        as f64
        / traced_steps;
    let counts = trace::instructions_between_calls(&log, "4cost3now");
    assert!(counts.is_ok(), "{:?}", counts.as_ref().err());
    let Ok(counts) = counts else { return };
    assert_eq!(counts.len(), METER_TRACED.count(), "traced steps");
    let trace_mean = counts.iter().sum::<u64>() as f64 / traced_steps;
    let trace_min = counts.iter().min().copied().unwrap_or(0);
    let trace_max = counts.iter().max().copied().unwrap_or(0);
    println!(
        "instructions per step, steps {METER_TRACED:?}: trace mean {trace_mean:.1} (min {trace_min}, max {trace_max}), meter mean {meter_mean:.1}, meter over steps 1-{METER_STEPS} min {} max {}",
        both.instructions_min, both.instructions_max
    );
    assert!(
        (meter_mean - trace_mean).abs() <= METER_TOLERANCE * trace_mean,
        "meter {meter_mean:.1} against trace {trace_mean:.1} instructions per step"
    );
    // Every traced step lies within the meter's extremes over the run.
    let within = |n: u64| {
        (n as f64) >= both.instructions_min as f64 * (1.0 - METER_TOLERANCE)
            && (n as f64) <= both.instructions_max as f64 * (1.0 + METER_TOLERANCE)
    };
    assert!(counts.iter().all(|&n| within(n)), "{counts:?}");
}

/// The paper scenario's first `METER_STEPS` steps on the `cost` firmware
/// under QEMU, traced over `METER_TRACED` into `log`; the firmware's
/// console, empty if the run failed (and the test with it).
fn run_traced(elf: &Path, log: &Path, qmp_socket: &Path) -> String {
    let opts = qemu::QemuOptions {
        icount: true,
        reply_timeout: std::time::Duration::from_secs(120),
        extra_args: trace::qemu_args(log, qmp_socket),
        ..qemu::QemuOptions::default()
    };
    let link = QemuLink::start_with(elf, &opts);
    assert!(
        link.is_ok(),
        "QEMU did not start: {:?}",
        link.as_ref().err()
    );
    let Ok(link) = link else {
        return String::new();
    };
    let qmp = trace::Qmp::connect(qmp_socket);
    assert!(qmp.is_ok(), "{:?}", qmp.as_ref().err());
    let Ok(qmp) = qmp else {
        return String::new();
    };
    let mut s = short_paper(FswFloat::F32);
    s.duration_s = METER_STEPS as f64 * s.truth.dt_s;
    let mut links = [
        trace::TracedLink::Primary {
            link: Box::new(link),
            qmp,
            sensor_frames: 0,
            traced: METER_TRACED,
        },
        trace::TracedLink::Secondary(InProcess::new(FswFloat::F32)),
    ];
    let run = sil::run_with(&s, &RunOptions::default(), &mut links);
    assert!(run.is_ok(), "run failed: {:?}", run.as_ref().err());
    let [trace::TracedLink::Primary { link, .. }, _] = links else {
        return String::new();
    };
    meter_reports(&link, METER_STEPS)
}

/// The firmware's console once its report for `steps` is in (written just
/// before the reply that closes the step, passed on by a reader thread).
fn meter_reports(link: &QemuLink, steps: u64) -> String {
    let waited = std::time::Instant::now();
    loop {
        let text = String::from_utf8_lossy(&link.console()).into_owned();
        if text.contains(&format!("cost: steps {steps} "))
            || waited.elapsed() > std::time::Duration::from_secs(5)
        {
            return text;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
