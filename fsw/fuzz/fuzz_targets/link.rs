//! Arbitrary input into the flight software's frame handler
//! (`fsw::onboard::Link`), f32 or f64 by the first byte. The rest is a run
//! of records `[len lo][len hi][how][len bytes]` (a
//! configuration frame is longer than 255 bytes): `how` even pushes the bytes as they
//! are (the decoder must cope), odd frames them with this protocol
//! version, the record's first byte as the kind and a valid CRC, so that
//! the fuzzer's payloads reach postcard and the flight software.
//!
//! Must hold: no panic; every reply decodes; every commanded thrust is
//! finite and not negative (the upper limit belongs to the configuration in
//! force, which `tests/tests/frame_mutation.rs` tracks).
#![no_main]

use fsw::onboard::{Link, MAX_REPLY_BYTES};
use libfuzzer_sys::fuzz_target;
use protocol::{cobs_fast, decode, Frame, MAX_ENCODED, PROTOCOL_VERSION};

const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

fn framed(kind_and_payload: &[u8], wire: &mut [u8; MAX_ENCODED + 8]) -> usize {
    let mut raw = [0u8; MAX_ENCODED];
    let n = kind_and_payload.len().min(MAX_ENCODED - 5);
    raw[0] = PROTOCOL_VERSION;
    raw[1..1 + n].copy_from_slice(&kind_and_payload[..n]);
    let crc = CRC32C.checksum(&raw[..1 + n]).to_le_bytes();
    raw[1 + n..5 + n].copy_from_slice(&crc);
    match cobs_fast::encode(&raw[..5 + n], &mut wire[..]) {
        Some(m) if m < wire.len() => {
            wire[m] = 0;
            m + 1
        }
        _ => 0,
    }
}

fn check(replies: &[u8]) {
    for frame in replies.split_inclusive(|b| *b == 0) {
        match decode(frame) {
            Ok(Frame::Command(c)) => {
                assert!(c.thrust_n.iter().all(|f| f.is_finite() && *f >= 0.0), "{c:?}");
                assert!(c.excitation_scale.is_finite(), "{c:?}");
            }
            Ok(Frame::Estimate(e)) => {
                let models = [e.accel, e.dynamics, e.fused];
                assert!(
                    models
                        .iter()
                        .all(|m| m.d_m.iter().chain(m.sigma_m.iter()).all(|v| v.is_finite())),
                    "{e:?}"
                );
            }
            other => panic!("reply {other:?}"),
        }
    }
}

fn run<T: nalgebra::RealField + Copy>(mut data: &[u8]) {
    let mut link: Box<Link<T>> = Box::new(Link::new());
    let mut out = [0u8; MAX_REPLY_BYTES];
    let mut wire = [0u8; MAX_ENCODED + 8];
    while let [lo, hi, how, rest @ ..] = data {
        let len = usize::from(u16::from_le_bytes([*lo, *hi])).min(rest.len());
        let (record, tail) = rest.split_at(len);
        data = tail;
        let n = if how % 2 == 0 {
            link.push(record, &mut out)
        } else {
            let m = framed(record, &mut wire);
            link.push(&wire[..m], &mut out)
        };
        check(&out[..n]);
    }
}

fuzz_target!(|data: &[u8]| {
    match data.split_first() {
        Some((f, rest)) if f % 2 == 0 => run::<f32>(rest),
        Some((_, rest)) => run::<f64>(rest),
        None => {}
    }
});
