//! Typed errors of the wire codec.

use core::fmt;

/// Why a byte sequence is not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DecodeError {
    /// No bytes between delimiters.
    Empty,
    /// More bytes than the largest frame can encode to.
    Oversize,
    /// Not valid COBS (a zero inside, or a code byte pointing past the end).
    BadCobs,
    /// The CRC-32 over version, kind and payload does not match.
    BadCrc,
    /// The version byte is not this protocol's.
    UnknownVersion(u8),
    /// The kind tag names no frame.
    UnknownKind(u8),
    /// The frame ends before its payload does.
    Truncated,
    /// The payload decoded with this many bytes left over.
    TrailingBytes(usize),
    /// The payload is not a valid encoding of its frame kind.
    BadPayload,
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "empty frame"),
            Self::Oversize => write!(f, "frame longer than the largest frame"),
            Self::BadCobs => write!(f, "bad COBS encoding"),
            Self::BadCrc => write!(f, "CRC-32 mismatch"),
            Self::UnknownVersion(v) => write!(f, "unknown protocol version {v}"),
            Self::UnknownKind(k) => write!(f, "unknown frame kind {k}"),
            Self::Truncated => write!(f, "truncated frame"),
            Self::TrailingBytes(n) => write!(f, "{n} trailing bytes after payload"),
            Self::BadPayload => write!(f, "payload does not decode as its frame kind"),
        }
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is smaller than the encoded frame.
    BufferTooSmall,
    /// The payload exceeds the largest payload (a bug in the size constants).
    PayloadTooLarge,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => write!(f, "output buffer too small"),
            Self::PayloadTooLarge => write!(f, "payload exceeds the largest frame"),
        }
    }
}

impl core::error::Error for DecodeError {}

impl core::error::Error for EncodeError {}
