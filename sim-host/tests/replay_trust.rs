//! A calibration tool must never certify a log it did not check: one test
//! per way a telemetry log can be damaged, edited, reordered, cut short or
//! left unfinished, each refused by `comcal replay` with exit 1 and named;
//! and outputs that are complete or absent, never overwriting an input.

mod common;
use common::{comcal, stderr};

use protocol::Frame;
use sim_host::scenario::Scenario;
use sim_host::telemetry::{checksum, LogWriter, FOOTER_MAGIC, HEADER_FIXED};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// A file `name` in a directory of its own, removed with the directory
/// when dropped (a failing test too), so that no test leaves files behind.
struct Scratch {
    dir: PathBuf,
    file: PathBuf,
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.file
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.file
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn tmp(name: &str) -> Scratch {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "comcal-replay-trust-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join(name);
    Scratch { dir, file }
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// A 5 s log of the paper scenario, written once.
fn clean_log() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let p = tmp("clean.tlm");
        let o = comcal(&[
            "run",
            "--scenario",
            "paper",
            "--duration",
            "5",
            "--quiet",
            "--log",
            path(&p),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(&p).unwrap_or_default()
    })
}

/// A log taken apart: header text, every frame's bytes, footer JSON.
#[derive(Debug, Clone)]
struct Parts {
    header: String,
    frames: Vec<Vec<u8>>,
    footer: String,
    /// Offsets: end of the header seal, start of the footer.
    frames_at: usize,
    footer_at: usize,
}

fn parts(bytes: &[u8]) -> Parts {
    let hlen = u32::from_le_bytes([bytes[10], bytes[11], bytes[12], bytes[13]]) as usize;
    let header = String::from_utf8_lossy(&bytes[HEADER_FIXED..HEADER_FIXED + hlen]).into_owned();
    let frames_at = HEADER_FIXED + hlen + 4;
    let footer_at = bytes
        .windows(FOOTER_MAGIC.len())
        .rposition(|w| w == FOOTER_MAGIC.as_slice())
        .unwrap_or_default();
    let frames = bytes[frames_at..footer_at]
        .split_inclusive(|&b| b == 0)
        .map(<[u8]>::to_vec)
        .collect();
    let footer = String::from_utf8_lossy(&bytes[footer_at + 37..bytes.len() - 4]).into_owned();
    Parts {
        header,
        frames,
        footer,
        frames_at,
        footer_at,
    }
}

/// Write the parts back as a log with every seal recomputed: what is left
/// for replay to catch is what the seals cannot.
fn sealed(p: &Parts) -> Vec<u8> {
    let Ok(mut w) = LogWriter::new(Vec::new(), &p.header) else {
        unreachable!()
    };
    for f in &p.frames {
        assert!(w.frames(f).is_ok());
    }
    w.finish(&p.footer).unwrap_or_default()
}

fn kind(frame: &[u8]) -> Option<Frame> {
    protocol::decode(frame).ok()
}

fn is_reply(frame: &[u8]) -> bool {
    matches!(kind(frame), Some(Frame::Command(_) | Frame::Estimate(_)))
}

/// Replay `bytes` from a file; the exit code and stderr.
fn replay(name: &str, bytes: &[u8]) -> (Option<i32>, String) {
    let p = tmp(name);
    let _ = std::fs::write(&p, bytes);
    let o = comcal(&["replay", path(&p)]);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    (o.status.code(), err)
}

/// Refused with exit 1, naming `want`, never saying "verified:".
fn assert_refused(name: &str, bytes: &[u8], want: &str) -> String {
    let (code, err) = replay(name, bytes);
    assert_eq!(code, Some(1), "{name}: {err}");
    assert!(err.contains(want), "{name}: want '{want}' in:\n{err}");
    assert!(err.contains("NOT VERIFIED"), "{name}: {err}");
    assert!(!err.contains("replay: verified"), "{name}: {err}");
    err
}

#[test]
fn clean_log_is_verified_with_exit_0() {
    let (code, err) = replay("clean-copy.tlm", clean_log());
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains(" 0 differ") && err.contains("replay: verified"),
        "{err}"
    );
    // Sealing the parts again gives the same bytes: the helper is faithful.
    assert!(sealed(&parts(clean_log())) == clean_log());
}

#[test]
fn replies_stripped_is_refused() {
    let mut p = parts(clean_log());
    p.frames.retain(|f| !is_reply(f));
    let err = assert_refused("stripped.tlm", &sealed(&p), "no replies");
    assert!(err.contains("unmatched reply"), "{err}");
}

#[test]
fn one_recorded_reply_dropped_is_an_unmatched_reply() {
    let mut p = parts(clean_log());
    let Some(i) = p
        .frames
        .iter()
        .position(|f| matches!(kind(f), Some(Frame::Estimate(_))))
    else {
        unreachable!("an estimate")
    };
    p.frames.remove(i);
    assert_refused("dropped.tlm", &sealed(&p), "unmatched reply");
}

#[test]
fn recorded_reply_the_fsw_did_not_give_is_a_missing_reply() {
    let mut p = parts(clean_log());
    let Some(i) = p
        .frames
        .iter()
        .position(|f| matches!(kind(f), Some(Frame::Command(c)) if c.seq == 20))
    else {
        unreachable!("command 20")
    };
    let dup = p.frames[i].clone();
    p.frames.insert(i + 1, dup);
    assert_refused("duplicated.tlm", &sealed(&p), "missing reply");
}

#[test]
fn reply_edited_with_a_valid_frame_crc_differs() {
    let mut p = parts(clean_log());
    let Some(i) = p
        .frames
        .iter()
        .position(|f| matches!(kind(f), Some(Frame::Command(c)) if c.seq == 30))
    else {
        unreachable!("command 30")
    };
    let Some(Frame::Command(mut c)) = kind(&p.frames[i]) else {
        unreachable!()
    };
    c.excitation_scale += 1e-9;
    let Ok((buf, n)) = protocol::encode_to_array(&Frame::Command(c)) else {
        unreachable!()
    };
    p.frames[i] = buf[..n].to_vec();
    let err = assert_refused("edited-reply.tlm", &sealed(&p), "reply differs");
    assert!(err.contains("first at seq 30"), "{err}");
}

#[test]
fn header_edited_breaks_the_header_checksum() {
    let mut bytes = clean_log().to_vec();
    let at = parts(&bytes).header.find("seed = 1").unwrap_or_default() + HEADER_FIXED;
    bytes[at + 7] = b'7'; // seed = 7, same length
    let err = assert_refused("header-seed.tlm", &bytes, "header checksum mismatch");
    // The footer was sealed for the original header too.
    assert!(err.contains("written for a header"), "{err}");
}

#[test]
fn header_resealed_with_other_settings_mismatches_the_config_frame() {
    let mut p = parts(clean_log());
    let Ok(mut s) = Scenario::from_toml(&p.header) else {
        unreachable!()
    };
    s.onboard.theta_max_rad *= 2.0;
    p.header = s.to_toml().unwrap_or_default();
    let err = assert_refused(
        "header-theta.tlm",
        &sealed(&p),
        "config frame does not match the header scenario",
    );
    assert!(err.contains("theta_max_rad"), "the field is named: {err}");
}

#[test]
fn header_resealed_with_another_offset_disagrees_with_the_footer() {
    let mut p = parts(clean_log());
    let Ok(mut s) = Scenario::from_toml(&p.header) else {
        unreachable!()
    };
    s.truth.primary.com_offset_m = [150e-6, 150e-6, 150e-6];
    p.header = s.to_toml().unwrap_or_default();
    assert_refused("header-offset.tlm", &sealed(&p), "true offset");
}

#[test]
fn footer_edited_breaks_the_footer_checksum() {
    let mut bytes = clean_log().to_vec();
    let p = parts(&bytes);
    let at = p.footer_at + 37 + p.footer.find("max_relative_nrad").unwrap_or_default();
    let digit = bytes[at..]
        .iter()
        .position(u8::is_ascii_digit)
        .unwrap_or_default();
    bytes[at + digit] = if bytes[at + digit] == b'1' {
        b'2'
    } else {
        b'1'
    };
    assert_refused("footer-edit.tlm", &bytes, "footer checksum mismatch");
}

#[test]
fn a_log_from_before_the_bound_still_verifies_and_says_it_has_none() {
    let mut p = parts(clean_log());
    let Ok(serde_json::Value::Object(mut footer)) = serde_json::from_str(&p.footer) else {
        unreachable!("the footer is a JSON object")
    };
    assert!(footer.remove("bound_um").is_some(), "{}", p.footer);
    p.footer = serde_json::Value::Object(footer).to_string();
    let file = tmp("no-bound.tlm");
    let _ = std::fs::write(&file, sealed(&p));
    let o = comcal(&["replay", path(&file)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("CR bound         not recorded"), "{out}");
}

#[test]
fn footer_frame_count_edited_and_resealed_disagrees_with_the_log() {
    let mut bytes = clean_log().to_vec();
    let at = parts(&bytes).footer_at;
    let count = u64::from_le_bytes(bytes[at + 9..at + 17].try_into().unwrap_or_default());
    bytes[at + 9..at + 17].copy_from_slice(&(count + 1).to_le_bytes());
    let end = bytes.len() - 4;
    let crc = checksum(&bytes[at..end]);
    bytes[end..].copy_from_slice(&crc.to_le_bytes());
    let err = assert_refused("footer-count.tlm", &bytes, "footer disagrees with the log");
    assert!(
        err.contains(&format!(
            "records {} frames, the log has {count}",
            count + 1
        )),
        "{err}"
    );
}

#[test]
fn two_frames_swapped_are_out_of_order() {
    let mut p = parts(clean_log());
    // Sensor frame 10 and the command answering it, resealed so that only
    // the order is wrong.
    let Some(i) = p
        .frames
        .iter()
        .position(|f| matches!(kind(f), Some(Frame::Sensor(s)) if s.seq == 10))
    else {
        unreachable!("sensor 10")
    };
    p.frames.swap(i, i + 1);
    assert_refused("swapped.tlm", &sealed(&p), "frame out of order");
    // Unsealed, the footer's frame checksum catches the swap as well.
    let mut bytes = clean_log().to_vec();
    let q = parts(&bytes);
    let start = q.frames_at + q.frames[..i].iter().map(Vec::len).sum::<usize>();
    let (a, b) = (q.frames[i].clone(), q.frames[i + 1].clone());
    bytes[start..start + b.len()].copy_from_slice(&b);
    bytes[start + b.len()..start + b.len() + a.len()].copy_from_slice(&a);
    assert_refused("swapped-raw.tlm", &bytes, "frames edited, reordered");
}

#[test]
fn log_truncated_inside_the_frames_is_refused_but_its_intact_part_replays() {
    let bytes = clean_log();
    let p = parts(bytes);
    let mid = p.frames_at + p.frames[..40].iter().map(Vec::len).sum::<usize>() + 25;
    let err = assert_refused("truncated.tlm", &bytes[..mid], "truncated log");
    assert!(err.contains(&format!("at byte {}", mid - 25)), "{err}");
    assert!(
        !err.contains(" 0 replayed"),
        "the intact part replays: {err}"
    );
}

#[test]
fn log_without_footer_is_refused() {
    let bytes = clean_log();
    let at = parts(bytes).footer_at;
    let err = assert_refused("no-footer.tlm", &bytes[..at], "no footer");
    assert!(err.contains(&format!("at byte {at}")), "{err}");
}

#[test]
fn random_byte_flipped_in_a_frame_is_damage() {
    let mut bytes = clean_log().to_vec();
    let p = parts(&bytes);
    // A fixed "random" byte well inside the frames section.
    let at = p.frames_at + (p.footer_at - p.frames_at) * 37 / 101;
    bytes[at] ^= 0x10;
    let err = assert_refused("flipped.tlm", &bytes, "damaged frame ending at byte");
    assert!(err.contains("frames edited, reordered"), "{err}");
}

fn scenario_file(name: &str) -> (Scratch, String) {
    let o = comcal(&["scenarios", "show", "paper"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let p = tmp(name);
    let _ = std::fs::write(&p, &text);
    (p, text)
}

#[test]
fn output_naming_the_scenario_file_is_refused_before_the_run() {
    let (scen, text) = scenario_file("keep.toml");
    let other_spelling = scen
        .parent()
        .map(|d| d.join(".").join("keep.toml"))
        .unwrap_or_default();
    for flag in ["--log", "--truth-csv"] {
        let o = comcal(&[
            "run",
            "--scenario",
            path(&scen),
            "--duration",
            "5",
            "--quiet",
            flag,
            path(&other_spelling),
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("same file as the input"),
            "{}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("simulated"), "refused before the run");
        assert_eq!(std::fs::read_to_string(&scen).unwrap_or_default(), text);
    }
}

#[test]
fn log_equal_to_truth_csv_is_refused() {
    let out = tmp("both.out");
    let _ = std::fs::remove_file(&out);
    let o = comcal(&[
        "run",
        "--duration",
        "5",
        "--quiet",
        "--log",
        path(&out),
        "--truth-csv",
        path(&out),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("same file as another output"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

/// `comcal run` with a file-size limit: the log hits it midway.
fn run_with_size_limit(log: &Path, ignore_signal: bool) -> Output {
    let _ = std::fs::remove_file(log);
    let script = format!(
        "ulimit -f 40 && {} exec \"$0\" \"$@\"",
        if ignore_signal { "trap '' XFSZ &&" } else { "" }
    );
    match Command::new("sh")
        .args(["-c", &script, env!("CARGO_BIN_EXE_comcal")])
        .args(["run", "--duration", "60", "--quiet", "--log", path(log)])
        .output()
    {
        Ok(o) => o,
        Err(e) => unreachable!("cannot start sh: {e}"),
    }
}

#[test]
fn run_failing_to_write_midway_names_the_file_and_leaves_no_log() {
    let log = tmp("full-disk.tlm");
    let o = run_with_size_limit(&log, true);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(path(&log)), "{}", stderr(&o));
    assert!(!log.exists(), "nothing at the final path");
}

#[test]
fn run_killed_midway_leaves_no_log() {
    let log = tmp("killed.tlm");
    let o = run_with_size_limit(&log, false);
    assert!(!o.status.success(), "the run was to be killed");
    assert!(!log.exists(), "nothing at the final path");
}

#[test]
fn bytes_after_the_footer_are_refused() {
    let mut bytes = clean_log().to_vec();
    bytes.extend_from_slice(b"appended");
    assert_refused("trailing.tlm", &bytes, "trailing bytes");
}

#[test]
fn header_cut_short_is_refused_with_exit_1() {
    let (code, err) = replay("header-cut.tlm", &clean_log()[..100]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("header cut short") && err.contains("NOT VERIFIED"),
        "{err}"
    );
}
