//! Streaming decoder: bytes arrive in arbitrary pieces (a UART), frames come
//! out at each `0x00` delimiter.

use crate::codec::{decode_in_place, decode_into, MAX_ENCODED};
use crate::error::DecodeError;
use crate::frames::Frame;

/// Collects bytes up to each delimiter and decodes the frame between.
///
/// A frame that overruns the buffer is discarded up to its delimiter and
/// reported once as [`DecodeError::Oversize`]; the decoder then resumes with
/// the next frame, so one bad frame never loses the ones after it.
#[derive(Debug)]
pub struct StreamDecoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflowed: bool,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflowed: false,
        }
    }

    /// Feed one byte; at a delimiter, returns the decoded frame or its error.
    /// Delimiters with nothing before them (idle line) yield nothing.
    pub fn push_byte(&mut self, byte: u8) -> Option<Result<Frame, DecodeError>> {
        if byte != 0 {
            self.extend(&[byte]);
            return None;
        }
        self.take_buffered().map(|buffered| {
            buffered.and_then(|len| decode_in_place(self.buf.get_mut(..len).unwrap_or(&mut [])))
        })
    }

    /// Feed bytes and hand every frame they complete (or its error) to
    /// `each`, in order; bytes after the last delimiter wait for the next
    /// call. The delimiter is found a word at a time ([`crate::cobs_fast::first_zero`]). Each frame is decoded where `each` reads it: a `Frame` is as
    /// large as its largest kind (a config frame, about 2 KiB), and
    /// returning one by value moved all of it at every level, for a sensor
    /// frame of 160 bytes too. Runs up to each delimiter are copied in one
    /// piece, not byte by byte.
    pub fn push_each(
        &mut self,
        mut bytes: &[u8],
        mut each: impl FnMut(&Result<Frame, DecodeError>),
    ) {
        // `split_at_checked`: the optimiser cannot see that the zero found
        // lies within `bytes`, and the flight build must keep no panic.
        while let Some((run, rest)) =
            crate::cobs_fast::first_zero(bytes).and_then(|at| bytes.split_at_checked(at))
        {
            bytes = rest.get(1..).unwrap_or(&[]);
            // One frame's room for both paths (a second on the target's
            // stack was 2 KiB more RAM): a whole frame in the input with
            // nothing buffered before it (the usual case: one frame per
            // call) is decoded straight from the input into the buffer, one
            // copy instead of two; else the buffered bytes and this run
            // are, in place.
            let decoded = if self.len == 0 && !self.overflowed && !run.is_empty() {
                decode_into(run, &mut self.buf)
            } else {
                self.extend(run);
                match self.take_buffered() {
                    None => continue,
                    Some(Err(e)) => Err(e),
                    Some(Ok(len)) => decode_in_place(self.buf.get_mut(..len).unwrap_or(&mut [])),
                }
            };
            each(&decoded);
        }
        self.extend(bytes);
    }

    /// At a delimiter, what was buffered before it: the length of a frame
    /// to decode, [`DecodeError::Oversize`] for one that overran, nothing
    /// for an idle line. The buffer starts the next frame empty.
    fn take_buffered(&mut self) -> Option<Result<usize, DecodeError>> {
        let (len, overflowed) = (self.len, self.overflowed);
        self.len = 0;
        self.overflowed = false;
        if overflowed {
            Some(Err(DecodeError::Oversize))
        } else if len == 0 {
            None
        } else {
            Some(Ok(len))
        }
    }

    fn extend(&mut self, run: &[u8]) {
        match self.buf.get_mut(self.len..self.len + run.len()) {
            Some(dst) => {
                dst.copy_from_slice(run);
                self.len += run.len();
            }
            None => self.overflowed = true,
        }
    }

    /// Bytes buffered of the frame in progress.
    pub fn pending(&self) -> usize {
        self.len
    }
}
