//! Every `comcal` command the README and `docs/*.md` show is one the
//! binary accepts: its subcommand exists, each `--flag` is in that
//! subcommand's help, and each scenario it names is a built-in or a file
//! in the repository. A reader copies these commands; one that exits 2
//! with "no built-in scenario" is a broken front door. Nothing is
//! simulated: the checks ask `--help` and `comcal scenarios` only.
//!
//! What counts as a command: a line of a code block (indented or fenced;
//! in a block with `$ ` prompts only the prompted lines, the rest being
//! output), and an inline code span that starts with `comcal ` (or with a
//! measuring wrapper such as `perf stat ... comcal`). `cargo run -p
//! sim-host ... -- ARGS` is `comcal ARGS`. Placeholders (`NAME`,
//! `FILE.toml`, `<seed>`, `f32|f64`) are not checked. A table's
//! `scenario` column names scenarios too, and is checked the same way.
//!
//! The README's generated results block (`comcal experiments` renders it
//! from `docs/results/results.json`, and `tests/experiments.rs` holds it
//! to that) names the experiments' own cells: they are built-ins too
//! (`optimal-neg150`, `glitches-paper-algorithm`, ...), so its commands
//! are checked like any other.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The markers of a generated block, as `comcal experiments` writes them.
const GENERATED_BEGIN: &str = "<!-- results:begin";
const GENERATED_END: &str = "<!-- results:end -->";

/// Programs that run a `comcal` command to measure it.
const WRAPPERS: [&str; 5] = ["perf", "valgrind", "time", "/usr/bin/time", "env"];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// README.md and every docs/*.md, relative to the repository root.
fn pages() -> Vec<PathBuf> {
    let mut v = vec![PathBuf::from("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "md") && p.is_file())
                .filter_map(|p| p.file_name().map(|n| Path::new("docs").join(n)))
                .collect()
        })
        .unwrap_or_default();
    docs.sort();
    v.extend(docs);
    v
}

/// Where a command was found and what it says.
#[derive(Debug, Clone)]
struct Found {
    page: String,
    line: usize,
    /// The text as written (for the report).
    text: String,
    /// What follows `comcal`.
    args: Vec<String>,
    /// Inside the generated results block.
    generated: bool,
}

/// A scenario named in a table's `scenario` column.
#[derive(Debug)]
struct Named {
    page: String,
    line: usize,
    name: String,
    generated: bool,
}

/// A name the docs use for something to fill in, not a literal.
fn placeholder(token: &str) -> bool {
    if token.contains(['<', '>', '|']) || token.chars().all(|c| c == '.' || c == '…') {
        return true;
    }
    let stem = token.split('.').next().unwrap_or_default();
    stem.chars().any(|c| c.is_ascii_uppercase()) && !stem.chars().any(|c| c.is_ascii_lowercase())
}

/// Tokens that end a command: a pipe, a redirection, a list, a comment.
fn separator(token: &str) -> bool {
    matches!(token, "|" | "||" | "&&" | ";" | "&" | "#" | "<" | "2>&1")
        || token.starts_with('>')
        || token.starts_with("2>")
}

/// The `comcal` commands in a line of shell text. `in_span`: only a text
/// that starts with `comcal` or a measuring wrapper counts (prose in code
/// spans names the program without running it).
fn commands_in(text: &str, in_span: bool) -> Vec<(String, Vec<String>)> {
    let tokens: Vec<&str> = text.split_whitespace().collect();
    let first = tokens.first().copied().unwrap_or_default();
    if in_span && first != "comcal" && first != "cargo" && !WRAPPERS.contains(&first) {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut i = 0;
    while i < tokens.len() {
        let t = tokens.get(i).copied().unwrap_or_default();
        let start = if t == "comcal" {
            Some(i + 1)
        } else if t == "cargo" && cargo_runs_comcal(tokens.get(i..).unwrap_or_default()) {
            tokens
                .iter()
                .skip(i)
                .position(|x| *x == "--")
                .map(|p| i + p + 1)
        } else {
            None
        };
        let Some(start) = start else {
            i += 1;
            continue;
        };
        let mut args = Vec::new();
        let mut j = start;
        while let Some(a) = tokens.get(j) {
            if separator(a) {
                break;
            }
            // `run.tlm;` ends the command it belongs to.
            if let Some(a) = a.strip_suffix(';') {
                args.push(a.to_string());
                j += 1;
                break;
            }
            args.push((*a).to_string());
            j += 1;
        }
        let shown = tokens.get(i..j).unwrap_or_default().join(" ");
        if !args.is_empty() {
            out.push((shown, args));
        }
        i = j.max(i + 1);
    }
    out
}

/// `cargo run [...] -p sim-host [...] -- ARGS` or `--bin comcal`.
fn cargo_runs_comcal(tokens: &[&str]) -> bool {
    let before: Vec<&str> = tokens.iter().take_while(|t| **t != "--").copied().collect();
    let run = before
        .iter()
        .skip(1)
        .find(|t| !t.starts_with('+'))
        .is_some_and(|t| *t == "run");
    let ours = before
        .windows(2)
        .any(|w| matches!(w, ["-p" | "--package", "sim-host"] | ["--bin", "comcal"]));
    run && ours && before.len() < tokens.len()
}

fn indent(line: &str) -> usize {
    line.len() - line.trim_start().len()
}

/// The backticked spans of `text` with their byte offsets.
fn spans(text: &str) -> Vec<(usize, &str)> {
    let mut v = Vec::new();
    let mut rest = text;
    let mut base = 0;
    while let Some(a) = rest.find('`') {
        let after = rest.get(a + 1..).unwrap_or_default();
        let Some(b) = after.find('`') else { break };
        v.push((base + a + 1, after.get(..b).unwrap_or_default()));
        let used = a + 1 + b + 1;
        base += used;
        rest = rest.get(used..).unwrap_or_default();
    }
    v
}

/// The reading of one page: what was found so far and what is pending.
struct Scanner<'a> {
    page: &'a str,
    found: Vec<Found>,
    named: Vec<Named>,
    /// Inside the generated results block.
    generated: bool,
    /// Prose waiting to be read as a paragraph: (line number, text).
    paragraph: Vec<(usize, &'a str)>,
    /// The code being read: (line number, text), continuations joined.
    block: Vec<(usize, String)>,
    /// The `scenario` column of the table being read.
    scenario_column: Option<usize>,
}

impl<'a> Scanner<'a> {
    fn push(&mut self, line: usize, shown: String, args: Vec<String>) {
        self.found.push(Found {
            page: self.page.to_string(),
            line,
            text: shown,
            args,
            generated: self.generated,
        });
    }

    /// The commands in the paragraph's code spans (a span may wrap).
    fn paragraph_done(&mut self) {
        let mut joined = String::new();
        let mut starts = Vec::new();
        for (n, l) in std::mem::take(&mut self.paragraph) {
            starts.push((joined.len(), n));
            joined.push_str(l.trim());
            joined.push(' ');
        }
        for (at, span) in spans(&joined) {
            let line = starts
                .iter()
                .rev()
                .find(|(o, _)| *o <= at)
                .map_or(0, |(_, n)| *n);
            for (shown, args) in commands_in(span, true) {
                self.push(line, shown, args);
            }
        }
    }

    /// The commands of a code block: with `$ ` prompts, only those lines.
    fn block_done(&mut self) {
        let block = std::mem::take(&mut self.block);
        let prompted = block.iter().any(|(_, l)| l.starts_with("$ "));
        for (n, l) in &block {
            let cmd = match l.strip_prefix("$ ") {
                Some(c) => c,
                None if prompted => continue,
                None => l.as_str(),
            };
            for (shown, args) in commands_in(cmd, false) {
                self.push(*n, shown, args);
            }
        }
    }

    /// A table row: its scenario column, then its spans (a row is its own
    /// paragraph: spans do not cross rows).
    fn table_row(&mut self, n: usize, row: &'a str, next: Option<&str>) {
        self.paragraph_done();
        let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        let separator = cells
            .iter()
            .all(|c| c.chars().all(|ch| ch == '-' || ch == ':'));
        if separator {
            // Nothing to read.
        } else if self.scenario_column.is_none()
            && next.is_some_and(|l| l.trim().starts_with("| ---"))
        {
            self.scenario_column = cells.iter().position(|c| *c == "scenario");
        } else if let Some(col) = self.scenario_column {
            for (_, name) in spans(cells.get(col).copied().unwrap_or_default()) {
                if !name.contains(' ') && !placeholder(name) {
                    self.named.push(Named {
                        page: self.page.to_string(),
                        line: n,
                        name: name.to_string(),
                        generated: self.generated,
                    });
                }
            }
        }
        self.paragraph.push((n, row));
        self.paragraph_done();
    }
}

/// One page's commands and scenario-column names.
fn scan(page: &str, text: &str) -> (Vec<Found>, Vec<Named>) {
    let lines: Vec<&str> = text.lines().collect();
    let mut s = Scanner {
        page,
        found: Vec::new(),
        named: Vec::new(),
        generated: false,
        paragraph: Vec::new(),
        block: Vec::new(),
        scenario_column: None,
    };
    let mut fenced = false;
    let mut prev_blank = true;
    let mut prev_code = false;
    let mut k = 0;
    while let Some(raw) = lines.get(k) {
        let n = k + 1;
        k += 1;
        let trimmed = raw.trim();
        let marker = trimmed.starts_with(GENERATED_BEGIN) || trimmed.starts_with(GENERATED_END);
        if marker || trimmed.starts_with("```") {
            s.paragraph_done();
            if marker || fenced {
                s.block_done();
            }
            if marker {
                s.generated = trimmed.starts_with(GENERATED_BEGIN);
            } else {
                fenced = !fenced;
            }
            prev_blank = marker;
            prev_code = false;
            continue;
        }
        if fenced || (indent(raw) >= 4 && (prev_blank || prev_code)) {
            s.paragraph_done();
            let mut code = trimmed.to_string();
            // Shell line continuations.
            while code.ends_with('\\') {
                code.pop();
                let Some(next) = lines.get(k) else { break };
                code.push(' ');
                code.push_str(next.trim());
                k += 1;
            }
            s.block.push((n, code));
            (prev_code, prev_blank) = (true, false);
            continue;
        }
        // Indented code may go on after a blank line, but the prompts and
        // their output are read one group at a time.
        s.block_done();
        if prev_code && trimmed.is_empty() {
            prev_blank = true;
            continue;
        }
        prev_code = false;
        prev_blank = trimmed.is_empty();
        if trimmed.is_empty() {
            s.paragraph_done();
            s.scenario_column = None;
        } else if trimmed.starts_with('|') {
            s.table_row(n, trimmed, lines.get(k).copied());
        } else {
            s.paragraph.push((n, trimmed));
        }
    }
    s.paragraph_done();
    s.block_done();
    (s.found, s.named)
}

/// `comcal ARGS... --help`, or `None` when it does not exit 0.
fn help(cache: &mut HashMap<Vec<String>, Option<String>>, path: &[String]) -> Option<String> {
    cache
        .entry(path.to_vec())
        .or_insert_with(|| {
            let o = Command::new(env!("CARGO_BIN_EXE_comcal"))
                .args(path)
                .arg("--help")
                .output()
                .ok()?;
            o.status
                .success()
                .then(|| String::from_utf8_lossy(&o.stdout).into_owned())
        })
        .clone()
}

/// Whether `help` lists `flag` (whole, not as the prefix of a longer one).
fn lists_flag(help: &str, flag: &str) -> bool {
    help.match_indices(flag).any(|(at, _)| {
        let next = help.get(at + flag.len()..).and_then(|r| r.chars().next());
        let before = help.get(..at).and_then(|r| r.chars().last());
        !next.is_some_and(|c| c.is_ascii_alphanumeric() || c == '-')
            && !before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '-')
    })
}

/// The subcommands a help text lists under `Commands:`.
fn subcommands(help: &str) -> BTreeSet<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with(' '))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

fn builtin_scenarios() -> BTreeSet<String> {
    let o = Command::new(env!("CARGO_BIN_EXE_comcal"))
        .arg("scenarios")
        .output();
    assert!(
        o.as_ref().is_ok_and(|o| o.status.success()),
        "comcal scenarios: {o:?}"
    );
    o.map(|o| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next().map(str::to_string))
            .collect()
    })
    .unwrap_or_default()
}

/// What is wrong with one command, if anything.
fn check(
    f: &Found,
    cache: &mut HashMap<Vec<String>, Option<String>>,
    scenario_ok: &dyn Fn(&str, bool) -> bool,
) -> Vec<String> {
    let mut why = Vec::new();
    let Some(top) = help(cache, &[]) else {
        return vec!["comcal --help fails".into()];
    };
    // Descend into subcommands as far as the words go.
    let mut path: Vec<String> = Vec::new();
    let mut page = top;
    let mut rest = f.args.as_slice();
    while let Some((word, tail)) = rest.split_first() {
        if word.starts_with('-') || subcommands(&page).is_empty() {
            break;
        }
        if placeholder(word) {
            return why;
        }
        let mut next = path.clone();
        next.push(word.clone());
        let Some(h) = help(cache, &next) else {
            why.push(format!(
                "no subcommand `comcal {}` (`--help` fails)",
                next.join(" ")
            ));
            return why;
        };
        path = next;
        page = h;
        rest = tail;
    }
    let shown = format!("comcal {}", path.join(" "));
    let mut i = 0;
    while let Some(a) = rest.get(i) {
        i += 1;
        let (flag, inline) = match a.split_once('=') {
            Some((fl, v)) if a.starts_with("--") => (fl, Some(v.to_string())),
            _ => (a.as_str(), None),
        };
        let long = flag.starts_with("--") && flag.len() > 2;
        let short = flag.len() == 2
            && flag.starts_with('-')
            && flag.chars().nth(1).is_some_and(|c| c.is_ascii_alphabetic());
        if (long || short) && !placeholder(flag) && !lists_flag(&page, flag) {
            why.push(format!("`{shown}` has no option {flag}"));
        }
        let value = || inline.clone().or_else(|| rest.get(i).cloned());
        if flag == "--scenario" {
            if let Some(v) = value() {
                if !placeholder(&v) && !scenario_ok(&v, f.generated) {
                    why.push(format!("`--scenario {v}`: no built-in scenario or file in the repository of that name"));
                }
            }
        }
    }
    if path == ["scenarios", "show"] {
        if let Some(v) = rest
            .first()
            .filter(|v| !v.starts_with('-') && !placeholder(v))
        {
            if !scenario_ok(v, f.generated) {
                why.push(format!(
                    "`scenarios show {v}`: no built-in scenario of that name"
                ));
            }
        }
    }
    why
}

#[test]
fn every_command_in_the_readme_and_docs_exists() {
    let builtins = builtin_scenarios();
    assert!(builtins.contains("optimal"), "built-ins: {builtins:?}");
    let mut cache = HashMap::new();
    let mut problems = Vec::new();
    let mut checked = 0usize;
    for page in pages() {
        let label = page.display().to_string();
        let text = std::fs::read_to_string(root().join(&page));
        assert!(text.is_ok(), "{label}: {:?}", text.as_ref().err());
        let (found, named) = scan(&label, &text.unwrap_or_default());
        let scenario_ok =
            |name: &str, _generated: bool| builtins.contains(name) || root().join(name).is_file();
        for f in &found {
            checked += 1;
            if std::env::var_os("COMCAL_LIST_DOC_COMMANDS").is_some() {
                println!("{}:{}: {}", f.page, f.line, f.text);
            }
            for why in check(f, &mut cache, &scenario_ok) {
                problems.push(format!("{}:{}: `{}`: {why}", f.page, f.line, f.text));
            }
        }
        for s in &named {
            if !scenario_ok(&s.name, s.generated) {
                let hint = if s.generated {
                    " (a cell of `comcal experiments`, whose scenarios are built-ins: see `experiment_variants` in scenario.rs)"
                } else {
                    ""
                };
                problems.push(format!(
                    "{}:{}: scenario column names `{}`, which is no built-in scenario or file in the repository{hint}",
                    s.page, s.line, s.name
                ));
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} commands found: the scan is broken"
    );
    assert!(
        problems.is_empty(),
        "{} of {checked} documented commands and names do not work:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn the_scan_reads_blocks_spans_prompts_and_cargo_run() {
    let page = "\
Prose with `comcal run --seed 3` and `comcal` alone.

    $ cargo run --release -p sim-host -- montecarlo \\
        --runs 8
    comcal montecarlo: output, not a command

    comcal design --out d.toml   # a comment --not-a-flag

| scenario | command |
| --- | --- |
| `paper` | `comcal run --log a.tlm; comcal replay a.tlm` |
";
    let (found, named) = scan("t.md", page);
    let got: Vec<(usize, String)> = found.iter().map(|f| (f.line, f.args.join(" "))).collect();
    assert_eq!(
        got,
        [
            (1, "run --seed 3".to_string()),
            (3, "montecarlo --runs 8".to_string()),
            (7, "design --out d.toml".to_string()),
            (11, "run --log a.tlm".to_string()),
            (11, "replay a.tlm".to_string()),
        ]
    );
    assert_eq!(named.len(), 1);
    assert!(named.iter().all(|n| n.name == "paper" && n.line == 11));
    assert!(placeholder("NAME") && placeholder("FILE.toml") && placeholder("<seed>"));
    assert!(placeholder("f32|f64") && !placeholder("optimal") && !placeholder("run.tlm"));
}
