//! The keyed seal of a telemetry log: an HMAC-SHA256 over every byte of
//! the log, which nobody without the key can recompute (the CRC-32C seals
//! of the header and footer catch damage, and anyone can recompute them).
//!
//! The seal is a record after the footer, so the log itself is unchanged
//! and a reader that does not check it still reads the log:
//!
//! ```text
//! +0   "COMCALMAC"   9 bytes seal magic
//! +9   version       u8 (SEAL_VERSION = 1)
//! +10  tag           32 bytes: HMAC-SHA256(key, log bytes 0 .. footer end,
//!                    then the seal magic and version)
//! ```
//!
//! The key is the whole content of a file, bytes as they are (a trailing
//! newline is part of the key), 1 to [`MAX_KEY_BYTES`] bytes.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

/// Magic that starts the seal record.
pub const SEAL_MAGIC: &[u8; 9] = b"COMCALMAC";
/// Seal record version.
pub const SEAL_VERSION: u8 = 1;
/// Bytes of the HMAC-SHA256 tag.
pub const TAG_BYTES: usize = 32;
/// Bytes of the whole seal record.
pub const SEAL_LEN: usize = SEAL_MAGIC.len() + 1 + TAG_BYTES;
/// Largest key file accepted, bytes (a key is a secret, not a document).
pub const MAX_KEY_BYTES: u64 = 64 * 1024;

type HmacSha256 = Hmac<Sha256>;

/// A seal key, read from its file. Its bytes are never printed.
#[derive(Clone, PartialEq, Eq)]
pub struct SealKey(Vec<u8>);

impl std::fmt::Debug for SealKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SealKey({} bytes)", self.0.len())
    }
}

/// Why a key file cannot be used.
#[derive(Debug)]
pub struct KeyError {
    /// The key file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub why: String,
}

impl std::fmt::Display for KeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "--seal-key {}: {}", self.path.display(), self.why)
    }
}

impl std::error::Error for KeyError {}

impl SealKey {
    /// The key in file `path`: its whole content, 1 to [`MAX_KEY_BYTES`]
    /// bytes.
    pub fn from_file(path: &Path) -> Result<Self, KeyError> {
        let fail = |why: String| KeyError {
            path: path.to_path_buf(),
            why,
        };
        let f = std::fs::File::open(path).map_err(|e| fail(format!("cannot read the key: {e}")))?;
        let mut bytes = Vec::new();
        f.take(MAX_KEY_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| fail(format!("cannot read the key: {e}")))?;
        if bytes.is_empty() {
            return Err(fail(
                "the key file is empty (a key is 1 to 65536 bytes)".into(),
            ));
        }
        if bytes.len() as u64 > MAX_KEY_BYTES {
            return Err(fail(format!(
                "the key file is longer than {MAX_KEY_BYTES} bytes (a key is 1 to {MAX_KEY_BYTES} bytes)"
            )));
        }
        Ok(Self(bytes))
    }

    /// A key from bytes (1 or more).
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        (!bytes.is_empty()).then(|| Self(bytes.to_vec()))
    }

    fn mac(&self) -> HmacSha256 {
        // HMAC takes a key of any length; this cannot fail.
        <HmacSha256 as Mac>::new_from_slice(&self.0).unwrap_or_else(|_| unreachable!())
    }
}

/// The HMAC of a log as it is written.
#[derive(Clone)]
pub struct Sealer(HmacSha256);

impl std::fmt::Debug for Sealer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Sealer")
    }
}

impl Sealer {
    /// A seal under `key`.
    pub fn new(key: &SealKey) -> Self {
        Self(key.mac())
    }

    /// Bytes of the log, in order.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }

    /// The seal record over every byte given.
    pub fn record(mut self) -> [u8; SEAL_LEN] {
        let mut rec = [0u8; SEAL_LEN];
        let (head, tag) = rec.split_at_mut(SEAL_MAGIC.len() + 1);
        head.get_mut(..SEAL_MAGIC.len())
            .unwrap_or(&mut [])
            .copy_from_slice(SEAL_MAGIC);
        if let Some(v) = head.last_mut() {
            *v = SEAL_VERSION;
        }
        self.0.update(head);
        tag.copy_from_slice(&self.0.finalize().into_bytes());
        rec
    }
}

/// What the keyed seal of a log says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SealStatus {
    /// The log carries no seal record (none was asked for).
    Unsealed,
    /// The log carries a seal record, not checked (no key given).
    NotChecked,
    /// The seal matches under the key: the log is as it was sealed.
    Valid,
    /// A key was given but the log carries no seal record.
    Missing,
    /// The seal does not match under the key: the log was edited after it
    /// was sealed, or the key is not the one it was sealed with.
    Mismatch,
}

impl SealStatus {
    /// Name in the JSON report.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unsealed => "unsealed",
            Self::NotChecked => "sealed_not_checked",
            Self::Valid => "valid",
            Self::Missing => "missing",
            Self::Mismatch => "mismatch",
        }
    }
}

/// Whether `rec` looks like a seal record (magic and version).
pub fn is_seal_record(rec: &[u8]) -> bool {
    rec.len() == SEAL_LEN
        && rec.starts_with(SEAL_MAGIC)
        && rec.get(SEAL_MAGIC.len()) == Some(&SEAL_VERSION)
}

/// A source read through, its bytes folded into an HMAC but for the last
/// [`SEAL_LEN`], kept back: at the end of the source they are the seal
/// record, if the log has one, and the HMAC covers what it seals.
pub struct MacTee<R> {
    src: R,
    mac: HmacSha256,
    tail: Vec<u8>,
}

impl<R> std::fmt::Debug for MacTee<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("MacTee")
    }
}

impl<R: Read> MacTee<R> {
    /// Read `src` under `key`.
    pub fn new(src: R, key: &SealKey) -> Self {
        Self {
            src,
            mac: key.mac(),
            tail: Vec::with_capacity(2 * SEAL_LEN),
        }
    }

    /// Once the source has been read to its end: whether its last bytes
    /// are a seal record that matches the HMAC of the bytes before it.
    pub fn verdict(mut self) -> io::Result<SealStatus> {
        let mut rest = Vec::new();
        self.read_to_end(&mut rest)?;
        if !is_seal_record(&self.tail) {
            return Ok(SealStatus::Missing);
        }
        let (head, tag) = self.tail.split_at(SEAL_MAGIC.len() + 1);
        self.mac.update(head);
        Ok(if self.mac.verify_slice(tag).is_ok() {
            SealStatus::Valid
        } else {
            SealStatus::Mismatch
        })
    }
}

impl<R: Read> Read for MacTee<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.src.read(buf)?;
        let got = buf.get(..n).unwrap_or(&[]);
        self.tail.extend_from_slice(got);
        if self.tail.len() > SEAL_LEN {
            let settled = self.tail.len() - SEAL_LEN;
            self.mac.update(self.tail.get(..settled).unwrap_or(&[]));
            self.tail.drain(..settled);
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> SealKey {
        SealKey::from_bytes(b"k").unwrap_or_else(|| unreachable!())
    }

    fn sealed(body: &[u8]) -> Vec<u8> {
        let mut s = Sealer::new(&key());
        s.update(body);
        let mut v = body.to_vec();
        v.extend_from_slice(&s.record());
        v
    }

    fn verdict(bytes: &[u8], k: &SealKey) -> SealStatus {
        MacTee::new(bytes, k)
            .verdict()
            .unwrap_or(SealStatus::Missing)
    }

    #[test]
    fn seal_round_trip_and_every_flip_is_caught() {
        let body: Vec<u8> = (0..200u8).collect();
        let v = sealed(&body);
        assert_eq!(verdict(&v, &key()), SealStatus::Valid);
        for i in [0, 57, 199, 200, 209, v.len() - 1] {
            let mut w = v.clone();
            w[i] ^= 1;
            assert_ne!(verdict(&w, &key()), SealStatus::Valid, "flip at {i}");
        }
        let other = SealKey::from_bytes(b"K").unwrap_or_else(|| unreachable!());
        assert_eq!(verdict(&v, &other), SealStatus::Mismatch);
        assert_eq!(verdict(&body, &key()), SealStatus::Missing);
        assert_eq!(verdict(&[], &key()), SealStatus::Missing);
    }

    #[test]
    fn the_key_is_never_printed() {
        assert_eq!(format!("{:?}", key()), "SealKey(1 bytes)");
    }
}
