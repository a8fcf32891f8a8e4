//! `chassis-can decode` on logs that hold nothing usable: never a silent success, every bad
//! line counted once with a bounded, escaped echo, and the lines after it still decoded.

use std::process::Command;

use chassis_can::e2e::E2eSender;
use chassis_can::messages::{BODY_IMU, BodyImu};

fn decode(name: &str, bytes: &[u8], args: &[&str]) -> (Option<i32>, String, String) {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("decode-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_chassis-can"))
        .arg("decode")
        .args(args)
        .arg(&path)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// A genuine BODY_IMU frame with counter `k`, as `candump -L` writes it.
fn good_line(k: u64) -> String {
    let imu = BodyImu {
        heave_accel: 0.1,
        pitch_rate: 0.0,
        roll_rate: 0.0,
        long_accel: 0.0,
    };
    let mut tx = E2eSender::new();
    let frames: Vec<_> = (0..=k).map(|_| tx.encode(&imu).unwrap()).collect();
    let hex: String = frames[frames.len() - 1]
        .as_slice()
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect();
    format!("({}.000000) vcan0 {:03X}#{hex}", 1000 + k, BODY_IMU.id)
}

#[test]
fn an_empty_or_wholly_unreadable_log_is_not_a_success() {
    for (name, bytes) in [
        ("empty.log", b"".to_vec()),
        ("blank.log", b"\n\n  \n".to_vec()),
        (
            "asc.log",
            b"date Mon Dec 21 10:00:00 2026\nbase hex timestamps absolute\n".to_vec(),
        ),
    ] {
        for args in [&[][..], &["--strict"][..], &["--csv"][..]] {
            let (code, _, err) = decode(name, &bytes, args);
            assert_eq!(code, Some(1), "{name} {args:?}: {err}");
            assert!(err.contains("no CAN frame"), "{name}: {err}");
        }
    }
}

#[test]
fn a_line_that_is_not_utf8_is_one_unreadable_line_and_the_rest_is_decoded() {
    let mut bytes = format!("{}\n", good_line(0)).into_bytes();
    bytes.extend_from_slice(b"(1.0) vcan0 \xff\xfe#00\x07\x1b[31m\n");
    bytes.extend_from_slice(format!("{}\n", good_line(1)).as_bytes());
    let (code, out, err) = decode("utf8.log", &bytes, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("2 frames: 2 E2E-valid"), "{out}");
    assert!(out.contains("1 unreadable lines"), "{out}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one message for the one bad line: {err}");
    assert!(
        lines[0].contains(":2: unreadable line (not UTF-8)"),
        "{err}"
    );
    assert!(
        !err.contains('\u{1b}'),
        "control bytes are escaped: {err:?}"
    );
    let (code, _, _) = decode("utf8.log", &bytes, &["--strict"]);
    assert_eq!(code, Some(1), "--strict fails on the unreadable line");
}

#[test]
fn a_long_unreadable_line_is_echoed_bounded() {
    let long = "x".repeat(1_000_000);
    let bytes = format!("{}\n{long}\n", good_line(0)).into_bytes();
    let (code, _, err) = decode("long.log", &bytes, &[]);
    assert_eq!(code, Some(0));
    assert!(err.len() < 400, "{} bytes of error", err.len());
    assert!(err.contains("1000000 bytes in all"), "{err}");
}
