//! `comcal estimate FILE`: the flight software's estimator and the host
//! methods on a telemetry CSV (docs/telemetry-format.md).

use super::error::CliError;
use super::overrides::FloatArg;
use super::print::v3;
use crate::ground::timeseries::write_timeseries;
use crate::ground::{estimate, read_telemetry, GroundEstimate, Telemetry};
use crate::output::{check_distinct, check_output};
use std::path::PathBuf;
use std::process::ExitCode;

/// `comcal estimate` arguments, as clap parses them.
#[derive(clap::Args, Debug, Clone)]
pub struct EstimateRequest {
    /// Telemetry CSV (`comcal run --export-telemetry FILE`, or the same
    /// columns from elsewhere: docs/telemetry-format.md).
    pub file: PathBuf,
    /// Print the summary as one JSON object on stdout: the flight
    /// software's `estimate_um` and `sigma_um` at the top level, the host
    /// methods under `methods`.
    #[arg(long)]
    pub json: bool,
    /// Write the estimate's history here as CSV: per estimate frame the
    /// estimate and 1-sigma (um), each model's test ratio and gate counts,
    /// and the primary's largest measured tilt since the row before (nrad).
    #[arg(long, value_name = "FILE.csv")]
    pub timeseries: Option<PathBuf>,
    /// Run the flight software's estimator in this float type instead of
    /// the one the telemetry was flown with: the same samples through both
    /// precisions, so the difference is what the precision costs.
    #[arg(long, value_name = "f32|f64")]
    pub float: Option<FloatArg>,
}

/// Summary keys that only the truth knows: left out of `estimate --json`
/// (the error ones too, unless the file carries the true offset).
const TRUTH_ONLY: [&str; 13] = [
    "bound_um",
    "bound_rms_um",
    "max_tilt_nrad",
    "max_relative_nrad",
    "samples_over_limit",
    "over_limit_s",
    "beams",
    "worst_beam",
    "links_relative",
    "link",
    "secondary_frames_rejected",
    "clamped_commands",
    "min_margin_nrad",
];

/// `comcal estimate`.
pub fn estimate_cmd(req: &EstimateRequest) -> Result<ExitCode, CliError> {
    if let Some(p) = &req.timeseries {
        check_output("--timeseries", p)?;
        check_distinct(&[req.file.as_path()], &[p.as_path()])?;
    }
    let mut t = read_telemetry(&req.file)?;
    let flown = t.scenario.onboard.float;
    if let Some(f) = req.float {
        t.scenario.onboard.float = f.into();
    }
    eprintln!(
        "comcal estimate: {}, scenario '{}', fsw {} (flown {flown}), {} rows",
        req.file.display(),
        t.scenario.name,
        t.scenario.onboard.float,
        t.rows.len()
    );
    let g = estimate(&t)?;
    let status = &g.summary.status;
    if req.json {
        println!("{}", serde_json::to_string(&estimate_json(&g, &req.file)?)?);
    } else if status.is_ok() {
        print_estimate(&g, &t)?;
    }
    if !status.is_ok() {
        eprintln!(
            "comcal estimate: {status} (exit {}); no estimate is reported",
            status.exit_code()
        );
        return Ok(ExitCode::from(status.exit_code()));
    }
    if let Some(p) = &req.timeseries {
        let two = t.scenario.truth.constellation.craft_count() > 2;
        let tilt = crate::ground::timeseries::measured(&g.sensor_tilt_nrad, two);
        write_timeseries(p, &g.estimates, &tilt)?;
        eprintln!("time series: {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The run's summary object less what only the truth knows, with the
/// host methods beside it.
pub fn estimate_json(
    g: &GroundEstimate,
    file: &std::path::Path,
) -> Result<serde_json::Value, CliError> {
    let mut v = serde_json::to_value(&g.summary)?;
    if let Some(o) = v.as_object_mut() {
        for k in TRUTH_ONLY {
            o.remove(k);
        }
        if !g.truth_known {
            for k in ["truth_um", "error_um", "rms_error_um"] {
                o.remove(k);
            }
            for m in ["accel_model", "dynamics_model"] {
                if let Some(mo) = o.get_mut(m).and_then(|x| x.as_object_mut()) {
                    mo.remove("error_um");
                }
            }
        }
        o.insert("telemetry".into(), file.display().to_string().into());
        o.insert("primary_rows".into(), g.primary_rows.into());
        let mut methods = serde_json::Map::new();
        for (m, r) in &g.methods {
            let val = match r {
                Ok(e) => serde_json::json!({
                    "title": m.title(),
                    "estimate_um": e.d_um,
                    "sigma_um": e.sigma_um,
                    "samples_used": e.samples_used,
                    "samples_rejected": e.samples_rejected,
                }),
                Err(why) => serde_json::json!({ "title": m.title(), "error": why }),
            };
            methods.insert(m.key().into(), val);
        }
        o.insert("methods".into(), methods.into());
    }
    Ok(v)
}

fn print_estimate(g: &GroundEstimate, t: &Telemetry) -> Result<(), CliError> {
    let r = &g.summary;
    println!(
        "scenario {}  fsw {}  (from the telemetry CSV)",
        r.scenario, r.fsw_float
    );
    println!("COM offset (body X, Y, Z), um:");
    println!("  fused estimate   {}", v3(r.estimate_um));
    if g.truth_known {
        println!(
            "  truth            {} (the file's truth_com_offset_um)",
            v3(r.truth_um)
        );
        println!("  error            {}", v3(r.error_um));
    }
    println!("  1-sigma          {}", v3(r.sigma_um));
    if g.truth_known {
        println!("  RMS error        {:.2} um", r.rms_error_um);
    }
    super::print::print_models(r)?;
    if !r.innovations_fit {
        println!(
            "  WARNING: the filter's innovations stopped fitting: {:.1}% of the samples rejected over one window; the estimate and its sigma are suspect",
            100.0 * r.max_window_rejection_fraction
        );
    }
    println!("host methods on the same telemetry (um):");
    for (m, res) in &g.methods {
        match res {
            Ok(e) => println!(
                "  {}\n    estimate {}  1-sigma {}",
                m.title(),
                v3(e.d_um),
                v3(e.sigma_um)
            ),
            Err(why) => println!("  {}: failed: {why}", m.title()),
        }
    }
    println!(
        "frames: {} rows of the primary over {:.1} s; sent {}, received {}, rejected {}",
        g.primary_rows, r.sim_s, r.frames_sent, r.frames_received, r.frames_rejected
    );
    println!(
        "thrusters: {} commands saturated (wrench scaled by the allocator), mean excitation scale {:.3}",
        r.saturated_commands, r.mean_excitation_scale
    );
    let _ = t;
    Ok(())
}
