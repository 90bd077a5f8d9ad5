//! Standard output that survives a closed pipe, and the print macros of
//! the subcommands (declared first in [`crate::cli`], so every subcommand
//! module sees them).

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

// In the cli modules `println!` and `print!` go through
// [`out`] and return a `StdoutError` with `?` (so they are for functions
// returning a `Result`), and `eprintln!` never panics (a closed stderr drops
// the line): the std macros panic on a closed pipe.
// The arguments are formatted first, in the caller (where a `?` in them
// means what it says).
macro_rules! println {
    ($($arg:tt)*) => {{
        let text = format!($($arg)*);
        // `o` is a `dyn Write`: its methods need no import.
        $crate::cli::stdout::out(|o| o.write_all(format!("{text}\n").as_bytes()))?
    }};
}

macro_rules! print {
    ($($arg:tt)*) => {{
        let text = format!($($arg)*);
        $crate::cli::stdout::out(|o| o.write_all(text.as_bytes()))?
    }};
}

macro_rules! eprintln {
    ($($arg:tt)*) => {{
        let line = format!("{}\n", format_args!($($arg)*));
        let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
    }};
}

/// Standard output could not be written (a full disk, a closed file; a
/// closed pipe is not an error, see [`out`]).
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.0)
    }
}

static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);

/// Whether the reader of standard output went away (`comcal ... | head`);
/// what is still to be printed is dropped.
pub fn stdout_closed() -> bool {
    STDOUT_CLOSED.load(Ordering::Relaxed)
}

/// Write to the locked standard output and flush. A closed pipe ends the
/// output quietly (the command still finishes and exits with its own code);
/// any other write error is a [`StdoutError`].
pub fn out(f: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), StdoutError> {
    if stdout_closed() {
        return Ok(());
    }
    let mut o = std::io::stdout().lock();
    match f(&mut o).and_then(|()| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            STDOUT_CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(StdoutError(e)),
    }
}
