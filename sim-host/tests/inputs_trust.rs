//! Scenario tables and command-line counts that must be refused, each by
//! name, with the value and the limit, exit 2, before anything is flown:
//! unknown keys in `[[truth.faults]]`, keys left out, a NaN excitation
//! end, SRP optics, a triangle's separation, too many windows, and run
//! counts without a limit. And `scenarios show` printing every key.

mod common;
use common::{comcal, run_refused, stderr, stdout};

use sim_host::scenario::{builtins, paper, Scenario};
use std::path::PathBuf;

/// A directory of its own for one test, removed when the test ends,
/// failed or not.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("comcal-inputs-{}-{test}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        Self(dir)
    }

    /// `text` written to `name` in it.
    fn file(&self, name: &str, text: &str) -> String {
        let p = self.0.join(name);
        let _ = std::fs::write(&p, text);
        p.to_string_lossy().into_owned()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn paper_toml() -> String {
    match paper().to_toml() {
        Ok(t) => t,
        Err(e) => unreachable!("{e}"),
    }
}

/// `comcal run` on `text` as a scenario file: exit 2, its message
/// containing every one of `needles`.
fn assert_refused(test: &str, text: &str, needles: &[&str]) {
    let dir = TempDir::new(test);
    let file = dir.file("s.toml", text);
    run_refused(test, &file, needles);
}

/// The paper scenario with one fault table appended.
fn with_fault(table: &str) -> String {
    format!("{}\n[[truth.faults]]\n{table}", paper_toml())
}

const STUCK_ON: &str =
    "kind = \"thruster_stuck_on\"\nspacecraft = \"primary\"\nthruster = 0\nstart_s = 1.0\n";
const LINK_NOISE: &str = "kind = \"link_noise\"\nspacecraft = \"primary\"\nstart_s = 0.0\n";
const RESTART: &str = "kind = \"fsw_restart\"\nspacecraft = \"primary\"\nstart_s = 1.0\n";

#[test]
fn a_misspelt_fault_duration_is_refused() {
    assert_refused(
        "duraton",
        &with_fault(&format!("{STUCK_ON}duraton_s = 5.0\n")),
        &[
            "truth.faults[0]: unknown key 'duraton_s' for kind 'thruster_stuck_on'",
            "expected one of: kind, spacecraft, thruster, start_s, duration_s",
        ],
    );
}

#[test]
fn a_misspelt_link_loss_is_refused() {
    assert_refused(
        "los",
        &with_fault(&format!("{LINK_NOISE}los = 0.3\n")),
        &["truth.faults[0]: unknown key 'los' for kind 'link_noise'"],
    );
}

#[test]
fn a_factor_on_a_stuck_thruster_is_refused() {
    assert_refused(
        "factor",
        &with_fault(&format!("{STUCK_ON}factor = 5.0\n")),
        &["truth.faults[0]: unknown key 'factor' for kind 'thruster_stuck_on'"],
    );
}

#[test]
fn a_sensor_on_link_noise_is_refused() {
    assert_refused(
        "sensor",
        &with_fault(&format!("{LINK_NOISE}sensor = \"tilt\"\n")),
        &["truth.faults[0]: unknown key 'sensor' for kind 'link_noise'"],
    );
}

#[test]
fn a_thruster_on_a_restart_is_refused_with_its_index() {
    // A good fault first: the bad one is named by its own index.
    let text = format!(
        "{}\n[[truth.faults]]\n{RESTART}thruster = 0\n",
        with_fault(STUCK_ON)
    );
    assert_refused(
        "thruster",
        &text,
        &["truth.faults[1]: unknown key 'thruster' for kind 'fsw_restart'"],
    );
}

#[test]
fn a_fault_of_no_known_kind_is_refused() {
    assert_refused(
        "kind",
        &with_fault("kind = \"thruster_stuck\"\nspacecraft = \"primary\"\nstart_s = 1.0\n"),
        &[
            "truth.faults[0]: unknown kind 'thruster_stuck'",
            "thruster_stuck_on",
        ],
    );
}

#[test]
fn a_good_fault_table_still_loads() {
    let dir = TempDir::new("good-fault");
    let file = dir.file(
        "s.toml",
        &with_fault(&format!("{STUCK_ON}duration_s = 5.0\n")),
    );
    match Scenario::load(&file) {
        Ok(s) => {
            assert_eq!(s.truth.faults.len(), 1);
            assert_eq!(s.truth.faults[0].duration_s, Some(5.0));
        }
        Err(e) => unreachable!("{e}"),
    }
}

/// Keys that once took a default when left out and now are required.
const REQUIRED: [&str; 9] = [
    "accel_glitch_rate",
    "accel_glitch_m_s2",
    "accel_bias_m_s2",
    "accel_bias_drift_m_s3",
    "accel_bias_walk_m_s2_rt_s",
    "windows",
    "thruster_misalignment_known_rad",
    "thruster_scale_known",
    "attitude_disturbance_walk_rad_s3_rt_s",
];

/// `text` without its first line that sets `key`.
fn without_key(text: &str, key: &str) -> Option<String> {
    let at = text.find(&format!("\n{key} = "))?;
    let end = text[at + 1..].find('\n').map(|e| at + 1 + e)?;
    Some(format!("{}{}", &text[..at], &text[end..]))
}

#[test]
fn every_required_key_left_out_is_refused_by_name() {
    let text = paper_toml();
    for key in REQUIRED {
        let Some(short) = without_key(&text, key) else {
            unreachable!("{key} is not in the paper scenario")
        };
        assert_refused(&format!("missing-{key}"), &short, &[&format!("`{key}`")]);
    }
}

/// The optional keys `scenarios show` writes at their defaults: each may
/// be left out and the scenario is the same.
const OPTIONAL: [&str; 5] = [
    "constellation",
    "second_telescope",
    "thruster_misalignment_rad",
    "thruster_scale_sigma",
    "guard_tube",
];

fn show(name: &str) -> String {
    let o = comcal(&["scenarios", "show", name]);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    stdout(&o)
}

#[test]
fn show_prints_every_key_and_reads_back_the_same_for_every_builtin() {
    for s in builtins() {
        let text = show(&s.name);
        for key in OPTIONAL {
            assert!(
                text.contains(&format!("\n{key} = ")),
                "{}: {key} not printed",
                s.name
            );
        }
        assert!(
            text.contains("[[truth.faults]]") || text.contains("# absent: truth.faults: no faults"),
            "{}: faults not printed",
            s.name
        );
        assert_eq!(
            Scenario::from_toml(&text).ok().as_ref(),
            Some(&s),
            "{}",
            s.name
        );
    }
}

#[test]
fn a_fault_appended_to_the_printed_scenario_loads() {
    let text = format!("{}\n[[truth.faults]]\n{STUCK_ON}", show("paper"));
    match Scenario::from_toml(&text) {
        Ok(s) => assert_eq!(s.truth.faults.len(), 1),
        Err(e) => unreachable!("{e}"),
    }
}

#[test]
fn optional_keys_left_out_take_their_documented_defaults() {
    let text = show("paper");
    let mut short = text.clone();
    for key in OPTIONAL {
        // Twice for the two spacecraft's thruster errors.
        while let Some(t) = without_key(&short, key) {
            short = t;
        }
    }
    assert!(short.len() < text.len());
    assert_eq!(Scenario::from_toml(&short).ok(), Some(paper()));
}

#[test]
fn show_names_the_absent_keys() {
    let text = show("fault-thruster-stuck-on");
    assert!(text.contains("# absent: truth.tertiary"), "{text}");
    assert!(
        text.contains(
            "# absent: truth.faults[0].duration_s: the fault lasts to the end of the run"
        ),
        "{text}"
    );
}

fn paper_with(key: &str, value: &str) -> String {
    let text = paper_toml();
    let Some(at) = text.find(&format!("\n{key} = ")) else {
        unreachable!("{key} not in the paper scenario")
    };
    let end = text[at + 1..].find('\n').map_or(text.len(), |e| at + 1 + e);
    format!("{}\n{key} = {value}{}", &text[..at], &text[end..])
}

#[test]
fn a_nan_excitation_end_is_refused() {
    assert_refused(
        "end-nan",
        &paper_with("excitation_end_s", "nan"),
        &["onboard.excitation_end_s: must be >= 0 s", "got NaN"],
    );
}

#[test]
fn a_negative_excitation_end_is_refused() {
    assert_refused(
        "end-neg",
        &paper_with("excitation_end_s", "-1.0"),
        &["onboard.excitation_end_s", "got -1"],
    );
}

#[test]
fn srp_optics_that_do_not_sum_to_one_are_refused_by_name() {
    assert_refused(
        "optics",
        &paper_with("ca", "0.7"),
        &[
            "truth.srp.optics: must be ca + cs + cd + ct = 1",
            "got a sum of 1.09",
        ],
    );
}

fn triangle_with_separation(sep: &str) -> String {
    paper_with("separation_rad", sep)
        .replace("[truth]\n", "[truth]\nconstellation = \"triangle\"\n")
}

#[test]
fn a_triangle_separation_of_pi_is_refused_with_its_range() {
    assert_refused(
        "sep-pi",
        &triangle_with_separation("3.141592653589793"),
        &[
            "truth.orbit.separation_rad: must be in (0, 2 pi) rad",
            "got 3.14159",
        ],
    );
}

#[test]
fn a_triangle_separation_near_pi_is_refused_with_the_triangle_range() {
    assert_refused(
        "sep-near-pi",
        &triangle_with_separation("3.1"),
        &[
            "truth.orbit.separation_rad: must be in a triangle, 0.2003 to 3.0414 rad",
            "got 3.1",
        ],
    );
}

#[test]
fn a_triangle_separation_of_a_microradian_is_refused() {
    assert_refused(
        "sep-tiny",
        &triangle_with_separation("0.000001"),
        &["truth.orbit.separation_rad: must be", "got 0.000001"],
    );
    assert_refused(
        "sep-small",
        &triangle_with_separation("0.1"),
        &[
            "truth.orbit.separation_rad: must be in a triangle",
            "got 0.1",
        ],
    );
}

#[test]
fn seven_windows_are_refused_naming_the_maximum() {
    let Some(optimal) = builtins().into_iter().find(|s| s.name == "optimal") else {
        unreachable!("optimal is built in")
    };
    let Ok(mut text) = optimal.to_toml() else {
        unreachable!("optimal prints")
    };
    let Some((at, _)) = text.match_indices("[[onboard.windows]]").last() else {
        unreachable!("optimal has windows")
    };
    let block = text[at..].to_string();
    for _ in optimal.onboard.windows.len()..7 {
        text.push('\n');
        text.push_str(&block);
    }
    assert_refused(
        "windows",
        &text,
        &["onboard.windows: must be at most 6 windows, got 7"],
    );
}

fn assert_flag_refused(args: &[&str], needles: &[&str]) {
    let o = comcal(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: '{n}' not in: {err}");
    }
}

#[test]
fn bench_refuses_zero_runs() {
    assert_flag_refused(
        &["bench", "--runs", "0"],
        &["--runs 0: must be 1 to 1000000"],
    );
}

#[test]
fn bench_refuses_runs_beyond_the_cap() {
    assert_flag_refused(
        &["bench", "--runs", "18446744073709551615"],
        &["--runs 18446744073709551615: must be 1 to 1000000"],
    );
}

#[test]
fn montecarlo_refuses_runs_beyond_the_cap() {
    assert_flag_refused(
        &[
            "montecarlo",
            "--runs",
            "1000001",
            "--duration",
            "5",
            "--quiet",
        ],
        &["--runs 1000001: must be 1 to 1000000"],
    );
}

#[test]
fn montecarlo_refuses_a_seed_range_beyond_the_cap() {
    assert_flag_refused(
        &[
            "montecarlo",
            "--seed-range",
            "0..18446744073709551615",
            "--duration",
            "5",
            "--quiet",
        ],
        &["--seed-range 0..18446744073709551615: at most 1000000 runs in one call, got 18446744073709551615"],
    );
}

#[test]
fn montecarlo_refuses_an_empty_seed_range() {
    assert_flag_refused(
        &[
            "montecarlo",
            "--seed-range",
            "5..5",
            "--duration",
            "5",
            "--quiet",
        ],
        &["--seed-range 5..5 is empty"],
    );
}

/// Every float leaf of `v` with its table path (array elements under
/// their array's path).
fn float_leaves(v: &toml::Value, path: &str, out: &mut Vec<(String, Vec<String>)>) {
    fn walk(v: &toml::Value, path: &str, at: &[String], out: &mut Vec<(String, Vec<String>)>) {
        match v {
            toml::Value::Float(_) => out.push((path.to_string(), at.to_vec())),
            toml::Value::Table(t) => {
                for (k, x) in t {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    let mut a = at.to_vec();
                    a.push(k.clone());
                    walk(x, &p, &a, out);
                }
            }
            toml::Value::Array(items) => {
                for (i, x) in items.iter().enumerate() {
                    let mut a = at.to_vec();
                    a.push(i.to_string());
                    walk(x, &format!("{path}[{i}]"), &a, out);
                }
            }
            _ => {}
        }
    }
    walk(v, path, &[], out);
}

fn set_leaf(v: &mut toml::Value, at: &[String], x: f64) {
    let mut cur = v;
    for k in at {
        let next = match cur {
            toml::Value::Table(t) => t.get_mut(k),
            toml::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get_mut(i)),
            _ => None,
        };
        let Some(n) = next else { return };
        cur = n;
    }
    *cur = toml::Value::Float(x);
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
}

/// A bad value in every float key of these built-ins: each refusal names
/// the key (its own name, or for an array element its array's) by path.
#[test]
fn a_bad_value_in_any_float_key_is_refused_by_its_name() {
    let mut unnamed = Vec::new();
    for name in [
        "paper-triangle",
        "fault-link-noise",
        "dual-channel",
        "paper-literal",
    ] {
        let Some(s) = builtins().into_iter().find(|s| s.name == name) else {
            unreachable!("{name} is built in")
        };
        let Ok(value) = toml::Value::try_from(&s) else {
            unreachable!("{name} is a TOML value")
        };
        let mut leaves = Vec::new();
        float_leaves(&value, "", &mut leaves);
        for (path, at) in leaves {
            // The key's own name: the last segment that is not an index.
            let key = at
                .iter()
                .rev()
                .find(|k| k.parse::<usize>().is_err())
                .cloned()
                .unwrap_or_default();
            for bad in [f64::NAN, -1.0, 1e300, f64::NEG_INFINITY] {
                let mut v = value.clone();
                set_leaf(&mut v, &at, bad);
                let Ok(text) = toml::to_string(&v) else {
                    continue;
                };
                let result = Scenario::from_toml(&text).and_then(|s| s.validate());
                if let Err(e) = result {
                    let msg = error_chain(&e);
                    // Or its array element (a window's period_s too long
                    // for its stop_s names the window's stop_s).
                    let element = path.rfind(']').map_or("", |i| &path[..=i]);
                    let named =
                        msg.contains(&key) || (!element.is_empty() && msg.contains(element));
                    if !named {
                        unnamed.push(format!("{name}: {path} = {bad}: {msg}"));
                    }
                }
            }
        }
    }
    assert!(
        unnamed.is_empty(),
        "{} unnamed:\n{}",
        unnamed.len(),
        unnamed.join("\n")
    );
}
