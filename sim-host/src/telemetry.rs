//! Telemetry log: every frame crossing the primary spacecraft's link, byte
//! for byte as sent, so that a run can be replayed bit-exactly, and sealed
//! so that a replay can tell an intact log from an edited, reordered,
//! truncated or unfinished one.
//!
//! Layout, version 2 (all integers little endian; CRC is CRC-32C, the
//! CRC-32/ISCSI the frames use):
//!
//! ```text
//! offset  field          size
//! 0       "COMCALTLM"    9 bytes magic
//! 9       version        u8 (LOG_VERSION = 2)
//! 10      header_len     u32
//! 14      header         header_len bytes of UTF-8 TOML: the scenario and seed
//! 14+n    header_crc     u32: CRC over bytes 0 .. 14+n (magic to header end)
//!
//! frames                 the encoded protocol frames in the order they
//!                        crossed the link, each ending in 0x00; direction
//!                        follows from the kind (config and sensor frames go
//!                        to the flight software, command and estimate frames
//!                        come from it)
//!
//! footer (absent if the run died; always the last bytes of the file):
//! +0      "COMCALEND"    9 bytes footer magic
//! +9      frame_count    u64: frames in the frames section (0x00 delimiters)
//! +17     frames_len     u64: bytes of the frames section
//! +25     frames_crc     u32: CRC over the frames section
//! +29     header_crc     u32: the header_crc above (binds footer to header)
//! +33     footer_len     u32
//! +37     footer         footer_len bytes of UTF-8 JSON: truth-side figures
//!                        (beam tilt, the true offset) the frames do not carry
//! +37+m   footer_crc     u32: CRC over the footer from its magic to here
//! ```
//!
//! The frames carry their own CRC and COBS framing, so a corrupted region
//! costs only the frames it touches: the reader resynchronises at the next
//! delimiter and reports each bad frame. The footer's count, length and
//! CRC of the frames section catch what per-frame checks cannot: frames
//! swapped, dropped, duplicated or cut off. The footer magic contains no
//! 0x00 and cannot start a valid frame (a frame's first decoded byte is the
//! protocol version, 1), so the reader finds it at a frame boundary without
//! knowing the file length: [`LogReader`] streams a log of any length in
//! bounded memory.
//!
//! A log may end in a keyed seal after its footer (`crate::seal`): an
//! HMAC-SHA256 over every byte before it, which the CRCs are not. The
//! reader recognises the record and reports it; only a reader given the
//! key can check it.

use crate::seal::{is_seal_record, SealKey, Sealer, SEAL_LEN};
use protocol::{DecodeError, Frame, FrameKind};
use std::io::{self, Read, Write};

/// Magic at the start of every log.
pub const LOG_MAGIC: &[u8; 9] = b"COMCALTLM";
/// Magic that starts the footer.
pub const FOOTER_MAGIC: &[u8; 9] = b"COMCALEND";
/// Log format version.
pub const LOG_VERSION: u8 = 2;
/// Bytes before the header text: magic, version, header_len.
pub const HEADER_FIXED: usize = LOG_MAGIC.len() + 1 + 4;
/// Bytes of the footer before its JSON: magic, counts, CRCs, footer_len.
pub const FOOTER_FIXED: usize = FOOTER_MAGIC.len() + 8 + 8 + 4 + 4 + 4;
/// Largest header or footer text a reader accepts, bytes.
pub const MAX_TEXT: usize = 1 << 20;

/// The log's checksum (CRC-32C, the frames' own) of some bytes.
pub fn checksum(bytes: &[u8]) -> u32 {
    protocol::codec::crc32c(bytes)
}

/// A CRC over bytes arriving in pieces.
#[derive(Clone)]
struct RunningCrc(u32);

impl RunningCrc {
    fn new() -> Self {
        Self(0)
    }
    fn update(&mut self, bytes: &[u8]) {
        self.0 = crc32c::crc32c_append(self.0, bytes);
    }
    fn value(&self) -> u32 {
        self.0
    }
}

impl std::fmt::Debug for RunningCrc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RunningCrc({:08x})", self.value())
    }
}

/// Why a log cannot be read at all (damage after the header is reported
/// item by item by [`LogReader`]).
#[derive(Debug)]
pub enum LogError {
    /// Reading or writing the file failed.
    Io(io::Error),
    /// The file does not start with the log magic.
    NotALog,
    /// The log version is not one this build reads.
    UnsupportedVersion(u8),
    /// The header is cut short or is not UTF-8.
    BadHeader(&'static str),
}

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "telemetry log I/O: {e}"),
            Self::NotALog => write!(f, "not a comcal telemetry log (bad magic)"),
            Self::UnsupportedVersion(v) => {
                write!(
                    f,
                    "telemetry log version {v} is not supported (this build reads {LOG_VERSION})"
                )
            }
            Self::BadHeader(why) => write!(f, "telemetry log header: {why}"),
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<io::Error> for LogError {
    fn from(e: io::Error) -> Self {
        Self::Io(e)
    }
}

/// Writes a log as the run goes.
#[derive(Debug)]
pub struct LogWriter<W: Write> {
    out: W,
    frames: u64,
    frames_len: u64,
    frames_crc: RunningCrc,
    header_crc: u32,
    /// The keyed seal, over every byte written, when one was asked for.
    sealer: Option<Sealer>,
}

impl<W: Write> LogWriter<W> {
    /// Start a log with its header (the scenario as TOML).
    pub fn new(out: W, header_toml: &str) -> Result<Self, LogError> {
        Self::sealed(out, header_toml, None)
    }

    /// Start a log that [`LogWriter::finish`] closes with a keyed seal
    /// under `key` (none: no seal, as [`LogWriter::new`]).
    pub fn sealed(out: W, header_toml: &str, key: Option<&SealKey>) -> Result<Self, LogError> {
        let len = u32::try_from(header_toml.len()).map_err(|_| LogError::BadHeader("too long"))?;
        let mut head = Vec::with_capacity(HEADER_FIXED + header_toml.len() + 4);
        head.extend_from_slice(LOG_MAGIC);
        head.push(LOG_VERSION);
        head.extend_from_slice(&len.to_le_bytes());
        head.extend_from_slice(header_toml.as_bytes());
        let header_crc = checksum(&head);
        head.extend_from_slice(&header_crc.to_le_bytes());
        let mut w = Self {
            out,
            frames: 0,
            frames_len: 0,
            frames_crc: RunningCrc::new(),
            header_crc,
            sealer: key.map(Sealer::new),
        };
        w.write(&head)?;
        Ok(w)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), LogError> {
        if let Some(s) = self.sealer.as_mut() {
            s.update(bytes);
        }
        self.out.write_all(bytes)?;
        Ok(())
    }

    /// Append encoded frames exactly as they crossed the link.
    pub fn frames(&mut self, encoded: &[u8]) -> Result<(), LogError> {
        self.frames += encoded.iter().filter(|&&b| b == 0).count() as u64;
        self.frames_len += encoded.len() as u64;
        self.frames_crc.update(encoded);
        self.write(encoded)
    }

    /// Frames written so far.
    pub fn frame_count(&self) -> u64 {
        self.frames
    }

    /// Close the log with its footer (the truth figures as JSON) and flush.
    pub fn finish(mut self, footer_json: &str) -> Result<W, LogError> {
        let len =
            u32::try_from(footer_json.len()).map_err(|_| LogError::BadHeader("footer too long"))?;
        let mut foot = Vec::with_capacity(FOOTER_FIXED + footer_json.len() + 4);
        foot.extend_from_slice(FOOTER_MAGIC);
        foot.extend_from_slice(&self.frames.to_le_bytes());
        foot.extend_from_slice(&self.frames_len.to_le_bytes());
        foot.extend_from_slice(&self.frames_crc.value().to_le_bytes());
        foot.extend_from_slice(&self.header_crc.to_le_bytes());
        foot.extend_from_slice(&len.to_le_bytes());
        foot.extend_from_slice(footer_json.as_bytes());
        let crc = checksum(&foot);
        foot.extend_from_slice(&crc.to_le_bytes());
        self.write(&foot)?;
        if let Some(s) = self.sealer.take() {
            self.out.write_all(&s.record())?;
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

/// The log header as read.
#[derive(Debug, Clone, PartialEq)]
pub struct LogHeader {
    /// The header TOML (the scenario).
    pub toml: String,
    /// The header CRC stored in the log.
    pub stored_crc: u32,
    /// The CRC of the header bytes as read.
    pub computed_crc: u32,
    /// File offset of the stored header CRC.
    pub crc_offset: u64,
}

impl LogHeader {
    /// Whether the header bytes are the ones the writer sealed.
    pub fn intact(&self) -> bool {
        self.stored_crc == self.computed_crc
    }
}

/// The log footer as read.
#[derive(Debug, Clone, PartialEq)]
pub struct LogFooter {
    /// File offset of the footer magic.
    pub offset: u64,
    /// Frames the writer wrote.
    pub frame_count: u64,
    /// Bytes of frames the writer wrote.
    pub frames_len: u64,
    /// CRC of the frames section the writer wrote.
    pub frames_crc: u32,
    /// The header CRC the writer wrote.
    pub header_crc: u32,
    /// The footer JSON (`None` if it is not UTF-8).
    pub json: Option<String>,
    /// The footer CRC stored in the log.
    pub stored_crc: u32,
    /// The CRC of the footer bytes as read.
    pub computed_crc: u32,
    /// Bytes after the footer, which should be none (a keyed seal record
    /// is not counted: see `sealed`).
    pub trailing_bytes: u64,
    /// The footer is followed by a keyed seal record (and nothing else);
    /// only a reader with the key can say whether it matches.
    pub sealed: bool,
}

impl LogFooter {
    /// Whether the footer bytes are the ones the writer sealed.
    pub fn intact(&self) -> bool {
        self.stored_crc == self.computed_crc
    }
}

/// One frame of a log: its place and its bytes as recorded (delimiter
/// included). Decoding is left to the reader's user, who may not need it
/// (a reply byte-identical to a freshly encoded one is that frame).
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame<'a> {
    /// Index of the frame in the frames section, from 0.
    pub index: u64,
    /// File offset of its first byte.
    pub offset: u64,
    /// The bytes as recorded, the 0x00 delimiter included.
    pub bytes: &'a [u8],
    /// Damage the reader found without decoding (an empty frame, or a run
    /// without delimiter longer than any frame).
    pub damage: Option<DecodeError>,
}

impl RawFrame<'_> {
    /// File offset of the delimiter that ends the frame.
    pub fn end_offset(&self) -> u64 {
        self.offset + (self.bytes.len() as u64).saturating_sub(1)
    }

    /// The decoded frame, or why it does not decode.
    pub fn decode(&self) -> Result<Frame, DecodeError> {
        match self.damage {
            Some(e) => Err(e),
            None => protocol::decode(self.bytes),
        }
    }

    /// The kind tag as it stands in the bytes, unchecked: a hint only,
    /// valid when the frame decodes. (The COBS code byte comes first; when
    /// it is 3 or more, the version and kind bytes follow it verbatim.)
    pub fn kind_hint(&self) -> Option<FrameKind> {
        match self.bytes {
            [code, _version, kind, ..] if *code >= 3 && self.damage.is_none() => {
                FrameKind::from_tag(*kind)
            }
            _ => None,
        }
    }
}

/// What a [`LogReader`] finds next.
// A frame is read once and dropped; boxing it buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum LogItem<'a> {
    /// A frame, decoded or damaged.
    Frame(RawFrame<'a>),
    /// The footer (the last item); check [`LogFooter::intact`].
    Footer(LogFooter),
    /// Footer magic found but the footer is unreadable (the last item).
    FooterDamaged {
        /// File offset of the footer magic.
        offset: u64,
        /// Why.
        why: &'static str,
    },
    /// The file ends inside a frame: a truncated log (the last item).
    Truncated {
        /// File offset of the incomplete frame.
        offset: u64,
        /// Its bytes.
        partial_bytes: u64,
    },
    /// The file ends after a whole frame but has no footer (the last item).
    NoFooter {
        /// File offset of the end of the file.
        offset: u64,
    },
}

/// What the frames section held, as read so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FramesSeen {
    /// Frames (delimiters).
    pub count: u64,
    /// Bytes.
    pub len: u64,
    /// CRC of those bytes.
    pub crc: u32,
}

const CHUNK: usize = 64 * 1024;

/// Reads a log from any byte source in bounded memory, item by item.
#[derive(Debug)]
pub struct LogReader<R: Read> {
    src: R,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
    done: bool,
    header: LogHeader,
    count: u64,
    len: u64,
    crc: RunningCrc,
    /// A run without delimiter longer than a chunk is being skipped since
    /// this offset.
    skipping: Option<u64>,
}

impl<R: Read> LogReader<R> {
    /// Read the header. Fails only if the source is no v2 log or its header
    /// cannot be read; a header whose CRC fails is returned (see
    /// [`LogHeader::intact`]).
    pub fn new(src: R) -> Result<Self, LogError> {
        let mut r = Self {
            src,
            buf: vec![0; 2 * CHUNK],
            pos: 0,
            end: 0,
            base: 0,
            eof: false,
            done: false,
            header: LogHeader {
                toml: String::new(),
                stored_crc: 0,
                computed_crc: 0,
                crc_offset: 0,
            },
            count: 0,
            len: 0,
            crc: RunningCrc::new(),
            skipping: None,
        };
        r.fill(HEADER_FIXED)?;
        let avail = r.avail();
        if avail.get(..LOG_MAGIC.len()) != Some(LOG_MAGIC.as_slice()) {
            return Err(LogError::NotALog);
        }
        let version = *avail
            .get(LOG_MAGIC.len())
            .ok_or(LogError::BadHeader("no version byte"))?;
        if version != LOG_VERSION {
            return Err(LogError::UnsupportedVersion(version));
        }
        let hlen = avail
            .get(LOG_MAGIC.len() + 1..HEADER_FIXED)
            .and_then(le_u32)
            .ok_or(LogError::BadHeader("no header length"))? as usize;
        if hlen > MAX_TEXT {
            return Err(LogError::BadHeader("header length implausible (damaged)"));
        }
        let total = HEADER_FIXED + hlen + 4;
        r.fill(total)?;
        let avail = r.avail();
        let (Some(sealed), Some(stored)) = (
            avail.get(..HEADER_FIXED + hlen),
            avail.get(HEADER_FIXED + hlen..total).and_then(le_u32),
        ) else {
            return Err(LogError::BadHeader("header cut short"));
        };
        let toml = std::str::from_utf8(sealed.get(HEADER_FIXED..).unwrap_or(&[]))
            .map_err(|_| LogError::BadHeader("header is not UTF-8 (damaged)"))?
            .to_string();
        r.header = LogHeader {
            toml,
            stored_crc: stored,
            computed_crc: checksum(sealed),
            crc_offset: (HEADER_FIXED + hlen) as u64,
        };
        r.pos += total;
        Ok(r)
    }

    /// The source, to read what is left of it.
    pub fn into_inner(self) -> R {
        self.src
    }

    /// The header.
    pub fn header(&self) -> &LogHeader {
        &self.header
    }

    /// Count, length and CRC of the frames read so far.
    pub fn frames_seen(&self) -> FramesSeen {
        FramesSeen {
            count: self.count,
            len: self.len,
            crc: self.crc.value(),
        }
    }

    fn avail(&self) -> &[u8] {
        self.buf.get(self.pos..self.end).unwrap_or(&[])
    }

    fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Make at least `need` bytes available from `pos` unless the source
    /// ends first.
    fn fill(&mut self, need: usize) -> io::Result<()> {
        while self.end - self.pos < need && !self.eof {
            if self.end == self.buf.len() || self.buf.len() - self.pos < need {
                // Move the unread bytes to the front (fewer than `need`).
                self.buf.copy_within(self.pos..self.end, 0);
                self.base += self.pos as u64;
                self.end -= self.pos;
                self.pos = 0;
                if self.buf.len() < need {
                    self.buf.resize(need, 0);
                }
            }
            let dst = self.buf.get_mut(self.end..).unwrap_or(&mut []);
            match self.src.read(dst) {
                Ok(0) => self.eof = true,
                Ok(n) => self.end += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    fn take_frames(&mut self, n: usize) {
        let bytes = self.buf.get(self.pos..self.pos + n).unwrap_or(&[]);
        self.crc.update(bytes);
        self.len += n as u64;
        self.pos += n;
    }

    /// The next item, or `None` after the last one.
    pub fn next_item(&mut self) -> Result<Option<LogItem<'_>>, LogError> {
        if self.done {
            return Ok(None);
        }
        loop {
            if self.skipping.is_none() {
                self.fill(FOOTER_MAGIC.len())?;
                let avail = self.avail();
                if avail.starts_with(FOOTER_MAGIC) {
                    self.done = true;
                    return self.read_footer().map(Some);
                }
                if avail.is_empty() && self.eof {
                    self.done = true;
                    return Ok(Some(LogItem::NoFooter {
                        offset: self.offset(),
                    }));
                }
                if self.eof && FOOTER_MAGIC.starts_with(avail) {
                    self.done = true;
                    return Ok(Some(LogItem::FooterDamaged {
                        offset: self.offset(),
                        why: "footer cut short",
                    }));
                }
            }
            match self.avail().iter().position(|&b| b == 0) {
                Some(i) => {
                    let start = self.pos;
                    let offset = self.offset();
                    self.take_frames(i + 1);
                    let index = self.count;
                    self.count += 1;
                    let bytes = self.buf.get(start..self.pos).unwrap_or(&[]);
                    let (offset, damage) = match self.skipping.take() {
                        Some(from) => (from, Some(DecodeError::Oversize)),
                        None if i == 0 => (offset, Some(DecodeError::Empty)),
                        None => (offset, None),
                    };
                    return Ok(Some(LogItem::Frame(RawFrame {
                        index,
                        offset,
                        bytes,
                        damage,
                    })));
                }
                None if self.eof => {
                    let offset = self.skipping.unwrap_or(self.offset());
                    let n = self.end - self.pos;
                    self.take_frames(n);
                    self.done = true;
                    return Ok(Some(LogItem::Truncated {
                        offset,
                        partial_bytes: self.offset() - offset,
                    }));
                }
                None => {
                    let n = self.end - self.pos;
                    if n >= CHUNK {
                        // No delimiter in a whole chunk: no frame is that
                        // long. Skip to the next delimiter.
                        self.skipping = self.skipping.or(Some(self.offset()));
                        self.take_frames(n);
                    }
                    self.fill(self.end - self.pos + 1)?;
                }
            }
        }
    }

    fn read_footer(&mut self) -> Result<LogItem<'_>, LogError> {
        let offset = self.offset();
        self.fill(FOOTER_FIXED)?;
        let fixed = self.avail().get(..FOOTER_FIXED).unwrap_or(&[]);
        let (Some(frame_count), Some(frames_len), Some(frames_crc), Some(header_crc), Some(jlen)) = (
            fixed.get(9..17).and_then(le_u64),
            fixed.get(17..25).and_then(le_u64),
            fixed.get(25..29).and_then(le_u32),
            fixed.get(29..33).and_then(le_u32),
            fixed.get(33..37).and_then(le_u32),
        ) else {
            return Ok(LogItem::FooterDamaged {
                offset,
                why: "footer cut short",
            });
        };
        let jlen = jlen as usize;
        if jlen > MAX_TEXT {
            return Ok(LogItem::FooterDamaged {
                offset,
                why: "footer length implausible",
            });
        }
        let total = FOOTER_FIXED + jlen + 4;
        self.fill(total)?;
        let avail = self.avail();
        let (Some(sealed), Some(stored_crc)) = (
            avail.get(..FOOTER_FIXED + jlen),
            avail.get(FOOTER_FIXED + jlen..total).and_then(le_u32),
        ) else {
            return Ok(LogItem::FooterDamaged {
                offset,
                why: "footer cut short",
            });
        };
        let computed_crc = checksum(sealed);
        let json = std::str::from_utf8(sealed.get(FOOTER_FIXED..).unwrap_or(&[]))
            .ok()
            .map(str::to_string);
        self.pos += total;
        // The first bytes after the footer are kept: they may be a seal.
        let mut after = Vec::with_capacity(SEAL_LEN + 1);
        let mut trailing_bytes = 0u64;
        loop {
            let avail = self.avail();
            let room = (SEAL_LEN + 1).saturating_sub(after.len()).min(avail.len());
            after.extend_from_slice(avail.get(..room).unwrap_or(&[]));
            trailing_bytes += avail.len() as u64;
            self.pos = self.end;
            if self.eof {
                break;
            }
            self.fill(1)?;
        }
        let sealed = is_seal_record(&after);
        if sealed {
            trailing_bytes = 0;
        }
        Ok(LogItem::Footer(LogFooter {
            offset,
            frame_count,
            frames_len,
            frames_crc,
            header_crc,
            json,
            stored_crc,
            computed_crc,
            trailing_bytes,
            sealed,
        }))
    }
}

fn le_u32(b: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

fn le_u64(b: &[u8]) -> Option<u64> {
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{encode_to_array, Frame, SensorFrame};

    fn sensor(seq: u32) -> Frame {
        Frame::Sensor(SensorFrame {
            seq,
            t_ns: u64::from(seq) * 100_000_000,
            gyro_rad_s: [1e-9, 2e-9, 3e-9],
            ang_accel_rad_s2: [0.0; 3],
            accel_m_s2: [1e-10; 3],
            tilt_rad: [1e-9, -1e-9],
            tilt2_rad: [0.0; 2],
            star_q_bn: [0.0, 0.0, 0.0, 1.0],
            valid: protocol::valid::ALL,
            flown: [protocol::Flown::Command; protocol::FLOWN_HISTORY],
        })
    }

    const HDR: &str = "scenario = \"t\"\n";

    fn log_of(n: u32) -> Vec<u8> {
        let mut w = LogWriter::new(Vec::new(), HDR).unwrap_or_else(|_| unreachable!());
        for s in 0..n {
            let Ok((buf, len)) = encode_to_array(&sensor(s)) else {
                unreachable!()
            };
            assert!(w.frames(&buf[..len]).is_ok());
        }
        assert_eq!(w.frame_count(), u64::from(n));
        w.finish("{\"ok\":true}").unwrap_or_default()
    }

    /// Every item as an owned value, read through a reader that hands out
    /// a few bytes at a time (to exercise the refills).
    #[allow(clippy::large_enum_variant)]
    #[derive(Debug, PartialEq)]
    enum Owned {
        Frame(u64, u64, Result<Frame, DecodeError>),
        Footer(LogFooter),
        FooterDamaged(u64),
        Truncated(u64, u64),
        NoFooter(u64),
    }

    struct Trickle<'a>(&'a [u8]);
    impl Read for Trickle<'_> {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let n = buf.len().min(self.0.len()).min(7);
            buf[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    fn read_all(bytes: &[u8]) -> Result<(LogHeader, Vec<Owned>, FramesSeen), LogError> {
        let mut r = LogReader::new(Trickle(bytes))?;
        let mut v = Vec::new();
        while let Some(item) = r.next_item()? {
            v.push(match item {
                LogItem::Frame(f) => {
                    if let Ok(fr) = f.decode() {
                        assert_eq!(f.kind_hint(), Some(fr.kind()));
                    }
                    Owned::Frame(f.index, f.offset, f.decode())
                }
                LogItem::Footer(f) => Owned::Footer(f),
                LogItem::FooterDamaged { offset, .. } => Owned::FooterDamaged(offset),
                LogItem::Truncated {
                    offset,
                    partial_bytes,
                } => Owned::Truncated(offset, partial_bytes),
                LogItem::NoFooter { offset } => Owned::NoFooter(offset),
            });
        }
        Ok((r.header().clone(), v, r.frames_seen()))
    }

    #[test]
    fn round_trip_with_footer() {
        let bytes = log_of(5);
        let Ok((h, items, seen)) = read_all(&bytes) else {
            unreachable!()
        };
        assert_eq!(h.toml, HDR);
        assert!(h.intact());
        assert_eq!(items.len(), 6);
        assert!(matches!(&items[3], Owned::Frame(3, _, Ok(f)) if *f == sensor(3)));
        let Owned::Footer(f) = &items[5] else {
            unreachable!("footer last: {:?}", items[5])
        };
        assert!(f.intact());
        assert_eq!(f.json.as_deref(), Some("{\"ok\":true}"));
        assert_eq!(
            (f.frame_count, f.frames_len, f.frames_crc),
            (seen.count, seen.len, seen.crc)
        );
        assert_eq!(f.header_crc, h.stored_crc);
        assert_eq!(f.trailing_bytes, 0);
    }

    #[test]
    fn corruption_costs_only_the_damaged_frame() {
        let mut bytes = log_of(5);
        let hdr = HEADER_FIXED + HDR.len() + 4;
        bytes[hdr + 200] ^= 0x55; // inside the second frame (frames are ~130 bytes)
        let Ok((_, items, _)) = read_all(&bytes) else {
            unreachable!()
        };
        let bad = items
            .iter()
            .filter(|e| matches!(e, Owned::Frame(_, _, Err(_))))
            .count();
        assert!(bad >= 1, "damage reported");
        assert!(items
            .iter()
            .any(|e| matches!(e, Owned::Frame(_, _, Ok(f)) if *f == sensor(4))));
        assert!(matches!(items.last(), Some(Owned::Footer(_))));
    }

    #[test]
    fn truncated_log_and_log_without_footer() {
        let bytes = log_of(5);
        let footer_at = bytes
            .windows(FOOTER_MAGIC.len())
            .position(|w| w == FOOTER_MAGIC.as_slice())
            .unwrap_or_default();
        let Ok((_, items, _)) = read_all(&bytes[..footer_at - 40]) else {
            unreachable!()
        };
        assert!(matches!(items.last(), Some(Owned::Truncated(_, n)) if *n > 0));
        let Ok((_, items, _)) = read_all(&bytes[..footer_at]) else {
            unreachable!()
        };
        assert_eq!(items.last(), Some(&Owned::NoFooter(footer_at as u64)));
        for cut in [footer_at + 4, footer_at + 20, bytes.len() - 1] {
            let Ok((_, items, _)) = read_all(&bytes[..cut]) else {
                unreachable!()
            };
            assert_eq!(
                items.last(),
                Some(&Owned::FooterDamaged(footer_at as u64)),
                "cut at {cut}"
            );
        }
    }

    #[test]
    fn edited_header_and_footer_fail_their_crc() {
        let mut bytes = log_of(3);
        bytes[HEADER_FIXED + 1] ^= 1;
        let last = bytes.len() - 6;
        bytes[last] ^= 1;
        let Ok((h, items, _)) = read_all(&bytes) else {
            unreachable!()
        };
        assert!(!h.intact());
        assert!(matches!(items.last(), Some(Owned::Footer(f)) if !f.intact()));
    }

    #[test]
    fn a_run_longer_than_any_frame_is_one_damaged_frame_then_resync() {
        let mut w = LogWriter::new(Vec::new(), HDR).unwrap_or_else(|_| unreachable!());
        let mut junk = vec![1u8; 3 * CHUNK + 17];
        junk.push(0);
        assert!(w.frames(&junk).is_ok());
        let Ok((buf, len)) = encode_to_array(&sensor(7)) else {
            unreachable!()
        };
        assert!(w.frames(&buf[..len]).is_ok());
        let bytes = w.finish("{}").unwrap_or_default();
        let Ok((_, items, seen)) = read_all(&bytes) else {
            unreachable!()
        };
        let start = (HEADER_FIXED + HDR.len() + 4) as u64;
        assert_eq!(items[0], Owned::Frame(0, start, Err(DecodeError::Oversize)));
        assert!(matches!(&items[1], Owned::Frame(1, _, Ok(f)) if *f == sensor(7)));
        assert!(matches!(&items[2], Owned::Footer(f) if f.intact() && f.frame_count == 2));
        assert_eq!(seen.len, junk.len() as u64 + len as u64);
    }

    #[test]
    fn bad_headers_are_errors() {
        assert!(matches!(read_all(b"nope"), Err(LogError::NotALog)));
        let mut v = LOG_MAGIC.to_vec();
        v.push(99);
        assert!(matches!(
            read_all(&v),
            Err(LogError::UnsupportedVersion(99))
        ));
        let mut v = LOG_MAGIC.to_vec();
        v.push(LOG_VERSION);
        v.extend_from_slice(&100u32.to_le_bytes());
        v.extend_from_slice(b"short");
        assert!(matches!(read_all(&v), Err(LogError::BadHeader(_))));
    }
}
