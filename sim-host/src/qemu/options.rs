//! How QEMU is run.

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

/// The QEMU system emulator for 32-bit Arm.
pub const QEMU_PROGRAM: &str = "qemu-system-arm";

/// How QEMU is run.
#[derive(Debug, Clone, PartialEq)]
pub struct QemuOptions {
    /// The emulator, [`QEMU_PROGRAM`] on PATH by default.
    pub program: PathBuf,
    /// Deterministic instruction counting (`-icount shift=0,align=off,sleep=off`):
    /// one virtual nanosecond per instruction, for the cost figures.
    pub icount: bool,
    /// Longest wait for the replies to one request.
    pub reply_timeout: Duration,
    /// Longest wait for QEMU's serial port to listen.
    pub connect_timeout: Duration,
    /// Further arguments, after the machine, serial and icount ones: e.g.
    /// `-d exec,nochain -D trace.log` for an execution trace, or `-qmp` to
    /// switch the trace on and off while the firmware runs.
    pub extra_args: Vec<OsString>,
}

impl Default for QemuOptions {
    fn default() -> Self {
        Self {
            program: PathBuf::from(QEMU_PROGRAM),
            icount: false,
            reply_timeout: Duration::from_secs(10),
            connect_timeout: Duration::from_secs(10),
            extra_args: Vec::new(),
        }
    }
}
