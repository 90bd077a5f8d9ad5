//! `comcal design`: find the excitation that minimises the predicted bound
//! and write it as a scenario.

use super::error::{err, CliError};
use super::progress::progress_bar;
use crate::design::{self, Design, DesignRequest, Phase};
use crate::output::{check_output, AtomicFile};
use protocol::units::{N_PER_UN, RAD_PER_NRAD, UN_PER_N};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// `comcal design` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct DesignArgs {
    /// Thrust noise per firing thruster, uN.
    #[arg(
        long,
        value_name = "X",
        default_value_t = 0.3,
        allow_negative_numbers = true
    )]
    pub thrust_noise_un: f64,
    /// Maneuver duration, s.
    #[arg(
        long = "duration",
        value_name = "S",
        default_value_t = 3600.0,
        allow_negative_numbers = true
    )]
    pub duration_s: f64,
    /// Simulated length of each phase probe, s.
    #[arg(
        long = "probe",
        value_name = "S",
        default_value_t = 200.0,
        allow_negative_numbers = true
    )]
    pub probe_s: f64,
    /// Largest true beam tilt a probe may show, nrad (the 10 nrad cone less
    /// the jitter a longer flight adds).
    #[arg(
        long,
        value_name = "NRAD",
        default_value_t = 8.0,
        allow_negative_numbers = true
    )]
    pub tilt_limit_nrad: f64,
    /// Seed of the probes and of the verifying flight.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Name of the scenario written.
    #[arg(long, default_value = "designed")]
    pub name: String,
    /// Write the scenario TOML here (`comcal run --scenario FILE` reads it).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the design as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Design for the three-spacecraft triangle: the primary keeps two
    /// links, so roll (which tilts the second beam) is bounded by the cone
    /// too and flies at the short periods pitch and yaw do; every beam of
    /// every spacecraft must stay in the cone.
    #[arg(long)]
    pub triangle: bool,
    /// Search schedules with both channels at once as well: phases whose
    /// couples fly beside a net force along one axis (the
    /// attitude-response model on), probed as long as the net-force
    /// channel's probe.
    #[arg(long)]
    pub both: bool,
    /// Keys of the paper's scenario the design starts from (the options
    /// above are set after them and win).
    #[command(flatten)]
    pub set: super::overrides::SetArgs,
}

/// The design request the arguments ask for; a value out of range is
/// refused naming its flag and range.
pub fn design_request(a: &DesignArgs) -> Result<DesignRequest, CliError> {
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
        thrust_noise_n: a.thrust_noise_un * N_PER_UN,
        duration_s: a.duration_s,
        probe_s: a.probe_s,
        tilt_limit_rad: a.tilt_limit_nrad * RAD_PER_NRAD,
        seed: a.seed,
        name: a.name.clone(),
        constellation: if a.triangle {
            crate::truth::Constellation::Triangle
        } else {
            crate::truth::Constellation::Pair
        },
        base: if a.set.settings.is_empty() {
            None
        } else {
            Some(a.set.apply(&crate::scenario::paper())?)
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
            format!("{n} {:.1} uN m at {period_s:.1} s", a * UN_PER_N)
        })
        .collect();
    let costly = match p.noise_weights.iter().position(|w| *w > 0.0) {
        Some(0) => "noise on accel X costly",
        Some(1) => "noise on accel Y costly",
        Some(2) => "noise on accel Z costly",
        _ => "minimum thrust",
    };
    let force = match p.force_n.iter().position(|f| *f > 0.0) {
        Some(k) => format!(
            ", with {:.1} uN along {} ({:.0} s square)",
            p.force_n.get(k).copied().unwrap_or(0.0) * UN_PER_N,
            ["X", "Y", "Z"].get(k).copied().unwrap_or("?"),
            crate::scenario::NET_FORCE_PERIOD_S
        ),
        None => String::new(),
    };
    format!(
        "  {:>4.0}% of the time: square couples {}, {:.0}% of the group, {costly}{force}",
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
    let req = design_request(a)?;
    // Opened first: an unwritable output fails before a minute of work.
    if let Some(p) = &a.out {
        check_output("--out", p)?;
    }
    let file = a.out.as_deref().map(AtomicFile::create).transpose()?;
    let base = design::base_scenario(&req);
    let phases = design::search_phases(
        &base.truth.primary.thrusters,
        base.truth.constellation,
        a.both,
    )?;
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
