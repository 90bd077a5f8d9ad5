//! `comcal design`: find the excitation that minimises the predicted bound
//! and write it as a scenario.

use super::{err, progress_bar, CliError};
use crate::design::{self, Design, DesignRequest, Phase};
use crate::output::AtomicFile;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// `comcal design` arguments.
#[derive(Debug, Clone)]
pub struct DesignArgs {
    /// Thrust noise per firing thruster, uN.
    pub thrust_noise_un: f64,
    /// Maneuver duration, s.
    pub duration_s: f64,
    /// Probe length, s.
    pub probe_s: f64,
    /// Tilt limit of a probe, nrad.
    pub tilt_limit_nrad: f64,
    /// Seed of the probes and the verifying flight.
    pub seed: u64,
    /// Scenario name.
    pub name: String,
    /// Scenario TOML to write.
    pub out: Option<PathBuf>,
    /// JSON summary on stdout.
    pub json: bool,
    /// No progress bar.
    pub quiet: bool,
    /// Design for the triangle (both of the primary's beams).
    pub triangle: bool,
}

fn check(a: &DesignArgs) -> Result<DesignRequest, CliError> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !(a.thrust_noise_un.is_finite() && a.thrust_noise_un >= 0.0 && a.thrust_noise_un <= 100.0) {
        return Err(err(format!(
            "--thrust-noise-un {}: must be in [0, 100] uN",
            a.thrust_noise_un
        )));
    }
    if !positive(a.duration_s) || a.duration_s < 100.0 || a.duration_s > 86_400.0 {
        return Err(err(format!(
            "--duration {}: must be in [100, 86400] s",
            a.duration_s
        )));
    }
    if !positive(a.probe_s) || a.probe_s < 60.0 || a.probe_s > a.duration_s {
        return Err(err(format!(
            "--probe {}: must be at least 60 s and at most the duration",
            a.probe_s
        )));
    }
    if !positive(a.tilt_limit_nrad) || a.tilt_limit_nrad > 10.0 {
        return Err(err(format!(
            "--tilt-limit-nrad {}: must be in (0, 10] nrad",
            a.tilt_limit_nrad
        )));
    }
    Ok(DesignRequest {
        thrust_noise_n: a.thrust_noise_un * 1e-6,
        duration_s: a.duration_s,
        probe_s: a.probe_s,
        tilt_limit_rad: a.tilt_limit_nrad * 1e-9,
        seed: a.seed,
        name: a.name.clone(),
        constellation: if a.triangle {
            crate::truth::Constellation::Triangle
        } else {
            crate::truth::Constellation::Pair
        },
    })
}

fn phase_line(p: &Phase, fraction: f64) -> String {
    let axis = ["roll", "pitch", "yaw"];
    let parts: Vec<String> = p
        .amplitude_nm
        .iter()
        .zip(axis)
        .enumerate()
        .filter(|(_, (a, _))| **a > 0.0)
        .map(|(k, (a, n))| {
            let period_s = if k == 0 {
                p.roll_period_s
            } else {
                p.cone_period_s
            };
            format!("{n} {:.1} uN m at {period_s:.1} s", a * 1e6)
        })
        .collect();
    let costly = match p.noise_weights.iter().position(|w| *w > 0.0) {
        Some(0) => "noise on accel X costly",
        Some(1) => "noise on accel Y costly",
        Some(2) => "noise on accel Z costly",
        _ => "minimum thrust",
    };
    format!(
        "  {:>4.0}% of the time: square couples {}, {:.0}% of the group, {costly}",
        fraction * 100.0,
        parts.join(", "),
        p.share * 100.0
    )
}

fn print_design(d: &Design, out: Option<&PathBuf>) -> Result<(), CliError> {
    let s = &d.schedule;
    println!(
        "design: {} phases probed, {} within the tilt limit",
        d.probes, d.probes_admissible
    );
    for (p, f) in s.phases.iter().zip(s.fractions.iter()) {
        println!("{}", phase_line(p, *f));
    }
    let v = |x: [f64; 3]| format!("[{:7.2}, {:7.2}, {:7.2}]", x[0], x[1], x[2]);
    println!(
        "predicted bound  {} um, RMS {:.2} um",
        v(s.predicted_um),
        s.predicted_rms_um
    );
    println!(
        "flown bound      {} um, RMS {:.2} um (seed {}, {:.0} s)",
        v(d.flown_bound_um),
        d.flown_bound_rms_um,
        d.scenario.seed,
        d.scenario.duration_s
    );
    println!(
        "max beam tilt of the flight {:.2} nrad (limit 10 nrad)",
        d.flown_max_tilt_nrad
    );
    let fp = &d.force_probe;
    println!(
        "net-force channel alone over the whole time {} um (probe tilt {:.2} nrad)",
        v(fp.alone_um),
        fp.max_tilt_nrad
    );
    match &d.best_shared {
        Some(b) if s.force_fraction > 0.0 => println!(
            "flown with {:.0}% of the time on the net-force channel",
            100.0 * b.force_fraction
        ),
        Some(b) => println!(
            "best schedule sharing time with it: {:.0}% on the net-force channel, predicted {} um, RMS {:.2} um: not used",
            100.0 * b.force_fraction,
            v(b.predicted_um),
            b.predicted_rms_um
        ),
        None => println!("net-force channel not used: its probe left the tilt limit"),
    }
    if let Some(p) = out {
        println!("scenario '{}' written to {}", d.scenario.name, p.display());
    }
    Ok(())
}

/// `comcal design`.
pub fn run_design(a: &DesignArgs) -> Result<ExitCode, CliError> {
    let req = check(a)?;
    // Opened first: an unwritable output fails before a minute of work.
    let file = a.out.as_deref().map(AtomicFile::create).transpose()?;
    let base = design::base_scenario(&req);
    let phases = design::candidate_phases(&base.truth.primary.thrusters, base.truth.constellation)?;
    let n = phases.len();
    eprintln!(
        "comcal design: {:.1} uN thrust noise, {:.0} s, {n} phases probed for {:.0} s each, seed {}",
        a.thrust_noise_un, a.duration_s, a.probe_s, a.seed
    );
    let bar = progress_bar(n as u64, a.quiet, "probing");
    let d = design::design(&req, &phases, &|| bar.inc(1))?;
    bar.finish_and_clear();
    if let Some(mut f) = file {
        f.write_all(d.scenario.to_toml()?.as_bytes())
            .map_err(|e| err(format!("writing the scenario: {e}")))?;
        f.commit()?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&d)?);
    } else {
        print_design(&d, a.out.as_ref())?;
    }
    Ok(ExitCode::SUCCESS)
}
