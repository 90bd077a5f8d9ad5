//! defmt global logger over semihosting: the encoded frames go to QEMU's
//! standard output (`-semihosting-config enable=on,target=native`); decode
//! them on the host with `defmt-print -e <firmware ELF>`.

use core::cell::RefCell;
use cortex_m::interrupt::{self, Mutex};
use cortex_m_semihosting::hio::{self, HostStream};

#[defmt::global_logger]
struct Logger;

/// The encoder and the host stream, shared by acquire/write/release. The
/// firmware runs no interrupts, so a critical section is only a formality.
static STATE: Mutex<RefCell<State>> = Mutex::new(RefCell::new(State {
    encoder: defmt::Encoder::new(),
    stream: None,
}));

struct State {
    encoder: defmt::Encoder,
    stream: Option<HostStream>,
}

fn with_state(f: impl FnOnce(&mut defmt::Encoder, &mut dyn FnMut(&[u8]))) {
    interrupt::free(|cs| {
        let mut st = STATE.borrow(cs).borrow_mut();
        let State { encoder, stream } = &mut *st;
        if stream.is_none() {
            *stream = hio::hstdout().ok();
        }
        let mut write = |bytes: &[u8]| {
            if let Some(s) = stream.as_mut() {
                // Logging must not stop the flight software: drop on error.
                let _ = s.write_all(bytes);
            }
        };
        f(encoder, &mut write);
    });
}

// SAFETY: defmt's contract is that acquire/release bracket each frame and
// are not re-entered; the firmware is single-threaded without interrupts,
// and all state sits behind a critical-section mutex.
#[allow(unsafe_code)]
unsafe impl defmt::Logger for Logger {
    fn acquire() {
        with_state(|e, w| e.start_frame(w));
    }

    unsafe fn flush() {}

    unsafe fn release() {
        with_state(|e, w| e.end_frame(w));
    }

    unsafe fn write(bytes: &[u8]) {
        with_state(|e, w| e.write(bytes, w));
    }
}
