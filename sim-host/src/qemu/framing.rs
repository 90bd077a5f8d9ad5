//! Framing over the serial line: a serial line has no message boundaries,
//! so the link knows from the protocol how many frames answer each request
//! (see the module doc of [`super`]).

use super::error::QemuError;
use super::process::QemuLink;
use crate::error::SimError;
use crate::link::{FswLink, InProcess};
use protocol::{command_flags, Frame, FrameKind};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

impl QemuLink {
    /// An error if bytes arrived that no request asked for (a reply the
    /// protocol did not foresee).
    fn check_idle(&mut self) -> Result<(), QemuError> {
        if !self.rx.is_empty() {
            return Err(QemuError::UnexpectedBytes(self.rx.len()));
        }
        let s = self.stream()?;
        let io = QemuError::Io;
        s.set_nonblocking(true).map_err(io)?;
        let mut probe = [0u8; 64];
        let peeked = s.peek(&mut probe);
        s.set_nonblocking(false).map_err(io)?;
        match peeked {
            Ok(0) => Err(self.exit_or(QemuError::Closed)),
            Ok(n) => Err(QemuError::UnexpectedBytes(n)),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(io(e)),
        }
    }

    /// A serial-line error, or QEMU's exit when that is what caused it.
    fn io_error(&mut self, e: std::io::Error) -> QemuError {
        self.exit_or(QemuError::Io(e))
    }

    /// QEMU's exit, when it is on its way out, else `fallback`. A reset or
    /// closed line usually means QEMU is exiting (only QEMU holds the
    /// firmware's end of it): give it time to be reaped so the error says
    /// why (an abort that writes a core dump can take seconds on a machine
    /// that keeps them; on a loaded one the line closed before QEMU was
    /// reaped, and the error said only that it closed).
    fn exit_or(&mut self, fallback: QemuError) -> QemuError {
        let waited = Instant::now();
        loop {
            if let Err(exited) = self.check_running() {
                return exited;
            }
            if waited.elapsed() > Duration::from_secs(5) {
                return fallback;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The timeout error with how far the replies got (expected, complete).
    fn timeout(&self, progress: (usize, usize)) -> QemuError {
        QemuError::ReplyTimeout {
            waited: self.reply_timeout,
            expected_frames: progress.0,
            got_frames: progress.1,
            partial_bytes: self.rx.len(),
        }
    }

    /// Read one complete reply frame, appending its bytes to `reply`.
    fn read_frame(
        &mut self,
        reply: &mut Vec<u8>,
        deadline: Instant,
        progress: (usize, usize),
    ) -> Result<Frame, QemuError> {
        loop {
            if let Some(end) = self.rx.iter().position(|&b| b == 0) {
                let frame: Vec<u8> = self.rx.drain(..=end).collect();
                reply.extend_from_slice(&frame);
                return protocol::decode(&frame).map_err(QemuError::Decode);
            }
            let Some(left) = deadline
                .checked_duration_since(Instant::now())
                .filter(|d| !d.is_zero())
            else {
                return Err(self.timeout(progress));
            };
            let mut buf = [0u8; 1024];
            let s = self.stream()?;
            s.set_read_timeout(Some(left)).map_err(QemuError::Io)?;
            match s.read(&mut buf) {
                Ok(0) => return Err(self.exit_or(QemuError::Closed)),
                Ok(n) => self.rx.extend_from_slice(buf.get(..n).unwrap_or(&[])),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    self.check_running()?;
                    return Err(self.timeout(progress));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io_error(e)),
            }
        }
    }

    /// Send the encoded frames of `request`; append every reply byte to
    /// `reply`, returning once all the replies the protocol foresees are in.
    pub fn exchange_frames(
        &mut self,
        request: &[u8],
        reply: &mut Vec<u8>,
    ) -> Result<(), QemuError> {
        self.check_idle()?;
        // Only a sensor frame is answered (a configuration frame is not,
        // nor is a frame the firmware cannot decode); whether an estimate
        // or a fault report follows its command the command says, so this link keeps no copy
        // of the flight software's estimate schedule.
        let sensors = request
            .split(|&b| b == 0)
            .filter(|f| matches!(protocol::decode(f), Ok(Frame::Sensor(_))))
            .count();
        if let Err(e) = self.stream()?.write_all(request) {
            return Err(self.io_error(e));
        }
        let deadline = Instant::now() + self.reply_timeout;
        let mut expected = 0usize;
        let mut got = 0usize;
        for _ in 0..sensors {
            expected += 1;
            let command = match self.read_frame(reply, deadline, (expected, got))? {
                Frame::Command(c) => c,
                other => {
                    return Err(QemuError::UnexpectedFrame(format!(
                        "{:?} frame where a command was due",
                        other.kind()
                    )))
                }
            };
            got += 1;
            // What follows the command, in the order the flight software
            // writes it.
            let follows = [
                (
                    command_flags::ESTIMATE_FOLLOWS,
                    FrameKind::Estimate,
                    "an estimate",
                ),
                (
                    command_flags::FAULT_FOLLOWS,
                    FrameKind::Fault,
                    "a fault report",
                ),
            ];
            for (flag, kind, what) in follows {
                if command.flags & flag == 0 {
                    continue;
                }
                expected += 1;
                let f = self.read_frame(reply, deadline, (expected, got))?;
                if f.kind() != kind {
                    return Err(QemuError::UnexpectedFrame(format!(
                        "{:?} frame where {what} was due",
                        f.kind()
                    )));
                }
                got += 1;
            }
        }
        if !self.rx.is_empty() {
            return Err(QemuError::UnexpectedBytes(self.rx.len()));
        }
        Ok(())
    }
}

impl FswLink for QemuLink {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        self.exchange_frames(request, reply).map_err(SimError::from)
    }
}

/// Either kind of link, so that one run can mix them (e.g. the primary on
/// QEMU, the secondary in process) in `sil::run_with`'s `[L; 2]`.
#[derive(Debug)]
pub enum AnyLink {
    /// In this process.
    InProcess(InProcess),
    /// Firmware under QEMU.
    Qemu(Box<QemuLink>),
}

impl FswLink for AnyLink {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        match self {
            Self::InProcess(l) => l.exchange(request, reply),
            Self::Qemu(l) => l.exchange(request, reply),
        }
    }
}
