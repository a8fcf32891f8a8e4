//! Signal and message descriptions (generated from `chassis.dbc` by `build.rs`) and the single
//! bit packer that every typed message goes through.
//!
//! A frame payload is always handled as an 8-byte buffer (classic CAN); bytes beyond the
//! message's DLC stay zero. Scaling follows the DBC: `physical = raw * factor + offset`, and
//! encoding rounds half to even, the same rule `cantools` applies, so frames are byte-identical
//! to that independent encoder.

use crate::CodecError;

/// Bit order of a signal inside the payload, as written in the DBC (`@1` / `@0`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteOrder {
    /// Intel, `@1`: the start bit is the least significant bit.
    LittleEndian,
    /// Motorola, `@0`: the start bit is the most significant bit (DBC "sawtooth" numbering).
    BigEndian,
}

/// One signal of one message, exactly as the DBC defines it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalDef {
    /// Name of the message the signal belongs to (for error messages).
    pub message: &'static str,
    /// Signal name in the DBC.
    pub name: &'static str,
    /// Start bit in DBC numbering.
    pub start_bit: u16,
    /// Width in bits (1..=64).
    pub size: u8,
    /// Bit order.
    pub byte_order: ByteOrder,
    /// Two's-complement signed raw value.
    pub signed: bool,
    /// Scale from raw to physical.
    pub factor: f64,
    /// Offset from raw to physical.
    pub offset: f64,
    /// Smallest allowed physical value.
    pub min: f64,
    /// Largest allowed physical value.
    pub max: f64,
    /// Unit of the physical value.
    pub unit: &'static str,
    /// DBC comment.
    pub comment: &'static str,
    /// Value table (raw value, label), empty when the signal has none.
    pub choices: &'static [(u64, &'static str)],
}

/// E2E protection of a message: which signals hold the CRC and the counter, and the data ID.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct E2eDef {
    /// Data ID mixed into the CRC so a payload on the wrong CAN ID fails the check.
    pub data_id: u16,
    /// The 8-bit, byte-aligned CRC signal.
    pub crc: SignalDef,
    /// The rolling counter signal.
    pub counter: SignalDef,
}

impl E2eDef {
    /// Byte index of the CRC inside the payload.
    #[must_use]
    pub const fn crc_byte(&self) -> usize {
        (self.crc.start_bit / 8) as usize
    }

    /// Modulus of the rolling counter (16 for a 4-bit counter).
    #[must_use]
    pub const fn counter_modulus(&self) -> u16 {
        1u16 << self.counter.size
    }

    /// Writes `counter` (modulo the counter range) into an encoded payload, then the CRC over
    /// the result: a frame any receiver's CRC check accepts.
    pub fn seal(&self, payload: &mut Payload, counter: u64) {
        self.counter.set_raw_bits(
            &mut payload.data,
            counter % u64::from(self.counter_modulus()),
        );
        let crc = crate::e2e::compute_crc(self, payload.as_slice());
        self.crc.set_raw_bits(&mut payload.data, u64::from(crc));
    }
}

/// One message of the DBC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MessageDef {
    /// Message name in the DBC.
    pub name: &'static str,
    /// 11-bit CAN identifier.
    pub id: u16,
    /// Data length in bytes.
    pub dlc: u8,
    /// `GenMsgCycleTime` in milliseconds.
    pub cycle_time_ms: u32,
    /// Transmitting node.
    pub sender: &'static str,
    /// Receiving nodes (union over the signals).
    pub receivers: &'static [&'static str],
    /// DBC comment.
    pub comment: &'static str,
    /// All signals in DBC order, E2E signals included.
    pub signals: &'static [SignalDef],
    /// E2E protection, when the message carries a CRC and a counter.
    pub e2e: Option<E2eDef>,
}

impl MessageDef {
    /// Looks a signal up by name.
    #[must_use]
    pub fn signal(&self, name: &str) -> Option<&'static SignalDef> {
        self.signals.iter().find(|s| s.name == name)
    }

    /// True for the E2E bookkeeping signals (CRC and counter) of this message.
    #[must_use]
    pub fn is_e2e_signal(&self, signal: &SignalDef) -> bool {
        self.e2e
            .is_some_and(|e| e.crc.name == signal.name || e.counter.name == signal.name)
    }
}

const fn mask(size: u8) -> u64 {
    if size >= 64 {
        u64::MAX
    } else {
        (1u64 << size) - 1
    }
}

impl SignalDef {
    /// Shift of the signal's least significant bit in the 64-bit word the payload is read as
    /// (little-endian word for Intel signals, big-endian word for Motorola signals).
    const fn lsb_shift(&self) -> u32 {
        match self.byte_order {
            ByteOrder::LittleEndian => self.start_bit as u32,
            ByteOrder::BigEndian => {
                let msb = (7 - self.start_bit as u32 / 8) * 8 + self.start_bit as u32 % 8;
                msb + 1 - self.size as u32
            }
        }
    }

    fn word(&self, data: &[u8; 8]) -> u64 {
        match self.byte_order {
            ByteOrder::LittleEndian => u64::from_le_bytes(*data),
            ByteOrder::BigEndian => u64::from_be_bytes(*data),
        }
    }

    fn store(&self, data: &mut [u8; 8], word: u64) {
        *data = match self.byte_order {
            ByteOrder::LittleEndian => word.to_le_bytes(),
            ByteOrder::BigEndian => word.to_be_bytes(),
        };
    }

    /// The raw bits of the signal, unsigned, not sign-extended.
    #[must_use]
    pub fn raw_bits(&self, data: &[u8; 8]) -> u64 {
        (self.word(data) >> self.lsb_shift()) & mask(self.size)
    }

    /// Writes raw bits (masked to the signal's width), leaving every other bit unchanged.
    pub fn set_raw_bits(&self, data: &mut [u8; 8], raw: u64) {
        let shift = self.lsb_shift();
        let m = mask(self.size) << shift;
        let word = (self.word(data) & !m) | ((raw << shift) & m);
        self.store(data, word);
    }

    /// The raw value as an integer, sign-extended for signed signals.
    #[must_use]
    pub fn raw_value(&self, data: &[u8; 8]) -> i128 {
        let bits = self.raw_bits(data);
        if self.signed && self.size < 64 && bits >> (self.size - 1) & 1 == 1 {
            i128::from(bits) - (1i128 << self.size)
        } else if self.signed && self.size == 64 {
            i128::from(bits.cast_signed())
        } else {
            i128::from(bits)
        }
    }

    /// Physical value of the raw bits, without any range check.
    #[must_use]
    pub fn physical(&self, data: &[u8; 8]) -> f64 {
        #[allow(clippy::cast_precision_loss)] // raw values here are at most 32 bits wide
        let raw = self.raw_value(data) as f64;
        raw * self.factor + self.offset
    }

    /// True when `value` lies in the DBC's `[min|max]`.
    #[must_use]
    pub fn in_range(&self, value: f64) -> bool {
        value >= self.min && value <= self.max
    }

    /// Physical value, rejecting raw values whose physical value is outside `[min|max]`.
    ///
    /// # Errors
    /// [`CodecError::OutOfRange`] when the sender put a value outside the DBC range.
    pub fn decode(&self, data: &[u8; 8]) -> Result<f64, CodecError> {
        let value = self.physical(data);
        if self.in_range(value) {
            Ok(value)
        } else {
            Err(CodecError::OutOfRange {
                message: self.message,
                signal: self.name,
            })
        }
    }

    /// Raw value for a physical value: `(value - offset) / factor`, rounded half to even.
    ///
    /// # Errors
    /// [`CodecError::NotFinite`] for NaN or infinity, [`CodecError::OutOfRange`] outside
    /// `[min|max]` or outside what the signal's width can hold; never a silent wrap.
    pub fn raw_for(&self, value: f64) -> Result<i128, CodecError> {
        if !value.is_finite() {
            return Err(CodecError::NotFinite {
                message: self.message,
                signal: self.name,
            });
        }
        let out_of_range = CodecError::OutOfRange {
            message: self.message,
            signal: self.name,
        };
        if !self.in_range(value) {
            return Err(out_of_range);
        }
        #[allow(clippy::cast_possible_truncation)] // bounded by the width check below
        let raw = ((value - self.offset) / self.factor).round_ties_even() as i128;
        let (lo, hi) = if self.signed {
            (-(1i128 << (self.size - 1)), (1i128 << (self.size - 1)) - 1)
        } else {
            (0, (1i128 << self.size) - 1)
        };
        if raw < lo || raw > hi {
            return Err(out_of_range);
        }
        Ok(raw)
    }

    /// Encodes a physical value into the payload.
    ///
    /// # Errors
    /// As [`SignalDef::raw_for`].
    pub fn encode(&self, data: &mut [u8; 8], value: f64) -> Result<(), CodecError> {
        let raw = self.raw_for(value)?;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        self.set_raw_bits(data, raw as u64);
        Ok(())
    }

    /// Encodes a raw integer (for unscaled integer, boolean and enumerated signals).
    ///
    /// # Errors
    /// [`CodecError::OutOfRange`] outside `[min|max]`.
    pub fn encode_raw(&self, data: &mut [u8; 8], raw: u64) -> Result<(), CodecError> {
        #[allow(clippy::cast_precision_loss)]
        let value = raw as f64 * self.factor + self.offset;
        if !self.in_range(value) {
            return Err(CodecError::OutOfRange {
                message: self.message,
                signal: self.name,
            });
        }
        self.set_raw_bits(data, raw);
        Ok(())
    }

    /// Label of a raw value in the signal's value table.
    #[must_use]
    pub fn choice(&self, raw: u64) -> Option<&'static str> {
        self.choices
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, l)| *l)
    }

    /// Resolution of the physical value (one raw step).
    #[must_use]
    pub fn resolution(&self) -> f64 {
        self.factor.abs()
    }
}

/// A classic CAN payload: up to 8 bytes, unused bytes zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Payload {
    /// Payload bytes; only the first `len` are sent.
    pub data: [u8; 8],
    /// Data length code (0..=8).
    pub len: u8,
}

impl Payload {
    /// An all-zero payload of `len` bytes.
    #[must_use]
    pub const fn zeroed(len: u8) -> Self {
        Self { data: [0; 8], len }
    }

    /// Copies a received payload.
    ///
    /// # Errors
    /// [`CodecError::Length`] for more than 8 bytes.
    pub fn from_slice(bytes: &[u8]) -> Result<Self, CodecError> {
        if bytes.len() > 8 {
            return Err(CodecError::Length {
                message: "?",
                expected: 8,
                actual: bytes.len(),
            });
        }
        let mut data = [0u8; 8];
        data[..bytes.len()].copy_from_slice(bytes);
        #[allow(clippy::cast_possible_truncation)]
        Ok(Self {
            data,
            len: bytes.len() as u8,
        })
    }

    /// The bytes that go on the bus.
    #[must_use]
    pub fn as_slice(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

/// A typed message of the DBC. Implemented by the generated structs.
///
/// The typed struct holds the application signals only; the CRC and counter belong to the
/// E2E layer ([`crate::e2e`]).
pub trait Message: Sized + Copy {
    /// The DBC description.
    const DEF: &'static MessageDef;
    /// Indices into `DEF.signals` of the struct's fields, in field order.
    const FIELDS: &'static [usize];

    /// Writes the application signals into a zeroed 8-byte buffer.
    ///
    /// # Errors
    /// A value out of range or not finite.
    fn encode_signals(&self, data: &mut [u8; 8]) -> Result<(), CodecError>;

    /// Reads the application signals.
    ///
    /// # Errors
    /// A value out of range, or a raw value missing from the value table.
    fn decode_signals(data: &[u8; 8]) -> Result<Self, CodecError>;

    /// Field values as physical numbers (enums and booleans as their raw value), in
    /// [`Message::FIELDS`] order.
    fn values(&self, out: &mut [f64]);

    /// Builds the message from physical values in [`Message::FIELDS`] order.
    ///
    /// # Errors
    /// A value out of range, not finite, not an integer where one is needed, or too few values.
    fn from_values(values: &[f64]) -> Result<Self, CodecError>;

    /// Encodes to a payload of the message's DLC; E2E fields left zero.
    ///
    /// # Errors
    /// As [`Message::encode_signals`].
    fn encode(&self) -> Result<Payload, CodecError> {
        let mut p = Payload::zeroed(Self::DEF.dlc);
        self.encode_signals(&mut p.data)?;
        Ok(p)
    }

    /// Decodes a received payload, checking its length against the DLC.
    ///
    /// # Errors
    /// [`CodecError::Length`] on a DLC mismatch, else as [`Message::decode_signals`].
    fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
        if bytes.len() != usize::from(Self::DEF.dlc) {
            return Err(CodecError::Length {
                message: Self::DEF.name,
                expected: Self::DEF.dlc,
                actual: bytes.len(),
            });
        }
        let mut data = [0u8; 8];
        data[..bytes.len()].copy_from_slice(bytes);
        Self::decode_signals(&data)
    }
}

/// Helper used by generated code: an integer-valued field from a physical value.
///
/// # Errors
/// [`CodecError::OutOfRange`] for a non-integer or out-of-range value.
pub fn integer_value(sig: &SignalDef, value: f64) -> Result<u64, CodecError> {
    let raw = sig.raw_for(value)?;
    #[allow(clippy::cast_precision_loss)]
    let exact = (raw as f64 * sig.factor + sig.offset - value).abs() < 1e-9;
    if !exact || raw < 0 {
        return Err(CodecError::OutOfRange {
            message: sig.message,
            signal: sig.name,
        });
    }
    #[allow(clippy::cast_sign_loss, clippy::cast_possible_truncation)]
    Ok(raw as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    const fn sig(start_bit: u16, size: u8, byte_order: ByteOrder, signed: bool) -> SignalDef {
        SignalDef {
            message: "T",
            name: "S",
            start_bit,
            size,
            byte_order,
            signed,
            factor: 1.0,
            offset: 0.0,
            min: -1e12,
            max: 1e12,
            unit: "",
            comment: "",
            choices: &[],
        }
    }

    #[test]
    fn little_endian_layout_matches_hand_computed_bits() {
        // 12-bit signal at bit 4: raw 0xABC occupies the high nibble of byte 0 and byte 1.
        let s = sig(4, 12, ByteOrder::LittleEndian, false);
        let mut d = [0u8; 8];
        s.set_raw_bits(&mut d, 0xABC);
        assert_eq!(d, [0xC0, 0xAB, 0, 0, 0, 0, 0, 0]);
        assert_eq!(s.raw_bits(&d), 0xABC);
    }

    #[test]
    fn big_endian_layout_matches_hand_computed_bits() {
        // Motorola 16-bit signal with start (MSB) bit 7: bytes 0..2 big-endian.
        let s = sig(7, 16, ByteOrder::BigEndian, false);
        let mut d = [0u8; 8];
        s.set_raw_bits(&mut d, 0x1234);
        assert_eq!(d, [0x12, 0x34, 0, 0, 0, 0, 0, 0]);
        // Motorola 12-bit signal, MSB at bit 11 (byte 1, bit 3): spans bytes 1..3.
        let s = sig(11, 12, ByteOrder::BigEndian, false);
        let mut d = [0u8; 8];
        s.set_raw_bits(&mut d, 0xFFF);
        assert_eq!(d, [0, 0x0F, 0xFF, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn signed_values_sign_extend_and_other_bits_survive() {
        let s = sig(12, 13, ByteOrder::LittleEndian, true);
        let mut d = [0xFFu8; 8];
        s.set_raw_bits(&mut d, (-5i64).cast_unsigned());
        assert_eq!(s.raw_value(&d), -5);
        // Bits outside the signal are untouched.
        assert_eq!(d[0], 0xFF);
        assert_eq!(d[1] & 0x0F, 0x0F);
        assert_eq!(d[3] & 0xE0, 0xE0);
    }

    #[test]
    fn encode_rounds_half_to_even_and_rejects_out_of_range() {
        let mut s = sig(0, 8, ByteOrder::LittleEndian, false);
        s.factor = 0.5;
        s.min = 0.0;
        s.max = 100.0;
        let mut d = [0u8; 8];
        // 1.25 / 0.5 = 2.5 -> 2 (half to even), 1.75 / 0.5 = 3.5 -> 4.
        s.encode(&mut d, 1.25).unwrap();
        assert_eq!(d[0], 2);
        s.encode(&mut d, 1.75).unwrap();
        assert_eq!(d[0], 4);
        assert_eq!(
            s.encode(&mut d, 100.5),
            Err(CodecError::OutOfRange {
                message: "T",
                signal: "S"
            })
        );
        assert!(matches!(
            s.encode(&mut d, f64::NAN),
            Err(CodecError::NotFinite { .. })
        ));
        // The failed encodes left the last good value.
        assert_eq!(d[0], 4);
    }

    #[test]
    fn width_overflow_is_an_error_not_a_wrap() {
        let mut s = sig(0, 4, ByteOrder::LittleEndian, false);
        s.min = 0.0;
        s.max = 100.0; // a range wider than the 4 bits can hold
        let mut d = [0u8; 8];
        assert!(s.encode(&mut d, 15.0).is_ok());
        assert!(matches!(
            s.encode(&mut d, 16.0),
            Err(CodecError::OutOfRange { .. })
        ));
    }
}
