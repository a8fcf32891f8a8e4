//! A rejected frame never changes what the receiver accepts next.
//!
//! Property: a genuine sender's stream (with up to `max_delta_counter - 1` frames lost at a
//! time, never silent for a timeout) interleaved with any number of non-genuine frames —
//! repeated counters, replays of older genuine frames, forged frames whose counter jumps or
//! goes back, bad CRCs, wrong lengths, all carrying wild values — gives exactly the verdicts
//! and validity on the genuine frames that the genuine stream alone gives, and no
//! non-genuine frame is ever accepted. A second receiver fed only the genuine frames is the
//! oracle.

use chassis_can::e2e::{E2eConfig, E2eReceiver, E2eSender, Verdict, compute_crc};
use chassis_can::messages::{BODY_IMU, BodyImu};
use chassis_can::{Message as _, Payload};
use proptest::prelude::*;

const MS: u64 = 1_000_000;
const CYCLE: u64 = 2 * MS;
const MODULUS: u64 = 16;

/// What to put on the bus next.
#[derive(Debug, Clone)]
enum Step {
    /// The sender's next frame after `lost` frames that never arrive, one cycle per frame.
    Genuine { lost: u8 },
    /// A copy of the last delivered genuine frame's counter with other values, CRC matching.
    Repeat,
    /// An exact copy of the `back`-th last delivered genuine frame (1 = the previous one).
    Replay { back: usize },
    /// Other values under the counter `delta` ahead of the last delivered one (3..=15, so
    /// both jumps ahead and counters behind), CRC matching.
    Forged { delta: u8 },
    /// Other values with the CRC of the last genuine frame.
    BadCrc,
    /// A forged frame cut (or padded) to a length other than the DLC.
    WrongLength { len: usize },
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        4 => (0u8..2).prop_map(|lost| Step::Genuine { lost }),
        1 => Just(Step::Repeat),
        1 => (1usize..20).prop_map(|back| Step::Replay { back }),
        1 => (3u8..16).prop_map(|delta| Step::Forged { delta }),
        1 => Just(Step::BadCrc),
        1 => (0usize..8).prop_map(|len| Step::WrongLength { len }),
    ]
}

/// The values a genuine sensor sends at frame `k`.
fn genuine(k: u64) -> BodyImu {
    #[allow(clippy::cast_precision_loss)]
    let x = (k as f64 * 0.1).sin();
    BodyImu {
        heave_accel: 0.5 * x,
        pitch_rate: 0.01 * x,
        roll_rate: -0.01 * x,
        long_accel: -1.0,
    }
}

/// The values an attacker or a confused gateway sends.
const WILD: BodyImu = BodyImu {
    heave_accel: -20.0,
    pitch_rate: 2.5,
    roll_rate: -2.5,
    long_accel: 9.0,
};

/// `WILD` under a chosen counter, with a matching CRC.
fn forged(counter: u64) -> Payload {
    let e2e = BODY_IMU.e2e.unwrap();
    let mut p = WILD.encode().unwrap();
    e2e.counter.set_raw_bits(&mut p.data, counter % MODULUS);
    let crc = compute_crc(&e2e, p.as_slice());
    e2e.crc.set_raw_bits(&mut p.data, u64::from(crc));
    p
}

struct Bus {
    sender: E2eSender,
    sent: u64,
    /// Delivered genuine frames, newest last.
    delivered: Vec<Payload>,
    t: u64,
}

impl Bus {
    fn counter(p: &Payload) -> u64 {
        BODY_IMU.e2e.unwrap().counter.raw_bits(&p.data)
    }

    /// The frame for `step` (None when it cannot be made yet) and whether it is genuine.
    fn frame(&mut self, step: &Step, max_delta: u8) -> Option<(Vec<u8>, bool)> {
        let last = self.delivered.last().copied();
        let reference = last.map(|p| Self::counter(&p));
        match *step {
            Step::Genuine { lost } => {
                for _ in 0..lost {
                    self.sender.encode(&genuine(self.sent)).unwrap();
                    self.sent += 1;
                }
                let p = self.sender.encode(&genuine(self.sent)).unwrap();
                self.sent += 1;
                self.t += CYCLE * (u64::from(lost) + 1);
                self.delivered.push(p);
                Some((p.as_slice().to_vec(), true))
            }
            Step::Repeat => Some((forged(reference?).as_slice().to_vec(), false)),
            Step::Replay { back } => {
                let n = self.delivered.len();
                let p = *self.delivered.get(n.checked_sub(back + 1)?)?;
                // Only replays the counter check can tell: a frame 16 - d behind looks like a
                // step of d, accepted for d <= max_delta (E2E profile 1 carries no time).
                let behind = (reference? + MODULUS - Self::counter(&p)) % MODULUS;
                (1..MODULUS - u64::from(max_delta))
                    .contains(&behind)
                    .then(|| (p.as_slice().to_vec(), false))
            }
            Step::Forged { delta } => Some((
                forged(reference? + u64::from(delta)).as_slice().to_vec(),
                false,
            )),
            Step::BadCrc => {
                let genuine = last?;
                let mut p = WILD.encode().unwrap();
                let e2e = BODY_IMU.e2e.unwrap();
                e2e.counter
                    .set_raw_bits(&mut p.data, (reference? + 1) % MODULUS);
                let mut crc = e2e.crc.raw_bits(&genuine.data);
                if crc == u64::from(compute_crc(&e2e, p.as_slice())) {
                    crc ^= 0x01;
                }
                e2e.crc.set_raw_bits(&mut p.data, crc);
                Some((p.as_slice().to_vec(), false))
            }
            Step::WrongLength { len } => {
                let p = forged(reference.unwrap_or(0) + 1);
                let mut v = p.data.to_vec();
                v.truncate(len.min(7));
                Some((v, false))
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn no_sequence_of_rejected_frames_changes_what_is_accepted(
        steps in proptest::collection::vec(step(), 1..200),
        max_delta in 1u8..=7,
    ) {
        let mut cfg = E2eConfig::for_message(&BODY_IMU, 5);
        cfg.max_delta_counter = max_delta;
        // Genuine gaps are at most two cycles: never a timeout.
        prop_assert!(cfg.timeout_ns > 2 * CYCLE);
        let mut bus = Bus { sender: E2eSender::new(), sent: 0, delivered: Vec::new(), t: 0 };
        let mut mixed = E2eReceiver::new();
        let mut oracle = E2eReceiver::new();
        for step in &steps {
            // A lost frame is only tolerated up to max_delta - 1 at a time.
            let step = match step {
                Step::Genuine { lost } if *lost >= max_delta => Step::Genuine { lost: 0 },
                // A forged counter within max_delta of the reference is indistinguishable
                // from a genuine frame after lost ones: not a forgery E2E can catch.
                Step::Forged { delta } if *delta <= max_delta => Step::Forged { delta: 8 },
                other => other.clone(),
            };
            let Some((frame, is_genuine)) = bus.frame(&step, max_delta) else { continue };
            let t = bus.t;
            let v = mixed.check(&BODY_IMU, &cfg, &frame, t, t);
            if is_genuine {
                let w = oracle.check(&BODY_IMU, &cfg, &frame, t, t);
                prop_assert_eq!(v, w, "verdict on a genuine frame differs from the oracle's");
                if v.accepted() {
                    prop_assert_ne!(BodyImu::decode(&frame).unwrap(), WILD);
                }
            } else {
                prop_assert!(
                    !v.accepted(),
                    "a non-genuine frame was accepted ({:?}): {:?}", step, v
                );
                prop_assert!(!matches!(v, Verdict::Ok(_)));
            }
            prop_assert_eq!(mixed.is_valid(), oracle.is_valid());
            prop_assert_eq!(mixed.is_timed_out(), oracle.is_timed_out());
            prop_assert_eq!(mixed.last_good_ns(), oracle.last_good_ns());
        }
        // The oracle accepted every genuine frame (no lost run beyond max_delta - 1).
        prop_assert_eq!(mixed.stats.ok, oracle.stats.ok);
        prop_assert_eq!(oracle.stats.ok as usize, bus.delivered.len());
    }
}

/// The sequence: right after genuine frame c, forged c+5 and c+6 (or a replay c-1,
/// then c), each with wild values and a good CRC: both rejected, and the next genuine frame
/// accepted.
#[test]
fn a_rejected_jump_does_not_let_the_next_forged_frame_in() {
    let cfg = E2eConfig::for_message(&BODY_IMU, 3);
    for forgeries in [[5u64, 6], [15, 0]] {
        let mut tx = E2eSender::new();
        let mut rx = E2eReceiver::new();
        let mut t = 0;
        let mut c = 0;
        for k in 0..4 {
            c = u64::from(tx.next_counter());
            let p = tx.encode(&genuine(k)).unwrap();
            t += CYCLE;
            assert!(rx.check(&BODY_IMU, &cfg, p.as_slice(), t, t).accepted());
        }
        for d in forgeries {
            let f = forged(c + d);
            assert!(
                !rx.check(&BODY_IMU, &cfg, f.as_slice(), t, t).accepted(),
                "forged counter c+{d} accepted"
            );
        }
        let p = tx.encode(&genuine(4)).unwrap();
        t += CYCLE;
        assert!(rx.check(&BODY_IMU, &cfg, p.as_slice(), t, t).accepted());
        assert_eq!(rx.stats.jumps + rx.stats.repeated, 2);
    }
}
