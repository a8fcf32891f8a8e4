//! The E2E profile as the DBC's top comment states it, rule by rule, against the code.
//!
//! Every figure is read from the comment text (and the data IDs from the `BA_ "E2EDataId"`
//! lines of the DBC), not retyped here: edit a rule in the DBC without the code, or the code
//! without the DBC, and the matching test fails.

use chassis_can::busload::{per_tick, ticks_per_cycle};
use chassis_can::e2e::{
    CRC8, CounterStatus, E2eConfig, E2eReceiver, E2eSender, E2eStats, Verdict, compute_crc,
};
use chassis_can::messages::{ABS_CMD, ALL, BODY_IMU, BodyImu};
use chassis_can::{DBC_TEXT, MessageDef, Payload, bus_comment};

const MS: u64 = 1_000_000;

/// The text of rule `(n)` of the comment.
fn rule(n: u32) -> &'static str {
    let c = bus_comment();
    let start = c
        .find(&format!("({n}) "))
        .unwrap_or_else(|| panic!("rule ({n}) missing from the DBC comment"));
    let rest = &c[start..];
    let end = rest[4..]
        .find(&format!("({}) ", n + 1))
        .map_or(rest.len(), |e| e + 4);
    &rest[..end]
}

/// The word right after `key` in `text`, without trailing punctuation.
fn after<'a>(text: &'a str, key: &str) -> &'a str {
    let at = text
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} missing from {text:?}"));
    text[at + key.len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .trim_end_matches([',', ';', '.', ')', ':'])
}

fn hex(text: &str, key: &str) -> u8 {
    let v = after(text, key);
    u8::from_str_radix(v.trim_start_matches("0x"), 16).unwrap_or_else(|_| panic!("{key} {v}"))
}

fn num(text: &str, key: &str) -> u64 {
    let v = after(text, key);
    v.parse()
        .unwrap_or_else(|_| panic!("{key} {v:?} is not a number"))
}

fn flag(text: &str, key: &str) -> bool {
    match after(text, key) {
        "true" => true,
        "false" => false,
        v => panic!("{key} {v}"),
    }
}

/// Bit-by-bit CRC from the parameters as stated (no reflection: the comment says so and the
/// first test checks it).
fn stated_crc(bytes: &[u8]) -> u8 {
    let r = rule(1);
    let (poly, init, xorout) = (hex(r, "poly "), hex(r, "init "), hex(r, "xorout "));
    let mut crc = init;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ poly
            } else {
                crc << 1
            };
        }
    }
    crc ^ xorout
}

/// The `E2EDataId` attribute of a message, read from the DBC text.
fn data_id_in_dbc(def: &MessageDef) -> u16 {
    let key = format!("BA_ \"E2EDataId\" BO_ {} ", def.id);
    let line = DBC_TEXT
        .lines()
        .find(|l| l.starts_with(&key))
        .unwrap_or_else(|| panic!("no E2EDataId for {}", def.name));
    let v = line[key.len()..].trim_end_matches(';').trim();
    v.parse().unwrap()
}

fn protected() -> impl Iterator<Item = &'static MessageDef> {
    ALL.iter().copied().filter(|d| d.e2e.is_some())
}

#[test]
fn rule_1_the_crc_parameters() {
    let r = rule(1);
    assert!(r.contains("CRC-8/SAE-J1850"));
    let a = CRC8.algorithm;
    assert_eq!(num(r, "width ") as u8, a.width);
    assert_eq!(hex(r, "poly "), a.poly);
    assert_eq!(hex(r, "init "), a.init);
    assert_eq!(flag(r, "refin "), a.refin);
    assert_eq!(flag(r, "refout "), a.refout);
    assert_eq!(hex(r, "xorout "), a.xorout);
    assert_eq!(hex(r, "check "), a.check);
    assert_eq!(stated_crc(b"123456789"), hex(r, "check "));
    // One whole byte.
    for d in protected() {
        let e2e = d.e2e.unwrap();
        assert_eq!((e2e.crc.size, e2e.crc.start_bit % 8), (8, 0), "{}", d.name);
    }
}

#[test]
fn rule_2_the_crc_input_and_the_length_check() {
    let r = rule(2);
    assert!(r.contains("low byte first") && r.contains("except the Crc byte"));
    for d in protected() {
        let e2e = d.e2e.unwrap();
        assert_eq!(e2e.data_id, data_id_in_dbc(d), "{}", d.name);
        let n = usize::from(d.dlc);
        let mut frame: Vec<u8> = (0..n).map(|k| (k as u8).wrapping_mul(37) ^ 0x5A).collect();
        let at = e2e.crc_byte();
        let id = e2e.data_id.to_le_bytes();
        let mut input = vec![id[0], id[1]];
        input.extend(
            frame
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != at)
                .map(|(_, b)| *b),
        );
        assert_eq!(compute_crc(&e2e, &frame), stated_crc(&input), "{}", d.name);
        // A frame of another length is rejected as such, before any CRC: even one whose CRC
        // byte matches the CRC over what it carries.
        frame.truncate(n - 1);
        if at < frame.len() {
            frame[at] = compute_crc(&e2e, &frame);
        }
        let mut rx = E2eReceiver::new();
        let cfg = E2eConfig::for_message(d, 5);
        assert_eq!(rx.check(d, &cfg, &frame, 0, 0), Verdict::WrongLength);
        assert_eq!(rx.stats.crc_errors, 0);
    }
}

#[test]
fn rule_3_the_counter() {
    let r = rule(3);
    assert!(r.contains("4 bits, 0 to 15"));
    let first = num(r, "after it starts carries ");
    let wrap_from = num(r, "transmitted frame; ");
    for d in protected() {
        let e2e = d.e2e.unwrap();
        assert_eq!(e2e.counter.size, 4, "{}", d.name);
        assert_eq!(u64::from(e2e.counter_modulus()) - 1, wrap_from);
    }
    let e2e = BODY_IMU.e2e.unwrap();
    let mut tx = E2eSender::new();
    let msg = BodyImu {
        heave_accel: 0.0,
        pitch_rate: 0.0,
        roll_rate: 0.0,
        long_accel: 0.0,
    };
    let counters: Vec<u64> = (0..20)
        .map(|_| e2e.counter.raw_bits(&tx.encode(&msg).unwrap().data))
        .collect();
    assert_eq!(counters[0], first);
    for w in counters.windows(2) {
        let expected = if w[0] == wrap_from { 0 } else { w[0] + 1 };
        assert_eq!(w[1], expected, "{counters:?}");
    }
}

fn genuine(n: usize) -> Vec<Payload> {
    let mut tx = E2eSender::new();
    let msg = BodyImu {
        heave_accel: 1.0,
        pitch_rate: 0.1,
        roll_rate: 0.0,
        long_accel: 0.0,
    };
    (0..n).map(|_| tx.encode(&msg).unwrap()).collect()
}

#[test]
fn rule_4_the_receiver_checks_in_order_and_the_counter_steps() {
    let r = rule(4);
    let max_delta = num(r, "max_delta_counter (default ");
    let age_cycles = num(r, "max_age when it is processed (default ");
    let cfg = E2eConfig::for_message(&BODY_IMU, 5);
    assert_eq!(u64::from(cfg.max_delta_counter), max_delta);
    assert_eq!(
        cfg.max_age_ns,
        age_cycles * u64::from(BODY_IMU.cycle_time_ms) * MS
    );
    let f = genuine(16);
    // Order: length before age before CRC before counter.
    let mut bad_crc_short = f[1];
    bad_crc_short.data[3] ^= 0xFF;
    let mut rx = E2eReceiver::new();
    assert!(rx.check(&BODY_IMU, &cfg, f[0].as_slice(), 0, 0).accepted());
    let stale = cfg.max_age_ns + 1;
    assert_eq!(
        rx.check(&BODY_IMU, &cfg, &bad_crc_short.as_slice()[..7], 0, stale),
        Verdict::WrongLength
    );
    assert_eq!(
        rx.check(&BODY_IMU, &cfg, bad_crc_short.as_slice(), 0, stale),
        Verdict::Stale
    );
    assert!(matches!(
        rx.check(&BODY_IMU, &cfg, bad_crc_short.as_slice(), 0, 0),
        Verdict::CrcError { .. }
    ));
    // Exactly at max_age is still fresh.
    assert!(
        rx.check(&BODY_IMU, &cfg, f[1].as_slice(), 0, cfg.max_age_ns)
            .accepted()
    );
    // Every counter step from the reference (1): 1..=max_delta accepted, the rest rejected.
    for step in 0..16u64 {
        let mut rx = E2eReceiver::new();
        assert!(rx.check(&BODY_IMU, &cfg, f[1].as_slice(), 0, 0).accepted());
        let v = rx.check(
            &BODY_IMU,
            &cfg,
            f[(1 + step as usize) % 16].as_slice(),
            0,
            0,
        );
        let expected = match step {
            0 => Verdict::Counter(CounterStatus::Repeated),
            d if d <= max_delta => Verdict::Ok(CounterStatus::Ok { lost: d as u8 - 1 }),
            d => Verdict::Counter(CounterStatus::Jump { delta: d as u8 }),
        };
        assert_eq!(v, expected, "step {step}");
    }
    // The first frame: any counter.
    for p in &f {
        let mut rx = E2eReceiver::new();
        assert_eq!(
            rx.check(&BODY_IMU, &cfg, p.as_slice(), 0, 0),
            Verdict::Ok(CounterStatus::Initial)
        );
    }
}

#[test]
fn rule_5_a_rejected_frame_changes_nothing_but_the_counts() {
    assert!(rule(5).contains("changes nothing in the receiver but its counts"));
    let cfg = E2eConfig::for_message(&BODY_IMU, 5);
    let f = genuine(16);
    let mut bad_crc = f[3];
    bad_crc.data[4] ^= 0x08;
    let rejected: [&[u8]; 6] = [
        f[2].as_slice(),       // repeat
        f[7].as_slice(),       // jump
        f[0].as_slice(),       // replay
        bad_crc.as_slice(),    // CRC
        &f[3].as_slice()[..5], // length
        f[15].as_slice(),      // counter behind
    ];
    let without_counts = |r: &E2eReceiver| {
        let mut r = *r;
        r.stats = E2eStats::default();
        r
    };
    for (n_good, frame) in (1..4).flat_map(|n| rejected.iter().map(move |f| (n, *f))) {
        let mut rx = E2eReceiver::new();
        for (k, p) in f[..n_good].iter().enumerate() {
            let t = k as u64 * 2 * MS;
            rx.check(&BODY_IMU, &cfg, p.as_slice(), t, t);
        }
        let t = (n_good as u64 - 1) * 2 * MS;
        // A frame of the stream's past can also be the repeat: only check rejected ones.
        let before = rx;
        if rx.check(&BODY_IMU, &cfg, frame, t, t).accepted() {
            continue;
        }
        assert_eq!(without_counts(&rx), without_counts(&before));
        assert_ne!(rx.stats, before.stats, "a rejected frame is counted");
    }
}

#[test]
fn rule_6_the_timeout_is_the_only_resynchronisation() {
    let r = rule(6);
    assert!(r.contains("the only resynchronisation"));
    let vecu = num(r, "vecu ");
    let cfg = E2eConfig::for_message(&BODY_IMU, vecu as u32);
    assert_eq!(cfg.timeout_ns, vecu * 2 * MS);
    let f = genuine(16);
    let mut rx = E2eReceiver::new();
    assert!(rx.check(&BODY_IMU, &cfg, f[0].as_slice(), 0, 0).accepted());
    // Within the timeout a jumped frame stays rejected, however often it comes.
    for k in 1..=vecu {
        let t = k * 2 * MS;
        assert!(!rx.check(&BODY_IMU, &cfg, f[8].as_slice(), t, t).accepted());
    }
    // Past it, the reference is cleared: the next frame with a good CRC starts again.
    let t = cfg.timeout_ns + 1;
    assert_eq!(
        rx.check(&BODY_IMU, &cfg, f[8].as_slice(), t, t),
        Verdict::Ok(CounterStatus::Initial)
    );
    assert!(rx.is_timed_out() || rx.stats.timeouts == 1);
}

#[test]
fn rule_7_validity() {
    let r = rule(7);
    let n = num(r, "accepted frames (default ");
    let cfg = E2eConfig::for_message(&BODY_IMU, 5);
    assert_eq!(u64::from(cfg.good_to_valid), n);
    let f = genuine(16);
    let mut rx = E2eReceiver::new();
    for k in 0..n {
        assert!(!rx.is_valid());
        let t = k * 2 * MS;
        rx.check(&BODY_IMU, &cfg, f[k as usize].as_slice(), t, t);
    }
    assert!(rx.is_valid());
    let last = (n - 1) * 2 * MS;
    assert!(rx.poll(&cfg, last + cfg.timeout_ns));
    assert!(
        !rx.poll(&cfg, last + cfg.timeout_ns + 1),
        "invalid from the timeout on"
    );
}

#[test]
fn rule_8_the_cycle_time_is_an_upper_bound() {
    let r = rule(8);
    let tick_ms = num(r, "smallest GenMsgCycleTime (");
    let fastest = ALL.iter().map(|d| d.cycle_time_ms).min().unwrap();
    assert_eq!(u64::from(fastest), tick_ms);
    // A healthy sender at any loop rate chassisd accepts sends every message at least as
    // often as its cycle time says, or every tick when the loop period is longer (per-tick
    // messages: every loop period).
    for rate in (100..=1000).step_by(10) {
        let period_ms = 1000.0 / f64::from(rate);
        for d in ALL {
            let every_ms = f64::from(ticks_per_cycle(d, f64::from(rate))) * period_ms;
            if per_tick(d) {
                assert_eq!(ticks_per_cycle(d, f64::from(rate)), 1);
            } else {
                assert!(
                    every_ms <= f64::from(d.cycle_time_ms).max(period_ms) + 1e-9,
                    "{} every {every_ms} ms at {rate} Hz",
                    d.name
                );
            }
        }
    }
    // The example: a 5 ms message on a 2 ms loop goes out every 4 ms.
    assert!(r.contains("a 5 ms message goes out every 4 ms"));
    assert_eq!(ABS_CMD.cycle_time_ms, 5);
    assert_eq!(ticks_per_cycle(&ABS_CMD, 500.0), 2);
}
