//! End-to-end protection of every control-relevant message, in the manner of AUTOSAR E2E
//! profile 1: a rolling counter incremented by one per transmission, and a CRC-8/SAE-J1850
//! (polynomial 0x1D, init 0xFF, final XOR 0xFF; check value 0x4B over `"123456789"`) computed over
//! the message's 16-bit data ID (low byte, then high byte) followed by every payload byte except
//! the CRC byte. Data ID, CRC and counter positions come from `chassis.dbc`.
//!
//! The receiver side ([`E2eReceiver`]) checks length, age, CRC and counter (repeat, jump beyond
//! `max_delta_counter`) of each frame and the message's timeout. The rules, as the top comment
//! of `chassis.dbc` states them for any implementer:
//!
//! - A frame is accepted when its length is the DLC, it is at most `max_age` old, its CRC
//!   matches and its counter is 1 to `max_delta_counter` ahead of the last accepted frame's
//!   (the first frame after start or after a timeout: any counter).
//! - **A rejected frame changes nothing** but the receiver's statistics: not the counter
//!   reference, not the validity. So after any sequence of rejected frames exactly the frames
//!   that would have been accepted without them are accepted: a rejected frame can never make
//!   a later one acceptable. (E2E authenticates nothing: a frame with a good CRC and a counter
//!   1 to `max_delta_counter` ahead is accepted whoever sent it — an exact replay of a frame
//!   16 − d old looks like a step of d — and so is any good-CRC frame after a timeout.)
//! - The only resynchronisation is the timeout: no accepted frame for `timeout`, and the
//!   reference is cleared, so the next frame that passes length, age and CRC is accepted
//!   whatever its counter (a sender that restarted, or a stream that moved on).
//! - Validity: valid after `good_to_valid` accepted frames since start or since the last
//!   timeout; invalid when the message times out. Rejected frames only delay validity by
//!   not being counted: a stream of corrupted frames in place of genuine ones is a missing
//!   stream, and times out like one.
//!
//! Everything here is allocation-free and fixed-size.

use crate::CodecError;
use crate::signal::{E2eDef, Message, MessageDef, Payload};

/// The CRC-8 used on this bus.
pub const CRC8: crc::Crc<u8> = crc::Crc::<u8>::new(&crc::CRC_8_SAE_J1850);

/// CRC of a payload for a message's E2E definition.
#[must_use]
pub fn compute_crc(e2e: &E2eDef, payload: &[u8]) -> u8 {
    let at = e2e.crc_byte();
    let mut d = CRC8.digest();
    d.update(&e2e.data_id.to_le_bytes());
    if at < payload.len() {
        d.update(&payload[..at]);
        d.update(&payload[at + 1..]);
    } else {
        d.update(payload);
    }
    d.finalize()
}

/// Counter relation of a frame to the previous good frame of the same message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CounterStatus {
    /// No previous frame to compare with (start, or after a timeout): accepted.
    Initial,
    /// Previous + 1 (or up to `max_delta_counter`, some frames lost in between): accepted.
    Ok {
        /// Frames lost since the previous one (0 when none).
        lost: u8,
    },
    /// Same counter as before: a repeated (duplicated or stuck) frame. Rejected.
    Repeated,
    /// A jump beyond `max_delta_counter` (a replay of an older frame looks the same). Rejected;
    /// the reference stays on the last accepted frame.
    Jump {
        /// The counter difference seen.
        delta: u8,
    },
}

impl CounterStatus {
    /// Relation of `counter` to `previous` for a counter of modulus `modulus`.
    #[must_use]
    pub fn classify(previous: Option<u8>, counter: u8, modulus: u16, max_delta: u8) -> Self {
        let Some(prev) = previous else {
            return Self::Initial;
        };
        #[allow(clippy::cast_possible_truncation)] // modulus <= 256
        let delta = ((u16::from(counter) + modulus - u16::from(prev)) % modulus) as u8;
        match delta {
            0 => Self::Repeated,
            d if d <= max_delta => Self::Ok { lost: d - 1 },
            d => Self::Jump { delta: d },
        }
    }

    /// True when the frame may be used.
    #[must_use]
    pub const fn accepted(self) -> bool {
        matches!(self, Self::Initial | Self::Ok { .. })
    }
}

/// What the E2E check says about one received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// CRC and counter good: the frame may be used.
    Ok(CounterStatus),
    /// CRC mismatch: corrupted or from a sender using another data ID.
    CrcError {
        /// CRC carried by the frame.
        received: u8,
        /// CRC computed over the frame.
        computed: u8,
    },
    /// Good CRC but the counter repeated or jumped.
    Counter(CounterStatus),
    /// The frame waited longer than `max_age` between reception and processing.
    Stale,
    /// The payload length is not the message's DLC.
    WrongLength,
}

impl Verdict {
    /// True when the frame's data may be used.
    #[must_use]
    pub const fn accepted(self) -> bool {
        matches!(self, Self::Ok(_))
    }
}

/// Receiver tuning of one message. Build with [`E2eConfig::for_message`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct E2eConfig {
    /// Largest accepted counter step (1 = no frame may be lost).
    pub max_delta_counter: u8,
    /// No good frame for this long: the message is timed out (ns).
    pub timeout_ns: u64,
    /// A frame older than this when processed is stale (ns).
    pub max_age_ns: u64,
    /// Accepted frames needed (since start or the last timeout) to become valid.
    pub good_to_valid: u8,
}

/// Invalid receiver tuning; names the parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum E2eConfigError {
    /// `max_delta_counter` must be in 1..modulus/2.
    #[error("max_delta_counter must be between 1 and half the counter range")]
    MaxDeltaCounter,
    /// `timeout_ns` must be at least one cycle time.
    #[error("timeout must be at least one cycle time")]
    Timeout,
    /// `max_age_ns` must be positive.
    #[error("max_age must be positive")]
    MaxAge,
    /// `good_to_valid` must be at least 1.
    #[error("good_to_valid must be at least 1")]
    GoodToValid,
    /// The message carries no CRC/counter.
    #[error("message has no E2E protection")]
    NotProtected,
}

impl E2eConfig {
    /// Defaults for a message: timeout after `timeout_cycles` cycle times, frames older than
    /// two cycle times are stale, one lost frame tolerated, 3 accepted frames to be valid.
    #[must_use]
    pub const fn for_message(def: &MessageDef, timeout_cycles: u32) -> Self {
        let cycle_ns = def.cycle_time_ms as u64 * 1_000_000;
        Self {
            max_delta_counter: 2,
            timeout_ns: cycle_ns * timeout_cycles as u64,
            max_age_ns: cycle_ns * 2,
            good_to_valid: 3,
        }
    }

    /// Checks the tuning against the message.
    ///
    /// # Errors
    /// The first parameter out of its allowed range.
    pub fn validate(&self, def: &MessageDef) -> Result<(), E2eConfigError> {
        let e2e = def.e2e.ok_or(E2eConfigError::NotProtected)?;
        let half = e2e.counter_modulus() / 2;
        if self.max_delta_counter == 0 || u16::from(self.max_delta_counter) >= half {
            return Err(E2eConfigError::MaxDeltaCounter);
        }
        if self.timeout_ns < u64::from(def.cycle_time_ms) * 1_000_000 {
            return Err(E2eConfigError::Timeout);
        }
        if self.max_age_ns == 0 {
            return Err(E2eConfigError::MaxAge);
        }
        if self.good_to_valid == 0 {
            return Err(E2eConfigError::GoodToValid);
        }
        Ok(())
    }
}

/// The sending side of one message: owns the rolling counter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct E2eSender {
    next: u8,
}

impl E2eSender {
    /// A sender whose first frame carries counter 0.
    #[must_use]
    pub const fn new() -> Self {
        Self { next: 0 }
    }

    /// The counter the next frame will carry.
    #[must_use]
    pub const fn next_counter(&self) -> u8 {
        self.next
    }

    /// Writes the counter and the CRC into an encoded payload, then advances the counter.
    ///
    /// # Errors
    /// [`CodecError::NotProtected`] for a message without E2E signals.
    pub fn protect(&mut self, def: &MessageDef, payload: &mut Payload) -> Result<(), CodecError> {
        let e2e = def
            .e2e
            .ok_or(CodecError::NotProtected { message: def.name })?;
        e2e.seal(payload, u64::from(self.next));
        #[allow(clippy::cast_possible_truncation)]
        {
            self.next = ((u16::from(self.next) + 1) % e2e.counter_modulus()) as u8;
        }
        Ok(())
    }

    /// Encodes a typed message and protects it.
    ///
    /// # Errors
    /// A value out of range, or a message without E2E signals.
    pub fn encode<M: Message>(&mut self, msg: &M) -> Result<Payload, CodecError> {
        let mut p = msg.encode()?;
        self.protect(M::DEF, &mut p)?;
        Ok(p)
    }
}

/// CRC and counter of a frame without any receiver state: what a log inspector needs.
///
/// Returns `(crc_ok, received_crc, computed_crc, counter)`.
#[must_use]
pub fn inspect(e2e: &E2eDef, payload: &[u8]) -> (bool, u8, u8, u8) {
    let mut data = [0u8; 8];
    let n = payload.len().min(8);
    data[..n].copy_from_slice(&payload[..n]);
    #[allow(clippy::cast_possible_truncation)]
    let received = e2e.crc.raw_bits(&data) as u8;
    let computed = compute_crc(e2e, &payload[..n]);
    #[allow(clippy::cast_possible_truncation)]
    let counter = e2e.counter.raw_bits(&data) as u8;
    (received == computed, received, computed, counter)
}

/// Counts of what a receiver has seen, for status displays.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct E2eStats {
    /// Frames accepted.
    pub ok: u32,
    /// Frames accepted after lost ones (sum of lost frames).
    pub lost: u32,
    /// CRC failures.
    pub crc_errors: u32,
    /// Repeated counters.
    pub repeated: u32,
    /// Counter jumps.
    pub jumps: u32,
    /// Stale frames.
    pub stale: u32,
    /// Wrong lengths.
    pub wrong_length: u32,
    /// Timeout events (transitions into timed-out).
    pub timeouts: u32,
}

/// The receiving side of one message: counter tracking, timeout and validity.
///
/// Only accepted frames and the passing of time change what it accepts next (see the module
/// documentation); a rejected frame is counted in [`E2eStats`] and nothing else.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct E2eReceiver {
    last_counter: Option<u8>,
    last_good_ns: Option<u64>,
    good_run: u8,
    valid: bool,
    timed_out: bool,
    /// What this receiver has seen so far.
    pub stats: E2eStats,
}

impl E2eReceiver {
    /// A receiver that has seen nothing: invalid until `good_to_valid` good frames arrive.
    #[must_use]
    pub const fn new() -> Self {
        Self {
            last_counter: None,
            last_good_ns: None,
            good_run: 0,
            valid: false,
            timed_out: false,
            stats: E2eStats {
                ok: 0,
                lost: 0,
                crc_errors: 0,
                repeated: 0,
                jumps: 0,
                stale: 0,
                wrong_length: 0,
                timeouts: 0,
            },
        }
    }

    /// Checks one received frame. `rx_ns` is when it was received, `now_ns` when it is
    /// processed (same clock). Only frames whose verdict is [`Verdict::accepted`] may be used.
    ///
    /// A message without E2E protection in the DBC only gets the length and age checks.
    pub fn check(
        &mut self,
        def: &MessageDef,
        cfg: &E2eConfig,
        payload: &[u8],
        rx_ns: u64,
        now_ns: u64,
    ) -> Verdict {
        self.poll(cfg, now_ns);
        let verdict = self.classify(def, cfg, payload, rx_ns, now_ns);
        match verdict {
            Verdict::Ok(status) => {
                self.stats.ok += 1;
                if let CounterStatus::Ok { lost } = status {
                    self.stats.lost += u32::from(lost);
                }
                self.last_good_ns = Some(rx_ns);
                self.timed_out = false;
                self.good_run = self.good_run.saturating_add(1);
                if self.good_run >= cfg.good_to_valid {
                    self.valid = true;
                }
            }
            // A rejected frame is counted, and changes nothing else.
            Verdict::CrcError { .. } => self.stats.crc_errors += 1,
            Verdict::Counter(CounterStatus::Repeated) => self.stats.repeated += 1,
            Verdict::Counter(_) => self.stats.jumps += 1,
            Verdict::Stale => self.stats.stale += 1,
            Verdict::WrongLength => self.stats.wrong_length += 1,
        }
        verdict
    }

    /// The verdict on one frame; only an accepted frame moves the counter reference.
    fn classify(
        &mut self,
        def: &MessageDef,
        cfg: &E2eConfig,
        payload: &[u8],
        rx_ns: u64,
        now_ns: u64,
    ) -> Verdict {
        if payload.len() != usize::from(def.dlc) {
            return Verdict::WrongLength;
        }
        if now_ns.saturating_sub(rx_ns) > cfg.max_age_ns {
            return Verdict::Stale;
        }
        let Some(e2e) = def.e2e else {
            return Verdict::Ok(CounterStatus::Initial);
        };
        let (crc_ok, received, computed, counter) = inspect(&e2e, payload);
        if !crc_ok {
            return Verdict::CrcError { received, computed };
        }
        let status = CounterStatus::classify(
            self.last_counter,
            counter,
            e2e.counter_modulus(),
            cfg.max_delta_counter,
        );
        if status.accepted() {
            self.last_counter = Some(counter);
            Verdict::Ok(status)
        } else {
            // Repeated or jumped (or replayed): the reference stays where it is. Resynchronising
            // on such a frame would let the next forged frame in (it would then look like +1).
            Verdict::Counter(status)
        }
    }

    /// Applies the timeout at `now_ns`; returns the validity. A timeout clears the
    /// counter reference: the documented (and only) resynchronisation.
    pub fn poll(&mut self, cfg: &E2eConfig, now_ns: u64) -> bool {
        let expired = match self.last_good_ns {
            Some(t) => now_ns.saturating_sub(t) > cfg.timeout_ns,
            None => false,
        };
        if expired && !self.timed_out {
            self.timed_out = true;
            self.stats.timeouts += 1;
            self.valid = false;
            self.good_run = 0;
            self.last_counter = None;
        }
        self.valid
    }

    /// Validity as of the last `check`/`poll`: `good_to_valid` accepted frames since start or
    /// the last timeout, and not timed out.
    #[must_use]
    pub const fn is_valid(&self) -> bool {
        self.valid
    }

    /// True once the message has been missing for longer than its timeout.
    #[must_use]
    pub const fn is_timed_out(&self) -> bool {
        self.timed_out
    }

    /// Reception time of the last accepted frame.
    #[must_use]
    pub const fn last_good_ns(&self) -> Option<u64> {
        self.last_good_ns
    }
}
