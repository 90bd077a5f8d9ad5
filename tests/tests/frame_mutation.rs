//! Hostile input into the flight software's frame handler
//! (`fsw::Link`), bounded so that it runs in CI: 60,000 frames per
//! float type, 120,000 in all, drawn from the frames a real run sends
//! (the configuration of both roles and a stream of sensor frames) and
//! mutated two ways:
//! - in the payload, with the CRC made valid again, so the mutation reaches
//!   the postcard decoder and, when it still decodes, the flight software:
//!   flipped bits, random bytes, special floats (NaN, infinities, huge,
//!   subnormal, negative zero) written over eight bytes, truncation and
//!   appended bytes;
//! - on the wire, with no CRC repair (the decoder must reject it), and runs of
//!   random bytes with and without delimiters.
//!
//! What must hold for every frame: no panic; every reply decodes; every
//! command's thrusts are finite and within `[0, max_n]` of the thruster
//! configuration in force; every estimate's estimates, sigmas, pointing
//! margin and excitation scale are finite. The test also checks that it
//! reached the hot path: configurations were accepted and refused, and
//! active commands with thrust were answered.

use comcal_tests::check_replies;
use fsw::{Link, MAX_REPLY_BYTES};
use nalgebra::RealField;
use protocol::{cobs_fast, decode, encode, Frame, MAX_ENCODED};
use rand::RngExt;
use rand_pcg::Pcg64;
use sim_host::error::SimError;
use sim_host::link::{FswLink, InProcess};
use sim_host::scenario::{FswFloat, Scenario};
use sim_host::sil::{run_with, RunOptions};

/// The master seed of this test's one named random stream, printed.
const SEED: u64 = 0x00c0_3ca1_f4a3_e001;
const FRAMES_PER_FLOAT: usize = 60_000;
/// CRC-32C (Castagnoli), the protocol's frame check.
const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Records every request a run sends to one flight software.
struct Recorder {
    inner: InProcess,
    requests: Vec<Vec<u8>>,
}

impl FswLink for Recorder {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        self.requests.push(request.to_vec());
        self.inner.exchange(request, reply)
    }
}

/// What a short run of the default scenario sends: each role's
/// configuration frame, and the primary's sensor frames.
struct Corpus {
    configs: Vec<protocol::ConfigFrame>,
    sensors: Vec<protocol::SensorFrame>,
}

fn corpus(float: FswFloat) -> Corpus {
    let mut s = Scenario::load("optimal").unwrap_or_else(|e| unreachable!("optimal: {e}"));
    s.duration_s = 30.0;
    s.onboard.float = float;
    let mut links = [
        Recorder {
            inner: InProcess::new(float),
            requests: Vec::new(),
        },
        Recorder {
            inner: InProcess::new(float),
            requests: Vec::new(),
        },
    ];
    let run = run_with(&s, &RunOptions::default(), &mut links);
    assert!(run.is_ok(), "{:?}", run.err());
    let mut configs = Vec::new();
    let mut sensors = Vec::new();
    for (i, link) in links.iter().enumerate() {
        for r in &link.requests {
            match decode(r) {
                Ok(Frame::Config(c)) => configs.push(c),
                Ok(Frame::Sensor(f)) if i == 0 => sensors.push(f),
                Ok(_) => {}
                Err(e) => unreachable!("a run sent a frame that does not decode: {e:?}"),
            }
        }
    }
    assert_eq!(configs.len(), 2, "one configuration per role");
    assert!(sensors.len() >= 290, "{} sensor frames", sensors.len());
    Corpus { configs, sensors }
}

fn encoded(f: &Frame) -> Vec<u8> {
    let mut out = vec![0u8; MAX_ENCODED];
    let n = encode(f, &mut out).unwrap_or_else(|e| unreachable!("encode: {e:?}"));
    out.truncate(n);
    out
}

/// The frame's raw bytes (version, kind, payload, CRC) out of its COBS
/// encoding with the delimiter.
fn raw_of(wire: &[u8]) -> Vec<u8> {
    let body = wire.strip_suffix(&[0]).unwrap_or(wire);
    let mut raw = vec![0u8; body.len()];
    let n = cobs_fast::decode(body, &mut raw).unwrap_or_else(|| unreachable!("cobs"));
    raw.truncate(n);
    raw
}

/// Raw bytes back onto the wire with a valid CRC over `head_and_payload`.
fn wire_of(head_and_payload: &[u8]) -> Vec<u8> {
    let mut raw = head_and_payload.to_vec();
    raw.extend_from_slice(&CRC32C.checksum(head_and_payload).to_le_bytes());
    let mut out = vec![0u8; raw.len() + raw.len() / 254 + 2];
    let n = cobs_fast::encode(&raw, &mut out).unwrap_or_else(|| unreachable!("cobs"));
    out.truncate(n);
    out.push(0);
    out
}

const SPECIAL_F64: [f64; 10] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    -f64::MAX,
    1e300,
    -1e-300,
    f64::MIN_POSITIVE / 4.0,
    -0.0,
    0.0,
];

/// Mutate the payload (the bytes between the two-byte header and the CRC)
/// and make the CRC valid again. The header is mutated too, rarely.
fn mutate_payload(wire: &[u8], rng: &mut Pcg64) -> Vec<u8> {
    let raw = raw_of(wire);
    let mut body = raw
        .get(..raw.len().saturating_sub(4))
        .unwrap_or(&[])
        .to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = body.len();
        if len <= 2 {
            break;
        }
        match rng.random_range(0..100) {
            0..=29 => {
                let i = rng.random_range(2..len);
                if let Some(b) = body.get_mut(i) {
                    *b ^= 1 << rng.random_range(0..8);
                }
            }
            30..=49 => {
                let i = rng.random_range(2..len);
                if let Some(b) = body.get_mut(i) {
                    *b = rng.random();
                }
            }
            50..=79 => {
                if len >= 10 {
                    let i = rng.random_range(2..=len - 8);
                    let v = SPECIAL_F64[rng.random_range(0..SPECIAL_F64.len())];
                    if let Some(dst) = body.get_mut(i..i + 8) {
                        dst.copy_from_slice(&v.to_le_bytes());
                    }
                }
            }
            80..=89 => body.truncate(rng.random_range(2..len)),
            90..=96 => {
                for _ in 0..rng.random_range(1..16) {
                    body.push(rng.random());
                }
            }
            _ => {
                let i = rng.random_range(0..2);
                if let Some(b) = body.get_mut(i) {
                    *b = rng.random();
                }
            }
        }
    }
    wire_of(&body)
}

/// Mutate the encoded bytes themselves (no CRC repair).
fn mutate_wire(wire: &[u8], rng: &mut Pcg64) -> Vec<u8> {
    let mut w = wire.to_vec();
    for _ in 0..rng.random_range(1..=3) {
        let len = w.len();
        if len == 0 {
            break;
        }
        let i = rng.random_range(0..len);
        match rng.random_range(0..3) {
            0 => {
                if let Some(b) = w.get_mut(i) {
                    *b ^= 1 << rng.random_range(0..8);
                }
            }
            1 => {
                if let Some(b) = w.get_mut(i) {
                    *b = rng.random();
                }
            }
            _ => w.truncate(i),
        }
    }
    w
}

fn random_bytes(rng: &mut Pcg64) -> Vec<u8> {
    let n = rng.random_range(0..2 * MAX_ENCODED);
    let with_zeros = rng.random_bool(0.5);
    (0..n)
        .map(|_| {
            let b: u8 = rng.random();
            if with_zeros || b != 0 {
                b
            } else {
                1
            }
        })
        .collect()
}

#[derive(Debug, Default)]
struct Tally {
    frames: usize,
    configs_sent: usize,
    configs_accepted: usize,
    configs_refused: usize,
    active_commands_with_thrust: usize,
    commands: usize,
    estimates: usize,
}

fn hammer<T: RealField + Copy>(float: FswFloat, seed: u64, rng: &mut Pcg64) -> Tally {
    let corpus = corpus(float);
    let mut link: Box<Link<T>> = Box::new(Link::new());
    let mut out = vec![0u8; MAX_REPLY_BYTES];
    let mut tally = Tally::default();
    // The limits of the configuration in force.
    let mut in_force: Vec<f64> = Vec::new();
    let dt_ns = corpus
        .sensors
        .get(1)
        .zip(corpus.sensors.first())
        .map_or(100_000_000, |(b, a)| b.t_ns - a.t_ns);
    let mut t_ns = corpus.sensors.first().map_or(0, |f| f.t_ns);
    for i in 0..FRAMES_PER_FLOAT {
        let r: f64 = rng.random();
        let mut config = None;
        let bytes = if r < 0.02 {
            // A configuration, as sent or mutated: primary or secondary.
            let c = &corpus.configs[rng.random_range(0..corpus.configs.len())];
            let wire = encoded(&Frame::Config(c.clone()));
            let wire = if rng.random_bool(0.6) {
                mutate_payload(&wire, rng)
            } else {
                wire
            };
            config = Some(decode(&wire));
            tally.configs_sent += 1;
            wire
        } else if r < 0.03 {
            random_bytes(rng)
        } else {
            // The recorded sensor stream, its time moved on so that the
            // flight software sees time increase.
            let mut s = corpus.sensors[i % corpus.sensors.len()];
            t_ns += dt_ns;
            s.t_ns = t_ns;
            s.seq = i as u32;
            let wire = encoded(&Frame::Sensor(s));
            match rng.random_range(0..100) {
                0..=14 => mutate_payload(&wire, rng),
                15..=19 => mutate_wire(&wire, rng),
                _ => wire,
            }
        };
        let before = link.counters();
        let n = link.push(&bytes, &mut out);
        let after = link.counters();
        if let Some(decoded) = config {
            if let (Ok(Frame::Config(c)), true) = (decoded, after.frames_in > before.frames_in) {
                in_force = c.thrusters.iter().map(|t| t.max_n).collect();
                tally.configs_accepted += 1;
            } else if after.refused > before.refused {
                tally.configs_refused += 1;
            }
        }
        let what = format!("{float} frame {i} (seed {seed:#x})");
        let replies = out.get(..n).unwrap_or(&[]);
        let checked = check_replies(replies, &in_force);
        assert!(
            checked.is_ok(),
            "{what}: {}",
            checked.as_ref().err().cloned().unwrap_or_default()
        );
        if let Ok(n) = checked {
            tally.commands += n.commands;
            tally.active_commands_with_thrust += n.active_with_thrust;
            tally.estimates += n.estimates;
        }
        tally.frames += 1;
    }
    tally
}

#[test]
fn mutated_and_random_frames_never_break_the_flight_software() {
    // Another seed explores further: COMCAL_MUTATION_SEED=N.
    let seed = std::env::var("COMCAL_MUTATION_SEED")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(SEED);
    println!("frame mutation: master seed {seed:#x}");
    let mut rng = sim_host::rng::stream(seed, "frame_mutation");
    for float in [FswFloat::F32, FswFloat::F64] {
        let t = match float {
            FswFloat::F32 => hammer::<f32>(float, seed, &mut rng),
            FswFloat::F64 => hammer::<f64>(float, seed, &mut rng),
        };
        println!("{float}: {t:?}");
        assert_eq!(t.frames, FRAMES_PER_FLOAT);
        // The test reached the flight software, not only the decoder.
        assert!(t.configs_accepted >= 100, "{float}: {t:?}");
        assert!(t.configs_refused >= 20, "{float}: {t:?}");
        assert!(
            t.active_commands_with_thrust >= FRAMES_PER_FLOAT / 2,
            "{float}: {t:?}"
        );
        assert!(t.estimates >= 100, "{float}: {t:?}");
    }
}
