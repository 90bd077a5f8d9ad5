//! `comcal replay FILE`.

use super::error::CliError;
use super::print::print_summary;
use crate::replay::{replay_file_sealed, ReplayError, ReplayReport, MAX_LISTED};
use crate::seal::{SealKey, SealStatus};
use crate::sil::SimError;
use crate::status::EXIT_REPLAY_MISMATCH;
use crate::telemetry::LogError;
use std::path::PathBuf;
use std::process::ExitCode;

/// `comcal replay` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayRequest {
    /// Telemetry log written by `comcal run --log`.
    pub file: PathBuf,
    /// Print the summary as one JSON object on stdout (with a `replay`
    /// object: the verdict, the seal, the figures not verified).
    #[arg(long)]
    pub json: bool,
    /// Require the log's keyed seal (written by `comcal run --seal-key`)
    /// to match under the key in this file: a log without one, edited
    /// after it was sealed, or sealed with another key is refused.
    #[arg(long, value_name = "KEYFILE")]
    pub seal_key: Option<PathBuf>,
    /// Write the estimate's history here as CSV once the log is verified:
    /// per estimate frame the estimate and 1-sigma (um), each model's test
    /// ratio and gate counts, the predicted margin and the primary's
    /// largest measured tilt since the row before (nrad).
    #[arg(long, value_name = "FILE.csv")]
    pub timeseries: Option<PathBuf>,
}

/// `comcal replay FILE`: exit 0 only for a log verified in full; 1
/// ([`EXIT_REPLAY_MISMATCH`]) for any damage, missing part, reordering,
/// short log, reply not reproduced, or keyed seal missing or not matching
/// under `--seal-key`; 2 for a file or key file that cannot be read, or a
/// file that is no v2 log.
pub fn replay(req: &ReplayRequest) -> Result<ExitCode, CliError> {
    let (file, json) = (req.file.as_path(), req.json);
    if let Some(p) = &req.timeseries {
        crate::output::check_output("--timeseries", p)?;
        crate::output::check_distinct(&[file], &[p.as_path()])?;
    }
    let key = req
        .seal_key
        .as_deref()
        .map(SealKey::from_file)
        .transpose()?;
    let r = match replay_file_sealed(file, key.as_ref()) {
        Ok(r) => r,
        Err(
            e @ ReplayError::Read {
                source: SimError::Log(LogError::BadHeader(_)) | SimError::Scenario(_),
                ..
            },
        ) => {
            eprintln!("replay: {e}");
            eprintln!(
                "replay: NOT VERIFIED: the header cannot be read or parsed, nothing could be replayed"
            );
            return Ok(ExitCode::from(EXIT_REPLAY_MISMATCH));
        }
        Err(e) => return Err(e.into()),
    };
    print_problems(&r);
    if json {
        let mut v = serde_json::to_value(&r.summary)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("replay".into(), r.json());
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_summary(&r.summary, &r.scenario)?;
    }
    print_unverified(&r);
    print_counts(&r);
    if !r.verified() {
        eprintln!(
            "replay: NOT VERIFIED: {} problem(s) in {}; the summary covers the intact part only",
            r.problem_count.max(1),
            file.display()
        );
        if req.timeseries.is_some() {
            eprintln!("replay: no time series written: the log is not verified");
        }
        return Ok(ExitCode::from(EXIT_REPLAY_MISMATCH));
    }
    if let Some(p) = &req.timeseries {
        let (estimates, tilt) = crate::ground::log_series::series_from_log(file)?;
        crate::ground::timeseries::write_timeseries(p, &estimates, &tilt)?;
        eprintln!("time series: {}", p.display());
    }
    eprintln!(
        "replay: verified: header and footer seals, config frame, {} frames in order covering the header's {:.1} s, every reply bit-identical{}",
        r.frames_read,
        r.header_duration_s,
        if r.seal == SealStatus::Valid {
            ", keyed seal"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// Every problem, each with what and where.
fn print_problems(r: &ReplayReport) {
    for d in &r.damage {
        eprintln!(
            "replay: damaged frame ending at byte {}: {} (skipped)",
            d.offset, d.what
        );
    }
    for p in r
        .problems
        .iter()
        .filter(|p| p.kind != crate::replay::ProblemKind::DamagedFrame)
    {
        eprintln!("replay: {p}");
    }
    if r.problem_count > MAX_LISTED as u64 {
        eprintln!(
            "replay: ... {} problems in all (the first {MAX_LISTED} listed)",
            r.problem_count
        );
    }
    if r.footer_missing {
        eprintln!(
            "replay: no intact truth footer: beam tilt figures and the bound unavailable (shown as 0)"
        );
    }
}

/// What was read and compared, the link's damage, the header's faults
/// that show nothing, and the keyed seal.
fn print_counts(r: &ReplayReport) {
    eprintln!(
        "replay: {} frames read, {} replayed, {} replies compared, {} differ{}; {:.0} frames/s",
        r.frames_read,
        r.frames_replayed,
        r.compared,
        r.mismatches,
        r.first_mismatch_seq
            .map(|q| format!(" (first at seq {q})"))
            .unwrap_or_default(),
        r.frames_read as f64 / r.wall_s.max(1e-9)
    );
    if r.link_damaged_frames > 0 {
        eprintln!(
            "replay: {} frames damaged on the scenario's noisy link, recorded as the flight software got them (the log's seal covers them)",
            r.link_damaged_frames
        );
    }
    for f in &r.inert_faults {
        eprintln!("replay: the header's fault {f}: nothing in the log can show it");
    }
    print_seal(r.seal);
}

/// The figures of the summary that only the footer gives, with their
/// values: the frames carry no truth, so replay cannot re-derive them
/// (it checks the primary's tilt against its recorded sensor, and the
/// faults flown against the header).
fn print_unverified(r: &ReplayReport) {
    let s = &r.summary;
    eprintln!(
        "replay: recorded, not verified (the run's truth figures from the footer, which the frames do not carry): \
         max beam tilt primary {:.2} nrad, secondary {:.2} nrad; samples over limit {}; max relative beam angle {:.2} nrad; \
         CR bound {} um; {} commands clamped by the truth; secondary link rejected {}; per-beam, per-link and link-noise figures",
        s.max_tilt_nrad.primary,
        s.max_tilt_nrad.secondary,
        s.samples_over_limit,
        s.max_relative_nrad,
        format!(
            "[{:.2}, {:.2}, {:.2}]",
            s.bound_um[0], s.bound_um[1], s.bound_um[2]
        ),
        s.clamped_commands,
        s.secondary_frames_rejected
    );
}

/// What the keyed seal says, when it does not refuse the log.
fn print_seal(seal: SealStatus) {
    match seal {
        SealStatus::Unsealed => eprintln!(
            "replay: the log is unsealed (no keyed seal): its CRC-32C seals detect damage, not edits"
        ),
        SealStatus::NotChecked => eprintln!(
            "replay: the log carries a keyed seal, not checked (no --seal-key given)"
        ),
        SealStatus::Valid => {
            eprintln!("replay: keyed seal (HMAC-SHA256) matches under the key given")
        }
        SealStatus::Missing | SealStatus::Mismatch => {}
    }
}
