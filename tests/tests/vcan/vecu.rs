//! The virtual ECU on a real vcan bus, without the daemon: its sensor frames arrive at their
//! DBC cycle times, all E2E-valid, and with no heartbeat its actuators stay passive.

use chassis_tests::{Vcan, repo_root, vecu_command, workspace_bin};

#[test]
fn vecu_publishes_every_sensor_message_at_its_cycle_time_with_valid_e2e() {
    let bus = Vcan::new("vecu-alone");
    let cap = bus.capture();
    let out_dir = bus.dir.join("vecu");
    // 2 s of the seed 001 half car, real time.
    let scenario = bus.dir.join("short.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"vecu alone\"\nvehicle = \"{}\"\nroad = \"{}\"\nduration_s = 2.0\n",
            repo_root()
                .join("configs/vehicles/seed001_half.toml")
                .display(),
            repo_root()
                .join("configs/roads/seed001_bump.toml")
                .display()
        ),
    )
    .unwrap();
    let st = vecu_command(
        &bus,
        &workspace_bin("vecu"),
        "realtime",
        &scenario,
        &out_dir,
    )
    .status()
    .unwrap();
    assert!(st.success(), "vecu failed: {st}");
    let lines = cap.stop();
    let capture = bus.dir.join("capture.log");
    std::fs::write(&capture, lines.join("\n") + "\n").unwrap();

    // Frame counts per message over the 2 s run: 2 s / cycle time (1000 steps of 2 ms).
    let count = |id: &str| {
        lines
            .iter()
            .filter(|l| l.contains(&format!(" {id}#")))
            .count()
    };
    let expect = [
        ("110", 1000),
        ("111", 1000),
        ("112", 1000),
        ("113", 400),
        ("114", 400),
        ("115", 200),
        ("116", 100),
        ("080", 1000),
        ("120", 200),
    ];
    for (id, n) in expect {
        assert_eq!(count(id), n, "frames of {id}");
    }

    let out = std::process::Command::new(workspace_bin("chassis-can"))
        .args(["decode", "--strict", "--summary"])
        .arg(&capture)
        .output()
        .unwrap();
    let summary = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{summary}");
    eprintln!("vecu alone: {}", summary.trim());

    // No daemon: the actuator ECU never left Init, and the truth log covers the whole run.
    let act = std::fs::read_to_string(out_dir.join("actuator.csv")).unwrap();
    assert!(
        act.lines()
            .skip(1)
            .all(|l| l.split(',').nth(1) == Some("Init"))
    );
    let truth = std::fs::read_to_string(out_dir.join("truth.csv")).unwrap();
    assert_eq!(truth.lines().count(), 1 + 1000);
    // The truth log carries the actuator ECU's state per step: Init, no heartbeat, and no
    // force command ever (its age is NaN); the summary counts no command steps.
    let header: Vec<&str> = truth.lines().next().unwrap().split(',').collect();
    let state = header.iter().position(|c| *c == "ecu_state").unwrap();
    let age = header
        .iter()
        .position(|c| *c == "ecu_command_age_s")
        .unwrap();
    for l in truth.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!((f[state], f[age]), ("Init", "NaN"), "{l}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 1000);
    assert_eq!(summary["commands"]["steps"], 0);
    assert!(out_dir.join("metrics.json").exists());
}
