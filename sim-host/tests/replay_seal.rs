//! Replay certifies only what it checked, and a keyed seal that a forger
//! cannot recompute: each forged log below is built as a forger would,
//! by editing bytes and recomputing every CRC-32C seal, and each is
//! refused by `comcal replay` (exit 1) naming why.

mod common;
use common::{comcal, stderr, stdout};

use protocol::Frame;
use sim_host::report::InjectedFault;
use sim_host::scenario::Scenario;
use sim_host::seal::SEAL_LEN;
use sim_host::telemetry::{checksum, LogWriter, FOOTER_MAGIC, HEADER_FIXED};
use sim_host::truth::faults::{FaultKind, FaultSpec, Spacecraft};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// A directory of its own, removed when dropped (a failing test too).
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let d =
            std::env::temp_dir().join(format!("comcal-replay-seal-{}-{tag}", std::process::id()));
        let _ = std::fs::create_dir_all(&d);
        Self(d)
    }

    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        let _ = std::fs::write(&p, bytes);
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

const KEY: &[u8] = b"ground station key 1\n";

/// `comcal run --duration SECONDS --log` of a scenario, with the seal key
/// `KEY` or not; the log's bytes.
fn logged(scenario: &str, seconds: &str, sealed: bool) -> Vec<u8> {
    let dir = TempDir::new(&format!("{scenario}-{seconds}-{sealed}"));
    let key = dir.file("key", KEY);
    let log = dir.0.join("run.tlm");
    let mut args = vec![
        "run",
        "--scenario",
        scenario,
        "--duration",
        seconds,
        "--quiet",
        "--log",
        path(&log),
    ];
    if sealed {
        args.extend(["--seal-key", path(&key)]);
    }
    let o = comcal(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read(&log).unwrap_or_default()
}

/// 60 s of the paper scenario, sealed under `KEY`.
fn sealed_log() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| logged("paper", "60", true))
}

/// The same log without its seal record: what a run without
/// `--seal-key` writes (the seal is a record after the footer).
fn unsealed_log() -> &'static [u8] {
    let b = sealed_log();
    &b[..b.len() - SEAL_LEN]
}

/// 30 s over the noisy link of `fault-link-noise`.
fn noisy_log() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| logged("fault-link-noise", "30", false))
}

/// A log taken apart: header text, every frame, footer JSON.
struct Parts {
    header: String,
    frames: Vec<Vec<u8>>,
    footer: String,
}

fn footer_at(bytes: &[u8]) -> usize {
    bytes
        .windows(FOOTER_MAGIC.len())
        .rposition(|w| w == FOOTER_MAGIC.as_slice())
        .unwrap_or_default()
}

fn parts(bytes: &[u8]) -> Parts {
    let hlen = u32::from_le_bytes([bytes[10], bytes[11], bytes[12], bytes[13]]) as usize;
    let frames_at = HEADER_FIXED + hlen + 4;
    let at = footer_at(bytes);
    Parts {
        header: String::from_utf8_lossy(&bytes[HEADER_FIXED..HEADER_FIXED + hlen]).into_owned(),
        frames: bytes[frames_at..at]
            .split_inclusive(|&b| b == 0)
            .map(<[u8]>::to_vec)
            .collect(),
        footer: String::from_utf8_lossy(&bytes[at + 37..bytes.len() - 4]).into_owned(),
    }
}

/// The parts as a log with every CRC-32C seal recomputed.
fn resealed(p: &Parts) -> Vec<u8> {
    let Ok(mut w) = LogWriter::new(Vec::new(), &p.header) else {
        unreachable!()
    };
    for f in &p.frames {
        assert!(w.frames(f).is_ok());
    }
    w.finish(&p.footer).unwrap_or_default()
}

/// Recompute, in place, every CRC-32C seal of an unsealed log after a
/// byte was edited anywhere in it.
fn recrc(b: &mut [u8]) {
    let hlen = u32::from_le_bytes([b[10], b[11], b[12], b[13]]) as usize;
    let hend = HEADER_FIXED + hlen;
    let hcrc = checksum(&b[..hend]);
    b[hend..hend + 4].copy_from_slice(&hcrc.to_le_bytes());
    let at = footer_at(b);
    let frames = &b[hend + 4..at];
    let count = frames.iter().filter(|&&x| x == 0).count() as u64;
    let (len, fcrc) = (frames.len() as u64, checksum(frames));
    b[at + 9..at + 17].copy_from_slice(&count.to_le_bytes());
    b[at + 17..at + 25].copy_from_slice(&len.to_le_bytes());
    b[at + 25..at + 29].copy_from_slice(&fcrc.to_le_bytes());
    b[at + 29..at + 33].copy_from_slice(&hcrc.to_le_bytes());
    let end = b.len() - 4;
    let crc = checksum(&b[at..end]);
    b[end..].copy_from_slice(&crc.to_le_bytes());
}

/// `comcal replay` of `bytes` with `extra` arguments (`{key}` is a file
/// holding `key`); exit code, stdout, stderr.
fn replay(bytes: &[u8], key: &[u8], extra: &[&str]) -> (Option<i32>, String, String) {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = TempDir::new(&format!("replay-{}", N.fetch_add(1, Ordering::Relaxed)));
    let log = dir.file("log.tlm", bytes);
    let key = dir.file("key", key);
    let mut args = vec!["replay", path(&log)];
    args.extend(
        extra
            .iter()
            .map(|a| if *a == "{key}" { path(&key) } else { a }),
    );
    let o = comcal(&args);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    (o.status.code(), stdout(&o), err)
}

/// Refused with exit 1, naming `want`, never "verified:".
fn assert_refused(bytes: &[u8], extra: &[&str], want: &str) -> String {
    let (code, _, err) = replay(bytes, KEY, extra);
    assert_eq!(code, Some(1), "{want}: {err}");
    assert!(err.contains(want), "want '{want}' in:\n{err}");
    assert!(
        err.contains("NOT VERIFIED") && !err.contains("replay: verified"),
        "{err}"
    );
    err
}

const WITH_KEY: &[&str] = &["--seal-key", "{key}"];

#[test]
fn sealed_log_verifies_under_its_key_and_says_so_without() {
    let (code, out, err) = replay(sealed_log(), KEY, &["--seal-key", "{key}", "--json"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("keyed seal (HMAC-SHA256) matches") && err.contains("replay: verified"));
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&out) else {
        unreachable!("JSON: {out}")
    };
    assert_eq!(v["replay"]["seal"], "valid");
    assert_eq!(v["replay"]["verified"], true);
    let (code, _, err) = replay(sealed_log(), KEY, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("keyed seal, not checked"), "{err}");
    let (code, _, err) = replay(unsealed_log(), KEY, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("the log is unsealed"), "{err}");
}

#[test]
fn a_byte_flipped_anywhere_with_the_crcs_recomputed_is_refused_under_the_key() {
    let base = unsealed_log();
    let seal = &sealed_log()[base.len()..];
    let p = parts(base);
    // A letter of the description: the header still parses, and nothing
    // but the keyed seal covers it.
    let d = p.header.find("description").unwrap_or_default() + 16;
    let in_description = HEADER_FIXED
        + d
        + p.header[d..]
            .bytes()
            .position(|c| c.is_ascii_alphabetic())
            .unwrap_or_default();
    let reply_at = footer_at(base) - p.frames.last().map_or(0, Vec::len) - 5;
    let in_footer =
        footer_at(base) + 37 + p.footer.find("max_relative_nrad").unwrap_or_default() + 20;
    for at in [in_description, reply_at, in_footer] {
        let mut b = base.to_vec();
        b[at] ^= if b[at].is_ascii_digit() { 0x01 } else { 0x20 };
        recrc(&mut b);
        b.extend_from_slice(seal);
        assert_refused(&b, WITH_KEY, "keyed seal mismatch");
    }
    let mut b = sealed_log().to_vec();
    let last = b.len() - 1;
    b[last] ^= 1;
    assert_refused(&b, WITH_KEY, "keyed seal mismatch");
}

#[test]
fn wrong_key_and_missing_seal_are_refused() {
    let (code, _, err) = replay(sealed_log(), b"another key", WITH_KEY);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("keyed seal mismatch"), "{err}");
    assert_refused(unsealed_log(), WITH_KEY, "no keyed seal");
}

#[test]
fn empty_or_unreadable_key_files_are_refused_naming_them() {
    let (code, _, err) = replay(sealed_log(), b"", WITH_KEY);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--seal-key") && err.contains("key file is empty"),
        "{err}"
    );
    let dir = TempDir::new("keys");
    let missing = dir.0.join("no-such-key");
    let log = dir.0.join("run.tlm");
    let o = comcal(&[
        "run",
        "--duration",
        "1",
        "--quiet",
        "--log",
        path(&log),
        "--seal-key",
        path(&missing),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(path(&missing)), "{}", stderr(&o));
    assert!(!log.exists() && !stderr(&o).contains("simulated"));
    let empty = dir.file("empty", b"");
    let o = comcal(&[
        "run",
        "--duration",
        "1",
        "--quiet",
        "--log",
        path(&log),
        "--seal-key",
        path(&empty),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("key file is empty"), "{}", stderr(&o));
    let key = dir.file("key", KEY);
    let o = comcal(&[
        "run",
        "--duration",
        "1",
        "--quiet",
        "--log",
        path(&key),
        "--seal-key",
        path(&key),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&key).unwrap_or_default(),
        KEY,
        "the key survives"
    );
}

fn is_kind(f: &[u8], command: bool) -> bool {
    match protocol::decode(f) {
        Ok(Frame::Command(_)) => command,
        Ok(Frame::Estimate(_)) => !command,
        _ => false,
    }
}

/// A bit flipped in the `nth` recorded reply (a command, or an estimate):
/// its frame CRC fails, as a reply damaged in the log would.
fn flip_reply(p: &mut Parts, command: bool, nth: usize) {
    let Some(i) = p
        .frames
        .iter()
        .enumerate()
        .filter(|(_, f)| is_kind(f, command))
        .nth(nth)
        .map(|(i, _)| i)
    else {
        unreachable!("a reply")
    };
    p.frames[i][8] ^= 0x04;
}

#[test]
fn a_damaged_reply_in_a_noisy_link_log_is_not_link_damage() {
    let (code, _, err) = replay(noisy_log(), KEY, &[]);
    assert_eq!(code, Some(0), "the noisy log itself verifies: {err}");
    for command in [true, false] {
        let mut p = parts(noisy_log());
        flip_reply(&mut p, command, 20);
        assert_refused(&resealed(&p), &[], "unmatched reply");
    }
}

/// The header's scenario with one more fault on the primary, and the
/// footer's faults flown to match: a forger's consistent edit.
fn with_fault(p: &mut Parts, kind: FaultKind, start_s: f64) {
    let Ok(mut s) = Scenario::from_toml(&p.header) else {
        unreachable!()
    };
    s.truth.faults.push(FaultSpec {
        kind,
        spacecraft: Spacecraft::Primary,
        start_s,
        duration_s: None,
    });
    p.header = s.to_toml().unwrap_or_default();
    let Ok(serde_json::Value::Object(mut footer)) = serde_json::from_str(&p.footer) else {
        unreachable!()
    };
    let injected: Vec<InjectedFault> = s.truth.faults.iter().map(InjectedFault::of).collect();
    footer.insert(
        "faults".into(),
        serde_json::json!({ "injected": injected, "detected": [] }),
    );
    p.footer = serde_json::Value::Object(footer).to_string();
}

const QUIET_LINK: FaultKind = FaultKind::LinkNoise {
    loss: 0.0,
    bit_flip_per_byte: 0.0,
    duplicate: 0.0,
    reorder: 0.0,
};

#[test]
fn header_faults_the_frames_cannot_show_relax_nothing() {
    let mut p = parts(unsealed_log());
    with_fault(&mut p, QUIET_LINK, 0.0);
    let (code, _, err) = replay(&resealed(&p), KEY, &[]);
    assert_eq!(code, Some(0), "a consistent header verifies: {err}");
    assert!(
        err.contains("every chance 0") && err.contains("nothing in the log can show it"),
        "{err}"
    );
    // A perfect link: a damaged frame is damage to the log.
    flip_reply(&mut p, true, 100);
    assert_refused(&resealed(&p), &[], "damaged frame");

    let mut p = parts(unsealed_log());
    with_fault(&mut p, FaultKind::FswRestart, 1e9);
    flip_reply(&mut p, false, 10);
    assert_refused(&resealed(&p), &[], "damaged frame");
}

#[test]
fn header_faults_the_footer_did_not_fly_are_refused() {
    let mut p = parts(unsealed_log());
    let footer = p.footer.clone();
    with_fault(&mut p, FaultKind::FswRestart, 1e9);
    p.footer = footer;
    assert_refused(&resealed(&p), &[], "are not the header scenario's");
}

#[test]
fn forged_pointing_figures_are_contradicted_and_labelled_not_verified() {
    let p0 = parts(unsealed_log());
    let (_, out, err) = replay(unsealed_log(), KEY, &["--json"]);
    assert!(
        err.contains("recorded, not verified") && err.contains("samples over limit"),
        "{err}"
    );
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&out) else {
        unreachable!("JSON: {out}")
    };
    let unverified = v["replay"]["recorded_not_verified"].to_string();
    for k in ["max_tilt_nrad", "samples_over_limit", "bound_um"] {
        assert!(unverified.contains(k), "{unverified}");
    }
    let Ok(serde_json::Value::Object(mut footer)) = serde_json::from_str(&p0.footer) else {
        unreachable!()
    };
    footer.insert(
        "max_tilt_nrad".into(),
        serde_json::json!({"primary": 1.0, "secondary": 1.0}),
    );
    footer.insert("samples_over_limit".into(), serde_json::json!(0));
    let p = Parts {
        footer: serde_json::Value::Object(footer).to_string(),
        ..p0
    };
    assert_refused(
        &resealed(&p),
        &[],
        "less than the recorded tilt sensor proves",
    );
}

#[test]
fn a_log_cut_in_half_and_resealed_is_short() {
    let mut p = parts(unsealed_log());
    let half = p
        .frames
        .iter()
        .position(|f| matches!(protocol::decode(f), Ok(Frame::Sensor(s)) if s.seq == 300))
        .unwrap_or_default();
    p.frames.truncate(half);
    let err = assert_refused(&resealed(&p), &[], "the log is short");
    assert!(
        err.contains("cover 30.0 s") && err.contains("runs 60.0 s"),
        "{err}"
    );
}

#[test]
fn link_damage_outside_the_headers_noise_window_is_the_logs() {
    let mut p = parts(noisy_log());
    let Ok(mut s) = Scenario::from_toml(&p.header) else {
        unreachable!()
    };
    for f in &mut s.truth.faults {
        f.duration_s = Some(1.0);
    }
    p.header = s.to_toml().unwrap_or_default();
    let Ok(serde_json::Value::Object(mut footer)) = serde_json::from_str(&p.footer) else {
        unreachable!()
    };
    let injected: Vec<InjectedFault> = s.truth.faults.iter().map(InjectedFault::of).collect();
    footer["faults"]["injected"] = serde_json::json!(injected);
    p.footer = serde_json::Value::Object(footer).to_string();
    assert_refused(&resealed(&p), &[], "where the header's link_noise");
}
