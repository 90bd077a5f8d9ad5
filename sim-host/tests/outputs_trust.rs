//! Outputs never destroy what they replace: devices, FIFOs and symbolic
//! links are written through or refused, every output is checked before
//! anything is simulated, an interrupted run removes its temporaries, and an
//! OS error is printed once.

mod common;
use common::{comcal, stderr, TempDir};

use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// The names in `d`, hidden ones included.
fn names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Refused before simulating: exit 2, the flag and the problem named, and
/// no "comcal run: scenario ..." line (it is printed once the outputs pass).
fn assert_refused_before_running(o: &Output, flag: &str, problem: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(&format!("comcal: error: {flag} ")), "{e}");
    assert!(e.contains(problem), "{e}");
    assert!(e.contains("nothing was simulated"), "{e}");
    assert!(!e.contains("s simulated, fsw"), "simulated first: {e}");
}

#[test]
fn a_character_device_is_written_through_and_stays_a_device() {
    let runs: [&[&str]; 3] = [
        &["run", "--duration", "5", "--quiet", "--log", "/dev/null"],
        &[
            "run",
            "--duration",
            "5",
            "--quiet",
            "--truth-csv",
            "/dev/null",
        ],
        &[
            "montecarlo",
            "--duration",
            "5",
            "--runs",
            "1",
            "--out",
            "/dev/null",
        ],
    ];
    for args in runs {
        let o = comcal(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let t = std::fs::metadata("/dev/null").map(|m| m.file_type());
        assert!(
            t.is_ok_and(|t| t.is_char_device()),
            "{args:?} replaced /dev/null"
        );
    }
}

#[test]
fn a_fifo_is_written_through_and_stays_a_fifo() {
    let d = TempDir::new("outputs-fifo");
    let fifo = d.join("log.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo failed");
    let reader_path = fifo.clone();
    let reader = std::thread::spawn(move || std::fs::read(reader_path).unwrap_or_default());
    let o = comcal(&["run", "--duration", "5", "--quiet", "--log", path(&fifo)]);
    let read = reader.join().unwrap_or_default();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(read.starts_with(b"COMCALTLM"), "{} bytes read", read.len());
    assert!(read.windows(9).any(|w| w == b"COMCALEND"), "no footer read");
    let t = std::fs::symlink_metadata(&fifo).map(|m| m.file_type());
    assert!(t.is_ok_and(|t| t.is_fifo()), "the FIFO was replaced");
    assert_eq!(names(&d), ["log.fifo"], "a temporary was left");
}

#[test]
fn a_symbolic_link_to_a_file_keeps_the_link_and_writes_its_target() {
    let d = TempDir::new("outputs-link");
    let target = d.join("target.tlm");
    let link = d.join("link.tlm");
    assert!(std::fs::write(&target, b"old").is_ok());
    assert!(std::os::unix::fs::symlink(&target, &link).is_ok());
    let o = comcal(&["run", "--duration", "5", "--quiet", "--log", path(&link)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = std::fs::symlink_metadata(&link).map(|m| m.file_type());
    assert!(t.is_ok_and(|t| t.is_symlink()), "the link was replaced");
    let written = std::fs::read(&target).unwrap_or_default();
    assert!(
        written.starts_with(b"COMCALTLM"),
        "the target was not written"
    );
    assert_eq!(names(&d), ["link.tlm", "target.tlm"]);
}

#[test]
fn a_log_to_dev_stdout_reaches_stdout() {
    let o = comcal(&["run", "--duration", "5", "--quiet", "--log", "/dev/stdout"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        o.stdout.windows(9).any(|w| w == b"COMCALTLM"),
        "no log on stdout"
    );
    assert!(o.stdout.windows(9).any(|w| w == b"COMCALEND"), "no footer");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_naming_the_flag_before_running() {
    let d = TempDir::new("outputs-refused");
    let file = d.join("file");
    assert!(std::fs::write(&file, b"keep").is_ok());
    let log = d.join("never.tlm");
    let o = comcal(&["run", "--log", path(&log), "--plots", path(&file)]);
    assert_refused_before_running(&o, "--plots", "exists and is not a directory");
    assert!(!log.exists(), "the log was written before the refusal");
    let o = comcal(&["run", "--log", path(&d)]);
    assert_refused_before_running(&o, "--log", "is a directory");
    let missing = d.join("no-such-dir").join("x.csv");
    let o = comcal(&["run", "--truth-csv", path(&missing)]);
    assert_refused_before_running(&o, "--truth-csv", "does not exist");
    let under_a_file = file.join("x.tlm");
    let o = comcal(&["run", "--log", path(&under_a_file)]);
    assert_refused_before_running(&o, "--log", "is not a directory");
    let dangling = d.join("dangling.tlm");
    assert!(std::os::unix::fs::symlink(d.join("gone"), &dangling).is_ok());
    let o = comcal(&["run", "--log", path(&dangling)]);
    assert_refused_before_running(&o, "--log", "symbolic link to a missing file");
    let o = comcal(&["design", "--out", path(&d)]);
    assert_refused_before_running(&o, "--out", "is a directory");
    assert_eq!(std::fs::read(&file).unwrap_or_default(), b"keep");
    assert_eq!(names(&d), ["dangling.tlm", "file"], "something was left");
}

#[test]
fn an_os_error_is_printed_once() {
    let d = TempDir::new("outputs-once");
    let missing = d.join("missing.json");
    let o = comcal(&["montecarlo-merge", path(&missing)]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.matches("(os error 2)").count(), 1, "{e}");
}

/// Start `comcal ARGS` in `d` with its output kept apart.
fn spawn(d: &Path, args: &[&str]) -> Option<Child> {
    Command::new(env!("CARGO_BIN_EXE_comcal"))
        .args(args)
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .ok()
}

/// Wait until a name in `d` contains `part`, at most two minutes.
fn wait_for(d: &Path, part: &str) -> bool {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(120) {
        if names(d).iter().any(|n| n.contains(part)) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// Send `signal` to the child once its temporary `part` exists; its exit
/// code and standard error.
fn interrupt(d: &Path, args: &[&str], part: &str, signal: &str) -> (Option<i32>, String) {
    let Some(mut child) = spawn(d, args) else {
        unreachable!("cannot start comcal")
    };
    let appeared = wait_for(d, part);
    let sent = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status();
    if !appeared {
        let _ = child.kill();
    }
    let o = child.wait_with_output();
    assert!(appeared, "no {part} appeared in {}", d.display());
    assert!(sent.is_ok_and(|s| s.success()), "kill failed");
    let Ok(o) = o else {
        unreachable!("cannot wait for comcal")
    };
    (o.status.code(), stderr(&o))
}

#[test]
fn sigint_removes_the_run_s_temporaries_says_so_and_exits_130() {
    let d = TempDir::new("outputs-sigint");
    let args = [
        "run",
        "--duration",
        "36000",
        "--quiet",
        "--log",
        "x.tlm",
        "--truth-csv",
        "x.csv",
    ];
    let (code, e) = interrupt(&d, &args, ".x.csv.", "-INT");
    assert_eq!(code, Some(130), "{e}");
    assert!(
        e.contains("comcal: interrupted; removed 2 temporary files"),
        "{e}"
    );
    assert_eq!(names(&d), Vec::<String>::new(), "left behind");
}

#[test]
fn sigterm_removes_a_montecarlo_shard_s_temporary() {
    let d = TempDir::new("outputs-sigterm");
    let args = ["montecarlo", "--runs", "400", "--quiet", "--out", "mc.json"];
    let (code, e) = interrupt(&d, &args, ".mc.json.", "-TERM");
    assert_eq!(code, Some(130), "{e}");
    assert!(
        e.contains("comcal: interrupted; removed 1 temporary file"),
        "{e}"
    );
    assert_eq!(names(&d), Vec::<String>::new(), "left behind");
}

#[test]
fn sigint_removes_a_design_s_temporary_and_the_experiments_scratch() {
    let d = TempDir::new("outputs-sigint-design");
    let (code, e) = interrupt(
        &d,
        &["design", "--quiet", "--out", "d.toml"],
        ".d.toml.",
        "-INT",
    );
    assert_eq!(code, Some(130), "{e}");
    assert!(
        e.contains("comcal: interrupted; removed 1 temporary file"),
        "{e}"
    );
    assert_eq!(names(&d), Vec::<String>::new(), "left behind");
    let args = ["experiments", "--quiet", "--out", "."];
    let (code, e) = interrupt(&d, &args, ".scratch-", "-INT");
    assert_eq!(code, Some(130), "{e}");
    assert!(e.contains("comcal: interrupted; removed "), "{e}");
    assert_eq!(names(&d), Vec::<String>::new(), "left behind");
}
