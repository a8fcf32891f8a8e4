//! Reader for the log format `candump -l` writes and `candump -L` prints:
//! `(1700000000.123456) vcan0 110#0011223344556677`.

/// One logged frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedFrame<'a> {
    /// Timestamp in seconds.
    pub time_s: f64,
    /// Interface name.
    pub iface: &'a str,
    /// CAN identifier (without flags).
    pub id: u32,
    /// True for a 29-bit identifier.
    pub extended: bool,
    /// True for an error frame (CAN_ERR_FLAG set in the identifier).
    pub error_frame: bool,
    /// True for a remote (RTR) frame.
    pub remote: bool,
    /// Payload bytes (classic CAN: up to 8; CAN FD: up to 64).
    pub data: [u8; 64],
    /// Number of payload bytes.
    pub len: usize,
    /// True for a CAN FD frame (`##`).
    pub fd: bool,
}

impl LoggedFrame<'_> {
    /// The payload.
    #[must_use]
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len]
    }
}

/// Why a log line could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LogError {
    /// No `(timestamp)` at the start.
    #[error("missing (timestamp)")]
    Timestamp,
    /// No interface name.
    #[error("missing interface name")]
    Interface,
    /// No `id#data`.
    #[error("missing id#data")]
    Frame,
    /// The identifier is not 3 or 8 hex digits.
    #[error("bad CAN identifier")]
    Id,
    /// The payload is not whole hex bytes, or too long.
    #[error("bad payload hex")]
    Data,
}

const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;

fn hex(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Parses one line of a candump log.
///
/// # Errors
/// [`LogError`] naming the part of the line that is malformed.
pub fn parse_line(line: &str) -> Result<LoggedFrame<'_>, LogError> {
    let line = line.trim();
    let rest = line.strip_prefix('(').ok_or(LogError::Timestamp)?;
    let (ts, rest) = rest.split_once(')').ok_or(LogError::Timestamp)?;
    let time_s: f64 = ts.trim().parse().map_err(|_| LogError::Timestamp)?;
    let mut parts = rest.split_whitespace();
    let iface = parts.next().ok_or(LogError::Interface)?;
    let frame = parts.next().ok_or(LogError::Frame)?;
    let (id_hex, data_hex) = frame.split_once('#').ok_or(LogError::Frame)?;
    // Hex digits only: `from_str_radix` alone would also take a sign (`+80`).
    if !id_hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(LogError::Id);
    }
    let raw_id = u32::from_str_radix(id_hex, 16).map_err(|_| LogError::Id)?;
    let (extended, error_frame) = match id_hex.len() {
        3 => (false, false),
        8 => (
            raw_id & CAN_EFF_FLAG != 0 || raw_id & CAN_ERR_FLAG == 0,
            raw_id & CAN_ERR_FLAG != 0,
        ),
        _ => return Err(LogError::Id),
    };
    let id = if error_frame {
        raw_id & !(CAN_ERR_FLAG | CAN_EFF_FLAG | CAN_RTR_FLAG)
    } else if extended {
        raw_id & 0x1FFF_FFFF
    } else {
        raw_id
    };
    let mut out = LoggedFrame {
        time_s,
        iface,
        id,
        extended: extended && !error_frame,
        error_frame,
        remote: false,
        data: [0; 64],
        len: 0,
        fd: false,
    };
    let mut data = data_hex.as_bytes();
    if let Some(fd) = data.strip_prefix(b"#") {
        // CAN FD: one flags nibble, then data.
        out.fd = true;
        data = fd.get(1..).ok_or(LogError::Data)?;
    } else if data.first().is_some_and(|b| *b == b'R' || *b == b'r') {
        out.remote = true;
        return Ok(out);
    }
    let data: Vec<u8> = data.iter().copied().filter(|b| *b != b'.').collect();
    if !data.len().is_multiple_of(2) || data.len() / 2 > if out.fd { 64 } else { 8 } {
        return Err(LogError::Data);
    }
    for (i, pair) in data.chunks_exact(2).enumerate() {
        let hi = hex(pair[0]).ok_or(LogError::Data)?;
        let lo = hex(pair[1]).ok_or(LogError::Data)?;
        out.data[i] = hi << 4 | lo;
    }
    out.len = data.len() / 2;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_classic_frames() {
        let f = parse_line("(1700000000.123456) vcan0 110#0011223344556677").unwrap();
        assert!((f.time_s - 1_700_000_000.123_456).abs() < 1e-6);
        assert_eq!(f.iface, "vcan0");
        assert_eq!(f.id, 0x110);
        assert!(!f.extended && !f.error_frame && !f.fd);
        assert_eq!(f.payload(), &[0, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77]);
        let e = parse_line("(0.5) can0 080#").unwrap();
        assert_eq!(e.len, 0);
    }

    #[test]
    fn parses_extended_error_remote_and_fd() {
        let x = parse_line("(1.0) can0 12345678#AA").unwrap();
        assert!(x.extended);
        assert_eq!(x.id, 0x1234_5678);
        let err = parse_line("(1.0) can0 20000004#0000000000000000").unwrap();
        assert!(err.error_frame);
        assert_eq!(err.id, 4);
        let r = parse_line("(1.0) can0 123#R").unwrap();
        assert!(r.remote);
        let fd = parse_line("(1.0) can0 123##1112233").unwrap();
        assert!(fd.fd);
        assert_eq!(fd.payload(), &[0x11, 0x22, 0x33]);
    }

    #[test]
    fn malformed_lines_name_the_problem() {
        assert_eq!(parse_line("vcan0 110#00"), Err(LogError::Timestamp));
        assert_eq!(parse_line("(x) vcan0 110#00"), Err(LogError::Timestamp));
        assert_eq!(parse_line("(1.0)"), Err(LogError::Interface));
        assert_eq!(parse_line("(1.0) vcan0 11000"), Err(LogError::Frame));
        assert_eq!(parse_line("(1.0) vcan0 11#00"), Err(LogError::Id));
        assert_eq!(parse_line("(1.0) vcan0 +80#00"), Err(LogError::Id));
        assert_eq!(parse_line("(1.0) vcan0 -0000080#00"), Err(LogError::Id));
        assert_eq!(parse_line("(1.0) vcan0 110#0"), Err(LogError::Data));
        assert_eq!(parse_line("(1.0) vcan0 110#zz"), Err(LogError::Data));
        assert_eq!(
            parse_line("(1.0) vcan0 110#001122334455667788"),
            Err(LogError::Data)
        );
    }
}
