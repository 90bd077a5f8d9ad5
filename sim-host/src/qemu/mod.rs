//! Processor-in-the-loop: the flight software as firmware on an emulated
//! Cortex-M4F (QEMU `mps2-an386`), reached over its UART.
//!
//! [`QemuLink`] starts QEMU with the firmware ELF, connects to the emulated
//! serial port over loopback TCP, and carries the same encoded frames as the
//! in-process link ([`crate::sil::InProcess`]), byte for byte. A serial line
//! has no message boundaries, so the link knows how many frames answer a
//! request from the protocol itself: nothing for a configuration frame, a
//! command frame for each sensor frame, and after it an estimate frame when
//! one is due (every `estimate_every_steps` accepted sensor frames of a
//! configured primary; a refused sensor frame is answered by an idle
//! command and counts for nothing). QEMU is killed when the link is
//! dropped, on success, on error and on unwinding alike.
//!
//! - [`process`]: starting QEMU, its pipes, stopping it;
//! - [`framing`]: the frames each request is answered with, [`AnyLink`];
//! - [`elf`]: the float type a firmware image names;
//! - [`cost`]: the cost figures of a `cost` build.

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

mod cost;
mod elf;
mod error;
mod framing;
mod process;

pub use cost::{measure_cost, parse_cost, CostFigures};
pub use elf::firmware_float;
pub use error::QemuError;
pub use framing::AnyLink;
pub use process::{qemu_available, QemuLink};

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
