//! The cells of the result tables: which scenario each flies and which
//! rows (method and label) it reports.

use super::{labels, Cell, ExperimentsError, Plan, RowSpec, Source, Table, TABLE5_BASE};
use crate::scenario::Scenario;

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
        let designed = builtin(&format!("optimal-{}", name.trim_start_matches("table4-")))?;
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
    let literal = builtin(&format!("{TABLE5_BASE}-paper-algorithm"))?;
    let no_outlier = builtin(&format!("{TABLE5_BASE}-no-outlier-removal"))?;
    let no_drift = builtin(&format!("{TABLE5_BASE}-no-drift-removal"))?;
    let grace = builtin(&format!("{TABLE5_BASE}-grace-large"))?;
    let designed = builtin(&format!("optimal-{TABLE5_BASE}"))?;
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
