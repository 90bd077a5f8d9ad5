//! Scenarios a user can read and change on the command line: `--set`,
//! `extends`, "did you mean", `--version`, `--json` listings.

mod common;
use common::{comcal, stderr, stdout, TempDir};

fn path(p: &std::path::Path) -> &str {
    p.to_str().unwrap_or_default()
}

fn json(o: &std::process::Output) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    // Timing is the only thing two identical runs differ in.
    if let Some(m) = v.as_object_mut() {
        m.remove("wall_s");
        m.remove("sim_wall_ratio");
    }
    v
}

fn refused(args: &[&str], want: &[&str]) {
    let o = comcal(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    for w in want {
        assert!(
            stderr(&o).contains(w),
            "{args:?}: no '{w}' in {}",
            stderr(&o)
        );
    }
}

#[test]
fn set_changes_the_key_it_names() {
    let o = comcal(&[
        "scenarios",
        "show",
        "optimal",
        "--set",
        "truth.noise.accel_m_s2=2e-12",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("accel_m_s2 = 0.000000000002\n"),
        "{}",
        stdout(&o)
    );
    let o = comcal(&[
        "scenarios",
        "show",
        "paper",
        "--set",
        "onboard.float=f32",
        "--set",
        "truth.primary.thrusters[3].max_n=2e-4",
        "--set",
        "seed=9",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shown = stdout(&o);
    assert!(shown.contains("float = \"f32\""), "{shown}");
    assert!(shown.contains("\nseed = 9\n"), "{shown}");
    assert_eq!(shown.matches("max_n = 0.0002\n").count(), 1, "{shown}");
}

#[test]
fn set_refuses_unknown_keys_wrong_types_and_ranges_by_name() {
    let show = |set: &'static str| ["scenarios", "show", "optimal", "--set", set];
    refused(
        &show("truth.nois.accel_m_s2=1"),
        &["truth.nois", "did you mean 'noise'?"],
    );
    refused(
        &show("truth.noise.accel_m_s=1e-12"),
        &["'accel_m_s'", "did you mean 'accel_m_s2'?"],
    );
    refused(
        &show("truth.noise.accel_m_s2=abc"),
        &["must be a number", "\"abc\""],
    );
    refused(
        &show("truth.noise.accel_m_s2=-1"),
        &[
            "--set truth.noise.accel_m_s2=-1",
            "at most 1 m/s^2",
            "got -1",
        ],
    );
    refused(
        &show("onboard.float=f33"),
        &["onboard.float", "expected `f32` or `f64`"],
    );
    refused(&show("truth.primary.thrusters[20].max_n=1"), &["0 to 11"]);
    refused(&show("truth=1"), &["a single value"]);
    refused(&show("novalue"), &["expected key.path=value"]);
    refused(
        &["run", "--duration", "10", "--set", "onboard.damping=5"],
        &["onboard.damping", "at most 2"],
    );
    refused(
        &["bench", "--set", "truth.dt_s=1"],
        &["truth.dt_s", "0.2 s"],
    );
    refused(
        &[
            "montecarlo",
            "--runs",
            "1",
            "--set",
            "onboard.mpc_horizon_steps=0",
        ],
        &["--set onboard.mpc_horizon_steps=0", "1 to 64 control steps"],
    );
    refused(
        &["design", "--quiet", "--set", "truth.nois.accel_m_s2=1"],
        &["did you mean 'noise'?"],
    );
}

#[test]
fn a_file_extending_optimal_flies_as_optimal_with_the_same_set() {
    let dir = TempDir::new("extends");
    let file = dir.join("quiet.toml");
    let _ = std::fs::write(
        &file,
        "extends = \"optimal\"\n[truth.noise]\naccel_m_s2 = 2e-12\n",
    );
    let run = |args: &[&str]| {
        let mut a = vec!["run", "--duration", "200", "--json", "--quiet"];
        a.extend_from_slice(args);
        let o = comcal(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        json(&o)
    };
    let from_file = run(&["--scenario", path(&file)]);
    let from_set = run(&["--set", "truth.noise.accel_m_s2=2e-12"]);
    let plain = run(&[]);
    assert_eq!(from_file, from_set);
    assert_ne!(from_file, plain, "the setting changed nothing");

    // A chain: a file extending that file.
    let chained = dir.join("seeded.toml");
    let _ = std::fs::write(&chained, "extends = \"quiet.toml\"\nseed = 7\n");
    let o = comcal(&["scenarios", "show", path(&chained)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("\nseed = 7\n") && stdout(&o).contains("accel_m_s2 = 0.000000000002\n")
    );

    let bad = dir.join("bad.toml");
    let _ = std::fs::write(&bad, "extends = \"optimla\"\n");
    refused(
        &["scenarios", "show", path(&bad)],
        &["did you mean 'optimal'?"],
    );
    let _ = std::fs::write(&bad, "extends = \"bad.toml\"\n");
    refused(&["scenarios", "show", path(&bad)], &["extends", "a cycle?"]);
    let _ = std::fs::write(
        &bad,
        "extends = \"optimal\"\n[truth.noise]\naccel_m_s2 = \"x\"\n",
    );
    refused(
        &["scenarios", "show", path(&bad)],
        &["truth.noise.accel_m_s2", "must be a number"],
    );
}

#[test]
fn mistyped_scenario_names_get_a_suggestion() {
    refused(
        &["scenarios", "show", "optimla"],
        &["'optimla'", "did you mean 'optimal'?"],
    );
    refused(&["run", "--scenario", "papr"], &["did you mean 'paper'?"]);
    refused(
        &["montecarlo", "--scenario", "conign", "--runs", "1"],
        &["did you mean 'coning'?"],
    );
    let o = comcal(&["run", "--scenario", "zzzzzzzzzz"]);
    assert!(!stderr(&o).contains("did you mean"), "{}", stderr(&o));
}

#[test]
fn version_names_the_commit() {
    let o = comcal(&["--version"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let commit = text
        .split("(commit ")
        .nth(1)
        .and_then(|r| r.split([',', ')']).next())
        .unwrap_or_default();
    assert!(
        text.starts_with(&format!("comcal {} ", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    assert!(
        commit == "unknown"
            || (commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit())),
        "{text}"
    );
}

#[test]
fn scenarios_json_lists_every_built_in() {
    let o = comcal(&["scenarios", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let list: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap_or_default();
    let text = stdout(&comcal(&["scenarios"]));
    assert_eq!(list.len(), text.lines().count());
    for (entry, line) in list.iter().zip(text.lines()) {
        let name = entry["name"].as_str().unwrap_or_default();
        assert!(line.starts_with(&format!("{name} ")), "{line} / {entry}");
        assert!(
            entry["duration_s"].as_f64().is_some_and(|d| d > 0.0),
            "{entry}"
        );
        let kind = entry["kind"].as_str().unwrap_or_default();
        assert!(
            ["fault", "designed", "twin", "table", "maneuver"].contains(&kind),
            "{entry}"
        );
        assert_eq!(kind == "fault", name.starts_with("fault-"), "{entry}");
        assert_eq!(kind == "twin", name.ends_with("-1e-5"), "{entry}");
    }
    let optimal = list
        .iter()
        .find(|e| e["name"] == "optimal")
        .cloned()
        .unwrap_or_default();
    assert_eq!(optimal["kind"], "designed");
    assert_eq!(optimal["constellation"], "pair");
    let designed = list.iter().filter(|e| e["kind"] == "designed").count();
    let twins = list.iter().filter(|e| e["kind"] == "twin").count();
    assert!(
        twins >= 4 && twins == designed,
        "{designed} designed, {twins} twins"
    );
}

#[test]
fn the_scenario_reference_is_current() {
    let o = comcal(&["scenarios", "reference"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/scenario-reference.md");
    let committed = std::fs::read_to_string(page).unwrap_or_default();
    let generated = stdout(&o);
    let first_difference = committed
        .lines()
        .zip(generated.lines())
        .position(|(a, b)| a != b)
        .map_or(String::new(), |i| format!(" (first at line {})", i + 1));
    assert!(
        committed == generated,
        "docs/scenario-reference.md is not what the validation says{first_difference}; \
         regenerate it: cargo run -p sim-host -- scenarios reference > docs/scenario-reference.md"
    );
    // Every key scenarios show prints has its row.
    for line in stdout(&comcal(&["scenarios", "show", "optimal"])).lines() {
        if let Some((key, _)) = line.split_once(" = ") {
            assert!(
                generated.contains(&format!(".{key}` |"))
                    || generated.contains(&format!("| `{key}` |")),
                "{key}"
            );
        }
    }
    assert!(generated.contains("| `truth.noise.accel_m_s2` | m/s^2 | number | finite, > 0 and at most 1 m/s^2 | required |"));
}

#[test]
fn experiments_json_names_what_it_wrote_and_quick_figures_say_so() {
    let dir = TempDir::new("experiments-json");
    let out = dir.join("out");
    let o = comcal(&[
        "experiments",
        "--quick",
        "--quiet",
        "--json",
        "--out",
        path(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    assert_eq!(v["quick"], true, "{v}");
    let files: Vec<&str> = v["files"]
        .as_array()
        .map(|a| a.iter().filter_map(|f| f.as_str()).collect())
        .unwrap_or_default();
    assert_eq!(files.len(), 7, "{v}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        assert!(!text.is_empty(), "{f} missing");
        if f.ends_with(".svg") {
            assert!(text.contains("quick run: not an accuracy claim"), "{f}");
        }
    }
    let fig14 = files.iter().find(|f| f.ends_with("fig14_models.svg"));
    let fig14 = std::fs::read_to_string(fig14.copied().unwrap_or_default()).unwrap_or_default();
    assert!(
        fig14.contains("fused (coincides with"),
        "figure 14 hides the fused line"
    );
    let headline = v["headline"].as_array().cloned().unwrap_or_default();
    assert!(!headline.is_empty(), "{v}");
    for h in &headline {
        assert!(
            h["rms_error_um"].as_f64().is_some_and(f64::is_finite),
            "{h}"
        );
        assert!(
            h["command"]
                .as_str()
                .is_some_and(|c| c.starts_with("comcal montecarlo")),
            "{h}"
        );
    }
}
