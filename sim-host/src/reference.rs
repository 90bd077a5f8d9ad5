//! `docs/scenario-reference.md`, generated (`comcal scenarios reference`):
//! every scenario key with its unit, the range it must lie in, what it
//! takes when left out and what it means.
//!
//! Nothing here restates a range. Each key's range is what the one
//! validation ([`Scenario::validate`], which runs the flight software's
//! own [`protocol::ConfigFrame::validate`]) answers when the key is set
//! to values it must refuse (NaN, negative, zero, huge, an unknown word);
//! whether it may be left out and its default are what the schema does
//! when it is removed; its meaning is the doc comment of the field it is
//! read into, taken from the source compiled into this binary; its unit
//! is its name's suffix (the house rule names carry units). A test
//! regenerates the page and fails on any difference.

use crate::scenario::text::{apply, every_key_table, from_table, Setting};
use crate::scenario::{builtins, Scenario, ScenarioError};
use std::collections::BTreeMap;
use toml::{Table, Value};

/// The sources whose doc comments say what each key means: the scenario,
/// the truth, the faults, the onboard tuning and the thruster layout.
const SOURCES: [&str; 6] = [
    include_str!("scenario.rs"),
    include_str!("truth/config.rs"),
    include_str!("truth/srp.rs"),
    include_str!("truth/faults.rs"),
    include_str!("../../protocol/src/config.rs"),
    include_str!("../../protocol/src/frames.rs"),
];

/// Names the sources re-export a type under.
const ALIASES: [(&str, &str); 2] = [
    ("OnboardSettings", "OnboardTuning"),
    ("TruthConfig", "TruthConfig"),
];

/// One field of a struct (or of an enum's variant): its doc and type.
#[derive(Debug, Clone)]
struct Field {
    doc: String,
    ty: String,
}

/// The fields of every struct and enum in [`SOURCES`], by type name.
fn schema() -> BTreeMap<String, BTreeMap<String, Field>> {
    let mut types: BTreeMap<String, BTreeMap<String, Field>> = BTreeMap::new();
    for src in SOURCES {
        let mut current: Option<String> = None;
        let mut doc = String::new();
        for line in src.lines() {
            let t = line.trim();
            if let Some(d) = t.strip_prefix("///") {
                doc.push_str(d.trim());
                doc.push(' ');
                continue;
            }
            if t.starts_with("#[") {
                continue;
            }
            let head = t
                .strip_prefix("pub struct ")
                .or(t.strip_prefix("pub enum "));
            if let Some(h) = head.filter(|_| !line.starts_with(' ')) {
                current = h.split([' ', '{', '(', '<']).next().map(str::to_string);
            } else if line.starts_with('}') {
                current = None;
            } else if let (Some(c), Some((name, ty))) = (&current, t.split_once(": ")) {
                let name = name.trim_start_matches("pub ");
                if name
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch == '_' || ch.is_ascii_digit())
                {
                    let field = Field {
                        doc: doc.trim().to_string(),
                        ty: ty.trim_end_matches(',').to_string(),
                    };
                    types
                        .entry(c.clone())
                        .or_default()
                        .entry(name.to_string())
                        .or_insert(field);
                }
            }
            doc.clear();
        }
    }
    types
}

/// The type a field's type names, among those the schema knows.
fn inner_type(ty: &str, schema: &BTreeMap<String, BTreeMap<String, Field>>) -> Option<String> {
    ty.split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .map(|w| ALIASES.iter().find(|(a, _)| *a == w).map_or(w, |(_, t)| *t))
        .find(|w| schema.contains_key(*w))
        .map(str::to_string)
}

/// A field of a type one of `fields` names (a fault's `kind` lends the
/// keys of its variants to the fault's table).
fn flattened<'a>(
    fields: &BTreeMap<String, Field>,
    name: &str,
    schema: &'a BTreeMap<String, BTreeMap<String, Field>>,
) -> Option<&'a Field> {
    fields
        .values()
        .filter_map(|f| schema.get(&inner_type(&f.ty, schema)?))
        .find_map(|inner| inner.get(name))
}

/// A doc comment's first sentence, links as plain code.
fn first_sentence(doc: &str) -> String {
    let doc = doc.replace("[`", "`").replace("`]", "`");
    // A sentence ends at a full stop before a capital ("eqs. 53" does not).
    let end = doc
        .match_indices(". ")
        .find(|(i, _)| {
            doc.get(i + 2..)
                .is_some_and(|r| r.starts_with(char::is_uppercase))
        })
        .map_or(doc.len(), |(i, _)| i + 1);
    doc.get(..end).unwrap_or(&doc).trim().to_string()
}

/// What a key (its path, indices as `[i]`) means.
fn meaning(path: &str, schema: &BTreeMap<String, BTreeMap<String, Field>>) -> String {
    let mut ty = "Scenario".to_string();
    let mut doc = String::new();
    for part in path.split('.') {
        let name = part.trim_end_matches("[i]");
        let Some(fields) = schema.get(&ty) else {
            // A variant's name (`fusion.Fixed`): its fields are the enum's.
            continue;
        };
        let Some(f) = fields.get(name).or_else(|| flattened(fields, name, schema)) else {
            if name.chars().next().is_some_and(char::is_uppercase) {
                continue;
            }
            return String::new();
        };
        doc = f.doc.clone();
        // A flattened enum (a fault's kind) lends its variants' fields.
        let next = inner_type(&f.ty, schema);
        if let Some(n) = next {
            ty = n;
        }
    }
    first_sentence(&doc)
}

/// A key's unit, from its name's suffix.
fn unit(path: &str) -> &'static str {
    const SUFFIXES: [(&str, &str); 22] = [
        ("_m_s2_rt_s", "m/s^2/sqrt(s)"),
        ("_rad_s3_rt_s", "rad/s^3/sqrt(s)"),
        ("_m2_s", "m^2/s"),
        ("_m_s3", "m/s^3"),
        ("_m_s2", "m/s^2"),
        ("_rad_s2", "rad/s^2"),
        ("_rad_s", "rad/s"),
        ("_kg_m2", "kg m^2"),
        ("_w_m2", "W/m^2"),
        ("_rad", "rad"),
        ("_kg", "kg"),
        ("_nm", "N m"),
        ("_ns", "ns"),
        ("_s", "s"),
        ("_m", "m"),
        ("_n", "N"),
        ("_steps", "control steps"),
        ("_per_byte", "per byte"),
        ("_rate", "per sample"),
        ("_periods", "periods"),
        ("_window", "results"),
        ("_samples", "results"),
    ];
    let name = path.rsplit('.').next().unwrap_or(path);
    SUFFIXES
        .iter()
        .find(|(s, _)| name.ends_with(s))
        .map_or("-", |(_, u)| u)
}

/// Every leaf key of a table: its path with indices as `[i]`, and the
/// concrete path of its first occurrence (indices as `[0]`, `[3]`).
fn leaves(v: &Value, generic: &str, concrete: &str, out: &mut Vec<(String, String)>) {
    let join = |a: &str, b: &str| {
        if a.is_empty() {
            b.to_string()
        } else {
            format!("{a}.{b}")
        }
    };
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                leaves(x, &join(generic, k), &join(concrete, k), out);
            }
        }
        Value::Array(items) if items.first().is_some_and(Value::is_table) => {
            for (i, x) in items.iter().enumerate() {
                leaves(
                    x,
                    &format!("{generic}[i]"),
                    &format!("{concrete}[{i}]"),
                    out,
                );
            }
        }
        _ => {
            if !out.iter().any(|(g, _)| g == generic) {
                out.push((generic.to_string(), concrete.to_string()));
            }
        }
    }
}

/// The values a probe sets a key to, for a key now holding `v`: each
/// one the validation should refuse if the key has a limit there.
fn probes(v: &Value) -> Vec<Value> {
    match v {
        Value::Float(_) => [f64::NAN, -1.0, 0.0, 1e300, -1e300, f64::INFINITY]
            .map(Value::Float)
            .to_vec(),
        Value::Integer(_) => [0, 1, 1_000, 65_535, 1_000_000_000]
            .map(Value::Integer)
            .to_vec(),
        Value::String(_) => vec![Value::String("?".into())],
        Value::Array(items) => {
            // The first number replaced, the shape kept.
            let mut out = Vec::new();
            for p in [f64::NAN, -1.0, 0.0, 1e300] {
                let mut a = v.clone();
                if replace_first_number(&mut a, p) {
                    out.push(a);
                }
            }
            if items.is_empty() {
                out.push(Value::Array(vec![Value::Float(f64::NAN)]));
            }
            out
        }
        _ => Vec::new(),
    }
}

fn replace_first_number(v: &mut Value, x: f64) -> bool {
    match v {
        Value::Float(f) => {
            *f = x;
            true
        }
        Value::Integer(_) => {
            *v = Value::Float(x);
            true
        }
        Value::Array(items) => items.iter_mut().any(|i| replace_first_number(i, x)),
        _ => false,
    }
}

/// `truth.primary.thrusters[3].dir` as `truth.primary.thrusters[i].dir`.
fn generic(path: &str) -> String {
    let mut out = String::new();
    let mut in_index = false;
    for c in path.chars() {
        match c {
            '[' => {
                in_index = true;
                out.push_str("[i");
            }
            ']' => {
                in_index = false;
                out.push(']');
            }
            _ if in_index => {}
            _ => out.push(c),
        }
    }
    out
}

/// What the validation answers when `concrete` of `base` is set to each
/// probe: the ranges it names for this key, in the order first met.
fn ranges(base: &Table, key: &str, concrete: &str) -> Vec<String> {
    let parts: Vec<&str> = concrete.split('.').collect();
    let Some(current) = lookup(base, &parts) else {
        return Vec::new();
    };
    let mut found: Vec<String> = Vec::new();
    for p in probes(&current) {
        let mut t = base.clone();
        let set = Setting {
            path: concrete.to_string(),
            value: p,
        };
        // A coercion refusal (an integer key given 1e300) says nothing
        // about the range.
        if apply(&mut t, &set).is_err() {
            continue;
        }
        let said = match from_table(&t).and_then(|s| s.validate()) {
            // A check on the table the key is in (the optics' sum, the
            // fixed fusion weights) counts for the key too.
            Err(ScenarioError::Invalid { path, allowed, .. })
                if key == generic(&path) || key.starts_with(&format!("{}.", generic(&path))) =>
            {
                allowed
            }
            Err(ScenarioError::Parse(e)) => match e.message().split_once("expected ") {
                Some((head, want)) if head.contains("unknown") => {
                    let want = want
                        .trim()
                        .trim_end_matches(')')
                        .trim_start_matches("one of");
                    format!("one of {}", want.trim_start_matches(':').trim())
                }
                _ => continue,
            },
            _ => continue,
        };
        if !found.contains(&said) {
            found.push(said);
        }
    }
    found
}

fn lookup(t: &Table, parts: &[&str]) -> Option<Value> {
    let (first, rest) = parts.split_first()?;
    let (name, index) = match first.split_once('[') {
        Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
        None => (*first, None),
    };
    let mut v = t.get(name)?;
    if let Some(i) = index {
        v = v.as_array()?.get(i)?;
    }
    match (rest.is_empty(), v) {
        (true, v) => Some(v.clone()),
        (false, Value::Table(inner)) => lookup(inner, rest),
        _ => None,
    }
}

fn remove(t: &mut Table, parts: &[&str]) -> bool {
    let Some((first, rest)) = parts.split_first() else {
        return false;
    };
    let (name, index) = match first.split_once('[') {
        Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
        None => (*first, None),
    };
    if rest.is_empty() && index.is_none() {
        return t.remove(name).is_some();
    }
    let Some(mut v) = t.get_mut(name) else {
        return false;
    };
    if let Some(i) = index {
        match v.as_array_mut().and_then(|a| a.get_mut(i)) {
            Some(x) => v = x,
            None => return false,
        }
    }
    match v {
        Value::Table(inner) => remove(inner, rest),
        _ => false,
    }
}

/// What the schema does with the key left out: `None` when it refuses
/// (required), else the value it takes (or that none is taken).
fn when_left_out(base: &Table, concrete: &str) -> Option<String> {
    let parts: Vec<&str> = concrete.split('.').collect();
    let mut t = base.clone();
    if !remove(&mut t, &parts) {
        return None;
    }
    let s = from_table(&t).ok()?;
    let back = every_key_table(&s).ok()?;
    Some(match lookup(&back, &parts) {
        Some(v) => format!("`{v}`"),
        None => "none".to_string(),
    })
}

/// The TOML type of a key's value, in words.
fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "string",
        Value::Integer(_) => "integer",
        Value::Float(_) => "number",
        Value::Boolean(_) => "true/false",
        Value::Array(a) if a.first().is_some_and(Value::is_array) => "array of arrays",
        Value::Array(_) => "array",
        Value::Datetime(_) => "date",
        Value::Table(_) => "table",
    }
}

fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// One key's row of the table.
fn row(
    key: &str,
    (base, concrete): (&Table, &str),
    schema: &BTreeMap<String, BTreeMap<String, Field>>,
) -> String {
    let value = lookup(base, &concrete.split('.').collect::<Vec<_>>());
    let ty = value.as_ref().map_or("-", kind);
    let found = ranges(base, key, concrete);
    let range = if found.is_empty() {
        match ty {
            "true/false" => "true or false".to_string(),
            "string" => "any text".to_string(),
            _ => "no limit met at the built-ins' values (see below the table)".to_string(),
        }
    } else {
        found.join("; ")
    };
    let left_out = when_left_out(base, concrete)
        .map_or("required".to_string(), |d| format!("may be left out: {d}"));
    format!(
        "| `{key}` | {} | {ty} | {} | {} | {} |",
        unit(key),
        cell(&range),
        cell(&left_out),
        cell(&meaning(key, schema))
    )
}

/// Where `key` occurs in each table, as a concrete path.
fn leaves_in<'a>(tables: &'a [Table], key: &str, out: &mut Vec<(&'a Table, String)>) {
    for t in tables {
        let mut found = Vec::new();
        leaves(&Value::Table(t.clone()), "", "", &mut found);
        if let Some((_, c)) = found.into_iter().find(|(g, _)| g == key) {
            out.push((t, c));
        }
    }
}

/// The page, as Markdown.
pub fn reference_markdown() -> Result<String, ScenarioError> {
    let schema = schema();
    let all: Vec<Scenario> = builtins();
    let tables: Vec<Table> = all.iter().map(every_key_table).collect::<Result<_, _>>()?;
    let mut keys: Vec<(String, usize, String)> = Vec::new();
    for (i, t) in tables.iter().enumerate() {
        let mut found = Vec::new();
        leaves(&Value::Table(t.clone()), "", "", &mut found);
        for (g, c) in found {
            if !keys.iter().any(|(k, _, _)| *k == g) {
                keys.push((g, i, c));
            }
        }
    }
    let mut out = String::from(HEADER);
    for (key, i, concrete) in &keys {
        // A key no probe of its first scenario refused (a force channel's
        // period while the channel is off) is probed in the others too.
        let mut found = Vec::new();
        leaves_in(&tables, key, &mut found);
        let checked = found
            .iter()
            .find(|(t, c)| !ranges(t, key, c).is_empty())
            .or(found.first());
        let (base, concrete) = match checked {
            Some((t, c)) => (*t, c.as_str()),
            None => match tables.get(*i) {
                Some(t) => (t, concrete.as_str()),
                None => continue,
            },
        };
        out.push_str(&row(key, (base, concrete), &schema));
        out.push('\n');
    }
    out.push_str(FOOTER);
    Ok(out)
}

/// The page's opening.
const HEADER: &str = "# Scenario keys

<!-- Generated by `comcal scenarios reference > docs/scenario-reference.md`;
do not edit: `cargo test -p sim-host --test scenario_cli` fails when it differs. -->

Every key of a scenario file (what `comcal scenarios show NAME` prints,
`--set KEY=VALUE` changes and `extends` merges over), in the order
`scenarios show` prints them. Generated from the one validation: the
range column is what `comcal` answers when the key is set to values it
must refuse (NaN, negative, zero, 1e300, infinity, an unknown word), so
it cannot drift from the check; \"may be left out\" is what the schema
takes when the key is removed; the meaning is the doc comment of the
field the key is read into. Several ranges in one cell are the refusals
met in turn (a value may pass the first and fail the next). `[i]` is any
element of an array of tables. A triangle's `truth.tertiary` table, when
given, has the keys of `truth.secondary`.

| key | unit | type | range | when left out | meaning |
| --- | --- | --- | --- | --- | --- |
";

/// The page's close.
const FOOTER: &str = "
\"No limit met\" says no probe of any built-in was refused: the seed
takes any integer, and an excitation channel's period is checked only
while its waveform is not `Off` (every built-in's force channels are
off), as the torque channels' row says. Ranges that depend on another key (an excitation period of at least two
control steps, a margin below `onboard.theta_max_rad`, a thrust noise
below a tenth of the weakest thruster) are stated as the check states
them, in words. Whatever the flight software's configure step refuses
beyond these (a plan it cannot allocate) is refused before the run, by
the spacecraft it concerns (`docs/trust.md`).
";
