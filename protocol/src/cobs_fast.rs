//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999), without
//! the `cobs` crate's per-byte state machine.
//!
//! The link carries every frame four times per control step in
//! software-in-the-loop (encode and decode on each side). Where no run
//! fills a block (every frame of a run), encoding is one copy of the frame
//! shifted by a byte with a code written at each zero, the zeros found a
//! word at a time, and decoding is one copy with the code chain followed in
//! it; otherwise both go block by block.
//! The output is the same standard COBS (no trailing delimiter here); the
//! wire tests check both directions against the `cobs` crate.

/// Largest encoding of `len` bytes: one code byte per 254 data bytes, plus one.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encode `src` into `dst`; returns the encoded length, or `None` when `dst`
/// is too small. The encoding contains no zero byte.
///
/// Where every run between zeros is shorter than a full block (a frame's
/// runs are a few bytes: about 270 zeros in the 773 bytes of a control step), the
/// encoding is `src` shifted by one with each zero replaced by its run's
/// code: one copy, then a code written at each zero, the zeros found a word
/// at a time ([`zero_mask`]). Otherwise block by block ([`encode_blocks`]).
///
/// The zeros are a third of a frame's bytes (a zero thrust is eight), so
/// the work per zero is the cost: whether a run could reach a full block
/// is asked once a word (no zero of the word can close a longer run than
/// one ending at its last byte), not once a zero, and a code is written
/// with no test of its size.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    #[cfg(target_pointer_width = "64")]
    {
        encode_words(src, dst, close_word)
    }
    #[cfg(not(target_pointer_width = "64"))]
    {
        encode_words(src, dst, close_runs)
    }
}

/// [`encode`] with each zero's code written one at a time
/// ([`close_runs`]): what 32-bit targets (the flight build) run, where
/// [`close_word`]'s table would cost 2 KiB of flash and its 64-bit
/// multiply three; the same bytes.
pub fn encode_zero_by_zero(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    encode_words(src, dst, close_runs)
}

/// [`encode`], each whole word's zeros closed by `close` (the word's
/// offset in `src` and its bytes or zero mask as `close` takes them).
#[inline(always)]
fn encode_words(
    src: &[u8],
    dst: &mut [u8],
    close: impl Fn(&mut [u8], usize, usize, u64) -> usize,
) -> Option<usize> {
    let n = src.len();
    let out = dst.get_mut(..n + 1)?;
    copy_into(out.get_mut(1..)?, src);
    // Where the code of the run being read goes; each zero's encoded
    // position is the next code's.
    let mut code_at = 0usize;
    // Words read by `get`, not `chunks_exact`, whose zero-size check the
    // flight build kept as a panic.
    let mut base = 0usize;
    while let Some(Ok(word)) = src.get(base..base + 8).map(<[u8; 8]>::try_from) {
        // `code_at <= base`: every zero closed so far lies before `base`.
        if base + 8 - code_at > MID_RUN_CODE_MAX {
            return encode_blocks(src, dst);
        }
        code_at = close(out, code_at, base, u64::from_le_bytes(word));
        base += 8;
    }
    // The last bytes as a word padded with non-zero bytes, which close no
    // run; the run after the last zero ends at `n + 1`, where the whole
    // tail's runs are checked at once (a full block at the very end would
    // be closed with 0xff, which the block-by-block encoding does alike).
    if n + 1 - code_at > MID_RUN_CODE_MAX {
        return encode_blocks(src, dst);
    }
    let mut tail = [0xffu8; 8];
    copy_into(&mut tail, src.get(base..).unwrap_or(&[]));
    code_at = close_runs(out, code_at, base, u64::from_le_bytes(tail));
    close_run(out, code_at, n + 1);
    Some(n + 1)
}

/// Largest code of a run that a zero ends: a run of 254 before a zero is
/// a full block (0xff) and an empty one, not one code.
const MID_RUN_CODE_MAX: usize = 0xfe;

/// Write the code of each zero of the word `word` at `base`, one zero at
/// a time, the first closing the run whose code goes at `code_at`;
/// returns where the next code goes. The caller has checked that no run
/// closed here is longer than [`MID_RUN_CODE_MAX`].
#[inline]
fn close_runs(out: &mut [u8], mut code_at: usize, base: usize, word: u64) -> usize {
    let mut mask = zero_mask(word);
    while mask != 0 {
        let next = base + (mask.trailing_zeros() / 8) as usize + 1;
        close_run(out, code_at, next);
        code_at = next;
        mask &= mask - 1;
    }
    code_at
}

/// [`close_runs`] for a whole word of `src` at `base` (`out` holds `src`
/// shifted by one byte, so the word's bytes are `out[base + 1..base +
/// 9]`), all its zeros at once: the first zero's code goes at `code_at`
/// (its run began before the word), every later zero's is its distance
/// to the zero before it, a function of the word's zero pattern alone,
/// looked up ([`WORD_CODES`]) and written with the word's bytes in one
/// store; the last zero's place is where the next code goes. About a
/// third of the instructions of a code a zero: a frame's zeros come
/// several to a word (a zero thrust is four or eight of them).
#[cfg(target_pointer_width = "64")]
#[inline]
fn close_word(out: &mut [u8], code_at: usize, base: usize, word: u64) -> usize {
    let mask = zero_mask(word);
    if mask == 0 {
        return code_at;
    }
    let first = (mask.trailing_zeros() / 8) as usize;
    let last = ((63 - mask.leading_zeros()) / 8) as usize;
    close_run(out, code_at, base + first + 1);
    let codes = WORD_CODES
        .get(zero_pattern(mask))
        .copied()
        .unwrap_or_default();
    if let Some(Ok(slot)) = out
        .get_mut(base + 1..base + 9)
        .map(<&mut [u8; 8]>::try_from)
    {
        *slot = (word | codes).to_le_bytes();
    }
    base + last + 1
}

/// The zero pattern of a [`zero_mask`] (bit `i` set: byte `i` is zero):
/// the high bit of each byte moved to the top byte, bit `8 i + 7` to
/// bit `56 + i`, by one multiply (each of the eight partial products
/// lands on its own bit, so no two add and none carries into the top
/// byte).
#[cfg(target_pointer_width = "64")]
#[inline]
fn zero_pattern(mask: u64) -> usize {
    ((mask >> 7).wrapping_mul(0x0102_0408_1020_4080) >> 56) as usize
}

/// By a word's zero pattern (bit `i` set: byte `i` is zero), the codes of
/// its zeros but the first as they go in the word's encoded bytes: a
/// zero `j` that an earlier zero `i` of the word precedes (no zero
/// between) closes the run that starts at `i`'s place, so byte `i`
/// holds `j - i`; every other byte 0 (the word's own bytes go there).
#[cfg(target_pointer_width = "64")]
static WORD_CODES: [u64; 256] = word_codes();

/// Evaluated by the compiler only ([`WORD_CODES`]), where an index out of
/// range fails the build instead of panicking, and a slice's `get_mut`
/// is not available.
#[cfg(target_pointer_width = "64")]
#[allow(clippy::indexing_slicing)]
const fn word_codes() -> [u64; 256] {
    let mut table = [0u64; 256];
    let mut pattern = 0usize;
    while pattern < 256 {
        let mut codes = 0u64;
        let mut before: Option<usize> = None;
        let mut j = 0usize;
        while j < 8 {
            if pattern >> j & 1 == 1 {
                if let Some(i) = before {
                    codes |= ((j - i) as u64) << (8 * i);
                }
                before = Some(j);
            }
            j += 1;
        }
        table[pattern] = codes;
        pattern += 1;
    }
    table
}

/// Write at `code_at` the code of the run ending at `next_code_at` (the
/// encoded position of the zero that ends it, or one past the end), which
/// the caller has checked is at most [`MID_RUN_CODE_MAX`] (so the cast
/// keeps it whole).
#[inline]
fn close_run(out: &mut [u8], code_at: usize, next_code_at: usize) {
    if let Some(slot) = out.get_mut(code_at) {
        *slot = (next_code_at - code_at) as u8;
    }
}

/// The high bit of each zero byte of `x`, exactly (no carry crosses a
/// byte: `(x & 0x7f..7f) + 0x7f..7f` stays under 0x100 in each).
#[inline]
fn zero_mask(x: u64) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    !(((x & LOW7).wrapping_add(LOW7)) | x | LOW7)
}

/// Block by block: each block's zero is found eight bytes at a time
/// ([`first_zero`]) and the run before it copied whole, a short run byte
/// by byte (a command's zero thrusts make many runs of none). A block
/// with no zero in its 254 bytes is closed with no implied zero, and a
/// full block at the very end needs no empty block after it.
fn encode_blocks(src: &[u8], dst: &mut [u8]) -> Option<usize> {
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
        copy_into(out, run);
    }
}

/// `out.copy_from_slice(src)` for slices of one length, with no panic
/// path: the lengths are equal at every call, but the optimiser cannot
/// always see it, and the flight build must link no panic (a zipped copy
/// compiles to the same `memcpy`).
#[inline]
fn copy_into(out: &mut [u8], src: &[u8]) {
    for (o, &b) in out.iter_mut().zip(src) {
        *o = b;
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
    // Words read by `get`, not `chunks_exact`, whose zero-size check the
    // flight build kept as a panic.
    let mut at = 0usize;
    while let Some(Ok(word)) = bytes.get(at..at + 8).map(<[u8; 8]>::try_from) {
        let x = u64::from_le_bytes(word);
        let mask = x.wrapping_sub(LO) & !x & HI;
        if mask != 0 {
            return Some(at + (mask.trailing_zeros() / 8) as usize);
        }
        at += 8;
    }
    bytes
        .get(at..)?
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
/// by one word-wide search first. With no full block (no 0xff code: a
/// frame's runs are short) the decoding is `src` less its first byte with
/// each later code replaced by a zero: one copy, then the code chain
/// followed, a zero written at each code; otherwise run by run.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    if first_zero(src).is_some() {
        return None;
    }
    let n = src.len();
    let (Some(body), Some(out)) = (src.get(1..), dst.get_mut(..n.saturating_sub(1))) else {
        return if n == 0 {
            Some(0)
        } else {
            decode_runs(src, dst)
        };
    };
    copy_into(out, body);
    // Each code after the first is, in `out`, the byte one before its place
    // in `src`: the chain is followed in `out`, each code read and zeroed
    // where it lies (one bounds test a code, which also ends the chain).
    let first = *src.first()?;
    if first == 0xff {
        return decode_runs(src, dst);
    }
    let mut at = usize::from(first) - 1;
    while let Some(slot) = out.get_mut(at) {
        let code = *slot;
        if code == 0xff {
            return decode_runs(src, dst);
        }
        *slot = 0;
        at += usize::from(code);
    }
    // The last code ends exactly at the end of `src`.
    (at == n - 1).then_some(n - 1)
}

/// [`decode`] run by run, for an encoding with full blocks (or a `dst`
/// shorter than `src`): each run copied, a zero after each but a full
/// block's. `src` holds no zero (the caller checked).
fn decode_runs(src: &[u8], dst: &mut [u8]) -> Option<usize> {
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
