//! `comcal replay FILE`.

use super::error::CliError;
use super::print::print_summary;
use crate::replay::{replay_file, ReplayError, MAX_LISTED};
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
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `comcal replay FILE`: exit 0 only for a log verified in full; 1
/// ([`EXIT_REPLAY_MISMATCH`]) for any damage, missing part, reordering or
/// reply not reproduced; 2 for a file that cannot be read or is no v2 log.
pub fn replay(req: &ReplayRequest) -> Result<ExitCode, CliError> {
    let (file, json) = (req.file.as_path(), req.json);
    let r = match replay_file(file) {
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
    if json {
        println!("{}", serde_json::to_string(&r.summary)?);
    } else {
        print_summary(&r.summary, &r.scenario)?;
    }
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
    if !r.verified() {
        eprintln!(
            "replay: NOT VERIFIED: {} problem(s) in {}; the summary covers the intact part only",
            r.problem_count.max(1),
            file.display()
        );
        return Ok(ExitCode::from(EXIT_REPLAY_MISMATCH));
    }
    eprintln!(
        "replay: verified: header and footer seals, config frame, {} frames in order, every reply bit-identical",
        r.frames_read
    );
    Ok(ExitCode::SUCCESS)
}
