//! The demo's bus part (`scripts/demo --inner`) on a shortened copy of the demo scenario: vecu
//! and chassisd over vcan with `candump -l` running; the capture decodes completely with
//! cantools and `chassis.dbc`, and `chassis-can decode` finds every frame E2E-valid except the
//! injected fault's (a burst of RIDE_HEIGHT frames with a wrong CRC, and — when the burst took
//! less than the message's timeout on the capture's clock — the counter jump of the first good
//! frame after it; after a longer gap that frame starts the message again).

use std::path::Path;
use std::process::Command;

use chassis_tests::{python, repo_root, workspace_bin};

#[test]
fn demo_capture_decodes_and_only_the_injected_fault_is_invalid() {
    let root = repo_root();
    let dir = std::env::temp_dir().join(format!("chassis-demo-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The demo scenario, shortened: 3 s over the bump with the CRC fault at 1.0–1.05 s, and
    // without the stop (which needs the whole run).
    let full = std::fs::read_to_string(root.join("configs/scenarios/demo_full_car.toml")).unwrap();
    let braking = full.find("[braking]").expect("demo scenario brakes");
    let braking_end = braking + full[braking..].find("\n\n").expect("end of [braking]");
    let text = format!("{}{}", &full[..braking], &full[braking_end..])
        .replace("duration_s = 18.0", "duration_s = 3.0")
        .replace("start_s = 8.0", "start_s = 1.0")
        .replace("end_s = 8.05", "end_s = 1.05")
        .replace("\"../", &format!("\"{}/configs/", root.display()));
    let scenario = dir.join("demo_short.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = dir.join("out");
    let bin_dir = workspace_bin("vecu").parent().unwrap().to_path_buf();
    let run = Command::new(root.join("scripts/demo"))
        .current_dir(&root)
        .arg("--inner")
        .arg("--scenario")
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .env("CHASSIS_BIN_DIR", &bin_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "demo bus part failed:\n{stdout}\n{stderr}\nchassisd log:\n{}",
        std::fs::read_to_string(out.join("chassisd.log")).unwrap_or_default()
    );
    // Live status lines were shown while vecu ran.
    assert!(stdout.contains("[chassisd] mode"), "{stdout}");
    let log = out.join("candump.log");
    assert!(log.exists(), "no capture: {stdout}");

    // cantools decodes every frame.
    let ct = Command::new(python())
        .arg(root.join("scripts/demo_report.py"))
        .arg("capture")
        .arg(root.join("can-dbc/chassis.dbc"))
        .arg(&log)
        .output()
        .unwrap();
    let ct_out = String::from_utf8_lossy(&ct.stdout);
    assert!(
        ct.status.success(),
        "{ct_out}{}",
        String::from_utf8_lossy(&ct.stderr)
    );
    eprintln!("{}", ct_out.trim());

    // chassis-can: every frame valid except the injected fault's.
    let frames = decode(&log);
    let invalid: Vec<&Frame> = frames.iter().filter(|f| !f.valid).collect();
    let rh_in_window: Vec<&Frame> = frames
        .iter()
        .filter(|f| f.name == "RIDE_HEIGHT" && !f.crc_ok)
        .collect();
    eprintln!(
        "capture: {} frames, {} E2E-invalid ({} RIDE_HEIGHT with a bad CRC)",
        frames.len(),
        invalid.len(),
        rh_in_window.len()
    );
    assert!(frames.len() > 3000, "only {} frames", frames.len());
    // 50 ms of a 2 ms message: 25 frames (±1 for where the window edges fall).
    assert!(
        (24..=26).contains(&rh_in_window.len()),
        "{} RIDE_HEIGHT frames with a bad CRC",
        rh_in_window.len()
    );
    for f in &invalid {
        let after_fault = f.name == "RIDE_HEIGHT" && f.crc_ok && f.counter.starts_with("jump");
        assert!(
            f.name == "RIDE_HEIGHT" && (!f.crc_ok || after_fault),
            "unexpected invalid frame: {}",
            f.line
        );
    }
    assert!(invalid.len() <= rh_in_window.len() + 1);
    // The bad frames are one burst in plant time (the domain's clock: the step of the
    // PLANT_SYNC after each frame; the capture's wall-clock stamps say nothing about a lockstep
    // run's time): consecutive steps, inside the fault's 1.0–1.05 s window.
    let steps: Vec<u32> = rh_in_window
        .iter()
        .map(|f| f.step.expect("a PLANT_SYNC follows every sensor frame"))
        .collect();
    let dt_s = 0.002;
    eprintln!(
        "bad-CRC RIDE_HEIGHT frames in plant steps {}..={} ({:.3}..{:.3} s)",
        steps[0],
        steps[steps.len() - 1],
        f64::from(steps[0]) * dt_s,
        f64::from(steps[steps.len() - 1]) * dt_s
    );
    for w in steps.windows(2) {
        assert_eq!(
            w[1],
            w[0] + 1,
            "bad-CRC frames in steps {steps:?}: not one burst"
        );
    }
    for &k in &steps {
        let t = f64::from(k) * dt_s;
        assert!(
            (1.0 - dt_s..1.05 + dt_s).contains(&t),
            "a bad-CRC frame in step {k} ({t} s), outside the fault window"
        );
    }
    // vecu logged the injection with its time.
    let faults = std::fs::read_to_string(out.join("vecu/faults.log")).unwrap();
    assert!(
        faults.contains("corrupt_crc") || faults.contains("CorruptCrc"),
        "{faults}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

struct Frame {
    name: String,
    /// The plant step the frame belongs to: that of the next valid PLANT_SYNC.
    step: Option<u32>,
    crc_ok: bool,
    counter: String,
    valid: bool,
    line: String,
}

fn decode(log: &Path) -> Vec<Frame> {
    let out = Command::new(workspace_bin("chassis-can"))
        .arg("decode")
        .arg(log)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut frames: Vec<Frame> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains(" e2e="))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let field = |k: &str| {
                w.iter()
                    .find_map(|x| x.strip_prefix(k))
                    .unwrap_or_default()
                    .to_string()
            };
            Frame {
                name: w[3].to_string(),
                step: None,
                crc_ok: field("crc=") == "ok",
                counter: field("counter=")
                    .split_once(':')
                    .map(|(_, s)| s.to_string())
                    .unwrap_or_default(),
                valid: field("e2e=") == "valid",
                line: l.to_string(),
            }
        })
        .collect();
    // Each frame belongs to the step of the valid PLANT_SYNC that follows it.
    let mut pending = Vec::new();
    for k in 0..frames.len() {
        if frames[k].name == "PLANT_SYNC" && frames[k].valid {
            let step = frames[k]
                .line
                .split_whitespace()
                .find_map(|x| x.strip_prefix("Step="))
                .and_then(|v| v.parse::<f64>().ok());
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let step = step.map(|v| v as u32);
            for j in pending.drain(..) {
                let f: &mut Frame = &mut frames[j];
                f.step = step;
            }
        } else {
            pending.push(k);
        }
    }
    frames
}
