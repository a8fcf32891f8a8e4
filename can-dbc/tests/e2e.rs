//! E2E protection: CRC, counter, timeout and validity, with exact expectations.

use chassis_can::e2e::{
    CRC8, CounterStatus, E2eConfig, E2eConfigError, E2eReceiver, E2eSender, Verdict, compute_crc,
};
use chassis_can::messages::{BODY_IMU, BodyImu, RIDE_HEIGHT};
use chassis_can::{Message as _, Payload};

/// Bit-by-bit CRC-8, polynomial 0x1D, init 0xFF, final XOR 0xFF: an oracle independent of the
/// `crc` crate.
fn crc8_reference(bytes: &[u8]) -> u8 {
    let mut crc: u8 = 0xFF;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
        }
    }
    crc ^ 0xFF
}

#[test]
fn crc_matches_the_published_check_value() {
    assert_eq!(CRC8.checksum(b"123456789"), 0x4B);
    assert_eq!(crc8_reference(b"123456789"), 0x4B);
}

#[test]
fn crc_covers_the_data_id_and_every_byte_but_the_crc() {
    let e2e = BODY_IMU.e2e.unwrap();
    let payload = [0xAA, 1, 2, 3, 4, 5, 6, 7];
    let id = e2e.data_id.to_le_bytes();
    let expected = crc8_reference(&[id[0], id[1], 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(compute_crc(&e2e, &payload), expected);
    // The CRC byte itself does not enter the CRC.
    assert_eq!(compute_crc(&e2e, &[0x55, 1, 2, 3, 4, 5, 6, 7]), expected);
}

fn imu() -> BodyImu {
    BodyImu {
        heave_accel: 0.5,
        pitch_rate: -0.01,
        roll_rate: 0.002,
        long_accel: -3.0,
    }
}

const MS: u64 = 1_000_000;

fn frames(n: usize) -> Vec<Payload> {
    let mut tx = E2eSender::new();
    (0..n).map(|_| tx.encode(&imu()).unwrap()).collect()
}

#[test]
fn sender_counts_up_and_wraps() {
    let e2e = BODY_IMU.e2e.unwrap();
    let f = frames(18);
    let counters: Vec<u64> = f.iter().map(|p| e2e.counter.raw_bits(&p.data)).collect();
    assert_eq!(
        counters,
        [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 0, 1]
    );
    for p in &f {
        let (ok, ..) = chassis_can::e2e::inspect(&e2e, p.as_slice());
        assert!(ok);
    }
}

#[test]
fn receiver_verdicts_are_exact() {
    let cfg = E2eConfig::for_message(&BODY_IMU, 5); // timeout 10 ms, max age 4 ms
    let f = frames(16);
    let mut rx = E2eReceiver::new();
    let mut t = 0;
    let check = |rx: &mut E2eReceiver, p: &[u8], t: u64| rx.check(&BODY_IMU, &cfg, p, t, t);

    assert_eq!(
        check(&mut rx, f[0].as_slice(), t),
        Verdict::Ok(CounterStatus::Initial)
    );
    assert!(!rx.is_valid(), "one good frame is not enough");
    t += 2 * MS;
    assert_eq!(
        check(&mut rx, f[1].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 0 })
    );
    t += 2 * MS;
    assert_eq!(
        check(&mut rx, f[2].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 0 })
    );
    assert!(rx.is_valid(), "valid after three good frames");

    // Repeated frame.
    t += 2 * MS;
    assert_eq!(
        check(&mut rx, f[2].as_slice(), t),
        Verdict::Counter(CounterStatus::Repeated)
    );
    // One frame lost (counter 4 after 2) is tolerated with max_delta_counter 2.
    assert_eq!(
        check(&mut rx, f[4].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 1 })
    );
    // A jump of 4 (4 -> 8) is rejected, and the reference stays on 4: 9 is a jump too, and
    // the next genuine frame (5) is accepted.
    assert_eq!(
        check(&mut rx, f[8].as_slice(), t),
        Verdict::Counter(CounterStatus::Jump { delta: 4 })
    );
    assert_eq!(
        check(&mut rx, f[9].as_slice(), t),
        Verdict::Counter(CounterStatus::Jump { delta: 5 })
    );
    // A replay of an older frame (3, behind 4) is a jump of 15.
    assert_eq!(
        check(&mut rx, f[3].as_slice(), t),
        Verdict::Counter(CounterStatus::Jump { delta: 15 })
    );
    assert_eq!(
        check(&mut rx, f[5].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 0 })
    );
    assert_eq!(
        check(&mut rx, f[9].as_slice(), t),
        Verdict::Counter(CounterStatus::Jump { delta: 4 })
    );
    assert_eq!(
        check(&mut rx, f[6].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 0 })
    );

    // Corrupt one data bit: CRC error with the exact CRCs.
    let mut bad = f[10];
    bad.data[3] ^= 0x10;
    let e2e = BODY_IMU.e2e.unwrap();
    let received = bad.data[0];
    let computed = compute_crc(&e2e, bad.as_slice());
    assert_ne!(received, computed);
    assert_eq!(
        check(&mut rx, bad.as_slice(), t),
        Verdict::CrcError { received, computed }
    );
    // The corrupted frame did not advance the counter: the genuine frame 7 is fine.
    assert_eq!(
        check(&mut rx, f[7].as_slice(), t),
        Verdict::Ok(CounterStatus::Ok { lost: 0 })
    );

    // Wrong length.
    assert_eq!(
        check(&mut rx, &f[11].as_slice()[..7], t),
        Verdict::WrongLength
    );
    // Stale: received 5 ms before it is processed (max age 4 ms).
    assert_eq!(
        rx.check(&BODY_IMU, &cfg, f[11].as_slice(), t, t + 5 * MS),
        Verdict::Stale
    );

    assert_eq!(rx.stats.ok, 7); // frames 0, 1, 2, 4, 5, 6, 7
    assert_eq!(rx.stats.lost, 1);
    assert_eq!(rx.stats.repeated, 1);
    assert_eq!(rx.stats.jumps, 4);
    assert_eq!(rx.stats.crc_errors, 1);
    assert_eq!(rx.stats.wrong_length, 1);
    assert_eq!(rx.stats.stale, 1);
}

#[test]
fn timeout_is_detected_one_tick_after_the_limit_and_resets_the_counter() {
    let cfg = E2eConfig::for_message(&BODY_IMU, 5); // 10 ms
    let f = frames(8);
    let mut rx = E2eReceiver::new();
    for (k, p) in f[..3].iter().enumerate() {
        let t = k as u64 * 2 * MS;
        assert!(rx.check(&BODY_IMU, &cfg, p.as_slice(), t, t).accepted());
    }
    assert!(rx.is_valid());
    let last = 4 * MS;
    assert!(
        rx.poll(&cfg, last + 10 * MS),
        "exactly at the limit is not yet a timeout"
    );
    assert!(!rx.poll(&cfg, last + 10 * MS + 1));
    assert!(rx.is_timed_out());
    assert_eq!(rx.stats.timeouts, 1);
    // Polling again does not count a second event.
    assert!(!rx.poll(&cfg, last + 50 * MS));
    assert_eq!(rx.stats.timeouts, 1);
    // After a timeout any counter is accepted as a new start.
    let t = last + 60 * MS;
    assert_eq!(
        rx.check(&BODY_IMU, &cfg, f[7].as_slice(), t, t),
        Verdict::Ok(CounterStatus::Initial)
    );
    assert!(!rx.is_valid(), "needs three good frames again");
}

#[test]
fn validity_follows_accepted_frames_and_the_timeout_only() {
    let cfg = E2eConfig::for_message(&BODY_IMU, 5); // timeout 10 ms
    let f = frames(16);
    let mut rx = E2eReceiver::new();
    let mut bad = f[3];
    bad.data[5] ^= 1;
    let ms = |k: u64| k * 2 * MS;
    // (frame, time, valid after it): rejected frames neither invalidate nor reset the count.
    let seq: [(&[u8], u64, bool); 9] = [
        (f[0].as_slice(), ms(0), false),
        (bad.as_slice(), ms(0), false),
        (f[1].as_slice(), ms(1), false),
        (bad.as_slice(), ms(1), false),
        (f[2].as_slice(), ms(2), true), // third accepted frame
        (bad.as_slice(), ms(2), true),
        (bad.as_slice(), ms(2), true),
        (f[2].as_slice(), ms(2), true), // repeated: rejected, still valid
        (f[3].as_slice(), ms(3), true),
    ];
    for (k, (p, t, valid)) in seq.iter().enumerate() {
        rx.check(&BODY_IMU, &cfg, p, *t, *t);
        assert_eq!(rx.is_valid(), *valid, "after frame {k}");
    }
    // Only corrupted frames from now on: the input is invalid once it times out, 10 ms after
    // the last accepted frame, not before.
    let last = ms(3);
    for k in 1..=5 {
        let t = last + ms(k);
        rx.check(&BODY_IMU, &cfg, bad.as_slice(), t, t);
        assert!(
            rx.is_valid(),
            "{k} cycles of corrupted frames, within the timeout"
        );
    }
    let t = last + 10 * MS + 1;
    rx.check(&BODY_IMU, &cfg, bad.as_slice(), t, t);
    assert!(!rx.is_valid() && rx.is_timed_out());
    // After the timeout: three accepted frames again (any counter to start).
    for (k, p) in f[9..12].iter().enumerate() {
        let t = t + ms(k as u64);
        assert!(rx.check(&BODY_IMU, &cfg, p.as_slice(), t, t).accepted());
        assert_eq!(rx.is_valid(), k == 2, "after frame {k} past the timeout");
    }
}

#[test]
fn a_frame_on_the_wrong_id_fails_its_crc() {
    // BODY_IMU and RIDE_HEIGHT have the same DLC; the data ID tells them apart.
    let p = frames(1)[0];
    let cfg = E2eConfig::for_message(&RIDE_HEIGHT, 5);
    let mut rx = E2eReceiver::new();
    assert!(matches!(
        rx.check(&RIDE_HEIGHT, &cfg, p.as_slice(), 0, 0),
        Verdict::CrcError { .. }
    ));
}

#[test]
fn config_validation_names_the_parameter() {
    let good = E2eConfig::for_message(&BODY_IMU, 5);
    assert_eq!(good.validate(&BODY_IMU), Ok(()));
    let e = |f: fn(&mut E2eConfig)| {
        let mut c = good;
        f(&mut c);
        c.validate(&BODY_IMU).unwrap_err()
    };
    assert_eq!(
        e(|c| c.max_delta_counter = 0),
        E2eConfigError::MaxDeltaCounter
    );
    assert_eq!(
        e(|c| c.max_delta_counter = 8),
        E2eConfigError::MaxDeltaCounter
    );
    assert_eq!(e(|c| c.timeout_ns = MS), E2eConfigError::Timeout);
    assert_eq!(e(|c| c.max_age_ns = 0), E2eConfigError::MaxAge);
    assert_eq!(e(|c| c.good_to_valid = 0), E2eConfigError::GoodToValid);
}

#[test]
fn decoded_values_of_a_protected_frame_match_what_was_sent() {
    let p = frames(1)[0];
    let m = BodyImu::decode(p.as_slice()).unwrap();
    assert_eq!(m, imu());
}
