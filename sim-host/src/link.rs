//! The byte links to a flight software: the [`FswLink`] trait, the
//! in-process flight software behind its own codec ([`InProcess`]) and the
//! reusable frame encoder the driver writes requests with ([`Wire`]).

use crate::error::SimError;
use crate::scenario::FswFloat;
use fsw::{Link, MAX_REPLY_BYTES};
use protocol::Frame;

/// A flight software reached through bytes.
pub trait FswLink {
    /// Send one encoded frame; append every reply byte to `reply`.
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError>;

    /// Lose every state, as a reset of the flight software's processor
    /// does: what follows meets an unconfigured flight software.
    fn restart(&mut self) -> Result<(), SimError> {
        Err(SimError::Link(
            "this link cannot restart its flight software (an fsw_restart fault needs the in-process one)"
                .into(),
        ))
    }
}

/// The flight software in this process, behind its own codec.
#[derive(Debug)]
pub struct InProcess {
    link: FloatLink,
    out: Vec<u8>,
}

#[derive(Debug)]
enum FloatLink {
    F32(Box<Link<f32>>),
    F64(Box<Link<f64>>),
}

impl InProcess {
    /// A fresh, unconfigured flight software of the given float type.
    pub fn new(float: FswFloat) -> Self {
        let link = match float {
            FswFloat::F32 => FloatLink::F32(Box::default()),
            FswFloat::F64 => FloatLink::F64(Box::default()),
        };
        Self {
            link,
            out: vec![0u8; MAX_REPLY_BYTES],
        }
    }
}

impl InProcess {
    /// What its link did with the bytes it was given since the last
    /// (re)start: frames taken, undecodable, refused, sent.
    pub fn counters(&self) -> fsw::LinkCounters {
        match &self.link {
            FloatLink::F32(l) => l.counters(),
            FloatLink::F64(l) => l.counters(),
        }
    }
}

impl FswLink for InProcess {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let n = match &mut self.link {
            FloatLink::F32(l) => l.push(request, &mut self.out),
            FloatLink::F64(l) => l.push(request, &mut self.out),
        };
        reply.extend_from_slice(self.out.get(..n).unwrap_or(&[]));
        Ok(())
    }

    fn restart(&mut self) -> Result<(), SimError> {
        self.link = match self.link {
            FloatLink::F32(_) => FloatLink::F32(Box::default()),
            FloatLink::F64(_) => FloatLink::F64(Box::default()),
        };
        Ok(())
    }
}

/// An encoding buffer reused across frames (no allocation or zeroing per frame).
pub(crate) struct Wire {
    buf: Vec<u8>,
    len: usize,
}

impl Wire {
    pub(crate) fn new() -> Self {
        Self {
            buf: vec![0; protocol::MAX_ENCODED],
            len: 0,
        }
    }

    pub(crate) fn encode(&mut self, frame: &Frame) -> Result<&[u8], SimError> {
        self.len = protocol::encode(frame, &mut self.buf).map_err(SimError::Encode)?;
        Ok(self.bytes())
    }

    /// Send these encoded bytes next (a frame encoded before).
    pub(crate) fn load(&mut self, encoded: &[u8]) {
        self.buf.clear();
        self.buf.extend_from_slice(encoded);
        self.buf.resize(protocol::MAX_ENCODED.max(encoded.len()), 0);
        self.len = encoded.len();
    }

    pub(crate) fn bytes(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }
}
