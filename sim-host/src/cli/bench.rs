//! `comcal bench`: the performance figures.

use super::{stdout_closed, CliError};
use crate::montecarlo;
use crate::replay::replay_file;
use crate::sil::{self, RunOptions};
use std::process::ExitCode;
use std::time::Instant;

/// `comcal bench`: the performance figures, on `scenario` (by default the
/// one `run` takes), its seed, `duration_s` simulated per run.
pub fn bench(scenario: &str, duration_s: f64, runs: u64) -> Result<ExitCode, CliError> {
    let mut s = crate::scenario::Scenario::load(scenario)?;
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(super::err(format!(
            "--duration {duration_s}: must be a positive number of seconds"
        )));
    }
    s.duration_s = duration_s;
    let name = s.name.clone();
    println!(
        "bench: scenario '{name}', seed {}, fsw {}, {duration_s:.0} s per run",
        s.seed, s.onboard.float
    );
    let dir = std::env::temp_dir().join(format!("comcal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let log = dir.join("bench.tlm");
    let r = sil::run(&s, &RunOptions::default())?;
    println!(
        "run ({name}, {duration_s:.0} s, no log): {:.2} s wall, simulated/wall ratio {:.0}",
        r.summary.wall_s, r.summary.sim_wall_ratio
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    // The same maneuver and seed with the constellation switched: what the
    // third spacecraft, its flight software and the second telescopes
    // cost. Best of three of each, as one run's wall time on a shared
    // machine is noisy.
    let best_ratio = |sc: &crate::scenario::Scenario| -> Result<f64, CliError> {
        let mut best = 0.0_f64;
        for _ in 0..3 {
            best = best.max(sil::run(sc, &RunOptions::default())?.summary.sim_wall_ratio);
        }
        Ok(best)
    };
    let mut twin = s.clone();
    twin.truth.constellation = if s.truth.constellation.is_pair() {
        crate::truth::Constellation::Triangle
    } else {
        crate::truth::Constellation::Pair
    };
    twin.truth.tertiary = None;
    let (own, other) = (best_ratio(&s)?, best_ratio(&twin)?);
    let (pair, triangle) = if s.truth.constellation.is_pair() {
        (own, other)
    } else {
        (other, own)
    };
    println!(
        "pair against triangle ({name}, {duration_s:.0} s, no log, best of 3): simulated/wall ratio {pair:.0} and {triangle:.0}, the pair {:.2}x the triangle",
        pair / triangle.max(1e-9)
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let r = sil::run(
        &s,
        &RunOptions {
            log: Some(log.clone()),
            ..RunOptions::default()
        },
    )?;
    println!(
        "run ({name}, {duration_s:.0} s, with log): {:.2} s wall, simulated/wall ratio {:.0}",
        r.summary.wall_s, r.summary.sim_wall_ratio
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let t = Instant::now();
    let rep = replay_file(&log)?;
    let wall = t.elapsed().as_secs_f64();
    println!(
        "replay: {} frames ({} replayed) in {:.2} s: {:.0} frames/s ({} replies compared, {} differ, verified: {})",
        rep.frames_read,
        rep.frames_replayed,
        wall,
        rep.frames_read as f64 / wall.max(1e-9),
        rep.compared,
        rep.mismatches,
        rep.verified()
    );
    if stdout_closed() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(ExitCode::SUCCESS);
    }
    let t = Instant::now();
    let shard = montecarlo::campaign(&s, 1, (0, runs), &|| {})?;
    let wall = t.elapsed().as_secs_f64();
    println!(
        "montecarlo ({name}): {} runs of {:.0} s on {} threads in {:.2} s: {:.2} runs/s",
        shard.runs.len(),
        duration_s,
        rayon::current_num_threads(),
        wall,
        shard.runs.len() as f64 / wall.max(1e-9)
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(ExitCode::SUCCESS)
}
