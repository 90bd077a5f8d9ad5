//! Wire encoding: `[version][kind][postcard payload][CRC-32 LE]`, COBS
//! encoded, terminated by a single `0x00`.
//!
//! The CRC (CRC-32/ISCSI, i.e. CRC-32C) covers version, kind and payload, so
//! a corrupted header is caught as a bad CRC before it is read as a version.

use crate::cobs_fast;
use crate::error::{DecodeError, EncodeError};
use crate::frames::*;
#[cfg(not(feature = "fast-crc"))]
use crc::{Crc, CRC_32_ISCSI};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Protocol version byte; bump it with every change to the wire format.
pub const PROTOCOL_VERSION: u8 = 9;

#[cfg(not(feature = "fast-crc"))]
const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// CRC-32C of `bytes`. The host (feature `fast-crc`) checks every frame
/// with the CPU's CRC instruction (`crc32c`, SSE4.2 when the CPU has it):
/// software-in-the-loop runs eight frames through this per control step.
/// The firmware keeps the byte-wise 1 KiB table, which fits its flash. Both
/// compute the same CRC-32C (a test checks them against each other).
#[inline]
pub fn crc32c(bytes: &[u8]) -> u32 {
    #[cfg(feature = "fast-crc")]
    {
        crc32c::crc32c(bytes)
    }
    #[cfg(not(feature = "fast-crc"))]
    {
        CRC32.checksum(bytes)
    }
}
const HEADER: usize = 2;
const CRC_LEN: usize = 4;

/// Largest unencoded frame (header, payload, CRC), bytes.
pub const MAX_RAW: usize = HEADER + MAX_PAYLOAD + CRC_LEN;

/// Largest encoded size of a frame with the given worst-case payload,
/// COBS overhead and delimiter included.
pub const fn max_encoded_len(max_payload: usize) -> usize {
    cobs_fast::max_encoded_len(HEADER + max_payload + CRC_LEN) + 1
}

/// Largest encoded [`SensorFrame`], bytes.
pub const SENSOR_MAX_ENCODED: usize = max_encoded_len(SENSOR_MAX_PAYLOAD);
/// Largest encoded [`CommandFrame`], bytes.
pub const COMMAND_MAX_ENCODED: usize = max_encoded_len(COMMAND_MAX_PAYLOAD);
/// Largest encoded [`EstimateFrame`], bytes.
pub const ESTIMATE_MAX_ENCODED: usize = max_encoded_len(ESTIMATE_MAX_PAYLOAD);
/// Largest encoded [`FaultFrame`], bytes.
pub const FAULT_MAX_ENCODED: usize = max_encoded_len(FAULT_MAX_PAYLOAD);
/// Largest encoded [`ConfigFrame`], bytes.
pub const CONFIG_MAX_ENCODED: usize = max_encoded_len(CONFIG_MAX_PAYLOAD);
/// Largest encoded frame of any kind, bytes: size UART buffers with this.
pub const MAX_ENCODED: usize = max_encoded_len(MAX_PAYLOAD);

/// Encode `frame` into `out`; returns the number of bytes written, the
/// trailing `0x00` delimiter included.
pub fn encode(frame: &Frame, out: &mut [u8]) -> Result<usize, EncodeError> {
    match frame {
        Frame::Sensor(f) => encode_body(f, out),
        Frame::Command(f) => encode_body(f, out),
        Frame::Estimate(f) => encode_body(f, out),
        Frame::Config(f) => encode_body(f, out),
        Frame::Fault(f) => encode_body(f, out),
    }
}

/// A frame's body, which encodes as the frame of its kind.
pub trait Body: Serialize {
    /// Its kind on the wire.
    const KIND: FrameKind;
    /// [`encode_body`] of it.
    fn encode_into(&self, out: &mut [u8]) -> Result<usize, EncodeError>;
}

/// Encode a frame from its body alone: the bytes [`encode`] gives for the
/// frame of that kind, without building the [`Frame`] around it (a
/// `Frame` is as large as its largest kind, a config frame of about
/// 2 KiB, whatever it holds, and the flight software's replies are
/// encoded on its stack).
pub fn encode_body<B: Body>(body: &B, out: &mut [u8]) -> Result<usize, EncodeError> {
    body.encode_into(out)
}

// Scratch sized per kind: zeroing a config-sized buffer for every sensor
// frame would cost more than the encoding itself.
const fn raw(payload: usize) -> usize {
    HEADER + payload + CRC_LEN
}

macro_rules! body {
    ($t:ty, $kind:ident, $max:ident) => {
        impl Body for $t {
            const KIND: FrameKind = FrameKind::$kind;
            fn encode_into(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
                encode_payload::<{ raw($max) }, _>(Self::KIND as u8, self, out)
            }
        }
    };
}
body!(SensorFrame, Sensor, SENSOR_MAX_PAYLOAD);
body!(CommandFrame, Command, COMMAND_MAX_PAYLOAD);
body!(EstimateFrame, Estimate, ESTIMATE_MAX_PAYLOAD);
body!(ConfigFrame, Config, CONFIG_MAX_PAYLOAD);
body!(FaultFrame, Fault, FAULT_MAX_PAYLOAD);

fn encode_payload<const RAW: usize, T: Serialize>(
    kind: u8,
    value: &T,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut raw = [0u8; RAW];
    let dst = raw
        .get_mut(HEADER..RAW - CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let payload_len = postcard::to_slice(value, dst)
        .map(|s| s.len())
        .map_err(|_| EncodeError::PayloadTooLarge)?;
    let crc_at = HEADER + payload_len;
    let (head, _) = raw.split_at_mut(HEADER);
    head.copy_from_slice(&[PROTOCOL_VERSION, kind]);
    let body = raw.get(..crc_at).ok_or(EncodeError::PayloadTooLarge)?;
    let crc = crc32c(body).to_le_bytes();
    raw.get_mut(crc_at..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?
        .copy_from_slice(&crc);
    let src = raw
        .get(..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let n = cobs_fast::encode(src, out).ok_or(EncodeError::BufferTooSmall)?;
    let delim = out.get_mut(n).ok_or(EncodeError::BufferTooSmall)?;
    *delim = 0;
    Ok(n + 1)
}

/// Encode into a fixed buffer, returning it with its used length.
pub fn encode_to_array(frame: &Frame) -> Result<([u8; MAX_ENCODED], usize), EncodeError> {
    let mut out = [0u8; MAX_ENCODED];
    let n = encode(frame, &mut out)?;
    Ok((out, n))
}

/// Decode one encoded frame. The trailing `0x00` delimiter may be present or
/// absent; any other `0x00` inside is a COBS error.
pub fn decode(encoded: &[u8]) -> Result<Frame, DecodeError> {
    let body = strip_delimiter(encoded)?;
    let mut raw = [0u8; MAX_ENCODED];
    let dst = raw.get_mut(..body.len()).ok_or(DecodeError::Oversize)?;
    dst.copy_from_slice(body);
    decode_in_place(dst)
}

fn strip_delimiter(encoded: &[u8]) -> Result<&[u8], DecodeError> {
    let body = match encoded.split_last() {
        Some((0, rest)) => rest,
        Some(_) => encoded,
        None => return Err(DecodeError::Empty),
    };
    if body.is_empty() {
        return Err(DecodeError::Empty);
    }
    if body.len() > MAX_ENCODED {
        return Err(DecodeError::Oversize);
    }
    Ok(body)
}

/// Decode one encoded frame (without its delimiter) in the buffer that
/// holds it, which is overwritten: the streaming decoder's path, with no
/// copy.
pub fn decode_in_place(body: &mut [u8]) -> Result<Frame, DecodeError> {
    if body.is_empty() {
        return Err(DecodeError::Empty);
    }
    if body.len() > MAX_ENCODED {
        return Err(DecodeError::Oversize);
    }
    let n = cobs_fast::decode_in_place(body).ok_or(DecodeError::BadCobs)?;
    let raw = body.get(..n).ok_or(DecodeError::BadCobs)?;
    decode_raw(raw)
}

/// Decode one encoded frame (without its delimiter) from `body` into
/// `scratch` (at least [`MAX_ENCODED`] bytes): [`decode_in_place`] of a
/// copy of `body`, the copy and the decoding done in one pass.
pub fn decode_into(body: &[u8], scratch: &mut [u8]) -> Result<Frame, DecodeError> {
    if body.is_empty() {
        return Err(DecodeError::Empty);
    }
    if body.len() > MAX_ENCODED {
        return Err(DecodeError::Oversize);
    }
    let n = cobs_fast::decode(body, scratch).ok_or(DecodeError::BadCobs)?;
    let raw = scratch.get(..n).ok_or(DecodeError::BadCobs)?;
    decode_raw(raw)
}

fn decode_raw(raw: &[u8]) -> Result<Frame, DecodeError> {
    if raw.len() < HEADER + CRC_LEN {
        return Err(DecodeError::Truncated);
    }
    let (body, crc_bytes) = raw.split_at(raw.len() - CRC_LEN);
    let mut crc = [0u8; CRC_LEN];
    crc.copy_from_slice(crc_bytes);
    if crc32c(body) != u32::from_le_bytes(crc) {
        return Err(DecodeError::BadCrc);
    }
    let (head, payload) = body.split_at(HEADER);
    let (version, tag) = match head {
        [v, k] => (*v, *k),
        _ => return Err(DecodeError::Truncated),
    };
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::UnknownVersion(version));
    }
    match FrameKind::from_tag(tag) {
        Some(FrameKind::Sensor) => from_payload(payload).map(Frame::Sensor),
        Some(FrameKind::Command) => from_payload(payload).map(Frame::Command),
        Some(FrameKind::Estimate) => from_payload(payload).map(Frame::Estimate),
        Some(FrameKind::Config) => from_payload(payload).map(Frame::Config),
        Some(FrameKind::Fault) => from_payload(payload).map(Frame::Fault),
        None => Err(DecodeError::UnknownKind(tag)),
    }
}

fn from_payload<T: DeserializeOwned>(payload: &[u8]) -> Result<T, DecodeError> {
    match postcard::take_from_bytes::<T>(payload) {
        Ok((value, [])) => Ok(value),
        Ok((_, rest)) => Err(DecodeError::TrailingBytes(rest.len())),
        Err(postcard::Error::DeserializeUnexpectedEnd) => Err(DecodeError::Truncated),
        Err(_) => Err(DecodeError::BadPayload),
    }
}

#[cfg(test)]
// A test's slicing out of range is its failure, not a flight panic.
#[allow(clippy::indexing_slicing)]
mod tests {
    use super::crc32c;
    use crc::{Crc, CRC_32_ISCSI};

    /// Whichever implementation this build uses, it computes the CRC-32C of
    /// the byte-wise reference: every length up to several of the
    /// instruction's 8-byte words and a frame's worth, at every alignment.
    #[test]
    fn crc32c_is_the_bytewise_crc32c() {
        let reference = Crc::<u32>::new(&CRC_32_ISCSI);
        let bytes: [u8; 1100] =
            core::array::from_fn(|i| (i as u32).wrapping_mul(2_654_435_761).to_le_bytes()[3]);
        for start in 0..9 {
            for len in (0..80).chain([255, 256, 1024, 1091]) {
                let s = &bytes[start..start + len];
                assert_eq!(crc32c(s), reference.checksum(s), "start {start} len {len}");
            }
        }
        // The check value of the CRC-32C catalogue entry.
        assert_eq!(crc32c(b"123456789"), 0xe306_9283);
    }
}
