//! Over a real kernel vcan bus: every DBC message sent by a program on the `socketcan` tokio
//! socket, captured by `candump -L`, decoded by `cantools` with `chassis.dbc` to the values
//! sent, and found E2E-valid by `chassis-can decode` — and a corrupted copy of the capture found
//! invalid frame by frame.
//!
//! Part of the vcan batch (`main.rs`).

use std::fs::File;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use chassis_tests::{Vcan, python, repo_root, workspace_bin};

const PROBE: &str = "7FF#";

fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn data_lines(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.contains(PROBE))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_message_crosses_vcan_and_decodes_with_valid_e2e() {
    eprintln!(
        "vcan environment: {} {}",
        std::env::var("CHASSIS_VCAN").unwrap_or_default(),
        if std::env::var_os("CHASSIS_IN_VM").is_some() {
            "(inside the VM)"
        } else {
            "(native)"
        }
    );
    let bus = Vcan::new("smoke");
    let raw = bus.dir.join("raw.log");
    let mut candump = bus
        .command("stdbuf")
        .args(["-oL", "candump", "-L", bus.iface()])
        .stdout(File::create(&raw).unwrap())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("candump (can-utils) must be installed: scripts/setup installs it");

    // candump is ready once it logs our probe frame.
    wait_for("candump to start", Duration::from_secs(30), || {
        let _ = bus.command("cansend").args([bus.iface(), PROBE]).status();
        std::fs::read_to_string(&raw).is_ok_and(|t| t.contains(PROBE))
    });

    let sent_path = bus.dir.join("sent.json");
    let rounds = 3;
    let status = bus
        .command(workspace_bin("vcan-send-all"))
        .args([
            "--iface",
            bus.iface(),
            "--rounds",
            &rounds.to_string(),
            "--out",
        ])
        .arg(&sent_path)
        .status()
        .unwrap();
    assert!(status.success(), "vcan-send-all failed: {status}");
    let sent: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(&sent_path).unwrap()).unwrap();
    assert_eq!(sent.len(), rounds * chassis_can::messages::ALL.len());

    wait_for(
        "candump to capture every frame",
        Duration::from_secs(30),
        || data_lines(&std::fs::read_to_string(&raw).unwrap_or_default()).len() >= sent.len(),
    );
    let _ = candump.kill();
    let _ = candump.wait();

    let lines = data_lines(&std::fs::read_to_string(&raw).unwrap());
    let capture = bus.dir.join("capture.log");
    std::fs::write(&capture, lines.join("\n") + "\n").unwrap();
    assert_eq!(lines.len(), sent.len(), "frames captured vs sent");

    // The bus carried exactly our bytes, in order.
    for (line, s) in lines.iter().zip(&sent) {
        let frame = chassis_can::candump::parse_line(line).unwrap();
        assert_eq!(u64::from(frame.id), s["id"].as_u64().unwrap(), "{line}");
        let hex: String = frame.payload().iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(hex, s["data"].as_str().unwrap(), "{line}");
    }

    // cantools, reading candump's log with our DBC, finds the values we sent.
    let dbc = repo_root().join("can-dbc/chassis.dbc");
    let out = Command::new(python())
        .arg(repo_root().join("tests/python/decode_log.py"))
        .arg(&dbc)
        .arg(&capture)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cantools decode failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoded: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(decoded.len(), sent.len());
    let mut compared = 0;
    for (d, s) in decoded.iter().zip(&sent) {
        let def = chassis_can::messages::by_name(s["name"].as_str().unwrap()).unwrap();
        assert_eq!(d["name"], s["name"]);
        assert_eq!(
            d["values"]["Counter"].as_f64().unwrap(),
            s["counter"].as_f64().unwrap()
        );
        for (name, v) in s["values"].as_object().unwrap() {
            let sig = def.signal(name).unwrap();
            let theirs = d["values"][name].as_f64().unwrap();
            let ours = v.as_f64().unwrap();
            assert!(
                (theirs - ours).abs() <= sig.resolution() / 2.0 + 1e-9,
                "{}.{name}: sent {ours}, cantools decoded {theirs}",
                def.name
            );
            compared += 1;
        }
    }
    eprintln!(
        "cantools decoded {} frames, {compared} signal values matched",
        decoded.len()
    );

    // chassis-can finds every frame E2E-valid.
    let tool = workspace_bin("chassis-can");
    let out = Command::new(&tool)
        .args(["decode", "--strict"])
        .arg(&capture)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "chassis-can decode --strict failed:\n{text}"
    );
    let n = sent.len();
    assert!(
        text.contains(&format!("{n} frames: {n} E2E-valid, 0 invalid")),
        "{text}"
    );

    // A corrupted copy: a flipped data bit (CRC), a duplicated frame (repeat), a dropped frame.
    // Exactly the first two are invalid; the frame after each lost one is valid, `lost(1)`, as
    // chassisd's receiver takes it.
    let mut corrupted: Vec<String> = Vec::new();
    let mut expect_invalid = Vec::new(); // (index in corrupted log, expected crc, counter_status)
    for (k, line) in lines.iter().enumerate() {
        match k {
            15 => {
                // Flip the lowest bit of the last payload byte (never the CRC byte 0).
                let (head, data) = line.rsplit_once('#').unwrap();
                let mut bytes: Vec<u8> = (0..data.len() / 2)
                    .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                *bytes.last_mut().unwrap() ^= 1;
                let hex: String = bytes.iter().map(|b| format!("{b:02X}")).collect();
                expect_invalid.push((corrupted.len(), "crc"));
                corrupted.push(format!("{head}#{hex}"));
            }
            20 => {
                corrupted.push(line.clone());
                expect_invalid.push((corrupted.len(), "repeat"));
                corrupted.push(line.clone());
            }
            21 => {} // dropped: the next frame of the same message is 2 ahead
            _ => corrupted.push(line.clone()),
        }
    }
    // A frame with a bad CRC counts as lost, like the dropped one: the next frame of the same
    // message, one round later, is 2 ahead (one lost). Indices in the corrupted log: before
    // frame 20 they are unchanged; after 21 one duplicate was added and one frame removed.
    let next_of = |k: usize| {
        let id = chassis_can::candump::parse_line(&lines[k]).unwrap().id;
        (k + 1..lines.len())
            .find(|&j| chassis_can::candump::parse_line(&lines[j]).unwrap().id == id)
            .unwrap()
    };
    let mut expect_lost = Vec::new();
    for lost in [15, 21] {
        let next = next_of(lost);
        assert!(
            next > 21,
            "the test expects the next occurrence after the edits"
        );
        // In the corrupted log: one duplicate added before it, one frame removed.
        expect_lost.push(next);
    }
    let bad_log = bus.dir.join("corrupted.log");
    std::fs::write(&bad_log, corrupted.join("\n") + "\n").unwrap();

    let out = Command::new(&tool)
        .args(["decode", "--csv", "--strict"])
        .arg(&bad_log)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "--strict must fail on a corrupted log"
    );
    let csv = String::from_utf8_lossy(&out.stdout);
    // One verdict per frame (rows are per signal; column 0 is the frame index).
    let mut verdicts: Vec<(String, String, String)> = Vec::new();
    let mut stamps: Vec<(f64, String)> = Vec::new(); // (time_s, message) per frame
    for row in csv.lines().skip(1) {
        let cols: Vec<&str> = row.split(',').collect();
        let frame: usize = cols[0].parse().unwrap();
        if frame == verdicts.len() {
            verdicts.push((
                cols[5].to_string(),
                cols[7].to_string(),
                cols[8].to_string(),
            ));
            stamps.push((cols[1].parse().unwrap(), cols[4].to_string()));
        }
    }
    assert_eq!(verdicts.len(), corrupted.len(), "one verdict per frame");
    let invalid: Vec<usize> = verdicts
        .iter()
        .enumerate()
        .filter(|(_, v)| v.2 != "valid")
        .map(|(i, _)| i)
        .collect();
    let mut expected_idx: Vec<usize> = expect_invalid.iter().map(|e| e.0).collect();
    expected_idx.sort_unstable();
    assert_eq!(
        invalid, expected_idx,
        "exactly the corrupted frames are invalid"
    );
    for (idx, kind) in &expect_invalid {
        let (crc, counter, _) = &verdicts[*idx];
        match *kind {
            "crc" => assert!(crc.starts_with("bad("), "frame {idx}: {crc}"),
            _ => assert_eq!(counter, "repeat", "frame {idx}"),
        }
    }
    for &idx in &expect_lost {
        let (_, counter, e2e) = &verdicts[idx];
        // Judged on the capture's kernel timestamps, as the receiver would: within the
        // message's timeout (3 cycle times) of its last valid frame, one frame lost; after a
        // longer gap the message starts again.
        let (t, name) = &stamps[idx];
        let prev = (0..idx)
            .rev()
            .find(|&j| stamps[j].1 == *name && verdicts[j].2 == "valid")
            .expect("an earlier valid frame of the message");
        let cycle_s = f64::from(chassis_can::messages::by_name(name).unwrap().cycle_time_ms) / 1e3;
        let gap = t - stamps[prev].0;
        let expected = if gap > 3.0 * cycle_s {
            "initial"
        } else {
            "lost(1)"
        };
        eprintln!("frame {idx} ({name}) {gap:.4} s after the last valid one: {counter}");
        assert_eq!(
            (counter.as_str(), e2e.as_str()),
            (expected, "valid"),
            "frame {idx}"
        );
    }
    eprintln!("corrupted copy: frames {expected_idx:?} reported invalid, as injected");
}
