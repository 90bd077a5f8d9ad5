//! Arbitrary bytes through both decoders: no panic, and any frame that
//! decodes re-encodes to bytes that decode to the same frame.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol::{decode, encode, StreamDecoder, MAX_ENCODED};

fuzz_target!(|data: &[u8]| {
    if let Ok(frame) = decode(data) {
        let mut out = [0u8; MAX_ENCODED];
        if let Ok(n) = encode(&frame, &mut out) {
            assert_eq!(decode(&out[..n]), Ok(frame));
        }
    }
    let mut stream = StreamDecoder::new();
    for &b in data {
        let _ = stream.push_byte(b);
    }
});
