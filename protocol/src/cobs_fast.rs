//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999), without
//! the `cobs` crate's per-byte state machine.
//!
//! The link carries every frame four times per control step in
//! software-in-the-loop (encode and decode on each side). Encoding is one
//! tight pass; decoding copies each run between zeros, a long run in one
//! piece, a short one (a command's zero thrusts make many) byte by byte.
//! The output is the same standard COBS (no trailing delimiter here); a
//! property test checks both directions against the `cobs` crate.

/// Largest encoding of `len` bytes: one code byte per 254 data bytes, plus one.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encode `src` into `dst`; returns the encoded length, or `None` when `dst`
/// is too small. The encoding contains no zero byte.
///
/// One pass, byte by byte: a frame's runs between zeros are short (every
/// thruster commanded to 0.0 is eight zero bytes), so finding each run and
/// then copying it cost more per run than the bytes it moved.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    // Where the code of the block being filled goes, and that code (the
    // block's length plus one).
    let mut code_at = 0usize;
    let mut code: u8 = 1;
    let mut out = 1usize;
    for &b in src {
        if code == 0xff {
            // A full 254-byte block with more input after it: closed with
            // no implied zero (a full block at the very end needs no
            // empty block after it).
            *dst.get_mut(code_at)? = code;
            code_at = out;
            out += 1;
            code = 1;
        }
        if b == 0 {
            *dst.get_mut(code_at)? = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            *dst.get_mut(out)? = b;
            out += 1;
            code += 1;
        }
    }
    *dst.get_mut(code_at)? = code;
    Some(out)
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
/// input decodes it straight into its buffer.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    let n = src.len();
    let (mut read, mut write) = (0usize, 0usize);
    while read < n {
        let code = usize::from(*src.get(read)?);
        if code == 0 {
            return None;
        }
        let start = read + 1;
        let end = read + code;
        if end > n {
            return None;
        }
        let run = src.get(start..end)?;
        let out = dst.get_mut(write..write + run.len())?;
        if run.len() < SHORT_RUN {
            for (o, &b) in out.iter_mut().zip(run) {
                if b == 0 {
                    return None;
                }
                *o = b;
            }
        } else {
            if run.contains(&0) {
                return None;
            }
            out.copy_from_slice(run);
        }
        write += code - 1;
        read = end;
        if code < 255 && read < n {
            *dst.get_mut(write)? = 0;
            write += 1;
        }
    }
    Some(write)
}
