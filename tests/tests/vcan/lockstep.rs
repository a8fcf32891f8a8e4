//! `vecu` and `chassisd` as separate processes in lockstep over a real vcan bus: every plant
//! step is answered, the actuator ECU follows the daemon, the daemon's skyhook lowers the body
//! acceleration below the passive car's, and the run equals the in-process run of the same
//! engine (`chassisd-sim`) to rounding: the bus adds nothing but the DBC's quantisation.
//!
//! With `CHASSIS_BENCH_OUT=<dir>` set, the lockstep rate goes to `<dir>/lockstep.json`.

use std::process::{Command, Stdio};

use chassis_tests::{
    Vcan, compare_json, daemon_config, environment, read_json, repo_root, spawn_daemon_with,
    timing_bin, vecu_command, workspace_bin,
};

/// Relative agreement required between the run over vcan and the in-process run.
const EQUAL_REL: f64 = 1e-9;

#[test]
#[allow(clippy::too_many_lines)]
fn vecu_and_chassisd_close_the_loop_in_lockstep_and_equal_the_in_process_run() {
    let bus = Vcan::new("lockstep");
    let root = repo_root();
    // The daemon's wall-clock SYNC watchdog: under emulation (the VM) two processes in
    // lockstep can be descheduled for long stretches; allow for it.
    let cfg_path = daemon_config(
        &bus,
        "lockstep-vcan.toml",
        &[(
            "clock = \"can-sync\"",
            "clock = \"can-sync\"\nsync_timeout_ms = 2000",
        )],
    );
    let mut daemon = spawn_daemon_with(&bus, &timing_bin("chassisd"), &cfg_path, "chassisd.log");

    let scenario = root.join("configs/scenarios/seed001_full_bump.toml");
    let out = bus.dir.join("vecu");
    let v = vecu_command(&bus, &timing_bin("vecu"), "lockstep", &scenario, &out)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let vecu_err = String::from_utf8_lossy(&v.stderr);
    let _ = Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status();
    let st = daemon.wait().unwrap();
    assert!(v.status.success(), "vecu failed: {vecu_err}");
    assert!(st.success(), "chassisd exit {st}");
    assert!(
        !vecu_err.contains("no answer to SYNC"),
        "a step went unanswered: {vecu_err}"
    );
    assert!(vecu_err.contains("4000 steps"), "{vecu_err}");

    // The actuator ECU followed the daemon for (nearly) the whole run: only the arming time at
    // the start (inputs valid for arm_ms before Active) is passive.
    let act = std::fs::read_to_string(out.join("actuator.csv")).unwrap();
    let rows: Vec<&str> = act.lines().skip(1).collect();
    let normal = rows
        .iter()
        .filter(|l| l.split(',').nth(1) == Some("Normal"))
        .count();
    assert!(
        normal * 100 >= rows.len() * 95,
        "Normal in {normal} of {} steps",
        rows.len()
    );

    // Skyhook over CAN against the passive car in-process, same scenario, truth metrics.
    let passive_dir = bus.dir.join("passive");
    let p = Command::new(workspace_bin("chassis-sim"))
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&passive_dir)
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let over_can = read_json(&out.join("metrics.json"));
    let passive = read_json(&passive_dir.join("metrics.json"));
    let peak = |m: &serde_json::Value| m["ride"]["peak_accel_mps2"].as_f64().unwrap();
    let wk = |m: &serde_json::Value| m["ride"]["weighted_rms_mps2"].as_f64().unwrap();
    eprintln!(
        "lockstep over vcan: skyhook peak {:.3} m/s², Wk RMS {:.3}; passive in-process {:.3}, {:.3}; actuator Normal {normal}/{}",
        peak(&over_can),
        wk(&over_can),
        peak(&passive),
        wk(&passive),
        rows.len()
    );
    assert!(peak(&over_can) < peak(&passive));
    assert!(wk(&over_can) < wk(&passive));
    let forces: Vec<f64> = over_can["corners"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["force_peak_n"].as_f64().unwrap())
        .collect();
    assert!(
        forces.iter().all(|f| *f > 0.0 && *f <= 3000.0),
        "forces {forces:?}"
    );

    // The same daemon configuration and scenario with the daemon's engine in-process.
    let inproc_dir = bus.dir.join("inproc");
    let sim = Command::new(workspace_bin("chassisd-sim"))
        .arg("--config")
        .arg(&cfg_path)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--out")
        .arg(&inproc_dir)
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let inproc = read_json(&inproc_dir.join("metrics.json"));
    let diffs = compare_json(&over_can, &inproc, &["controller"])
        .unwrap_or_else(|e| panic!("metrics differ in shape or text: {e}"));
    let worst = diffs
        .iter()
        .max_by(|a, b| a.relative.total_cmp(&b.relative))
        .unwrap();
    eprintln!(
        "lockstep over vcan vs in-process engine: {} metrics, worst relative difference {:.3e} ({}: {} vs {})",
        diffs.len(),
        worst.relative,
        worst.path,
        worst.a,
        worst.b
    );
    assert!(diffs.len() > 30, "{} metrics compared", diffs.len());
    let bad: Vec<_> = diffs.iter().filter(|d| d.relative > EQUAL_REL).collect();
    assert!(
        bad.is_empty(),
        "metrics differ beyond {EQUAL_REL}: {bad:#?}"
    );

    // The truth logs agree step by step too (the plant's columns; the ECU's clock columns
    // differ by design: before step 0 the daemon already sent heartbeats over the bus).
    let truth = |d: &std::path::Path| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(d.join("truth.csv")).unwrap();
        let plant_columns = text
            .lines()
            .next()
            .unwrap()
            .split(',')
            .position(|c| c == "ecu_state")
            .expect("the actuator ECU's columns");
        text.lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .take(plant_columns)
                    .map(|x| x.parse().unwrap())
                    .collect()
            })
            .collect()
    };
    let (a, b) = (truth(&out), truth(&inproc_dir));
    assert_eq!(a.len(), b.len());
    let mut worst_row = (0usize, 0usize, 0.0f64);
    for (k, (ra, rb)) in a.iter().zip(&b).enumerate() {
        for (j, (x, y)) in ra.iter().zip(rb).enumerate() {
            let d = (x - y).abs() / x.abs().max(y.abs()).max(1e-12);
            if d > worst_row.2 {
                worst_row = (k, j, d);
            }
        }
    }
    eprintln!(
        "truth logs: {} steps, worst relative difference {:.3e} (step {}, column {})",
        a.len(),
        worst_row.2,
        worst_row.0,
        worst_row.1
    );
    assert!(worst_row.2 <= EQUAL_REL, "truth logs differ: {worst_row:?}");

    // Lockstep rate, for scripts/bench.
    let summary = read_json(&out.join("summary.json"));
    let ticks = summary["steps"].as_u64().unwrap();
    let seconds = summary["wall_s"].as_f64().unwrap();
    #[allow(clippy::cast_precision_loss)]
    let ticks_per_s = ticks as f64 / seconds;
    let rate = over_can["loop_rate_hz"].as_f64().unwrap();
    // Which build ran (the newer of release and the tests' profile: `timing_bin`).
    let build = if timing_bin("vecu").starts_with(chassis_tests::target_dir().join("release")) {
        "release"
    } else {
        "debug"
    };
    eprintln!(
        "lockstep rate ({}, {build} build): {ticks} ticks in {seconds:.2} s = {ticks_per_s:.0} ticks/s, {:.2}× real time at {rate} Hz",
        environment(),
        ticks_per_s / rate
    );
    if let Some(dir) = std::env::var_os("CHASSIS_BENCH_OUT") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        let doc = serde_json::json!({
            "ticks": ticks,
            "seconds": seconds,
            "ticks_per_s": ticks_per_s,
            "loop_rate_hz": rate,
            "realtime_factor": ticks_per_s / rate,
            "environment": environment(),
            "build": build,
            "scenario": over_can["scenario"],
        });
        std::fs::write(
            dir.join("lockstep.json"),
            serde_json::to_string_pretty(&doc).unwrap() + "\n",
        )
        .unwrap();
    }
}
