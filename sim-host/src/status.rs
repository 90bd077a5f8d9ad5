//! What a run's result is worth, and the exit status that says so.
//!
//! A run that did not produce a valid estimate must never print one: every
//! cause below has its own documented exit code, and Monte Carlo counts such
//! runs apart rather than averaging them in.

use serde::{Deserialize, Serialize};

/// Exit code: the run completed and its estimate is valid.
pub const EXIT_OK: u8 = 0;
/// Exit code: replay found a reply that differs, a damaged or missing part,
/// or an unmatched reply.
pub const EXIT_REPLAY_MISMATCH: u8 = 1;
/// Exit code: bad input (scenario, option, file) or an output that could not
/// be written; nothing was simulated, or what was is not kept.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code: the flight software refused its configuration.
pub const EXIT_CONFIG_REFUSED: u8 = 3;
/// Exit code: the run ended without a valid estimate.
pub const EXIT_NO_ESTIMATE: u8 = 4;
/// Exit code: the truth went non-finite.
pub const EXIT_TRUTH_NON_FINITE: u8 = 5;
/// Exit code: interrupted by SIGINT or SIGTERM (128 + SIGINT, as a shell
/// reports Ctrl-C); the run's temporary files were removed.
pub const EXIT_INTERRUPTED: u8 = 130;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", tag = "status", content = "reason")]
pub enum RunStatus {
    /// Completed with a valid estimate.
    #[default]
    Ok,
    /// The flight software refused its configuration (its reason).
    ConfigRefused(String),
    /// No valid estimate was produced (why).
    NoEstimate(String),
    /// The truth went non-finite (where and when).
    TruthNonFinite(String),
}

impl RunStatus {
    /// Whether the run's estimate may be reported and averaged.
    pub fn is_ok(&self) -> bool {
        matches!(self, Self::Ok)
    }

    /// The documented exit code of this outcome.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Ok => EXIT_OK,
            Self::ConfigRefused(_) => EXIT_CONFIG_REFUSED,
            Self::NoEstimate(_) => EXIT_NO_ESTIMATE,
            Self::TruthNonFinite(_) => EXIT_TRUTH_NON_FINITE,
        }
    }

    /// Short machine-readable name (`ok`, `config_refused`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::ConfigRefused(_) => "config_refused",
            Self::NoEstimate(_) => "no_estimate",
            Self::TruthNonFinite(_) => "truth_non_finite",
        }
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ok => f.write_str("ok"),
            Self::ConfigRefused(why) => {
                write!(f, "the flight software refused its configuration: {why}")
            }
            Self::NoEstimate(why) => write!(f, "no valid estimate: {why}"),
            Self::TruthNonFinite(why) => write!(f, "the truth went non-finite: {why}"),
        }
    }
}
