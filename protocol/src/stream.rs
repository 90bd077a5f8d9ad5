//! Streaming decoder: bytes arrive in arbitrary pieces (a UART), frames come
//! out at each `0x00` delimiter.

use crate::codec::{decode, MAX_ENCODED};
use crate::error::DecodeError;
use crate::frames::Frame;
use heapless::Vec;

/// Collects bytes up to each delimiter and decodes the frame between.
///
/// A frame that overruns the buffer is discarded up to its delimiter and
/// reported once as [`DecodeError::Oversize`]; the decoder then resumes with
/// the next frame, so one bad frame never loses the ones after it.
#[derive(Debug, Default)]
pub struct StreamDecoder {
    buf: Vec<u8, MAX_ENCODED>,
    overflowed: bool,
}

impl StreamDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: Vec::new(),
            overflowed: false,
        }
    }

    /// Feed one byte; at a delimiter, returns the decoded frame or its error.
    /// Delimiters with nothing before them (idle line) yield nothing.
    pub fn push_byte(&mut self, byte: u8) -> Option<Result<Frame, DecodeError>> {
        if byte != 0 {
            if self.buf.push(byte).is_err() {
                self.overflowed = true;
            }
            return None;
        }
        let out = if self.overflowed {
            Some(Err(DecodeError::Oversize))
        } else if self.buf.is_empty() {
            None
        } else {
            Some(decode(&self.buf))
        };
        self.buf.clear();
        self.overflowed = false;
        out
    }

    /// Feed bytes until a frame (or error) completes; returns it with the
    /// bytes not yet consumed, or `None` with an empty rest when all bytes
    /// went into a partial frame.
    pub fn push<'a>(&mut self, bytes: &'a [u8]) -> (Option<Result<Frame, DecodeError>>, &'a [u8]) {
        for (i, &b) in bytes.iter().enumerate() {
            if let Some(out) = self.push_byte(b) {
                return (Some(out), bytes.get(i + 1..).unwrap_or(&[]));
            }
        }
        (None, &[])
    }

    /// Bytes buffered of the frame in progress.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}
