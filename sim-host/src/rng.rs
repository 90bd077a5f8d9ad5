//! Named random streams derived from one master seed.
//!
//! Every noise source draws from its own stream (`"thrust.primary"`,
//! `"accel.secondary"`, ...), so adding or removing one source never shifts
//! the numbers another source sees, and any run is reproduced from its seed.
//!
//! Stream seed = `seed_from_u64(splitmix64(master_seed ^ fnv1a64(name)))`.
//! FNV-1a 64 (offset basis 0xcbf29ce484222325, prime 0x100000001b3) over the
//! UTF-8 bytes of the name is fixed and platform independent; the splitmix64
//! finaliser spreads seeds that differ in few bits.

use rand::SeedableRng;
use rand_pcg::Pcg64;

/// FNV-1a 64-bit hash of `bytes` (the reference constants).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The splitmix64 finaliser (Steele, Lea, Flood 2014).
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The generator of the stream `name` under `master_seed`.
pub fn stream(master_seed: u64, name: &str) -> Pcg64 {
    Pcg64::seed_from_u64(splitmix64(master_seed ^ fnv1a64(name.as_bytes())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn fnv1a64_reference_vectors() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a1 = stream(7, "thrust.primary").next_u64();
        let a2 = stream(7, "thrust.primary").next_u64();
        let b = stream(7, "thrust.secondary").next_u64();
        let c = stream(8, "thrust.primary").next_u64();
        assert_eq!(a1, a2);
        assert_ne!(a1, b);
        assert_ne!(a1, c);
    }
}
