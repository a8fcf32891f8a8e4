//! The chassis CAN database as code.
//!
//! - [`messages`]: one typed struct per message of `chassis.dbc`, generated at build time, plus
//!   the [`MessageDef`] descriptions (IDs, DLC, cycle times, senders, signals) that tools use.
//! - [`e2e`]: the end-to-end protection both ends of the bus use: rolling counter, CRC-8 over a
//!   per-message data ID and the payload, and the receiver's validity checks.
//! - [`busload`]: worst-case bus load from the DBC's cycle times.
//! - [`candump`]: reader for `candump -l` / `-L` logs.
//!
//! No frame layout is written by hand anywhere: it all comes from `chassis.dbc`.

pub mod busload;
pub mod candump;
pub mod e2e;
pub mod signal;

pub use signal::{ByteOrder, E2eDef, Message, MessageDef, Payload, SignalDef};

/// The DBC text the code was generated from, for tools that want to hand it to other programs.
pub const DBC_TEXT: &str = include_str!("../chassis.dbc");

/// The DBC's network comment (its first `CM_ "…";`): what the bus is and its complete E2E
/// profile, the specification an independent implementer works from.
#[must_use]
pub fn bus_comment() -> &'static str {
    DBC_TEXT
        .lines()
        .find_map(|l| l.strip_prefix("CM_ \""))
        .and_then(|l| l.strip_suffix("\";"))
        .unwrap_or("")
}

/// Typed messages generated from `chassis.dbc`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod messages {
    use crate::CodecError;
    use crate::signal::{
        ByteOrder, E2eDef, Message, MessageDef, Payload, SignalDef, integer_value,
    };
    include!(concat!(env!("OUT_DIR"), "/chassis_dbc.rs"));

    /// The description of the message with this CAN ID.
    #[must_use]
    pub fn by_id(id: u32) -> Option<&'static MessageDef> {
        ALL.iter().copied().find(|m| u32::from(m.id) == id)
    }

    /// The description of the message with this name.
    #[must_use]
    pub fn by_name(name: &str) -> Option<&'static MessageDef> {
        ALL.iter().copied().find(|m| m.name == name)
    }
}

/// Errors of encoding and decoding frames. Small and `Copy`, so the control loop can return
/// them without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    /// A physical value lies outside the DBC's `[min|max]` or the signal's width.
    #[error("{message}.{signal}: value out of the DBC range")]
    OutOfRange {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
    },
    /// NaN or infinity.
    #[error("{message}.{signal}: value is not finite")]
    NotFinite {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
    },
    /// A raw value that the signal's value table does not list.
    #[error("{message}.{signal}: raw value {raw} is not in the value table")]
    InvalidChoice {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
        /// The raw value received.
        raw: u64,
    },
    /// Payload length differs from the message's DLC (or a value list is too short).
    #[error("{message}: length {actual}, expected {expected}")]
    Length {
        /// Message name.
        message: &'static str,
        /// Expected length.
        expected: u8,
        /// Length seen.
        actual: usize,
    },
    /// No message with this CAN ID in the DBC.
    #[error("no message with CAN ID {id:#x} in the DBC")]
    UnknownId {
        /// The identifier.
        id: u32,
    },
    /// The message is not E2E protected but E2E was asked for.
    #[error("{message}: message has no E2E protection in the DBC")]
    NotProtected {
        /// Message name.
        message: &'static str,
    },
}
