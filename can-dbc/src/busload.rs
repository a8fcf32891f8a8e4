//! Worst-case bus load from the DBC's cycle times.
//!
//! A classic CAN data frame with an 11-bit identifier and `n` data bytes takes at most
//! `55 + 10·n` bit times on the wire, counting worst-case bit stuffing and the 3-bit
//! interframe space (135 bits for 8 bytes).

use crate::signal::MessageDef;

/// Largest share of the bitrate the default message set may use.
pub const BUDGET: f64 = 0.60;

/// Worst-case bits of a classic frame with an 11-bit ID and `dlc` data bytes.
#[must_use]
pub const fn frame_bits(dlc: u8) -> u32 {
    55 + 10 * dlc as u32
}

/// The shortest cycle time in the DBC: the messages with it are sent once per control tick.
#[must_use]
pub fn dbc_tick_ms() -> u32 {
    crate::messages::ALL
        .iter()
        .map(|m| m.cycle_time_ms)
        .min()
        .unwrap_or(2)
}

/// True for the messages that go on the bus every control tick (the DBC's fastest ones).
#[must_use]
pub fn per_tick(def: &MessageDef) -> bool {
    def.cycle_time_ms == dbc_tick_ms()
}

/// Ticks between two frames of `def` at loop rate `rate_hz` (at least 1): every tick for the
/// DBC's fastest messages, else the whole number of loop periods within the DBC cycle time
/// (never slower than it: receivers time out on it).
#[must_use]
pub fn ticks_per_cycle(def: &MessageDef, rate_hz: f64) -> u32 {
    if per_tick(def) || !(rate_hz.is_finite() && rate_hz > 0.0) {
        return 1;
    }
    let period_ms = 1000.0 / rate_hz;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (f64::from(def.cycle_time_ms) / period_ms + 1e-9).floor() as u32;
    n.max(1)
}

/// One message's share of the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageLoad {
    /// The message.
    pub def: &'static MessageDef,
    /// Cycle time used (ms).
    pub cycle_time_ms: f64,
    /// Worst-case bits per frame.
    pub frame_bits: u32,
    /// Bits per second.
    pub bits_per_second: f64,
}

/// Load of a message set on a bus.
#[derive(Debug, Clone, PartialEq)]
pub struct BusLoad {
    /// Per message.
    pub messages: Vec<MessageLoad>,
    /// Bitrate in bit/s.
    pub bitrate: u32,
    /// Sum of all messages (bit/s).
    pub total_bits_per_second: f64,
}

impl BusLoad {
    /// Share of the bitrate in use (0..1).
    #[must_use]
    pub fn utilisation(&self) -> f64 {
        self.total_bits_per_second / f64::from(self.bitrate)
    }

    /// True when the set fits the [`BUDGET`].
    #[must_use]
    pub fn within_budget(&self) -> bool {
        self.utilisation() <= BUDGET
    }
}

/// Bus load of `messages` at their DBC cycle times, or at overridden ones.
///
/// `cycle_ms` may return `Some(ms)` to override a message's cycle time (e.g. messages sent every
/// control tick at a configured loop rate); `None` keeps the DBC's `GenMsgCycleTime`.
#[must_use]
pub fn bus_load(
    messages: &[&'static MessageDef],
    bitrate: u32,
    cycle_ms: impl Fn(&MessageDef) -> Option<f64>,
) -> BusLoad {
    let messages: Vec<MessageLoad> = messages
        .iter()
        .map(|def| {
            let cycle = cycle_ms(def).unwrap_or_else(|| f64::from(def.cycle_time_ms));
            let bits = frame_bits(def.dlc);
            MessageLoad {
                def,
                cycle_time_ms: cycle,
                frame_bits: bits,
                bits_per_second: f64::from(bits) * 1000.0 / cycle,
            }
        })
        .collect();
    let total = messages.iter().map(|m| m.bits_per_second).sum();
    BusLoad {
        messages,
        bitrate,
        total_bits_per_second: total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages;

    #[test]
    fn frame_bits_match_the_worst_case_formula() {
        assert_eq!(frame_bits(8), 135);
        assert_eq!(frame_bits(0), 55);
        assert_eq!(frame_bits(5), 105);
    }

    #[test]
    fn default_set_fits_the_budget_at_the_default_bitrate() {
        let load = bus_load(messages::ALL, messages::DEFAULT_BITRATE, |_| None);
        // Hand computation from the DBC: 2 ms: SYNC (6 B) + five 8-byte frames = 790 bit every
        // 2 ms; 5 ms: three 8-byte frames; 10 ms: 6 B + 5 B + 6 B; 20 ms: one 8-byte frame.
        let expected = 790.0 * 500.0 + 405.0 * 200.0 + 335.0 * 100.0 + 135.0 * 50.0;
        assert!((load.total_bits_per_second - expected).abs() < 1e-6);
        assert!(load.within_budget(), "{:.1} %", load.utilisation() * 100.0);
        // The same set would not fit at 500 kbit/s: the reason for the 1 Mbit/s default.
        let slow = bus_load(messages::ALL, 500_000, |_| None);
        assert!(!slow.within_budget());
    }

    #[test]
    fn overrides_change_only_the_named_messages() {
        let base = bus_load(messages::ALL, 1_000_000, |_| None);
        let fast = bus_load(messages::ALL, 1_000_000, |d| {
            (d.name == "PLANT_SYNC").then_some(1.0)
        });
        let sync_bits = f64::from(frame_bits(messages::PLANT_SYNC.dlc));
        let diff = fast.total_bits_per_second - base.total_bits_per_second;
        assert!((diff - sync_bits * 500.0).abs() < 1e-6);
    }
}
