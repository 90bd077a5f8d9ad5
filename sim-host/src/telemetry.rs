//! Telemetry log: every frame crossing the primary spacecraft's link, byte
//! for byte as sent, so that a run can be replayed bit-exactly.
//!
//! Layout (all integers little endian):
//!
//! ```text
//! "COMCALTLM"            9 bytes magic
//! version                u8 (LOG_VERSION)
//! header_len             u32
//! header                 header_len bytes of UTF-8 TOML: the scenario and seed
//! frames                 the encoded protocol frames in the order they
//!                        crossed the link, each ending in 0x00; direction
//!                        follows from the kind (config and sensor frames go
//!                        to the flight software, command and estimate frames
//!                        come from it)
//! "COMCALEND"            9 bytes footer magic (optional: absent if the run died)
//! footer_len             u32
//! footer                 footer_len bytes of UTF-8 JSON: truth-side figures
//!                        (beam tilt, the true offset) that the frames do not carry
//! ```
//!
//! The frames carry their own CRC and COBS framing, so a corrupted region
//! costs only the frames it touches: the reader resynchronises at the next
//! delimiter and reports each bad frame.

use protocol::{DecodeError, Frame, StreamDecoder};
use std::io::{self, Write};

/// Magic at the start of every log.
pub const LOG_MAGIC: &[u8; 9] = b"COMCALTLM";
/// Magic that starts the footer.
pub const FOOTER_MAGIC: &[u8; 9] = b"COMCALEND";
/// Log format version.
pub const LOG_VERSION: u8 = 1;

/// Why a log cannot be read at all (frame-level damage is reported per frame).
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

impl std::error::Error for LogError {}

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
}

impl<W: Write> LogWriter<W> {
    /// Start a log with its header (the scenario as TOML).
    pub fn new(mut out: W, header_toml: &str) -> Result<Self, LogError> {
        out.write_all(LOG_MAGIC)?;
        out.write_all(&[LOG_VERSION])?;
        let len = u32::try_from(header_toml.len()).map_err(|_| LogError::BadHeader("too long"))?;
        out.write_all(&len.to_le_bytes())?;
        out.write_all(header_toml.as_bytes())?;
        Ok(Self { out, frames: 0 })
    }

    /// Append encoded frames exactly as they crossed the link.
    pub fn frames(&mut self, encoded: &[u8]) -> Result<(), LogError> {
        self.frames += encoded.iter().filter(|&&b| b == 0).count() as u64;
        self.out.write_all(encoded)?;
        Ok(())
    }

    /// Frames written so far.
    pub fn frame_count(&self) -> u64 {
        self.frames
    }

    /// Close the log with its truth footer (JSON) and flush.
    pub fn finish(mut self, footer_json: &str) -> Result<W, LogError> {
        self.out.write_all(FOOTER_MAGIC)?;
        let len =
            u32::try_from(footer_json.len()).map_err(|_| LogError::BadHeader("footer too long"))?;
        self.out.write_all(&len.to_le_bytes())?;
        self.out.write_all(footer_json.as_bytes())?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// One entry of a read log: a frame, or the error of a damaged one with the
/// byte offset (in the file) of the delimiter that ended it.
// Entries are few per step and read once; boxing the frame buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum LogEntry {
    /// A frame that decoded.
    Frame(Frame),
    /// A frame that did not.
    Bad {
        /// File offset of its terminating delimiter.
        offset: usize,
        /// Why it did not decode.
        error: DecodeError,
    },
}

/// A log read into memory.
#[derive(Debug, Clone)]
pub struct LogContents {
    /// The header TOML.
    pub header_toml: String,
    /// Frames and damaged frames in order.
    pub entries: Vec<LogEntry>,
    /// The footer JSON, if the log has an intact one.
    pub footer_json: Option<String>,
    /// Bytes after the last delimiter that form no frame (a truncated log).
    pub trailing_partial_bytes: usize,
}

/// Read a whole log. Damaged frames are entries, not errors; only an
/// unreadable header fails the read.
pub fn read_log(bytes: &[u8]) -> Result<LogContents, LogError> {
    let rest = bytes
        .strip_prefix(LOG_MAGIC.as_slice())
        .ok_or(LogError::NotALog)?;
    let (&version, rest) = rest
        .split_first()
        .ok_or(LogError::BadHeader("no version byte"))?;
    if version != LOG_VERSION {
        return Err(LogError::UnsupportedVersion(version));
    }
    let (hlen, rest) = take_len(rest).ok_or(LogError::BadHeader("no header length"))?;
    let (header, body) = rest
        .split_at_checked(hlen)
        .ok_or(LogError::BadHeader("header cut short"))?;
    let header_toml = std::str::from_utf8(header)
        .map_err(|_| LogError::BadHeader("header is not UTF-8"))?
        .to_string();
    let body_start = bytes.len() - body.len();

    let (frames, footer_json) = split_footer(body);
    let mut entries = Vec::new();
    let mut dec = StreamDecoder::new();
    for (i, &b) in frames.iter().enumerate() {
        match dec.push_byte(b) {
            Some(Ok(f)) => entries.push(LogEntry::Frame(f)),
            Some(Err(error)) => entries.push(LogEntry::Bad {
                offset: body_start + i,
                error,
            }),
            None => {}
        }
    }
    Ok(LogContents {
        header_toml,
        entries,
        footer_json,
        trailing_partial_bytes: dec.pending(),
    })
}

/// A `u32` little-endian length and the bytes after it.
fn take_len(bytes: &[u8]) -> Option<(usize, &[u8])> {
    let (len, rest) = bytes.split_first_chunk::<4>()?;
    Some((u32::from_le_bytes(*len) as usize, rest))
}

/// Split the frames from an intact footer. The footer magic has no zero
/// byte, so it can only be found right after the last frame's delimiter.
fn split_footer(body: &[u8]) -> (&[u8], Option<String>) {
    let at = body
        .windows(FOOTER_MAGIC.len())
        .rposition(|w| w == FOOTER_MAGIC.as_slice());
    let Some(at) = at else {
        return (body, None);
    };
    let (frames, footer) = body.split_at(at);
    let footer = footer.get(FOOTER_MAGIC.len()..).unwrap_or(&[]);
    let parsed = take_len(footer).and_then(|(n, text)| {
        (text.len() == n)
            .then(|| std::str::from_utf8(text).ok().map(str::to_string))
            .flatten()
    });
    match parsed {
        Some(json) => (frames, Some(json)),
        None => (body, None),
    }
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
            star_q_bn: [0.0, 0.0, 0.0, 1.0],
            valid: protocol::valid::ALL,
        })
    }

    fn log_of(n: u32) -> Vec<u8> {
        let mut w =
            LogWriter::new(Vec::new(), "scenario = \"t\"\n").unwrap_or_else(|_| unreachable!());
        for s in 0..n {
            let Ok((buf, len)) = encode_to_array(&sensor(s)) else {
                unreachable!()
            };
            assert!(w.frames(&buf[..len]).is_ok());
        }
        assert_eq!(w.frame_count(), u64::from(n));
        w.finish("{\"ok\":true}").unwrap_or_default()
    }

    #[test]
    fn round_trip_with_footer() {
        let Ok(log) = read_log(&log_of(5)) else {
            unreachable!()
        };
        assert_eq!(log.header_toml, "scenario = \"t\"\n");
        assert_eq!(log.entries.len(), 5);
        assert_eq!(log.entries[3], LogEntry::Frame(sensor(3)));
        assert_eq!(log.footer_json.as_deref(), Some("{\"ok\":true}"));
        assert_eq!(log.trailing_partial_bytes, 0);
    }

    #[test]
    fn corruption_costs_only_the_damaged_frame() {
        let mut bytes = log_of(5);
        let hdr = LOG_MAGIC.len() + 1 + 4 + "scenario = \"t\"\n".len();
        bytes[hdr + 200] ^= 0x55; // inside the second frame (frames are ~130 bytes)
        let Ok(log) = read_log(&bytes) else {
            unreachable!()
        };
        let bad = log
            .entries
            .iter()
            .filter(|e| matches!(e, LogEntry::Bad { .. }))
            .count();
        let good = log
            .entries
            .iter()
            .filter(|e| matches!(e, LogEntry::Frame(_)))
            .count();
        assert!(bad >= 1, "damage reported");
        assert!(good >= 3, "later frames survive: {good}");
        assert!(log.entries.contains(&LogEntry::Frame(sensor(4))));
    }

    #[test]
    fn truncated_log_reports_partial_frame_and_no_footer() {
        let bytes = log_of(5);
        let cut = &bytes[..bytes.len() - 40];
        let Ok(log) = read_log(cut) else {
            unreachable!()
        };
        assert!(log.footer_json.is_none());
        assert!(log.trailing_partial_bytes > 0 || log.entries.len() < 5);
    }

    #[test]
    fn bad_headers_are_errors() {
        assert!(matches!(read_log(b"nope"), Err(LogError::NotALog)));
        let mut v = LOG_MAGIC.to_vec();
        v.push(99);
        assert!(matches!(
            read_log(&v),
            Err(LogError::UnsupportedVersion(99))
        ));
        let mut v = LOG_MAGIC.to_vec();
        v.push(LOG_VERSION);
        v.extend_from_slice(&100u32.to_le_bytes());
        v.extend_from_slice(b"short");
        assert!(matches!(read_log(&v), Err(LogError::BadHeader(_))));
    }
}
