//! Cost figures measured on the target itself, printed over semihosting:
//! the stack high-water mark (by painting), overall and over the control
//! steps apart, and the instructions per control step. QEMU's DWT cycle
//! counter reads 0, but under `-icount shift=0` one virtual nanosecond is
//! one instruction, so the SysTick (running on the virtual core clock)
//! counts instructions; how many per tick is calibrated at start against a
//! loop whose instruction count is exact by construction (`calibration_loop`).
//! Instructions, not cycles.
//!
//! Why a calibration rather than the ratio derived from the board (the
//! mps2-an386 core clock is 25 MHz, so a tick is 40 ns, 40 instructions):
//! the derivation holds only as long as QEMU models the SysTick on that
//! clock, which it has changed before; the loop measures the ratio that
//! holds in the QEMU that runs. Under QEMU 7.2 it reads 40 exactly
//! (50,000 ticks for 2,000,000 instructions). The loop used to be
//! `cortex_m::asm::delay(n)`, taken for n + 2 instructions: its loop runs
//! n + 1 iterations of two, so every figure read half the truth
//! (`tests/tests/pil_qemu.rs` now checks the meter against an execution
//! trace).

use cortex_m::peripheral::SYST;
use cortex_m_semihosting::hprintln;

/// Painted below the stack pointer at start.
const PAINT: u32 = 0x5afe_c0de;
/// How far below the start-time stack pointer to paint, bytes. The RAM goal
/// is 32 KiB; a high-water mark at the bottom of the window is reported as
/// "at least".
const PAINT_WINDOW: usize = 256 * 1024;
/// Headroom left unpainted under the painter's own frame, bytes.
const PAINT_GUARD: usize = 256;
/// SysTick counter width.
const SYST_MASK: u32 = 0x00ff_ffff;
/// Iterations of the calibration loop.
const CAL_ITERATIONS: u32 = 1_000_000;
/// Instructions the calibration loop executes: `subs; bne` per iteration.
/// The handful around it (the counter's two reads, loading the count) are
/// fewer than a tick's worth, so they are not counted.
const CAL_INSTRUCTIONS: u32 = 2 * CAL_ITERATIONS;
/// Print the figures every this many control steps.
const REPORT_EVERY: u32 = 100;

extern "C" {
    /// Top of the stack (cortex-m-rt's `link.x`).
    static _stack_start: u32;
}

/// SysTick now (counts down). Out of line so that an execution trace sees
/// where a measured interval starts and ends (the test in
/// `tests/tests/pil_qemu.rs` finds this function by its name).
#[inline(never)]
pub fn now() -> u32 {
    SYST::get_current()
}

/// Exactly `CAL_INSTRUCTIONS` instructions, whatever the compiler does
/// around it: `cortex_m::asm::delay` is documented in cycles, not
/// instructions, and its count has changed between versions.
#[allow(unsafe_code)]
fn calibration_loop() {
    // SAFETY: counts a scratch register down to zero and touches neither
    // memory nor the stack; the flags it changes are declared clobbered
    // (no `preserves_flags`).
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) CAL_ITERATIONS => _,
            options(nomem, nostack),
        );
    }
}

/// Ticks since `t0`, modulo the counter's 24 bits: an interval longer than
/// 2^24 ticks (671 M instructions at QEMU's 40 a tick) would read short.
/// The longest measured is the configuration, 50 M at its goal.
fn ticks_since(t0: u32) -> u32 {
    t0.wrapping_sub(now()) & SYST_MASK
}

/// Running figures.
#[derive(Debug)]
pub struct Meter {
    cal_ticks: u32,
    stack_top: usize,
    paint_bottom: usize,
    /// High-water mark before the first control step (the configuration
    /// frames), bytes; the stack is painted again after it, so that the
    /// control steps' own mark is measured apart.
    setup_high_water: Option<(usize, bool)>,
    frame_ticks: u64,
    /// Ticks of the frames before the first control step (the
    /// configuration: how long a restarted flight software is blind).
    configure_ticks: u64,
    steps: u32,
    sum_ticks: u64,
    max_ticks: u32,
    /// The control step (from 1) that took `max_ticks`, the first if tied:
    /// which step to trace for the worst case.
    max_step: u32,
    min_ticks: u32,
}

impl Meter {
    /// Paint the stack, calibrate the counter.
    pub fn start() -> Self {
        let (stack_top, paint_bottom) = paint();
        let t0 = now();
        calibration_loop();
        let cal_ticks = ticks_since(t0).max(1);
        hprintln!(
            "cost: calibration {} ticks per {} instructions",
            cal_ticks,
            CAL_INSTRUCTIONS
        );
        Self {
            cal_ticks,
            stack_top,
            paint_bottom,
            setup_high_water: None,
            frame_ticks: 0,
            configure_ticks: 0,
            steps: 0,
            sum_ticks: 0,
            max_ticks: 0,
            max_step: 0,
            min_ticks: u32::MAX,
        }
    }

    fn instructions(&self, ticks: u64) -> u64 {
        ticks * u64::from(CAL_INSTRUCTIONS) / u64::from(self.cal_ticks)
    }

    /// The bytes of a frame went through the link since `t0`; `delimiter`
    /// when they closed it, `replied` when it was answered. A control step
    /// is one sensor frame through decode, the onboard loop and the
    /// encoding of the replies (not the UART waits).
    pub fn frame_done(&mut self, t0: u32, delimiter: bool, replied: bool) {
        self.frame_ticks += u64::from(ticks_since(t0));
        if !delimiter {
            return;
        }
        let ticks = u32::try_from(self.frame_ticks).unwrap_or(u32::MAX);
        self.frame_ticks = 0;
        // Config frames (no reply) and idle delimiters are not control
        // steps; every sensor frame is answered.
        if !replied {
            if self.steps == 0 {
                self.configure_ticks += u64::from(ticks);
                // Before the first control step: the configuration. Painted
                // again, the steps measure their own mark.
                let hw = high_water(self.stack_top, self.paint_bottom);
                self.setup_high_water = match self.setup_high_water {
                    Some(old) if old.0 >= hw.0 => Some(old),
                    _ => Some(hw),
                };
                self.paint_bottom = paint().1;
            }
            return;
        }
        self.steps += 1;
        self.sum_ticks += u64::from(ticks);
        if ticks > self.max_ticks {
            self.max_ticks = ticks;
            self.max_step = self.steps;
        }
        self.min_ticks = self.min_ticks.min(ticks);
        if self.steps.is_multiple_of(REPORT_EVERY) {
            self.report();
        }
    }

    fn report(&self) {
        // Converted before dividing: a mean in whole ticks would be off by
        // up to a tick's worth of instructions.
        let mean = self.instructions(self.sum_ticks) / u64::from(self.steps.max(1));
        let stepping = high_water(self.stack_top, self.paint_bottom);
        let setup = self.setup_high_water.unwrap_or((0, false));
        let overall = if setup.0 > stepping.0 {
            setup
        } else {
            stepping
        };
        let at_least = |clipped: bool| if clipped { ">=" } else { "" };
        hprintln!(
            "cost: steps {} instructions/step mean {} max {} min {} stack high-water {}{} bytes configuring {}{} stepping {}{} configure-instructions {} max-step {}",
            self.steps,
            mean,
            self.instructions(u64::from(self.max_ticks)),
            self.instructions(u64::from(self.min_ticks)),
            at_least(overall.1),
            overall.0,
            at_least(setup.1),
            setup.0,
            at_least(stepping.1),
            stepping.0,
            self.instructions(self.configure_ticks),
            self.max_step
        );
    }
}

/// Paint the stack below the current stack pointer; returns the stack top
/// and the bottom of the painted window.
#[inline(never)]
#[allow(unsafe_code)]
fn paint() -> (usize, usize) {
    // Only the address of the linker symbol is taken.
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let sp = cortex_m::register::msp::read() as usize;
    let hi = (sp - PAINT_GUARD) & !3;
    let lo = hi.saturating_sub(PAINT_WINDOW);
    let mut p = lo;
    while p < hi {
        // SAFETY: [lo, hi) lies below the live stack (interrupts are off, so
        // nothing else uses it) and inside the 4 MiB of RAM for any stack
        // top the board's memory.x allows; words are aligned.
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
    (top, lo)
}

/// Bytes of stack ever used, from the lowest word no longer painted; `true`
/// when the paint was used up to the bottom of the window.
#[allow(unsafe_code)]
fn high_water(top: usize, bottom: usize) -> (usize, bool) {
    let mut p = bottom;
    while p < top {
        // SAFETY: reads aligned words of RAM painted by `paint`.
        if unsafe { core::ptr::read_volatile(p as *const u32) } != PAINT {
            break;
        }
        p += 4;
    }
    (top - p, p == bottom)
}
