//! comcal flight software as firmware for the Cortex-M4F (QEMU
//! `mps2-an386`): bytes from UART0 go into [`fsw::Link`], its
//! encoded replies go back out. The same `Link` runs in process in the
//! simulator, so both answer every frame with the same bytes.
//!
//! Features: `f64` runs the flight software in double precision (default
//! f32); `cost` measures the stack high-water mark and the instructions per
//! control step and prints them over semihosting; `defmt` logs over
//! semihosting.
#![no_std]
#![no_main]

#[cfg(feature = "cost")]
mod cost;
#[cfg(feature = "defmt")]
mod logger;
mod uart;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use fsw::{Link, MAX_REPLY_BYTES};
use panic_halt as _;
use protocol::MAX_ENCODED;

/// Float type of the flight software in this build.
#[cfg(not(feature = "f64"))]
type Float = f32;
/// Float type of the flight software in this build.
#[cfg(feature = "f64")]
type Float = f64;

/// A marker the host can find in the ELF to tell which float type this
/// build runs (`sim_host::qemu::firmware_float`).
#[cfg(not(feature = "f64"))]
#[used]
static FSW_FLOAT_MARKER: [u8; 21] = *b"comcal-fsw-float=f32\0";
/// See above.
#[cfg(feature = "f64")]
#[used]
static FSW_FLOAT_MARKER: [u8; 21] = *b"comcal-fsw-float=f64\0";

/// Name of the float type in this build.
#[cfg(all(feature = "defmt", not(feature = "f64")))]
const FLOAT_NAME: &str = "f32";
/// Name of the float type in this build.
#[cfg(all(feature = "defmt", feature = "f64"))]
const FLOAT_NAME: &str = "f64";

/// SysTick reload for 1 ms at the board's 25 MHz core clock.
#[cfg(not(feature = "cost"))]
const SYSTICK_RELOAD: u32 = 25_000 - 1;
/// Free-running over the full 24 bits, to time control steps.
#[cfg(feature = "cost")]
const SYSTICK_RELOAD: u32 = 0x00ff_ffff;

// `#[entry]` expands to the exported reset-time entry symbol, which the
// `unsafe_code` lint counts as unsafe.
#[allow(unsafe_code)]
#[entry]
fn main() -> ! {
    // Keep the marker through the linker's section garbage collection.
    core::hint::black_box(&FSW_FLOAT_MARKER);
    let Some(mut core) = cortex_m::Peripherals::take() else {
        halt()
    };
    // A running SysTick (no interrupt) keeps QEMU's timers ticking: without
    // it about half of the runs stalled a second on the first frame.
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(SYSTICK_RELOAD);
    core.SYST.clear_current();
    core.SYST.enable_counter();

    #[cfg(feature = "cost")]
    let mut meter = cost::Meter::start();
    // `println` prints whatever the build's `DEFMT_LOG` level; the per-frame
    // counters below are `debug` (build with `DEFMT_LOG=debug` to see them).
    #[cfg(feature = "defmt")]
    defmt::println!("comcal firmware up, float {=str}", FLOAT_NAME);

    let uart = uart::Uart::uart0();
    let mut link = Link::<Float>::new();
    let mut out = [0u8; MAX_REPLY_BYTES];
    // One frame's bytes are collected first and then go through the link in
    // one call: the same bytes in the same order as feeding them one by
    // one, and the cost build times the work of a frame in one interval.
    let mut rx = [0u8; MAX_ENCODED + 1];
    loop {
        let mut n = 0;
        let mut delimiter = false;
        for slot in rx.iter_mut() {
            let byte = uart.read_byte();
            *slot = byte;
            n += 1;
            if byte == 0 {
                delimiter = true;
                break;
            }
        }
        #[cfg(feature = "cost")]
        let t0 = cost::now();
        let m = link.push(rx.get(..n).unwrap_or(&[]), &mut out);
        #[cfg(feature = "cost")]
        meter.frame_done(t0, delimiter, m > 0);
        uart.write_all(out.get(..m).unwrap_or(&[]));
        #[cfg(feature = "defmt")]
        if delimiter {
            let c = link.counters();
            defmt::debug!(
                "frames in {} out {} refused {} decode errors {}",
                c.frames_in,
                c.frames_out,
                c.refused,
                c.decode_errors
            );
        }
        #[cfg(not(any(feature = "cost", feature = "defmt")))]
        let _ = delimiter;
    }
}

/// Nothing left to do.
fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}
