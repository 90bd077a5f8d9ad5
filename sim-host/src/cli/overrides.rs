//! `--scenario` and the overrides `run` and `montecarlo` share, parsed by
//! clap straight into [`Overrides`].

use super::error::{err, CliError};
use crate::scenario::text::{apply, every_key_table, from_table, Setting};
use crate::scenario::{FswFloat, Scenario, ScenarioError};
use protocol::units::{M_PER_UM, N_PER_UN};
use std::path::Path;

/// The scenario `run`, `montecarlo` and `bench` take when none is named.
pub const DEFAULT_SCENARIO: &str = "optimal";

/// Float type of the flight software, as `--float` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FloatArg {
    // No doc comments on the values: clap would print them as a list and
    // change the layout of `--help`.
    F32,
    F64,
}

impl From<FloatArg> for FswFloat {
    fn from(f: FloatArg) -> Self {
        match f {
            FloatArg::F32 => FswFloat::F32,
            FloatArg::F64 => FswFloat::F64,
        }
    }
}

/// Scenario and overrides shared by `run` and `montecarlo`.
#[derive(clap::Args, Debug, Clone)]
pub struct Overrides {
    /// Built-in scenario name, or a path to a scenario .toml file.
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Simulated duration, s (overrides the scenario).
    #[arg(long = "duration", value_name = "S", allow_negative_numbers = true)]
    pub duration_s: Option<f64>,
    /// Thrust noise per firing thruster per sample, uN (both spacecraft).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub thrust_noise_un: Option<f64>,
    /// True COM offset of the primary, um, as X,Y,Z (e.g. -150,-150,-150).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub offset_um: Option<String>,
    /// Float type of the flight software.
    #[arg(long, value_name = "f32|f64")]
    pub float: Option<FloatArg>,
    #[command(flatten)]
    pub set: SetArgs,
}

/// `--set key.path=value`, for every command that takes a scenario.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SetArgs {
    /// Set one scenario key, as `comcal scenarios show` names it (a dotted
    /// path, array elements as name[i]), to a TOML value: e.g. --set
    /// truth.primary.thrust_noise_n=3e-7, --set onboard.float=f32. Repeatable;
    /// applied in order, before the command's own options (which win);
    /// checked as in a file. Every key: docs/scenario-reference.md.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub settings: Vec<Setting>,
}

impl SetArgs {
    /// `s` with the settings applied and validated; a refusal names the
    /// `--set` it comes from.
    pub fn apply(&self, s: &Scenario) -> Result<Scenario, CliError> {
        if self.settings.is_empty() {
            return Ok(s.clone());
        }
        let named = |t: &Setting, e: ScenarioError| -> CliError {
            // The cause (serde's, quoting the line) joined in: a new
            // error would drop it.
            let cause = std::error::Error::source(&e).map_or(String::new(), |c| format!(": {c}"));
            err(format!("--set {}={}: {e}{cause}", t.path, t.value))
        };
        let mut table = every_key_table(s)?;
        let mut out = s.clone();
        for t in &self.settings {
            // Parsed after each, so a value serde refuses (an unknown
            // enum word) is pinned on its own --set.
            apply(&mut table, t).map_err(|e| named(t, e))?;
            out = from_table(&table).map_err(|e| named(t, e))?;
        }
        out.validate().map_err(|e| {
            let path = match &e {
                ScenarioError::Invalid { path, .. } => path.clone(),
                _ => String::new(),
            };
            match self
                .settings
                .iter()
                .rev()
                .find(|t| path == t.path || path.starts_with(&format!("{}.", t.path)))
            {
                Some(t) => named(t, e),
                None => e.into(),
            }
        })?;
        Ok(out)
    }
}

impl Overrides {
    /// The scenario with the overrides applied and validated.
    pub fn scenario(&self) -> Result<Scenario, CliError> {
        let mut s = self.set.apply(&Scenario::load(&self.scenario)?)?;
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(err(format!(
                    "--duration {d}: must be a positive number of seconds"
                )));
            }
            s.duration_s = d;
        }
        if let Some(x) = self.thrust_noise_un {
            if !(x.is_finite() && x >= 0.0) {
                return Err(err(format!("--thrust-noise-un {x}: must be >= 0 uN")));
            }
            s.truth.primary.thrust_noise_n = x * N_PER_UN;
            s.truth.secondary.thrust_noise_n = x * N_PER_UN;
        }
        if let Some(text) = &self.offset_um {
            let v: Result<Vec<f64>, _> = text.split(',').map(|p| p.trim().parse::<f64>()).collect();
            match v.as_deref() {
                Ok([x, y, z]) if [x, y, z].iter().all(|c| c.is_finite()) => {
                    s.truth.primary.com_offset_m = [x * M_PER_UM, y * M_PER_UM, z * M_PER_UM];
                }
                _ => {
                    return Err(err(format!(
                        "--offset-um '{text}': expected three numbers in um, e.g. 200,200,200"
                    )))
                }
            }
        }
        if let Some(f) = self.float {
            s.onboard.float = f.into();
        }
        s.validate()?;
        Ok(s)
    }
}

/// The scenario file a `--scenario` names, if it names one (see
/// [`Scenario::load`]).
pub(crate) fn scenario_input(o: &Overrides) -> Option<&Path> {
    o.scenario
        .ends_with(".toml")
        .then_some(Path::new(o.scenario.as_str()))
}
