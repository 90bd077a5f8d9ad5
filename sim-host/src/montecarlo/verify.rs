//! A shard checked against itself before it is merged: its scenario text
//! against its own fields, and every run's derived figures re-derived from
//! the run's own fields by the expressions the run computed them with (the
//! JSON round trip is exact: serde_json's `float_roundtrip`), so an edited
//! summary contradicts itself or its shard.

use crate::bound::rms3;
use crate::report::{health_names, worst_beam, BeamReport, InjectedFault, ModelSummary};
use crate::report::{RunSummary, MISFIT_FACTOR};
use crate::scenario::Scenario;
use protocol::units::{NRAD_PER_RAD, NS_PER_S, UM_PER_M};

use super::campaign::{RunRecord, Shard};

/// What a shard's scenario fixes for every one of its runs.
#[derive(Debug)]
pub(super) struct Expected {
    name: String,
    float: String,
    sim_s: f64,
    truth_um: [f64; 3],
    theta_max_nrad: f64,
    outlier_significance: f64,
    beams: Vec<String>,
    injected: Vec<InjectedFault>,
}

/// The simulated time of a run of `s`: the expression `sil::simulate`
/// reports (whole steps, whole nanoseconds), whether the run ended early
/// or not.
fn simulated_s(s: &Scenario) -> f64 {
    let dt_ns = (s.truth.dt_s * NS_PER_S).round() as u64;
    let steps = (s.duration_s / s.truth.dt_s).round() as u64;
    (steps * dt_ns) as f64 * 1e-9
}

/// What the shard's recorded scenario fixes, or why the shard contradicts
/// its own scenario text.
pub(super) fn expected(shard: &Shard) -> Result<Expected, String> {
    let s = Scenario::from_toml(&shard.scenario_toml)
        .map_err(|e| format!("its scenario_toml is not a valid scenario: {e}"))?;
    if s.onboard.float != shard.fsw_float {
        return Err(format!(
            "fsw_float says {} but its own scenario_toml says onboard.float = \"{}\"",
            shard.fsw_float, s.onboard.float
        ));
    }
    if s.name != shard.scenario {
        return Err(format!(
            "scenario says '{}' but its own scenario_toml names '{}'",
            shard.scenario, s.name
        ));
    }
    if s.seed != shard.campaign_seed {
        return Err(format!(
            "campaign_seed says {} but its own scenario_toml has seed = {}",
            shard.campaign_seed, s.seed
        ));
    }
    let beams = crate::truth::World::new(&s.truth, s.seed)
        .map_err(|e| format!("its scenario_toml does not build a world: {e}"))?
        .beam_names()
        .iter()
        .map(|b| (*b).to_string())
        .collect();
    Ok(Expected {
        name: s.name.clone(),
        float: s.onboard.float.to_string(),
        sim_s: simulated_s(&s),
        truth_um: s.truth.primary.com_offset_m.map(|x| x * UM_PER_M),
        theta_max_nrad: s.onboard.theta_max_rad * NRAD_PER_RAD,
        outlier_significance: s.onboard.outlier_significance,
        beams,
        injected: s.truth.faults.iter().map(InjectedFault::of).collect(),
    })
}

/// The index range a shard records, checked against its runs: each index
/// of `[A, B)` exactly once, no other.
pub(super) fn check_range(shard: &Shard) -> Result<(), String> {
    let [a, b] = shard.seed_range;
    if b <= a {
        return Err(format!("seed_range {a}..{b} is empty"));
    }
    if let Some(r) = shard.runs.iter().find(|r| r.index < a || r.index >= b) {
        return Err(format!(
            "run {} is outside its seed_range {a}..{b}",
            r.index
        ));
    }
    if shard.runs.len() as u64 != b - a {
        return Err(format!(
            "its seed_range {a}..{b} holds {} runs, the shard {}",
            b - a,
            shard.runs.len()
        ));
    }
    Ok(())
}

/// Every relation of one run's summary to itself and to its shard, or the
/// first one that fails, naming the field.
pub(super) fn check_run(e: &Expected, r: &RunRecord) -> Result<(), String> {
    let s = &r.summary;
    identity(e, s)?;
    estimates(s)?;
    pointing(e, s)?;
    histograms(r)?;
    counts(e, s)
}

/// A run's tilt histograms against its beams: one a beam (or none, from a
/// record that predates them), every beam over the same samples, each
/// beam's highest bin the one of its worst tilt (the merged percentile is
/// capped at that tilt, so a histogram with a higher bin would overstate
/// nothing but one with a lower would be of other samples).
fn histograms(r: &RunRecord) -> Result<(), String> {
    let h = &r.tilt_histograms;
    let beams = &r.summary.beams;
    if h.is_empty() {
        return Ok(());
    }
    if h.len() != beams.len() {
        return Err(format!(
            "tilt_histograms: {} for {} beams",
            h.len(),
            beams.len()
        ));
    }
    let n = h.first().map_or(0, |x| x.samples());
    for (x, b) in h.iter().zip(beams) {
        if x.samples() != n || n == 0 {
            return Err(format!(
                "tilt_histograms: beam {} counts {} samples, beam {} {n}",
                b.beam,
                x.samples(),
                beams.first().map_or("", |b| b.beam.as_str())
            ));
        }
        let top = x.counts.keys().next_back().copied().unwrap_or(0);
        let bin = (b.max_tilt_nrad * crate::tilt_histogram::BINS_PER_NRAD).floor() as u32;
        if top != bin {
            return Err(format!(
                "tilt_histograms: beam {}'s highest bin is {top}, its max_tilt_nrad {} is in bin {bin}",
                b.beam, b.max_tilt_nrad
            ));
        }
    }
    Ok(())
}

/// The run is one of the shard's: scenario, float type, duration, truth,
/// faults flown.
fn identity(e: &Expected, s: &RunSummary) -> Result<(), String> {
    if s.scenario != e.name {
        return Err(format!(
            "scenario '{}' is not the shard's '{}'",
            s.scenario, e.name
        ));
    }
    if s.fsw_float != e.float {
        return Err(format!(
            "fsw_float {} is not the shard's {}",
            s.fsw_float, e.float
        ));
    }
    if s.sim_s != e.sim_s {
        return Err(format!(
            "sim_s = {} is not the {} s the shard's scenario simulates",
            s.sim_s, e.sim_s
        ));
    }
    if s.truth_um != e.truth_um {
        return Err(format!(
            "truth_um {:?} is not the shard's scenario's offset {:?}",
            s.truth_um, e.truth_um
        ));
    }
    if s.faults.injected != e.injected {
        return Err("faults.injected are not the faults the shard's scenario flies".into());
    }
    Ok(())
}

/// Each estimate's error is its estimate minus the truth, the RMS figures
/// are the RMS of their vectors, an ok run's sigma is positive.
fn estimates(s: &RunSummary) -> Result<(), String> {
    let fused = ModelSummary {
        estimate_um: s.estimate_um,
        error_um: s.error_um,
        sigma_um: s.sigma_um,
    };
    for (name, m) in [
        ("", &fused),
        ("accel_model.", &s.accel_model),
        ("dynamics_model.", &s.dynamics_model),
    ] {
        for i in 0..3 {
            let d = m.estimate_um[i] - s.truth_um[i];
            if m.error_um[i] != d {
                return Err(format!(
                    "{name}error_um[{i}] = {} is not {name}estimate_um[{i}] - truth_um[{i}] = {d}",
                    m.error_um[i]
                ));
            }
            let least = if name.is_empty() {
                f64::MIN_POSITIVE
            } else {
                0.0
            };
            if s.status.is_ok() && m.sigma_um[i] < least {
                return Err(format!(
                    "{name}sigma_um[{i}] = {} in an ok run: a sigma is {}",
                    m.sigma_um[i],
                    if name.is_empty() {
                        "positive"
                    } else {
                        "never negative"
                    }
                ));
            }
        }
    }
    let rms = (s.error_um.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt();
    if s.rms_error_um != rms {
        return Err(format!(
            "rms_error_um = {} is not the RMS of error_um, {rms}",
            s.rms_error_um
        ));
    }
    if s.bound_rms_um != rms3(s.bound_um) {
        return Err(format!(
            "bound_rms_um = {} is not the RMS of bound_um, {}",
            s.bound_rms_um,
            rms3(s.bound_um)
        ));
    }
    if let Some(i) = (0..3).find(|&i| s.bound_um[i] < 0.0) {
        return Err(format!("bound_um[{i}] = {} is negative", s.bound_um[i]));
    }
    if s.status.is_ok() && s.updates_accel == 0 {
        return Err(
            "status ok with updates_accel = 0: an ok run's accelerometer model accepted samples"
                .into(),
        );
    }
    Ok(())
}

/// Whether the tilt of a beam and its samples over theta_max agree: a
/// sample is over when its tilt in rad is; scaling to nrad keeps the order,
/// so only a tilt equal to the limit in nrad is undecided.
fn over_agrees(tilt_nrad: f64, samples_over: u64, limit_nrad: f64) -> Result<(), String> {
    if tilt_nrad > limit_nrad && samples_over == 0 {
        return Err(format!(
            "max_tilt_nrad = {tilt_nrad} is over theta_max ({limit_nrad} nrad) with 0 samples_over_limit"
        ));
    }
    if tilt_nrad < limit_nrad && samples_over > 0 {
        return Err(format!(
            "max_tilt_nrad = {tilt_nrad} is under theta_max ({limit_nrad} nrad) with {samples_over} samples_over_limit"
        ));
    }
    if tilt_nrad < 0.0 {
        return Err(format!("max_tilt_nrad = {tilt_nrad} is negative"));
    }
    Ok(())
}

/// First and last time over the limit of `beams`, merged as the run notes
/// them.
fn times(beams: &[&BeamReport]) -> Option<[f64; 2]> {
    beams
        .iter()
        .filter_map(|b| b.over_limit_s)
        .reduce(|a, b| [a[0].min(b[0]), a[1].max(b[1])])
}

/// Every beam of the scenario, each consistent with the limit, and the
/// per-spacecraft figures the worst and the sums of them.
fn pointing(e: &Expected, s: &RunSummary) -> Result<(), String> {
    let names: Vec<&str> = s.beams.iter().map(|b| b.beam.as_str()).collect();
    if names != e.beams {
        return Err(format!(
            "beams {names:?} are not the beams of the shard's scenario {:?}",
            e.beams
        ));
    }
    for b in &s.beams {
        over_agrees(b.max_tilt_nrad, b.samples_over_limit, e.theta_max_nrad)
            .map_err(|why| format!("beam {}: {why}", b.beam))?;
        let ok = match b.over_limit_s {
            None => b.samples_over_limit == 0,
            Some([first, last]) => b.samples_over_limit > 0 && 0.0 <= first && first <= last,
        };
        if !ok {
            return Err(format!(
                "beam {}: over_limit_s {:?} does not fit {} samples_over_limit",
                b.beam, b.over_limit_s, b.samples_over_limit
            ));
        }
    }
    // The primary's beams are those its telescopes send (`A->`).
    let (primary, others): (Vec<&BeamReport>, Vec<&BeamReport>) =
        s.beams.iter().partition(|b| b.beam.starts_with("A->"));
    let worst = |v: &[&BeamReport]| v.iter().map(|b| b.max_tilt_nrad).fold(0.0, f64::max);
    let tilt = s.max_tilt_nrad;
    if tilt.primary != worst(&primary) || tilt.secondary != worst(&others) {
        return Err(format!(
            "max_tilt_nrad {}/{} is not the worst of its beams, {}/{}",
            tilt.primary,
            tilt.secondary,
            worst(&primary),
            worst(&others)
        ));
    }
    let total: u64 = s.beams.iter().map(|b| b.samples_over_limit).sum();
    if s.samples_over_limit != total {
        return Err(format!(
            "samples_over_limit = {} is not the sum over its beams, {total}",
            s.samples_over_limit
        ));
    }
    if s.over_limit_s.primary != times(&primary) || s.over_limit_s.secondary != times(&others) {
        return Err("over_limit_s is not the first and last time of its beams".into());
    }
    if s.worst_beam != worst_beam(&s.beams) {
        return Err(format!(
            "worst_beam '{}' is not the beam with the largest tilt, '{}'",
            s.worst_beam,
            worst_beam(&s.beams)
        ));
    }
    Ok(())
}

/// The counters and flags derived from others.
fn counts(e: &Expected, s: &RunSummary) -> Result<(), String> {
    let rejected: u64 = s.rejected_by_reason.values().sum();
    if s.frames_rejected != rejected {
        return Err(format!(
            "frames_rejected = {} is not the sum of rejected_by_reason, {rejected}",
            s.frames_rejected
        ));
    }
    if s.fsw_health_flags != health_names(s.fsw_health) {
        return Err(format!(
            "fsw_health_flags {:?} are not the names of fsw_health = {}",
            s.fsw_health_flags, s.fsw_health
        ));
    }
    if let Some(f) = s
        .fsw_health_flags
        .iter()
        .find(|f| !s.fsw_health_seen.contains(f))
    {
        return Err(format!(
            "fsw_health_flags has {f}, fsw_health_seen does not"
        ));
    }
    let n = f64::from(s.updates_accel) + f64::from(s.outliers_accel);
    let fraction = if n > 0.0 {
        f64::from(s.outliers_accel) / n
    } else {
        0.0
    };
    if s.gate_rejection_fraction != fraction {
        return Err(format!(
            "gate_rejection_fraction = {} is not outliers_accel over all samples, {fraction}",
            s.gate_rejection_fraction
        ));
    }
    let fit = e.outlier_significance <= 0.0
        || s.max_window_rejection_fraction <= MISFIT_FACTOR * e.outlier_significance;
    if s.innovations_fit != fit || !(0.0..=1.0).contains(&s.max_window_rejection_fraction) {
        return Err(format!(
            "innovations_fit = {} does not follow from max_window_rejection_fraction = {}",
            s.innovations_fit, s.max_window_rejection_fraction
        ));
    }
    if s.wall_s > 0.0 && s.sim_wall_ratio != s.sim_s / s.wall_s {
        return Err(format!(
            "sim_wall_ratio = {} is not sim_s / wall_s",
            s.sim_wall_ratio
        ));
    }
    Ok(())
}
