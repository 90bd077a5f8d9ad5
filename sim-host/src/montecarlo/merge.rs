//! Shards merged into one campaign's statistics, or refused with why.

use crate::rng::fnv1a64;
use crate::scenario::FswFloat;

use super::campaign::{run_seed, RunRecord, Shard};
use super::stats::{stats, McStats};
use super::verify::{check_range, check_run, expected};

/// Why shards cannot be merged. `file` names the shard as given.
#[derive(Debug, Clone, PartialEq)]
pub enum MergeError {
    /// No shard at all.
    NoShards,
    /// The shards hold no run.
    NoRuns,
    /// A shard was written by another build than the first shard: its
    /// numerics may differ.
    Build {
        /// The shard.
        file: String,
        /// Its build (`Build`'s text).
        build: String,
        /// The first shard.
        first_file: String,
        /// The first shard's build.
        first_build: String,
    },
    /// A shard contradicts its own records (scenario text, float type,
    /// seed range).
    Contradiction {
        /// The shard.
        file: String,
        /// What contradicts what.
        what: String,
    },
    /// A run's summary contradicts itself or its shard: a derived figure
    /// that is not what its own fields give, or a field not the shard's.
    Run {
        /// The shard.
        file: String,
        /// The run's index.
        index: u64,
        /// What contradicts what, naming the field.
        what: String,
    },
    /// A shard's recorded digest is not the digest of its recorded scenario.
    DigestCorrupt {
        /// The shard.
        file: String,
        /// Recorded digest.
        recorded: u64,
        /// Digest of the recorded scenario text.
        computed: u64,
    },
    /// A shard's campaign seed differs from the first shard's.
    CampaignSeed {
        /// The shard.
        file: String,
        /// Its campaign seed.
        seed: u64,
        /// The first shard.
        first_file: String,
        /// The first shard's campaign seed.
        first_seed: u64,
    },
    /// A shard's flight-software float type differs from the first shard's.
    Float {
        /// The shard.
        file: String,
        /// Its float type.
        float: FswFloat,
        /// The first shard.
        first_file: String,
        /// The first shard's float type.
        first_float: FswFloat,
    },
    /// A shard ran a different scenario (digests differ).
    Scenario {
        /// The shard.
        file: String,
        /// The first shard.
        first_file: String,
        /// What differs, `key: first vs this` (at most a few keys).
        differences: Vec<String>,
    },
    /// A run's seed is not the one the campaign derives for its index.
    ForgedSeed {
        /// The shard.
        file: String,
        /// The run's index.
        index: u64,
        /// The seed it carries.
        seed: u64,
        /// `run_seed(campaign_seed, index)`.
        expected: u64,
    },
    /// A run index appears twice.
    Duplicate {
        /// The run's index.
        index: u64,
        /// The shard it appears in first.
        first_file: String,
        /// The shard it appears in again.
        file: String,
    },
    /// The merged indices are not 0..N without gaps.
    Gap {
        /// Missing index ranges `[a, b)` up to the largest index present.
        missing: Vec<(u64, u64)>,
        /// Largest index present.
        largest: u64,
    },
}

fn ranges(missing: &[(u64, u64)]) -> String {
    let mut parts: Vec<String> = missing
        .iter()
        .take(5)
        .map(|&(a, b)| {
            if b == a + 1 {
                a.to_string()
            } else {
                format!("{a}..{b}")
            }
        })
        .collect();
    if missing.len() > 5 {
        parts.push(format!("and {} more ranges", missing.len() - 5));
    }
    parts.join(", ")
}

impl std::fmt::Display for MergeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoShards => f.write_str("montecarlo-merge: no shard files"),
            Self::NoRuns => f.write_str("montecarlo-merge: the shards hold no runs: nothing to merge"),
            Self::Build { .. } | Self::Contradiction { .. } | Self::Run { .. } => {
                self.fmt_edited(f)
            }
            Self::DigestCorrupt {
                file,
                recorded,
                computed,
            } => write!(
                f,
                "{file}: scenario digest {recorded:#018x} is not the digest of its scenario ({computed:#018x}): damaged or edited shard"
            ),
            Self::CampaignSeed {
                file,
                seed,
                first_file,
                first_seed,
            } => write!(
                f,
                "{file}: campaign seed {seed} differs from {first_file} (campaign seed {first_seed}): not the same campaign"
            ),
            Self::Float {
                file,
                float,
                first_file,
                first_float,
            } => write!(
                f,
                "{file}: flight software float type {float} differs from {first_file} ({first_float}): not the same campaign"
            ),
            Self::Scenario {
                file,
                first_file,
                differences,
            } => {
                write!(
                    f,
                    "{file}: scenario differs from {first_file}: not the same campaign"
                )?;
                if differences.is_empty() {
                    f.write_str(" (scenario text differs)")
                } else {
                    write!(f, " ({}: {first_file} vs {file})", differences.join("; "))
                }
            }
            Self::ForgedSeed {
                file,
                index,
                seed,
                expected,
            } => write!(
                f,
                "{file}: run {index} has seed {seed}, but the campaign derives {expected} for it: not a run of this campaign"
            ),
            Self::Duplicate {
                index,
                first_file,
                file,
            } => {
                if file == first_file {
                    write!(f, "{file}: run {index} appears twice")
                } else {
                    write!(f, "run {index} appears in both {first_file} and {file}")
                }
            }
            Self::Gap { missing, largest } => write!(
                f,
                "the merged runs must be indices 0..{} without gaps; missing: {}",
                largest + 1,
                ranges(missing)
            ),
        }
    }
}

impl MergeError {
    /// The refusals of a shard that is not what its build wrote.
    fn fmt_edited(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Build {
                file,
                build,
                first_file,
                first_build,
            } => write!(
                f,
                "{file}: written by {build}, {first_file} by {first_build}: shards of different builds may differ in their numerics and are not merged; re-run one with the other's build"
            ),
            Self::Contradiction { file, what } => {
                write!(f, "{file}: {what}: damaged or edited shard")
            }
            Self::Run { file, index, what } => write!(
                f,
                "{file}: run {index}: {what}: the summary contradicts itself or its shard (damaged or edited)"
            ),
            _ => Ok(()),
        }
    }
}

impl std::error::Error for MergeError {}

/// The keys whose values differ between two scenario TOML texts, as
/// `key: a vs b`, at most `limit` of them.
fn toml_differences(a: &str, b: &str, limit: usize) -> Vec<String> {
    fn walk(path: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
        match (a, b) {
            (toml::Value::Table(x), toml::Value::Table(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(&p, u, v, out),
                        (u, v) => out.push(format!(
                            "{p}: {} vs {}",
                            u.map_or("absent".into(), ToString::to_string),
                            v.map_or("absent".into(), ToString::to_string)
                        )),
                    }
                }
            }
            (x, y) if x != y => out.push(format!("{path}: {x} vs {y}")),
            _ => {}
        }
    }
    let (Ok(x), Ok(y)) = (a.parse::<toml::Table>(), b.parse::<toml::Table>()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    walk("", &toml::Value::Table(x), &toml::Value::Table(y), &mut out);
    if out.len() > limit {
        let more = out.len() - limit;
        out.truncate(limit);
        out.push(format!("and {more} more"));
    }
    out
}

/// A shard against the first one: the same build, an intact digest, the
/// same campaign seed, float type and scenario.
fn belongs(file: &str, s: &Shard, first_file: &str, first: &Shard) -> Result<(), MergeError> {
    if s.build != first.build {
        return Err(MergeError::Build {
            file: file.into(),
            build: s.build.to_string(),
            first_file: first_file.into(),
            first_build: first.build.to_string(),
        });
    }
    let computed = fnv1a64(s.scenario_toml.as_bytes());
    if computed != s.scenario_digest {
        return Err(MergeError::DigestCorrupt {
            file: file.into(),
            recorded: s.scenario_digest,
            computed,
        });
    }
    if s.campaign_seed != first.campaign_seed {
        return Err(MergeError::CampaignSeed {
            file: file.into(),
            seed: s.campaign_seed,
            first_file: first_file.into(),
            first_seed: first.campaign_seed,
        });
    }
    if s.fsw_float != first.fsw_float {
        return Err(MergeError::Float {
            file: file.into(),
            float: s.fsw_float,
            first_file: first_file.into(),
            first_float: first.fsw_float,
        });
    }
    if s.scenario_digest != first.scenario_digest || s.scenario != first.scenario {
        return Err(MergeError::Scenario {
            file: file.into(),
            first_file: first_file.into(),
            differences: toml_differences(&first.scenario_toml, &s.scenario_toml, 4),
        });
    }
    Ok(())
}

/// A shard's runs, each checked: its seed the campaign's, its summary
/// consistent with itself and with the shard.
fn checked_runs<'a>(
    file: &'a str,
    s: &'a Shard,
) -> Result<Vec<(&'a str, &'a RunRecord)>, MergeError> {
    let contradiction = |what| MergeError::Contradiction {
        file: file.into(),
        what,
    };
    let want = expected(s).map_err(contradiction)?;
    check_range(s).map_err(contradiction)?;
    let mut runs = Vec::new();
    for r in &s.runs {
        let expected = run_seed(s.campaign_seed, r.index);
        if r.seed != expected || r.summary.seed != expected {
            return Err(MergeError::ForgedSeed {
                file: file.into(),
                index: r.index,
                seed: if r.seed == expected {
                    r.summary.seed
                } else {
                    r.seed
                },
                expected,
            });
        }
        check_run(&want, r).map_err(|what| MergeError::Run {
            file: file.into(),
            index: r.index,
            what,
        })?;
        runs.push((file, r));
    }
    Ok(runs)
}

/// The runs by index: each index once (so each seed once: every seed is
/// checked to be its index's), `0..N` without a gap.
fn in_order(mut runs: Vec<(&str, &RunRecord)>) -> Result<Vec<RunRecord>, MergeError> {
    runs.sort_by_key(|(_, r)| r.index);
    if let Some(w) = runs.windows(2).find(|w| w[0].1.index == w[1].1.index) {
        return Err(MergeError::Duplicate {
            index: w[0].1.index,
            first_file: w[0].0.to_string(),
            file: w[1].0.to_string(),
        });
    }
    let Some(last) = runs.last() else {
        return Err(MergeError::NoRuns);
    };
    let largest = last.1.index;
    let mut missing = Vec::new();
    let mut next = 0;
    for (_, r) in &runs {
        if r.index > next {
            missing.push((next, r.index));
        }
        next = r.index + 1;
    }
    if !missing.is_empty() {
        return Err(MergeError::Gap { missing, largest });
    }
    Ok(runs.into_iter().map(|(_, r)| r.clone()).collect())
}

/// Merge shards of one campaign, each with the name of its file. Refuses
/// shards of another build, scenario (any field, float type included) or
/// campaign seed, a shard that contradicts its own records, runs whose
/// seed the campaign does not derive or whose summary contradicts itself
/// or its shard, duplicates, gaps and an empty set; the statistics then
/// equal the unsharded campaign's.
pub fn merge(shards: &[(String, Shard)]) -> Result<McStats, MergeError> {
    let (first_file, first) = shards.first().ok_or(MergeError::NoShards)?;
    let mut runs: Vec<(&str, &RunRecord)> = Vec::new();
    for (file, s) in shards {
        belongs(file, s, first_file, first)?;
        runs.extend(checked_runs(file, s)?);
    }
    let runs = in_order(runs)?;
    Ok(stats(&first.scenario, first.campaign_seed, &runs))
}
