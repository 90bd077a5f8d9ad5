//! A scenario as a TOML table before it is a [`Scenario`]: `extends =
//! "NAME"` (a file holding only what differs from a built-in), `--set
//! key.path=value`, and the "did you mean" of a mistyped name.
//!
//! Both edit the table with every key written (what `scenarios show`
//! prints), so a key that does not exist there is refused by name, and a
//! value of the wrong TOML type is refused before serde sees it (serde
//! would name the type, not the key).

use super::{builtins, Scenario, ScenarioError};
use crate::suggest::suggestion;
use toml::{Table, Value};

/// Most `extends` links followed from one file: a file extending a file
/// that extends a built-in is two; a cycle ends here, named.
pub const MAX_EXTENDS_DEPTH: usize = 8;

impl Scenario {
    /// A built-in by name, or a `.toml` file by path.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if name_or_path.ends_with(".toml") {
            let text =
                std::fs::read_to_string(name_or_path).map_err(|source| ScenarioError::Read {
                    path: name_or_path.into(),
                    source,
                })?;
            let s = match toml::from_str::<toml::Table>(&text) {
                Ok(t) if t.contains_key("extends") => {
                    let dir = std::path::Path::new(name_or_path)
                        .parent()
                        .unwrap_or(std::path::Path::new("."));
                    from_table(&resolve_extends(t, dir, 0)?)?
                }
                _ => Scenario::from_toml(&text)?,
            };
            s.validate()?;
            return Ok(s);
        }
        builtin(name_or_path)
    }
}

/// The built-in called `name` (its refusal names the nearest).
pub fn builtin(name: &str) -> Result<Scenario, ScenarioError> {
    if let Some(s) = builtins().into_iter().find(|s| s.name == name) {
        return Ok(s);
    }
    Err(ScenarioError::Unknown(name.into()))
}

/// A scenario as a table with every key, defaults included.
pub fn every_key_table(s: &Scenario) -> Result<Table, ScenarioError> {
    let text = crate::truth::config::with_every_key(|| toml::to_string(s))
        .map_err(ScenarioError::Write)?;
    toml::from_str(&text).map_err(ScenarioError::Parse)
}

/// The scenario a table describes, parsed from its text so that serde's
/// refusals quote the offending line.
pub fn from_table(t: &Table) -> Result<Scenario, ScenarioError> {
    let text = toml::to_string(t).map_err(ScenarioError::Write)?;
    Scenario::from_toml(&text)
}

/// Merge `over` into `base`: tables key by key, all else (arrays of
/// thrusters, windows, faults included) replaced whole.
pub fn deep_merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => deep_merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Resolve a file's `extends`: the table of what it extends with the
/// file's own keys merged over it. `NAME` is a built-in or a `.toml` path
/// (relative to the file that names it).
pub fn resolve_extends(
    mut table: Table,
    dir: &std::path::Path,
    depth: usize,
) -> Result<Table, ScenarioError> {
    let Some(parent) = table.remove("extends") else {
        return Ok(table);
    };
    let invalid = |allowed: String, got: String| ScenarioError::Invalid {
        path: "extends".into(),
        allowed,
        got: Some(got),
    };
    let Value::String(name) = parent else {
        return Err(invalid(
            "a built-in scenario name or a .toml file, as a string".into(),
            parent.to_string(),
        ));
    };
    if depth >= MAX_EXTENDS_DEPTH {
        return Err(invalid(
            format!("at most {MAX_EXTENDS_DEPTH} files deep (a cycle?)"),
            name,
        ));
    }
    let mut base = if name.ends_with(".toml") {
        let path = dir.join(&name);
        let text = std::fs::read_to_string(&path).map_err(|source| ScenarioError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let t: Table = toml::from_str(&text).map_err(ScenarioError::Parse)?;
        let resolved = resolve_extends(t, path.parent().unwrap_or(dir), depth + 1)?;
        // Checked whole before anything is merged over it.
        every_key_table(&from_table(&resolved)?)?
    } else {
        every_key_table(&builtin(&name)?)?
    };
    check_types(&base, &table, "")?;
    deep_merge(&mut base, table);
    Ok(base)
}

/// The TOML type of a value, in words.
fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "true or false",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// `new` as the type of `old`: an integer where a number is wanted is
/// that number; any other mismatch is refused, naming `path`.
fn coerce(path: &str, old: &Value, new: Value) -> Result<Value, ScenarioError> {
    match (old, new) {
        (Value::Float(_), Value::Integer(i)) => Ok(Value::Float(i as f64)),
        (o, n) if std::mem::discriminant(o) == std::mem::discriminant(&n) => Ok(n),
        (o, n) => Err(ScenarioError::Invalid {
            path: path.into(),
            allowed: type_name(o).into(),
            got: Some(format!("{} ({n})", type_name(&n))),
        }),
    }
}

/// Refuse any scalar of `over` whose type differs from the same key's in
/// `base` (keys `base` lacks are left to the schema).
fn check_types(base: &Table, over: &Table, at: &str) -> Result<(), ScenarioError> {
    for (k, v) in over {
        let path = if at.is_empty() {
            k.clone()
        } else {
            format!("{at}.{k}")
        };
        match (base.get(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => check_types(b, o, &path)?,
            (Some(old), new) => {
                coerce(&path, old, new.clone())?;
            }
            (None, _) => {}
        }
    }
    Ok(())
}

/// One `--set key.path=value`: the path and the value as TOML (a bare
/// word that is no TOML value, `f32` say, is taken as a string).
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    /// Dotted path, array elements as `name[i]`.
    pub path: String,
    /// The value.
    pub value: Value,
}

impl std::str::FromStr for Setting {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let Some((path, value)) = text.split_once('=') else {
            return Err(format!(
                "'{text}': expected key.path=value, e.g. truth.primary.thrust_noise_n=3e-7"
            ));
        };
        let (path, value) = (path.trim(), value.trim());
        if path.is_empty() || path.split('.').any(str::is_empty) {
            return Err(format!("'{text}': the key path '{path}' has an empty part"));
        }
        let value = toml::from_str::<Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| Value::String(value.to_string()));
        Ok(Self {
            path: path.to_string(),
            value,
        })
    }
}

/// `name[i]` as the name and the index.
fn split_index(part: &str) -> (&str, Option<&str>) {
    match part.split_once('[') {
        Some((name, rest)) => (name, Some(rest.trim_end_matches(']'))),
        None => (part, None),
    }
}

fn no_key(path: &str, part: &str, siblings: &Table) -> ScenarioError {
    let keys: Vec<&str> = siblings.keys().map(String::as_str).collect();
    let at = path
        .split_once(&format!(".{part}"))
        .map_or("the top level", |(a, _)| a);
    ScenarioError::Invalid {
        path: path.into(),
        allowed: format!(
            "a key `comcal scenarios show` prints; those of {at} are {}",
            keys.join(", ")
        ),
        got: Some(format!(
            "'{part}', which is none{}",
            suggestion(part, keys.iter().copied())
        )),
    }
}

/// The value at `parts` below `table`, for writing.
fn slot<'a>(
    table: &'a mut Table,
    path: &str,
    parts: &[&str],
) -> Result<&'a mut Value, ScenarioError> {
    let Some((first, rest)) = parts.split_first() else {
        return Err(no_key(path, "", table));
    };
    let (name, index) = split_index(first);
    if !table.contains_key(name) {
        return Err(no_key(path, name, table));
    }
    let mut v = table
        .get_mut(name)
        .ok_or_else(|| no_key(path, name, &Table::new()))?;
    if let Some(i) = index {
        let Value::Array(items) = v else {
            return Err(ScenarioError::Invalid {
                path: path.into(),
                allowed: format!("'{name}' is no array: no [index] after it"),
                got: Some(format!("[{i}]")),
            });
        };
        let n = items.len();
        v = i
            .parse::<usize>()
            .ok()
            .and_then(|i| items.get_mut(i))
            .ok_or_else(|| ScenarioError::Invalid {
                path: path.into(),
                allowed: format!("an index of '{name}', 0 to {}", n.saturating_sub(1)),
                got: Some(format!("[{i}]")),
            })?;
    }
    if rest.is_empty() {
        return Ok(v);
    }
    match v {
        Value::Table(t) => slot(t, path, rest),
        _ => Err(ScenarioError::Invalid {
            path: path.into(),
            allowed: format!("'{first}' holds a value, not a table of keys"),
            got: Some(rest.join(".")),
        }),
    }
}

/// Apply one setting to a table with every key.
pub fn apply(table: &mut Table, s: &Setting) -> Result<(), ScenarioError> {
    let parts: Vec<&str> = s.path.split('.').collect();
    let v = slot(table, &s.path, &parts)?;
    if let Value::Table(_) = v {
        return Err(ScenarioError::Invalid {
            path: s.path.clone(),
            allowed: "a single value: name one of its keys".into(),
            got: Some("a whole table".into()),
        });
    }
    *v = coerce(&s.path, v, s.value.clone())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_parses_as_toml_or_a_word() {
        let s = "truth.dt_s=0.05".parse::<Setting>().map(|s| s.value);
        assert_eq!(s, Ok(Value::Float(0.05)));
        let s = "onboard.float=f32".parse::<Setting>().map(|s| s.value);
        assert_eq!(s, Ok(Value::String("f32".into())));
        assert!("novalue".parse::<Setting>().is_err());
        assert!("a..b=1".parse::<Setting>().is_err());
    }

    #[test]
    fn deep_merge_replaces_arrays_and_merges_tables() {
        let mut base: Table = toml::from_str("a = [1, 2]\n[t]\nx = 1\ny = 2\n").unwrap_or_default();
        let over: Table = toml::from_str("a = [3]\n[t]\ny = 5\n").unwrap_or_default();
        deep_merge(&mut base, over);
        let want: Table = toml::from_str("a = [3]\n[t]\nx = 1\ny = 5\n").unwrap_or_default();
        assert_eq!(base, want);
    }
}
