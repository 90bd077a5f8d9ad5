//! Wire-format tests: golden vectors, worst-case sizes, round trips, every
//! decode error, and random bytes.

use proptest::prelude::*;
use protocol::codec::{
    COMMAND_MAX_ENCODED, CONFIG_MAX_ENCODED, ESTIMATE_MAX_ENCODED, FAULT_MAX_ENCODED,
    SENSOR_MAX_ENCODED,
};
use protocol::*;

fn sensor() -> SensorFrame {
    SensorFrame {
        seq: 42,
        t_ns: 4_200_000_000,
        gyro_rad_s: [1.5e-9, -2.0e-8, 2.0e-5],
        ang_accel_rad_s2: [1.9e-7, -3.4e-8, 6.1e-8],
        accel_m_s2: [3.0e-8, -4.0e-11, 1.0e-10],
        tilt_rad: [5.0e-9, -2.5e-9],
        tilt2_rad: [-1.5e-9, 3.25e-9],
        star_q_bn: [0.0, 0.0, 0.5, 0.866_025_403_784_438_6],
        valid: valid::ALL,
        flown: [Flown::Next, Flown::Command, Flown::Nothing, Flown::Command],
    }
}

fn command() -> CommandFrame {
    let mut thrust_n = heapless::Vec::new();
    for k in 0..12 {
        let _ = thrust_n.push(1.0e-6 * f64::from(k));
    }
    let next_thrust_n = thrust_n.iter().rev().copied().collect();
    let brake_thrust_n = thrust_n.iter().map(|f| (0.5 * f) as f32).collect();
    let hold_thrust_n = thrust_n.iter().map(|f| (0.25 * f) as f32).collect();
    CommandFrame {
        seq: 42,
        t_ns: 4_200_000_000,
        mode: Mode::Calibrate,
        thrust_n,
        next_thrust_n,
        brake_thrust_n,
        hold_thrust_n,
        excitation_scale: 0.75,
        flags: command_flags::EXCITATION_SCALED,
    }
}

fn estimate() -> EstimateFrame {
    let m = |s: f64| ModelEstimate {
        d_m: [2.0e-4 * s, 1.9e-4 * s, 2.1e-4 * s],
        sigma_m: [2.5e-5, 2.0e-5, 2.5e-5],
    };
    EstimateFrame {
        seq: 36_000,
        t_ns: 3_600_000_000_000,
        accel: m(1.0),
        dynamics: m(0.5),
        fused: m(0.99),
        test_ratio_accel: 0.3,
        test_ratio_dyn: 0.1,
        updates_accel: 35_990,
        outliers_accel: 10,
        outliers_dyn: 0,
        pointing_margin_rad: 1.5e-9,
        excitation_scale: 1.0,
        health: health::ACCEL_ACTIVE | health::DYN_UNINFORMATIVE,
    }
}

fn config() -> ConfigFrame {
    let mut thrusters = heapless::Vec::new();
    for k in 0..12 {
        let s = if k % 2 == 0 { 1.0 } else { -1.0 };
        let _ = thrusters.push(ThrusterSpec {
            r_m: [s, -s, 0.5 * s],
            dir: [-s, 0.0, 0.0],
            max_n: 1.0e-4,
        });
    }
    let axis = |w, a, p| AxisExcitation {
        waveform: w,
        amplitude: a,
        period_s: p,
        phase_rad: 0.0,
        start_s: 10.0,
        ramp_s: 5.0,
    };
    ConfigFrame {
        role: Role::Primary,
        dt_ns: 100_000_000,
        inertia_kg_m2: protocol::PAPER_INERTIA_KG_M2,
        mass_kg: 600.0,
        thrusters,
        plane_normal_inertial: [0.0, -0.5, 0.866_025_403_784_438_6],
        orbit_rate_rad_s: 1.99e-5,
        beam2_azimuth_rad: Some(1.047_197_551_196_597_6),
        disturbance_ff_nm: [0.0, 1.0e-9, 4.1e-7],
        sigma_accel_m_s2: 4.14e-10,
        sigma_ang_accel_rad_s2: 1.0e-6,
        sigma_gyro_rad_s: 1.0e-8,
        sigma_tilt_rad: 5.0e-10,
        sigma_star_rad: 5.0e-6,
        thrust_noise_n: 3.0e-7,
        tuning: OnboardTuning {
            excitation: [
                axis(Waveform::Cosine, 2.0e-4, 16.0),
                axis(Waveform::Cosine, 6.2e-5, 1.7),
                axis(Waveform::Square, 6.2e-5, 1.27),
            ],
            force_excitation: [
                axis(Waveform::Off, 0.0, 1.0),
                axis(Waveform::Sine, 5.0e-5, 20.0),
                axis(Waveform::Off, 0.0, 1.0),
            ],
            excitation_end_s: 3600.0,
            theta_max_rad: 1.0e-8,
            mpc_margin_rad: 1.0e-9,
            fusion: FusionWeights::Fixed {
                s1_m: 1.0e-6,
                s2_m: 1.0e-5,
            },
            prior_sigma_d_m: 1.0e-3,
            ..OnboardTuning::paper()
        },
    }
}

fn fault() -> FaultFrame {
    FaultFrame {
        seq: 18_007,
        t_ns: 1_800_700_000_000,
        onset_t_ns: 1_800_500_000_000,
        detected_t_ns: 1_800_600_000_000,
        kind: FaultKind::ThrusterStuckOn,
        thruster: 3,
        magnitude: 9.87e-5,
    }
}

fn samples() -> [(&'static str, Frame); 5] {
    [
        ("sensor", Frame::Sensor(sensor())),
        ("command", Frame::Command(command())),
        ("estimate", Frame::Estimate(estimate())),
        ("config", Frame::Config(config())),
        ("fault", Frame::Fault(fault())),
    ]
}

fn hex(bytes: &[u8]) -> String {
    let mut s = String::new();
    for (i, b) in bytes.iter().enumerate() {
        s.push_str(&format!("{b:02x}"));
        s.push(if i % 32 == 31 { '\n' } else { ' ' });
    }
    s.trim_end().to_string() + "\n"
}

#[test]
fn block_cobs_edge_cases() {
    use protocol::cobs_fast::{decode_in_place, encode, max_encoded_len};
    let long: Vec<u8> = (0..600).map(|i| (i % 255 + 1) as u8).collect();
    for data in [
        vec![],
        vec![0],
        vec![0, 0],
        vec![1],
        vec![1, 0],
        long[..254].to_vec(),
        long[..255].to_vec(),
        [&long[..253], &[0]].concat(),
        [&long[..254], &[0]].concat(),
        [&long[..254], &[0, 7]].concat(),
        [&[0], &long[..254]].concat(),
        long.clone(),
    ] {
        let mut out = vec![0u8; max_encoded_len(data.len())];
        let n = encode(&data, &mut out).unwrap_or(usize::MAX);
        assert_eq!(out[..n], cobs::encode_vec(&data)[..], "{data:?}");
        let mut copy = vec![0u8; n];
        assert_eq!(
            protocol::cobs_fast::decode(&out[..n], &mut copy),
            Some(data.len())
        );
        assert_eq!(copy[..data.len()], data[..]);
        let mut back = out[..n].to_vec();
        assert_eq!(decode_in_place(&mut back), Some(data.len()));
        assert_eq!(back[..data.len()], data[..]);
    }
    assert_eq!(
        encode(&[1, 2, 3], &mut [0u8; 3]),
        None,
        "too small a buffer"
    );
    assert_eq!(decode_in_place(&mut [5, 1, 2]), None, "code past the end");
    assert_eq!(decode_in_place(&mut [3, 0, 1]), None, "zero inside");
}

/// The word-at-a-time COBS against the `cobs` crate on its edges, every
/// case: each pattern of zeros and non-zeros up to 13 bytes (the padded
/// last word, a zero at each place of a word), and a run of 240 to 262
/// non-zero bytes (where a block fills: the encoder asks once a word
/// whether a run could) at each offset into a word, alone, after a zero,
/// before one and between two.
#[test]
fn word_cobs_matches_the_cobs_crate_on_its_edges() {
    use protocol::cobs_fast::{
        decode, decode_in_place, encode, encode_zero_by_zero, max_encoded_len,
    };
    let check = |data: &[u8]| {
        let mut out = vec![0u8; max_encoded_len(data.len())];
        let n = encode(data, &mut out).unwrap_or(usize::MAX);
        assert_eq!(
            out[..n.min(out.len())],
            cobs::encode_vec(data)[..],
            "{data:?}"
        );
        let mut by_zero = vec![0u8; max_encoded_len(data.len())];
        let m = encode_zero_by_zero(data, &mut by_zero).unwrap_or(usize::MAX);
        assert_eq!(by_zero[..m.min(by_zero.len())], out[..n.min(out.len())]);
        let mut copy = vec![0u8; n];
        assert_eq!(decode(&out[..n], &mut copy), Some(data.len()), "{data:?}");
        assert_eq!(copy[..data.len()], data[..]);
        let mut back = out[..n].to_vec();
        assert_eq!(decode_in_place(&mut back), Some(data.len()));
        assert_eq!(back[..data.len()], data[..]);
    };
    for len in 0..=13usize {
        for pattern in 0..(1u32 << len) {
            let data: Vec<u8> = (0..len)
                .map(|i| {
                    if pattern >> i & 1 == 1 {
                        0
                    } else {
                        (i as u8) * 19 + 1
                    }
                })
                .collect();
            check(&data);
        }
    }
    // Each zero pattern of a whole word after each pattern of up to
    // eight bytes before it (the word's first code closes a run begun
    // anywhere before it), with bytes after it.
    for lead in 0..=8usize {
        for before in 0..(1u32 << lead) {
            for pattern in 0..256u32 {
                let data: Vec<u8> = (0..lead + 8 + 3)
                    .map(|i| {
                        let zero = if i < lead {
                            before >> i & 1 == 1
                        } else {
                            i < lead + 8 && pattern >> (i - lead) & 1 == 1
                        };
                        if zero {
                            0
                        } else {
                            (i as u8).wrapping_mul(23) | 1
                        }
                    })
                    .collect();
                check(&data);
            }
        }
    }
    for run in 240..=262usize {
        let long: Vec<u8> = (0..run).map(|i| (i % 251 + 1) as u8).collect();
        for lead in 0..9usize {
            let head: Vec<u8> = (0..lead).map(|i| i as u8 + 1).collect();
            check(&[&head[..], &long[..]].concat());
            check(&[&head[..], &[0], &long[..]].concat());
            check(&[&head[..], &long[..], &[0]].concat());
            check(&[&head[..], &[0], &long[..], &[0], &[5, 6]].concat());
        }
    }
}

fn enc(frame: &Frame) -> Vec<u8> {
    let mut out = vec![0u8; MAX_ENCODED];
    match encode(frame, &mut out) {
        Ok(n) => out.truncate(n),
        Err(e) => unreachable!("encode failed: {e}"),
    }
    out
}

/// The committed golden vectors pin the wire format: a change to any frame
/// or to the framing must change these files on purpose
/// (`UPDATE_GOLDEN=1 cargo test -p protocol --test wire` rewrites them).
#[test]
fn golden_vectors() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    for (name, frame) in samples() {
        let path = dir.join(format!("{name}.hex"));
        let got = hex(&enc(&frame));
        if update {
            std::fs::create_dir_all(&dir).ok();
            std::fs::write(&path, &got).ok();
        }
        let want = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(
            got,
            want,
            "golden vector {name} differs from {}",
            path.display()
        );
        assert_eq!(decode(&enc(&frame)), Ok(frame), "{name} round trip");
    }
}

#[test]
fn every_frame_starts_with_version_and_kind() {
    for (_, frame) in samples() {
        let e = enc(&frame);
        let mut raw = e[..e.len() - 1].to_vec();
        let n = cobs::decode_in_place(&mut raw).unwrap_or(0);
        assert!(n > 6);
        assert_eq!(raw[0], PROTOCOL_VERSION);
        assert_eq!(raw[1], frame.kind() as u8);
        assert_eq!(*e.last().unwrap_or(&1), 0, "delimiter");
        assert!(!e[..e.len() - 1].contains(&0), "no zero inside");
    }
}

/// Worst-case frames (every varint at its longest, every vector full) must
/// fit the compile-time maxima, and the maxima must not be loose by more
/// than the COBS slack, so the constants track the frames.
#[test]
fn maximum_encoded_sizes_hold() {
    let mut c = command();
    c.seq = u32::MAX;
    c.t_ns = u64::MAX;
    c.flags = u8::MAX;
    c.thrust_n.clear();
    c.next_thrust_n.clear();
    c.brake_thrust_n.clear();
    c.hold_thrust_n.clear();
    for _ in 0..MAX_THRUSTERS {
        let _ = c.thrust_n.push(f64::MAX);
        let _ = c.next_thrust_n.push(f64::MAX);
        let _ = c.brake_thrust_n.push(f32::MAX);
        let _ = c.hold_thrust_n.push(f32::MAX);
    }
    let mut s = sensor();
    s.seq = u32::MAX;
    s.t_ns = u64::MAX;
    let mut e = estimate();
    e.seq = u32::MAX;
    e.t_ns = u64::MAX;
    e.updates_accel = u32::MAX;
    e.outliers_accel = u32::MAX;
    e.outliers_dyn = u32::MAX;
    e.health = u16::MAX;
    let f = FaultFrame {
        seq: u32::MAX,
        t_ns: u64::MAX,
        onset_t_ns: u64::MAX,
        detected_t_ns: u64::MAX,
        thruster: u8::MAX,
        ..fault()
    };
    let mut g = config();
    g.dt_ns = u64::MAX;
    let t = &mut g.tuning;
    t.mpc_horizon_steps = u16::MAX;
    t.mpc_tail_steps = u16::MAX;
    t.outlier_window = u16::MAX;
    t.outlier_min_samples = u16::MAX;
    t.estimate_every_steps = u16::MAX;
    let w = protocol::ExcitationWindow {
        channel: protocol::ExcitationChannel::ForceZ,
        waveform: Waveform::Square,
        amplitude: 1.0,
        period_s: 1.0,
        phase_rad: 1.0,
        start_s: 1.0,
        stop_s: 2.0,
        ramp_periods: u16::MAX,
        noise_weights: [1.0; 3],
    };
    while t.windows.push(w).is_ok() {}
    while g.thrusters.push(g.thrusters[0]).is_ok() {}
    let cases = [
        (Frame::Sensor(s), SENSOR_MAX_ENCODED, SENSOR_MAX_PAYLOAD),
        (Frame::Command(c), COMMAND_MAX_ENCODED, COMMAND_MAX_PAYLOAD),
        (
            Frame::Estimate(e),
            ESTIMATE_MAX_ENCODED,
            ESTIMATE_MAX_PAYLOAD,
        ),
        (Frame::Config(g), CONFIG_MAX_ENCODED, CONFIG_MAX_PAYLOAD),
        (Frame::Fault(f), FAULT_MAX_ENCODED, FAULT_MAX_PAYLOAD),
    ];
    for (frame, max_enc, max_payload) in cases {
        let n = enc(&frame).len();
        assert!(n <= max_enc, "{:?}: {n} > {max_enc}", frame.kind());
        assert!(max_enc <= MAX_ENCODED);
        // Worst-case raw length is header + payload + CRC; COBS adds at most
        // one byte per 254 plus one, and the delimiter one more.
        assert!(
            n + max_enc / 254 + 2 >= max_payload + 6,
            "{:?}: max {max_payload} is loose (encoded {n})",
            frame.kind()
        );
    }
}

fn raw_frame(version: u8, kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut raw = vec![version, kind];
    raw.extend_from_slice(payload);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI).checksum(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; cobs::max_encoding_length(raw.len())];
    let n = cobs::encode(&raw, &mut out);
    out.truncate(n);
    out.push(0);
    out
}

#[test]
fn every_decode_error_is_produced() {
    assert_eq!(decode(&[]), Err(DecodeError::Empty));
    assert_eq!(decode(&[0]), Err(DecodeError::Empty));
    assert_eq!(
        decode(&vec![1u8; MAX_ENCODED + 1]),
        Err(DecodeError::Oversize)
    );
    assert_eq!(decode(&[3, 1, 0, 1, 0]), Err(DecodeError::BadCobs));
    // A code byte pointing past the end.
    assert_eq!(decode(&[9, 1, 2]), Err(DecodeError::BadCobs));

    let good = enc(&Frame::Sensor(sensor()));
    let mut flipped = good.clone();
    flipped[10] ^= if flipped[10] == 1 { 3 } else { 1 };
    assert_eq!(decode(&flipped), Err(DecodeError::BadCrc));

    let payload = postcard::to_allocvec(&sensor()).unwrap_or_default();
    assert_eq!(
        decode(&raw_frame(PROTOCOL_VERSION + 1, 1, &payload)),
        Err(DecodeError::UnknownVersion(PROTOCOL_VERSION + 1))
    );
    assert_eq!(
        decode(&raw_frame(PROTOCOL_VERSION, 99, &payload)),
        Err(DecodeError::UnknownKind(99))
    );
    assert_eq!(
        decode(&raw_frame(
            PROTOCOL_VERSION,
            1,
            &payload[..payload.len() - 3]
        )),
        Err(DecodeError::Truncated)
    );
    assert_eq!(
        decode(&raw_frame(PROTOCOL_VERSION, 1, &[])),
        Err(DecodeError::Truncated)
    );
    assert_eq!(decode(&[2, 1, 0]), Err(DecodeError::Truncated));
    let mut long = payload.clone();
    long.extend_from_slice(&[7, 7]);
    assert_eq!(
        decode(&raw_frame(PROTOCOL_VERSION, 1, &long)),
        Err(DecodeError::TrailingBytes(2))
    );
    // Mode tag 200 names no variant.
    let mut bad = postcard::to_allocvec(&command()).unwrap_or_default();
    let mode_at = 1 + 5; // seq varint (1 byte for 42), t_ns varint (5 bytes)
    bad[mode_at] = 120;
    assert_eq!(
        decode(&raw_frame(PROTOCOL_VERSION, 2, &bad)),
        Err(DecodeError::BadPayload)
    );
}

#[test]
fn encode_reports_small_buffer() {
    let mut out = [0u8; 16];
    assert_eq!(
        encode(&Frame::Config(config()), &mut out),
        Err(EncodeError::BufferTooSmall)
    );
}

#[test]
fn stream_decoder_resynchronises_after_garbage() {
    let mut bytes = vec![0, 0, 5, 6, 7, 0];
    for (_, f) in samples() {
        bytes.extend(enc(&f));
    }
    bytes.extend(vec![1u8; MAX_ENCODED + 10]);
    bytes.push(0);
    bytes.extend(enc(&Frame::Sensor(sensor())));
    let mut dec = StreamDecoder::new();
    // Byte by byte, as a UART delivers them.
    let out: Vec<_> = bytes.iter().filter_map(|b| dec.push_byte(*b)).collect();
    let n = samples().len();
    assert_eq!(out.len(), n + 3);
    assert!(out[0].is_err());
    for (i, (_, f)) in samples().into_iter().enumerate() {
        assert_eq!(out[i + 1], Ok(f));
    }
    assert_eq!(out[n + 1], Err(DecodeError::Oversize));
    assert_eq!(out[n + 2], Ok(Frame::Sensor(sensor())));
    assert_eq!(dec.pending(), 0);
    // push_each hands over the same frames and errors, in odd-sized
    // pieces and all at once (whole frames then decoded straight from the
    // input, no partial frame buffered).
    for size in [7, 1, 300, bytes.len()] {
        let mut each = Vec::new();
        for chunk in bytes.chunks(size) {
            dec.push_each(chunk, |f| each.push(f.clone()));
        }
        assert_eq!(each, out, "pieces of {size} bytes");
        assert_eq!(dec.pending(), 0);
    }
}

#[test]
fn a_body_encodes_as_its_frame() {
    for (name, f) in samples() {
        let mut a = [0u8; MAX_ENCODED];
        let mut b = [0u8; MAX_ENCODED];
        let n = encode(&f, &mut a);
        let m = match &f {
            Frame::Sensor(x) => encode_body(x, &mut b),
            Frame::Command(x) => encode_body(x, &mut b),
            Frame::Estimate(x) => encode_body(x, &mut b),
            Frame::Config(x) => encode_body(x, &mut b),
            Frame::Fault(x) => encode_body(x, &mut b),
        };
        assert_eq!(n, m, "{name}");
        let n = n.unwrap_or(0);
        assert!(n > 0, "{name}");
        assert_eq!(a[..n], b[..n], "{name}");
    }
}

fn arb_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>().prop_filter("NaN breaks equality", |x| !x.is_nan()),
        -1e-3..1e-3f64
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn sensor_round_trip(seq in any::<u32>(), t in any::<u64>(), v in prop::array::uniform17(arb_f64()), valid in any::<u8>()) {
        let f = SensorFrame {
            seq, t_ns: t,
            gyro_rad_s: [v[0], v[1], v[2]],
            ang_accel_rad_s2: [v[3], v[4], v[5]],
            accel_m_s2: [v[6], v[7], v[8]],
            tilt_rad: [v[9], v[10]],
            tilt2_rad: [v[15], v[16]],
            star_q_bn: [v[11], v[12], v[13], v[14]],
            valid,
            flown: [0u8, 1, 2, 3].map(|k| [Flown::Command, Flown::Next, Flown::Nothing, Flown::Brake, Flown::Hold][usize::from((valid >> k) % 5)]),
        };
        prop_assert_eq!(decode(&enc(&Frame::Sensor(f))), Ok(Frame::Sensor(f)));
    }

    #[test]
    fn command_round_trip(seq in any::<u32>(), t in any::<u64>(), thrust in prop::collection::vec(arb_f64(), 0..=MAX_THRUSTERS), scale in arb_f64(), flags in any::<u8>(), mode in 0..4u8) {
        let mode = [Mode::Idle, Mode::Hold, Mode::Calibrate, Mode::ExcitationStopped][usize::from(mode)];
        let f = CommandFrame {
            seq, t_ns: t, mode,
            thrust_n: heapless::Vec::from_slice(&thrust).unwrap_or_default(),
            next_thrust_n: thrust.iter().rev().copied().collect(),
            brake_thrust_n: thrust.iter().map(|f| *f as f32).collect(),
            hold_thrust_n: thrust.iter().rev().map(|f| *f as f32).collect(),
            excitation_scale: scale, flags,
        };
        prop_assert_eq!(decode(&enc(&Frame::Command(f.clone()))), Ok(Frame::Command(f)));
    }

    #[test]
    fn estimate_round_trip(seq in any::<u32>(), v in prop::array::uniform20(arb_f64()), n in any::<(u32, u32, u32)>(), health in any::<u16>()) {
        let m = |o: usize| ModelEstimate { d_m: [v[o], v[o + 1], v[o + 2]], sigma_m: [v[o + 3], v[o + 4], v[o + 5]] };
        let f = EstimateFrame {
            seq, t_ns: u64::from(seq) * 3,
            accel: m(0), dynamics: m(6), fused: m(12),
            test_ratio_accel: v[18], test_ratio_dyn: v[19],
            updates_accel: n.0, outliers_accel: n.1, outliers_dyn: n.2,
            pointing_margin_rad: v[0], excitation_scale: v[1], health,
        };
        prop_assert_eq!(decode(&enc(&Frame::Estimate(f))), Ok(Frame::Estimate(f)));
    }

    #[test]
    fn fault_round_trip(seq in any::<u32>(), t in any::<u64>(), onset in any::<u64>(), kind in 0..4u8, thruster in any::<u8>(), magnitude in arb_f64()) {
        let kind = [FaultKind::ThrusterStuckOn, FaultKind::ThrusterStuckOff, FaultKind::ThrustNoise, FaultKind::Unisolated][usize::from(kind)];
        let f = FaultFrame { seq, t_ns: t, onset_t_ns: onset, detected_t_ns: onset / 2 + t / 2, kind, thruster, magnitude };
        prop_assert_eq!(decode(&enc(&Frame::Fault(f))), Ok(Frame::Fault(f)));
    }

    #[test]
    fn config_round_trip(mass in arb_f64(), n in 0..=MAX_THRUSTERS, h in any::<u16>()) {
        let mut c = config();
        c.mass_kg = mass;
        c.thrusters.truncate(n.min(c.thrusters.len()));
        c.tuning.mpc_horizon_steps = h;
        prop_assert_eq!(decode(&enc(&Frame::Config(c.clone()))), Ok(Frame::Config(c)));
    }

    /// Random bytes never panic the decoder; they decode to a frame only if
    /// they happen to carry a valid CRC, which random data almost never does.
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..(2 * MAX_ENCODED))) {
        let _ = decode(&bytes);
        let mut dec = StreamDecoder::new();
        for b in &bytes {
            let _ = dec.push_byte(*b);
        }
    }

    /// The block-wise COBS gives exactly the `cobs` crate's encoding, and
    /// each decodes the other's (runs of zeros and of 254+ non-zero bytes
    /// are the edge cases, so both are generated often).
    #[test]
    fn block_cobs_matches_the_cobs_crate(data in prop::collection::vec(prop_oneof![Just(0u8), 1..=255u8, 1..=255u8, 1..=255u8], 0..1200)) {
        let mut ours = vec![0u8; protocol::cobs_fast::max_encoded_len(data.len())];
        let n = protocol::cobs_fast::encode(&data, &mut ours);
        prop_assert!(n.is_some());
        let n = n.unwrap_or(0);
        ours.truncate(n);
        let theirs = cobs::encode_vec(&data);
        prop_assert_eq!(&ours, &theirs);
        prop_assert!(!ours.contains(&0));
        let mut back = ours.clone();
        let m = protocol::cobs_fast::decode_in_place(&mut back);
        prop_assert_eq!(m, Some(data.len()));
        prop_assert_eq!(&back[..data.len()], &data[..]);
        let mut copy = vec![0u8; ours.len()];
        prop_assert_eq!(protocol::cobs_fast::decode(&ours, &mut copy), Some(data.len()));
        prop_assert_eq!(&copy[..data.len()], &data[..]);
    }

    /// Long runs (a zero about every 300 bytes, so blocks of 254 and runs
    /// across them) encode as the `cobs` crate's and decode back, and the
    /// word-wide zero search finds what the byte-wise one finds, at any
    /// offset into the data.
    #[test]
    fn block_cobs_long_runs_and_the_zero_search(
        data in prop::collection::vec(prop_oneof![1 => Just(0u8), 300 => 1..=255u8], 0..1500),
        skip in 0..16usize,
    ) {
        let mut ours = vec![0u8; protocol::cobs_fast::max_encoded_len(data.len())];
        let n = protocol::cobs_fast::encode(&data, &mut ours).unwrap_or(usize::MAX);
        prop_assert_eq!(&ours[..n.min(ours.len())], &cobs::encode_vec(&data)[..]);
        let mut copy = vec![0u8; n];
        prop_assert_eq!(protocol::cobs_fast::decode(&ours[..n], &mut copy), Some(data.len()));
        prop_assert_eq!(&copy[..data.len()], &data[..]);
        let tail = &data[skip.min(data.len())..];
        prop_assert_eq!(protocol::cobs_fast::first_zero(tail), tail.iter().position(|&b| b == 0));
    }

    /// Garbage never panics the decoder and never decodes past its input.
    #[test]
    fn block_cobs_decode_rejects_or_shrinks(mut data in prop::collection::vec(any::<u8>(), 0..600)) {
        let len = data.len();
        let mut copy = vec![0u8; len];
        let copied = protocol::cobs_fast::decode(&data, &mut copy);
        let in_place = protocol::cobs_fast::decode_in_place(&mut data);
        // Decoding into another buffer is decoding a copy in place.
        prop_assert_eq!(copied, in_place);
        if let Some(m) = in_place {
            prop_assert!(m <= len);
            prop_assert_eq!(&copy[..m], &data[..m]);
        }
    }

    /// Any single-bit flip of a valid frame is caught (COBS or CRC or a
    /// structural error), never decoded as a different frame.
    #[test]
    fn bit_flips_are_detected(which in 0..4usize, byte in any::<prop::sample::Index>(), bit in 0..8u8) {
        let (_, frame) = samples()[which].clone();
        let mut e = enc(&frame);
        let i = byte.index(e.len() - 1);
        e[i] ^= 1 << bit;
        let got = decode(&e);
        prop_assert!(got.is_err() || got == Ok(frame));
    }
}

#[test]
fn a_sensor_frame_out_of_range_is_not_in_range_though_finite() {
    use protocol::validate::{sensor_frame_in_range, MAX_SENSOR_TILT_RAD};
    let ok = sensor();
    assert!(sensor_frame_in_range(&ok));
    let mut huge_tilt = ok;
    huge_tilt.tilt_rad[1] = 1e300;
    assert!(!sensor_frame_in_range(&huge_tilt));
    let mut edge = ok;
    edge.tilt_rad[0] = MAX_SENSOR_TILT_RAD;
    assert!(sensor_frame_in_range(&edge));
    edge.tilt_rad[0] = -MAX_SENSOR_TILT_RAD * 1.000_001;
    assert!(!sensor_frame_in_range(&edge));
    let mut nan_gyro = ok;
    nan_gyro.gyro_rad_s[2] = f64::NAN;
    assert!(!sensor_frame_in_range(&nan_gyro));
    let mut big_accel = ok;
    big_accel.accel_m_s2[0] = -2.0;
    assert!(!sensor_frame_in_range(&big_accel));
    let mut zero_q = ok;
    zero_q.star_q_bn = [0.0; 4];
    assert!(!sensor_frame_in_range(&zero_q));
    let mut big_tilt2 = ok;
    big_tilt2.tilt2_rad[1] = 0.2;
    assert!(!sensor_frame_in_range(&big_tilt2));
}

#[test]
fn a_second_telescope_nearly_along_the_first_is_refused() {
    let mut c = config();
    for (a, ok) in [
        (None, true),
        (Some(-1.047_197_551_196_597_6), true),
        (Some(0.11), true),
        (Some(3.0), true),
        (Some(0.09), false),
        (Some(-3.1), false),
        (Some(4.0), false),
        (Some(f64::NAN), false),
    ] {
        c.beam2_azimuth_rad = a;
        let r = c.validate();
        assert_eq!(r.is_ok(), ok, "{a:?}");
        if !ok {
            assert!(r.is_err_and(|e| e.field == "beam2_azimuth_rad"));
        }
    }
}

#[test]
fn a_config_with_a_disturbance_or_orbit_rate_the_f32_software_cannot_hold_is_refused() {
    let mut c = config();
    assert!(c.validate().is_ok());
    c.disturbance_ff_nm[1] = 3.4e258;
    assert!(c.validate().is_err_and(|e| e.field == "disturbance_ff_nm"));
    let mut c = config();
    c.orbit_rate_rad_s = -0.02;
    assert!(c.validate().is_err_and(|e| e.field == "orbit_rate_rad_s"));
}
