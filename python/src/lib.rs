//! `comcal._comcal`: the Rust half of the `comcal` Python package, thin
//! wrappers of sim-host's library. Each returns what the CLI's `--json`
//! prints (as its JSON text) and the time series as columns; the Python
//! half (`comcal/__init__.py`) makes results, numpy arrays and exceptions
//! of them. Every simulation runs with the GIL released.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use sim_host::cli::{self, DesignArgs, SetArgs};
use sim_host::ground::timeseries;
use sim_host::montecarlo;
use sim_host::scenario::text::{apply, every_key_table, from_table, Setting};
use sim_host::scenario::{builtins, Scenario};
use std::path::{Path, PathBuf};

mod convert;
use convert::{
    from_error, from_py, from_scenario, raise, scenario_error, table_from_py, table_to_py,
};

/// The time series as (column name, values) pairs.
type Columns = Vec<(String, Vec<f64>)>;

/// A run's outcome: its JSON, its time series, its status name and text,
/// and the exit code the CLI gives it.
type Outcome = (String, Columns, String, String, u8);

/// The scenario `spec` names (a built-in's name, a `.toml` path, or a dict
/// of its keys), with `set` applied key by key as `--set` applies them,
/// then `duration_s`, then checked whole.
fn resolve(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    set: Option<&Bound<'_, PyDict>>,
    duration_s: Option<f64>,
) -> PyResult<Scenario> {
    let mut s = if let Ok(d) = spec.downcast::<PyDict>() {
        from_table(&table_from_py("", d)?).map_err(|e| from_scenario(py, &e))?
    } else {
        let name: String = spec.extract()?;
        Scenario::load(&name).map_err(|e| from_scenario(py, &e))?
    };
    if let Some(set) = set {
        let mut table = every_key_table(&s).map_err(|e| from_scenario(py, &e))?;
        for (k, v) in set.iter() {
            let path: String = k.extract()?;
            let setting = Setting {
                value: from_py(&path, &v)?,
                path: path.clone(),
            };
            // Parsed after each, as `--set` does, so that a refusal is
            // pinned on its own key.
            let named = |e: sim_host::scenario::ScenarioError| match e {
                sim_host::scenario::ScenarioError::Invalid { .. } => from_scenario(py, &e),
                other => scenario_error(
                    py,
                    &format!("set {path}: {}", convert::chain(&other)),
                    Some(&path),
                    None,
                    Some(&v.to_string()),
                ),
            };
            apply(&mut table, &setting).map_err(named)?;
            s = from_table(&table).map_err(named)?;
        }
    }
    if let Some(d) = duration_s {
        s.duration_s = d;
    }
    s.validate().map_err(|e| from_scenario(py, &e))?;
    Ok(s)
}

/// The scenario as a dict with every key (what `comcal scenarios show`
/// prints).
#[pyfunction]
#[pyo3(signature = (spec, set=None, duration_s=None))]
fn scenario_table<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    set: Option<&Bound<'py, PyDict>>,
    duration_s: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let s = resolve(py, spec, set, duration_s)?;
    let t = every_key_table(&s).map_err(|e| from_scenario(py, &e))?;
    table_to_py(py, &t)
}

/// The scenario as TOML with every key, as `comcal scenarios show` prints
/// it (reads back as the same scenario).
#[pyfunction]
fn scenario_toml(py: Python<'_>, spec: &Bound<'_, PyAny>) -> PyResult<String> {
    let s = resolve(py, spec, None, None)?;
    s.to_toml_every_key().map_err(|e| from_scenario(py, &e))
}

/// The built-in scenarios' names.
#[pyfunction]
fn scenario_names() -> Vec<String> {
    builtins().into_iter().map(|s| s.name).collect()
}

fn json<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| from_error(py, &e))
}

/// Fly a scenario once.
#[pyfunction]
#[pyo3(signature = (spec, seed=None, duration_s=None, set=None))]
fn run(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    seed: Option<u64>,
    duration_s: Option<f64>,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<Outcome> {
    let mut s = resolve(py, spec, set, duration_s)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let opts = sim_host::sil::RunOptions {
        record_series: true,
        ..Default::default()
    };
    let r = py
        .allow_threads(|| sim_host::sil::run(&s, &opts))
        .map_err(|e| from_error(py, &e))?;
    let columns = r.series.as_ref().map_or_else(Vec::new, |series| {
        timeseries::columns(&series.estimates, &cli::run::truth_tilts(series))
    });
    let st = &r.summary.status;
    Ok((
        json(py, &r.summary)?,
        columns,
        st.name().into(),
        st.to_string(),
        st.exit_code(),
    ))
}

/// Refuse a run count the CLI refuses.
fn check_runs(py: Python<'_>, start: u64, stop: u64) -> PyResult<()> {
    let n = stop.saturating_sub(start);
    if stop > start && n <= cli::montecarlo::MAX_RUNS {
        return Ok(());
    }
    let allowed = format!("1 to {} runs in one call", cli::montecarlo::MAX_RUNS);
    Err(scenario_error(
        py,
        &format!("runs {start}..{stop}: must be {allowed}"),
        Some("runs"),
        Some(&allowed),
        Some(&n.to_string()),
    ))
}

/// Runs `runs` (start..stop) of the campaign of `seed`, the GIL released:
/// the scenario flown and its shard, for the shard and statistics calls.
fn fly_runs(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    seed: u64,
    runs: (u64, u64),
    duration_s: Option<f64>,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<(Scenario, montecarlo::Shard)> {
    check_runs(py, runs.0, runs.1)?;
    let s = resolve(py, spec, set, duration_s)?;
    let shard = py
        .allow_threads(|| montecarlo::campaign(&s, seed, runs, &|| {}))
        .map_err(|e| from_error(py, &e))?;
    Ok((s, shard))
}

/// Runs `start..stop` of the campaign of `seed` as a shard (the JSON that
/// `comcal montecarlo --out` writes).
#[pyfunction]
#[pyo3(signature = (spec, seed, start, stop, duration_s=None, set=None))]
fn montecarlo_shard(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    seed: u64,
    start: u64,
    stop: u64,
    duration_s: Option<f64>,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let (_, shard) = fly_runs(py, spec, seed, (start, stop), duration_s, set)?;
    serde_json::to_string_pretty(&shard).map_err(|e| from_error(py, &e))
}

/// The statistics of runs `start..stop` of the campaign of `seed` (what
/// `comcal montecarlo --json` prints).
#[pyfunction]
#[pyo3(signature = (spec, seed, start, stop, duration_s=None, set=None))]
fn montecarlo_stats(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    seed: u64,
    start: u64,
    stop: u64,
    duration_s: Option<f64>,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let (s, shard) = fly_runs(py, spec, seed, (start, stop), duration_s, set)?;
    json(py, &montecarlo::stats(&s.name, seed, &shard.runs))
}

/// Shards (each a name and its JSON text) merged with the checks of
/// `comcal montecarlo-merge`; their statistics as it prints them.
#[pyfunction]
fn montecarlo_merge(py: Python<'_>, shards: Vec<(String, String)>) -> PyResult<String> {
    let parsed: Result<Vec<(String, montecarlo::Shard)>, _> = shards
        .iter()
        .map(|(name, text)| {
            montecarlo::parse_shard(text, Path::new(name)).map(|s| (name.clone(), s))
        })
        .collect();
    let parsed = parsed.map_err(|e| raise(py, "MergeError", &convert::chain(&e), &[]))?;
    let st = py
        .allow_threads(|| montecarlo::merge(&parsed))
        .map_err(|e| raise(py, "MergeError", &convert::chain(&e), &[]))?;
    json(py, &st)
}

/// `comcal design`: its JSON and the designed scenario's keys.
#[pyfunction]
#[pyo3(signature = (thrust_noise_un=0.3, duration_s=3600.0, probe_s=200.0, tilt_limit_nrad=8.0, seed=2026, name="designed".to_string(), triangle=false, set=None, both=false))]
#[allow(clippy::too_many_arguments)]
fn design<'py>(
    py: Python<'py>,
    thrust_noise_un: f64,
    duration_s: f64,
    probe_s: f64,
    tilt_limit_nrad: f64,
    seed: u64,
    name: String,
    triangle: bool,
    set: Option<&Bound<'py, PyDict>>,
    both: bool,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    let mut settings = Vec::new();
    for (k, v) in set.into_iter().flat_map(|d| d.iter()) {
        let path: String = k.extract()?;
        settings.push(Setting {
            value: from_py(&path, &v)?,
            path,
        });
    }
    let args = DesignArgs {
        thrust_noise_un,
        duration_s,
        probe_s,
        tilt_limit_nrad,
        seed,
        name,
        out: None,
        json: true,
        quiet: true,
        triangle,
        both,
        set: SetArgs { settings },
    };
    let req = cli::design::design_request(&args).map_err(|e| from_error(py, e.as_ref()))?;
    let d = py
        .allow_threads(|| {
            let base = sim_host::design::base_scenario(&req);
            let phases = sim_host::design::search_phases(
                &base.truth.primary.thrusters,
                base.truth.constellation,
                both,
            )?;
            sim_host::design::design(&req, &phases, &|| {})
        })
        .map_err(|e| from_error(py, &e))?;
    let t = every_key_table(&d.scenario).map_err(|e| from_scenario(py, &e))?;
    Ok((json(py, &d)?, table_to_py(py, &t)?))
}

/// `comcal estimate FILE`: the flight software's estimator and the host
/// methods on a telemetry CSV.
#[pyfunction]
fn estimate(py: Python<'_>, path: PathBuf) -> PyResult<Outcome> {
    let t = sim_host::ground::read_telemetry(&path)
        .map_err(|e| raise(py, "TelemetryError", &convert::chain(&e), &[]))?;
    let g = py
        .allow_threads(|| sim_host::ground::estimate(&t))
        .map_err(|e| from_error(py, &e))?;
    let v = cli::estimate::estimate_json(&g, &path).map_err(|e| from_error(py, e.as_ref()))?;
    let two = t.scenario.truth.constellation.craft_count() > 2;
    let tilt = timeseries::measured(&g.sensor_tilt_nrad, two);
    let st = &g.summary.status;
    Ok((
        json(py, &v)?,
        timeseries::columns(&g.estimates, &tilt),
        st.name().into(),
        st.to_string(),
        st.exit_code(),
    ))
}

/// `comcal replay FILE`: its JSON, whether the log verified, and (when it
/// did) the time series.
#[pyfunction]
#[pyo3(signature = (path, seal_key=None))]
fn replay(
    py: Python<'_>,
    path: PathBuf,
    seal_key: Option<PathBuf>,
) -> PyResult<(String, bool, Columns)> {
    let key = seal_key
        .as_deref()
        .map(sim_host::seal::SealKey::from_file)
        .transpose()
        .map_err(|e| from_error(py, &e))?;
    let r = py
        .allow_threads(|| sim_host::replay::replay_file_sealed(&path, key.as_ref()))
        .map_err(|e| raise(py, "ReplayMismatch", &convert::chain(&e), &[]))?;
    let mut v = serde_json::to_value(&r.summary).map_err(|e| from_error(py, &e))?;
    if let Some(o) = v.as_object_mut() {
        o.insert("replay".into(), r.json());
    }
    let verified = r.verified();
    let columns = if verified {
        let (estimates, tilt) =
            sim_host::ground::log_series::series_from_log(&path).map_err(|e| from_error(py, &e))?;
        timeseries::columns(&estimates, &tilt)
    } else {
        Vec::new()
    };
    Ok((json(py, &v)?, verified, columns))
}

/// The build (its version and commit) that shards carry.
#[pyfunction]
fn build() -> String {
    montecarlo::Build::this().to_string()
}

#[pymodule]
fn _comcal(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(scenario_table, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_toml, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_names, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo_shard, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo_stats, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo_merge, m)?)?;
    m.add_function(wrap_pyfunction!(design, m)?)?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(build, m)?)?;
    m.add("MAX_RUNS", cli::montecarlo::MAX_RUNS)?;
    Ok(())
}
