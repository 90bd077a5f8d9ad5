//! The error every subcommand returns.

/// A failed subcommand, printed as `comcal: error: ...`.
pub type CliError = Box<dyn std::error::Error>;

pub(crate) fn err(msg: impl Into<String>) -> CliError {
    msg.into().into()
}
