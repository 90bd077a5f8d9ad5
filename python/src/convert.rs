//! Between Python and comcal: a scenario key's value as TOML and back, and
//! comcal's errors as the Python exceptions of `comcal.errors`, each with
//! the field it names and the range that field must lie in.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyString, PyTuple};
use sim_host::scenario::ScenarioError;
use toml::Value;

/// A TOML value as the Python object `tomllib` would give.
pub fn to_py(py: Python<'_>, v: &Value) -> PyResult<PyObject> {
    Ok(match v {
        Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Integer(i) => i.into_pyobject(py)?.into_any().unbind(),
        Value::Float(f) => f.into_pyobject(py)?.into_any().unbind(),
        Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any().unbind(),
        Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any().unbind(),
        Value::Array(a) => {
            let items: PyResult<Vec<PyObject>> = a.iter().map(|x| to_py(py, x)).collect();
            PyList::new(py, items?)?.into_any().unbind()
        }
        Value::Table(t) => table_to_py(py, t)?.into_any().unbind(),
    })
}

/// A TOML table as a Python dict.
pub fn table_to_py<'py>(py: Python<'py>, t: &toml::Table) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in t {
        d.set_item(k, to_py(py, v)?)?;
    }
    Ok(d)
}

/// A Python value as TOML; `at` names the key in a refusal.
pub fn from_py(at: &str, o: &Bound<'_, PyAny>) -> PyResult<Value> {
    if o.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(o.extract()?));
    }
    if o.is_instance_of::<PyString>() {
        return Ok(Value::String(o.extract()?));
    }
    if let Ok(i) = o.extract::<i64>() {
        return Ok(Value::Integer(i));
    }
    if let Ok(f) = o.extract::<f64>() {
        return Ok(Value::Float(f));
    }
    if let Ok(d) = o.downcast::<PyDict>() {
        return Ok(Value::Table(table_from_py(at, d)?));
    }
    if o.is_instance_of::<PyList>() || o.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, x) in o.try_iter()?.enumerate() {
            items.push(from_py(&format!("{at}[{i}]"), &x?)?);
        }
        return Ok(Value::Array(items));
    }
    Err(scenario_error(
        o.py(),
        &format!("scenario: {at}: a TOML value (bool, int, float, str, list or dict), got {o}"),
        Some(at),
        Some("a bool, int, float, str, list or dict"),
        Some(&o.to_string()),
    ))
}

/// A Python dict of scenario keys as a TOML table.
pub fn table_from_py(at: &str, d: &Bound<'_, PyDict>) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let path = if at.is_empty() {
            key.clone()
        } else {
            format!("{at}.{key}")
        };
        t.insert(key, from_py(&path, &v)?);
    }
    Ok(t)
}

/// An error and its causes on one line, as the CLI prints them.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let more = c.to_string();
        if !text.contains(&more) {
            text.push_str(": ");
            text.push_str(&more);
        }
        cause = c.source();
    }
    text
}

/// `comcal.errors.NAME(message)` with the given attributes set.
pub fn raise(py: Python<'_>, name: &str, message: &str, attrs: &[(&str, Option<&str>)]) -> PyErr {
    let made = || -> PyResult<PyErr> {
        let class = py.import("comcal.errors")?.getattr(name)?;
        let e = class.call1((message,))?;
        for (k, v) in attrs {
            e.setattr(*k, *v)?;
        }
        Ok(PyErr::from_value(e))
    };
    made().unwrap_or_else(|e| e)
}

/// `comcal.errors.ScenarioError`: the field (a scenario key or an
/// argument) and the range it must lie in.
pub fn scenario_error(
    py: Python<'_>,
    message: &str,
    field: Option<&str>,
    allowed: Option<&str>,
    got: Option<&str>,
) -> PyErr {
    raise(
        py,
        "ScenarioError",
        message,
        &[("field", field), ("allowed", allowed), ("got", got)],
    )
}

/// A scenario's refusal as `ScenarioError`, with its key and range when
/// it names them.
pub fn from_scenario(py: Python<'_>, e: &ScenarioError) -> PyErr {
    let message = chain(e);
    match e {
        ScenarioError::Invalid { path, allowed, got } => {
            scenario_error(py, &message, Some(path), Some(allowed), got.as_deref())
        }
        _ => scenario_error(py, &message, None, None, None),
    }
}

/// Any other comcal error: a scenario's as [`from_scenario`], an
/// argument out of range (`--flag X: must be RANGE`, the CLI's words) as
/// `ScenarioError` naming the keyword argument, the rest as `ComcalError`.
pub fn from_error(py: Python<'_>, e: &(dyn std::error::Error + 'static)) -> PyErr {
    if let Some(s) = e.downcast_ref::<ScenarioError>() {
        return from_scenario(py, s);
    }
    if let Some(sim_host::error::SimError::Scenario(s)) =
        e.downcast_ref::<sim_host::error::SimError>()
    {
        return from_scenario(py, s);
    }
    let message = chain(e);
    if let Some((flag, rest)) = message.strip_prefix("--").and_then(|m| m.split_once(' ')) {
        if let Some((got, allowed)) = rest.split_once(": must be ") {
            let field = argument_name(flag);
            return scenario_error(
                py,
                &message,
                Some(&field),
                Some(allowed),
                Some(got.trim_end_matches(':')),
            );
        }
    }
    raise(py, "ComcalError", &message, &[])
}

/// The keyword argument a CLI flag is in Python (`--duration` is
/// `duration_s`, `--probe` is `probe_s`).
fn argument_name(flag: &str) -> String {
    match flag {
        "duration" => "duration_s".into(),
        "probe" => "probe_s".into(),
        f => f.replace('-', "_"),
    }
}
