//! The progress bar of the long subcommands.

use indicatif::{ProgressBar, ProgressStyle};

pub(crate) fn progress_bar(len: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(&format!(
        "{what} [{{bar:40}}] {{percent:>3}}% {{elapsed}} (eta {{eta}})"
    )) {
        b.set_style(style);
    }
    b
}
