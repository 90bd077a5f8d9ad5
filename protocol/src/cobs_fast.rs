//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999), without
//! the `cobs` crate's per-byte state machine.
//!
//! The link carries every frame four times per control step in
//! software-in-the-loop (encode and decode on each side). Encoding is one
//! block at a time (each block's zero found a word at a time, the run
//! before it copied); decoding copies each run between zeros, a long run
//! in one piece, a short one (a command's zero thrusts make many) byte by
//! byte.
//! The output is the same standard COBS (no trailing delimiter here); a
//! property test checks both directions against the `cobs` crate.

/// Largest encoding of `len` bytes: one code byte per 254 data bytes, plus one.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encode `src` into `dst`; returns the encoded length, or `None` when `dst`
/// is too small. The encoding contains no zero byte.
///
/// Block by block: each block's zero is found eight bytes at a time
/// ([`first_zero`]) and the run before it copied whole, a short run byte
/// by byte (a command's zero thrusts make many runs of none). A block
/// with no zero in its 254 bytes is closed with no implied zero, and a
/// full block at the very end needs no empty block after it.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    let mut rest = src;
    let mut out = 0usize;
    loop {
        let limit = rest.len().min(FULL_BLOCK);
        let block = rest.get(..limit)?;
        let (run, zero_found) = match first_zero(block) {
            Some(at) => (block.get(..at)?, true),
            None => (block, false),
        };
        *dst.get_mut(out)? = u8::try_from(run.len() + 1).ok()?;
        copy_run(run, dst.get_mut(out + 1..out + 1 + run.len())?);
        out += 1 + run.len();
        if zero_found {
            rest = rest.get(run.len() + 1..)?;
        } else if run.len() == FULL_BLOCK && rest.len() > FULL_BLOCK {
            rest = rest.get(FULL_BLOCK..)?;
        } else {
            return Some(out);
        }
    }
}

/// Data bytes of a block whose code is 0xff (no zero implied after it).
const FULL_BLOCK: usize = 254;

/// Copy `run` into `out` (of its length): a short run byte by byte, as a
/// call to the copy costs more than its few bytes.
#[inline]
fn copy_run(run: &[u8], out: &mut [u8]) {
    if run.len() < SHORT_RUN {
        for (o, &b) in out.iter_mut().zip(run) {
            *o = b;
        }
    } else {
        out.copy_from_slice(run);
    }
}

/// Index of the first zero byte of `bytes`, eight bytes at a time: a word
/// has a zero byte where `(x - 0x01..01) & !x & 0x80..80` has its high
/// bit, and the lowest such bit is exact (the borrow can only mark bytes
/// above a true zero). The byte-by-byte search took 7.9 instructions per
/// byte of a link that moves 773 bytes a control step.
#[inline]
pub fn first_zero(bytes: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let mut words = bytes.chunks_exact(8);
    let mut at = 0usize;
    for w in &mut words {
        // Always eight bytes (`chunks_exact`); the fallback is the
        // byte-wise search, never taken.
        let Ok(word) = <[u8; 8]>::try_from(w) else {
            return w.iter().position(|&b| b == 0).map(|i| at + i);
        };
        let x = u64::from_le_bytes(word);
        let mask = x.wrapping_sub(LO) & !x & HI;
        if mask != 0 {
            return Some(at + (mask.trailing_zeros() / 8) as usize);
        }
        at += 8;
    }
    words
        .remainder()
        .iter()
        .position(|&b| b == 0)
        .map(|i| at + i)
}

/// Decode `buf` in place (no delimiter in it); returns the decoded length,
/// or `None` for an invalid encoding (a zero byte, or a code pointing past
/// the end).
pub fn decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let n = buf.len();
    let (mut read, mut write) = (0usize, 0usize);
    while read < n {
        let code = usize::from(*buf.get(read)?);
        if code == 0 {
            return None;
        }
        let start = read + 1;
        let end = read + code;
        if end > n {
            return None;
        }
        let run = buf.get(start..end)?;
        if run.contains(&0) {
            return None;
        }
        // The run moves down to `write` (never past `read`, so source and
        // destination may overlap, the destination first): copied forward
        // through cells, which cannot panic, where `copy_within` checks
        // its ranges with one.
        let window = core::cell::Cell::from_mut(buf.get_mut(write..end)?).as_slice_of_cells();
        for (o, b) in window.iter().zip(window.iter().skip(start - write)) {
            o.set(b.get());
        }
        write += code - 1;
        read = end;
        if code < 255 && read < n {
            *buf.get_mut(write)? = 0;
            write += 1;
        }
    }
    Some(write)
}

/// Runs shorter than this are checked and copied byte by byte: a call to
/// the slice search and copy costs more than the bytes of a short run.
const SHORT_RUN: usize = 16;

/// Decode `src` (no delimiter in it) into `dst`; returns the decoded length,
/// or `None` for an invalid encoding (as [`decode_in_place`]) or a `dst`
/// too small. The same decoding as [`decode_in_place`] of a copy of `src`,
/// without the copy: a streaming decoder that sees a whole frame in its
/// input decodes it straight into its buffer. A zero anywhere is refused
/// by one word-wide search first, so the code chain is then followed by
/// copying each run, with no test per byte.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    if first_zero(src).is_some() {
        return None;
    }
    let n = src.len();
    let (mut read, mut write) = (0usize, 0usize);
    while read < n {
        let code = usize::from(*src.get(read)?);
        let end = read + code;
        if end > n {
            return None;
        }
        let run = src.get(read + 1..end)?;
        copy_run(run, dst.get_mut(write..write + run.len())?);
        write += code - 1;
        read = end;
        if code < 255 && read < n {
            *dst.get_mut(write)? = 0;
            write += 1;
        }
    }
    Some(write)
}
