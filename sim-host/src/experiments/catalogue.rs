//! The cells of the result tables: which scenario each flies and which
//! rows (method and label) it reports.

use super::{labels, Cell, ExperimentsError, Plan, RowSpec, Source, Table, TABLE5_BASE};
use crate::scenario::Scenario;
use protocol::Waveform;

fn builtin(name: &str) -> Result<Scenario, ExperimentsError> {
    crate::scenario::builtins()
        .into_iter()
        .find(|s| s.name == name)
        .ok_or_else(|| ExperimentsError::MissingScenario(name.into()))
}

fn row(label: &str, source: Source) -> RowSpec {
    RowSpec {
        label: label.into(),
        source,
    }
}

fn cell(key: &str, table: Table, scenario: Scenario, rows: Vec<RowSpec>) -> Cell {
    Cell {
        key: key.into(),
        table,
        scenario,
        rows,
    }
}

/// The excitation of the GRACE-style row: every axis driven at the
/// thrusters' couple authority with a long period, the pointing limit and
/// the MPC off. What the 10 nrad limit costs is this row against the
/// designed maneuver; its tilt is what the accuracy would take.
fn grace_large(base: &Scenario) -> Scenario {
    let mut s = base.clone();
    s.name = format!("{}-grace-large", base.name);
    s.description = "Large maneuver with no pointing limit: 2e-4 N m square couples on every axis at once, 60/70/80 s periods started a quarter period in, MPC off".into();
    for (k, x) in s.onboard.excitation.iter_mut().enumerate() {
        x.waveform = Waveform::Square;
        x.amplitude = 2.0e-4;
        x.period_s = 60.0 + 10.0 * k as f64;
        // A quarter period in: the square starts with half a swing, so the
        // rate it builds has zero mean and the angle stays bounded (from
        // phase 0 the body would drift by tau T / (4 J) per second).
        x.phase_rad = std::f64::consts::FRAC_PI_2;
        x.start_s = 20.0;
        x.ramp_s = 0.0;
    }
    s.onboard.windows.clear();
    s.onboard.mpc_enabled = false;
    // The cone is the pointing limit the loop and the figures use; the
    // maneuver is allowed to leave it by orders of magnitude.
    s.onboard.theta_max_rad = 1e-3;
    s
}

/// The cells of the plan, in table order.
pub fn cells(plan: &Plan) -> Result<Vec<Cell>, ExperimentsError> {
    let mut v = Vec::new();
    v.extend(table1_cells()?);
    v.extend(table3_cells()?);
    v.extend(table4_cells()?);
    v.extend(table5_cells()?);
    for c in &mut v {
        if let Some(d) = plan.duration_s {
            c.scenario.duration_s = d;
        }
        c.scenario
            .validate()
            .map_err(|e| ExperimentsError::Scenario(c.key.clone(), e.to_string()))?;
    }
    Ok(v)
}

/// Table 1: the paper's three waveforms.
fn table1_cells() -> Result<Vec<Cell>, ExperimentsError> {
    use Source::*;
    let mut v = Vec::new();
    for (key, name) in [
        ("t1-sine", "table1-sine"),
        ("t1-cosine", "table1-cosine"),
        ("t1-square", "table1-square"),
    ] {
        let wave = name.trim_start_matches("table1-");
        v.push(cell(
            key,
            Table::Table1,
            builtin(name)?,
            vec![row(wave, Fused)],
        ));
    }
    Ok(v)
}

/// Table 3: the paper's design and the designed maneuver at each thrust
/// noise, then both in the triangle.
fn table3_cells() -> Result<Vec<Cell>, ExperimentsError> {
    use Source::*;
    let mut v = Vec::new();
    for (paper, designed) in [
        ("table3-0.3un", "optimal"),
        ("table3-0.8un", "optimal-0.8un"),
        ("table3-1.5un", "optimal-1.5un"),
    ] {
        v.push(cell(
            &format!("t3-{paper}"),
            Table::Table3,
            builtin(paper)?,
            vec![row(labels::PAPER_DESIGN, Fused)],
        ));
        v.push(cell(
            &format!("t3-{designed}"),
            Table::Table3,
            builtin(designed)?,
            vec![row(labels::DESIGNED, Fused)],
        ));
    }
    // The whole constellation: every beam of three spacecraft in the cone.
    for (key, name, label) in [
        (
            "t3-paper-triangle",
            "paper-triangle",
            labels::PAPER_TRIANGLE,
        ),
        (
            "t3-optimal-triangle",
            "optimal-triangle",
            labels::DESIGNED_TRIANGLE,
        ),
    ] {
        v.push(cell(
            key,
            Table::Table3,
            builtin(name)?,
            vec![row(label, Fused)],
        ));
    }
    Ok(v)
}

/// Table 4: both at each COM offset.
fn table4_cells() -> Result<Vec<Cell>, ExperimentsError> {
    use Source::*;
    let mut v = Vec::new();
    for name in ["table4-neg150", "table4-250", "table4-mixed"] {
        let paper = builtin(name)?;
        let mut designed = builtin("optimal")?;
        designed.truth.primary.com_offset_m = paper.truth.primary.com_offset_m;
        designed.name = format!("optimal-{}", name.trim_start_matches("table4-"));
        v.push(cell(
            &format!("t4-{name}"),
            Table::Table4,
            paper,
            vec![row(labels::PAPER_DESIGN, Fused)],
        ));
        v.push(cell(
            &format!("t4-{}", designed.name),
            Table::Table4,
            designed,
            vec![row(labels::DESIGNED, Fused)],
        ));
    }
    Ok(v)
}

/// Table 5: the methods side by side on the base scenario, the paper's
/// algorithm, the ablations, the large GRACE-style maneuver and the
/// designed one.
fn table5_cells() -> Result<Vec<Cell>, ExperimentsError> {
    use Source::*;
    let mut v = Vec::new();
    let base = builtin(TABLE5_BASE)?;
    let [literal, no_outlier, no_drift, designed] = table5_variants(&base)?;
    let grace = grace_large(&base);
    v.push(cell(
        "t5-base",
        Table::Table5,
        base,
        vec![
            row(labels::FUSION, Fused),
            row("accelerometer model alone", AccelModel),
            row("dynamics model alone", DynamicsModel),
            row(
                "batch least squares (GRACE-style), measured angular acceleration",
                BatchLeastSquaresMeasured,
            ),
            row(
                "batch least squares (GRACE-style), angular acceleration from the commanded torque",
                BatchLeastSquares,
            ),
            row(
                "Kalman filter + RTS smoother + chi-square elimination (Taiji-1-style)",
                EkfRtsSmoother,
            ),
        ],
    ));
    v.push(cell(
        "t5-paper-algorithm",
        Table::Table5,
        literal,
        vec![row(labels::PAPER_LITERAL, Fused)],
    ));
    v.push(cell(
        "t5-no-outlier-removal",
        Table::Table5,
        no_outlier,
        vec![row("comcal fusion without outlier removal", Fused)],
    ));
    v.push(cell(
        "t5-no-drift-removal",
        Table::Table5,
        no_drift,
        vec![row(
            "comcal fusion without drift removal (no alpha t, constant bias)",
            Fused,
        )],
    ));
    v.push(cell(
        "t5-grace-large",
        Table::Table5,
        grace,
        vec![
            row(labels::GRACE_LARGE, BatchLeastSquares),
            row("comcal fusion, large maneuver, no pointing limit", Fused),
        ],
    ));
    v.push(cell(
        "t5-designed",
        Table::Table5,
        designed,
        vec![row(labels::DESIGNED_T5, Fused)],
    ));
    Ok(v)
}

/// The variants of table 5's base: the paper's algorithm on it, without
/// outlier removal, without drift removal, and the designed maneuver on
/// its glitches.
fn table5_variants(base: &Scenario) -> Result<[Scenario; 4], ExperimentsError> {
    let mut literal = base.clone();
    literal.name = format!("{TABLE5_BASE}-paper-algorithm");
    {
        let p = builtin("paper-literal")?.onboard;
        let o = &mut literal.onboard;
        o.omega_dot_source = p.omega_dot_source;
        o.dyn_omega_dot_source = p.dyn_omega_dot_source;
        o.per_sample_inversion = p.per_sample_inversion;
        o.fusion = p.fusion;
    }
    let mut no_outlier = base.clone();
    no_outlier.name = format!("{TABLE5_BASE}-no-outlier-removal");
    no_outlier.onboard.outlier_significance = 0.0;
    let mut no_drift = base.clone();
    no_drift.name = format!("{TABLE5_BASE}-no-drift-removal");
    // Eq. 49 without its `alpha t`: the drift state pinned at zero and the
    // bias held constant (a walking bias would follow a drift).
    no_drift.onboard.prior_sigma_drift_m_s3 = 1e-20;
    no_drift.onboard.accel_bias_walk_m_s2_rt_s = 0.0;
    let mut designed = builtin("optimal")?;
    designed.name = format!("optimal-{TABLE5_BASE}");
    designed.truth.noise.accel_glitch_rate = base.truth.noise.accel_glitch_rate;
    designed.truth.noise.accel_glitch_m_s2 = base.truth.noise.accel_glitch_m_s2;
    Ok([literal, no_outlier, no_drift, designed])
}
