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
//! - [`cost`]: the cost figures of a `cost` build;
//! - [`options`]: how QEMU is run.

mod cost;
mod elf;
mod error;
mod framing;
mod options;
mod process;

pub use cost::{measure_cost, parse_cost, CostFigures};
pub use elf::firmware_float;
pub use error::QemuError;
pub use framing::AnyLink;
pub use options::{QemuOptions, QEMU_PROGRAM};
pub use process::{qemu_available, QemuLink};
