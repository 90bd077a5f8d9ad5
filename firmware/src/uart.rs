//! Polled driver for the CMSDK APB UART of the mps2 boards (UART0 at
//! `0x4000_4000` on mps2-an386). No interrupts, no FIFO: QEMU holds bytes
//! back on its side (TCP flow control) while the receive buffer is full, so
//! polling loses nothing.

/// Base address of UART0.
const UART0_BASE: usize = 0x4000_4000;
/// Data register: read takes the received byte, write sends one.
const DATA: usize = 0x00;
/// Status register.
const STATE: usize = 0x04;
/// Control register.
const CTRL: usize = 0x08;
/// Baud-rate divider (QEMU ignores the value but wants it at least 16).
const BAUDDIV: usize = 0x10;

const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
/// Receive overrun, write 1 to clear.
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;

/// One CMSDK APB UART.
#[derive(Debug)]
pub struct Uart {
    base: usize,
}

impl Uart {
    /// UART0, enabled for transmit and receive.
    pub fn uart0() -> Self {
        let u = Self { base: UART0_BASE };
        u.write_reg(BAUDDIV, 16);
        u.write_reg(CTRL, CTRL_TX_EN | CTRL_RX_EN);
        u
    }

    // The one place with unsafe code in the driver: volatile access to the
    // UART's memory-mapped registers.
    #[allow(unsafe_code)]
    fn read_reg(&self, offset: usize) -> u32 {
        // SAFETY: `base + offset` is one of the word-aligned registers of a
        // CMSDK UART that exists on this board (mps2-an386 memory map);
        // reading it has no effect beyond the documented register semantics.
        unsafe { core::ptr::read_volatile((self.base + offset) as *const u32) }
    }

    #[allow(unsafe_code)]
    fn write_reg(&self, offset: usize, value: u32) {
        // SAFETY: as in `read_reg`; the register is writable.
        unsafe { core::ptr::write_volatile((self.base + offset) as *mut u32, value) }
    }

    /// Wait for a byte and take it.
    pub fn read_byte(&self) -> u8 {
        loop {
            let state = self.read_reg(STATE);
            if state & STATE_RX_OVERRUN != 0 {
                self.write_reg(STATE, STATE_RX_OVERRUN);
            }
            if state & STATE_RX_FULL != 0 {
                // Only the low 8 bits carry data.
                return (self.read_reg(DATA) & 0xff) as u8;
            }
            core::hint::spin_loop();
        }
    }

    /// Send one byte, waiting while the transmitter is busy.
    pub fn write_byte(&self, byte: u8) {
        while self.read_reg(STATE) & STATE_TX_FULL != 0 {
            core::hint::spin_loop();
        }
        self.write_reg(DATA, u32::from(byte));
    }

    /// Send every byte of `bytes`.
    pub fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            self.write_byte(b);
        }
    }
}
