//! vecu and chassisd in real time over vcan (vecu `--clock realtime`, chassisd `monotonic`):
//! how many plant steps found no fresh force command (missing, or older than one period), and
//! the ride metrics against the lockstep run of the same engine (`chassisd-sim`, which equals
//! lockstep over vcan: `lockstep.rs`). And chassisd killed with SIGKILL mid-run: the actuator
//! ECU goes passive within the heartbeat timeout.

use std::process::{Command, Stdio};

use chassis_tests::{
    Vcan, daemon_config, daemon_status, environment, read_json, repo_root, spawn_daemon_with,
    timing_bin, vecu_command, workspace_bin,
};

/// Heartbeat timeout of vecu's actuator ECU: 5 CHASSISD_STATUS cycles of 2 ms (the default of
/// `--heartbeat-timeout-cycles`).
const HEARTBEAT_TIMEOUT_S: f64 = 0.010;
/// The plant step at 500 Hz.
const STEP_S: f64 = 0.002;

/// The seed 001 full car over its bump, for `duration_s`, written with absolute paths.
fn scenario(bus: &Vcan, duration_s: f64) -> std::path::PathBuf {
    scenario_from(
        bus,
        "seed001_full_bump.toml",
        "duration_s = 8.0",
        duration_s,
    )
}

/// Scenario `file` with `duration` (its duration line) set to `duration_s`.
fn scenario_from(bus: &Vcan, file: &str, duration: &str, duration_s: f64) -> std::path::PathBuf {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("configs/scenarios").join(file))
        .unwrap()
        .replace(
            "\"../vehicles/",
            &format!("\"{}/configs/vehicles/", root.display()),
        )
        .replace(
            "\"../roads/",
            &format!("\"{}/configs/roads/", root.display()),
        )
        .replace(duration, &format!("duration_s = {duration_s}"));
    assert!(text.contains(&format!("duration_s = {duration_s}")));
    let p = bus.dir.join(format!("scenario-{duration_s}s-{file}"));
    std::fs::write(&p, text).unwrap();
    p
}

fn monotonic_config(bus: &Vcan) -> std::path::PathBuf {
    daemon_config(
        bus,
        "lockstep-vcan.toml",
        &[("clock = \"can-sync\"", "clock = \"monotonic\"")],
    )
}

#[test]
#[allow(clippy::too_many_lines)]
fn in_real_time_commands_arrive_every_period_and_the_ride_matches_lockstep() {
    let bus = Vcan::new("realtime");
    let cfg = monotonic_config(&bus);
    let scenario = scenario(&bus, 20.0);
    eprintln!(
        "real time: {} and {}",
        timing_bin("vecu").display(),
        timing_bin("chassisd").display()
    );
    let mut daemon = spawn_daemon_with(&bus, &timing_bin("chassisd"), &cfg, "chassisd.log");
    let out = bus.dir.join("vecu");
    let v = vecu_command(&bus, &timing_bin("vecu"), "realtime", &scenario, &out)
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
    let summary = read_json(&out.join("summary.json"));
    let c = &summary["commands"];
    let (steps, late) = (c["steps"].as_u64().unwrap(), c["late"].as_u64().unwrap());
    #[allow(clippy::cast_precision_loss)]
    let late_pct = 100.0 * late as f64 / steps as f64;
    eprintln!(
        "real time ({}): {steps} steps with commands, {late} without a fresh force command \
         ({late_pct:.3} %), command age p50 {:.3} ms p99 {:.3} ms max {:.3} ms; vecu steps late {}",
        environment(),
        c["age_p50_s"].as_f64().unwrap() * 1e3,
        c["age_p99_s"].as_f64().unwrap() * 1e3,
        c["age_max_s"].as_f64().unwrap() * 1e3,
        summary["late_steps"]
    );
    // The same scenario and daemon configuration in lockstep (the in-process engine).
    let lock_dir = bus.dir.join("lockstep");
    let sim = Command::new(workspace_bin("chassisd-sim"))
        .arg("--config")
        .arg(&cfg)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--out")
        .arg(&lock_dir)
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let rt = read_json(&out.join("metrics.json"));
    let lock = read_json(&lock_dir.join("metrics.json"));
    let mut rows = Vec::new();
    for key in [
        "peak_accel_mps2",
        "rms_accel_mps2",
        "weighted_rms_mps2",
        "vdv_mps175",
        "peak_heave_m",
    ] {
        rows.push((
            format!("ride.{key}"),
            rt["ride"][key].as_f64().unwrap(),
            lock["ride"][key].as_f64().unwrap(),
        ));
    }
    for (i, (a, b)) in rt["corners"]
        .as_array()
        .unwrap()
        .iter()
        .zip(lock["corners"].as_array().unwrap())
        .enumerate()
    {
        for key in ["travel_rms_m", "tire_deflection_rms_m", "force_rms_n"] {
            rows.push((
                format!("corners[{i}].{key}"),
                a[key].as_f64().unwrap(),
                b[key].as_f64().unwrap(),
            ));
        }
    }
    let mut worst = (String::new(), 0.0f64);
    eprintln!("real time vs lockstep ({}):", environment());
    for (name, a, b) in &rows {
        let rel = (a - b).abs() / b.abs().max(1e-12);
        eprintln!(
            "  {name:32} {a:12.6} {b:12.6} {:+7.2} %",
            100.0 * (a - b) / b
        );
        if rel > worst.1 {
            worst = (name.clone(), rel);
        }
    }
    eprintln!("  worst: {} {:.2} %", worst.0, worst.1 * 100.0);

    assert!(steps >= 9_900, "commands in only {steps} steps of 10000");
    #[allow(clippy::cast_precision_loss)]
    let plant_late_pct = 100.0 * summary["late_steps"].as_f64().unwrap() / steps as f64;
    if environment() == "native" || plant_late_pct < 1.0 {
        // A machine that paces the plant (vecu itself late in < 1 % of its steps). Natively
        // the loop meets 500 Hz: < 0.1 %. Under emulation (QEMU TCG) both processes and the
        // kernel's vcan run on translated code and are descheduled for milliseconds at a
        // time; 5 % still shows a loop that keeps its rate (a burst, a drift or a stalled
        // tick exceeds it by far).
        let bound = if environment() == "vm" { 5.0 } else { 0.1 };
        assert!(
            late_pct < bound,
            "{late_pct:.3} % of steps without a fresh command (bound {bound} %)"
        );
        // One period of transport delay (sensors of step k act at step k+1 or k+2 instead of
        // k) changes an 8 Hz-band ride by a few per cent; more means commands went missing.
        assert!(worst.1 < 0.05, "real time differs from lockstep: {worst:?}");
    } else {
        // The emulated machine could not pace the plant itself at 500 Hz: a figure of how
        // late commands are is then one of the machine, not of chassisd. What still holds:
        // the daemon answered throughout, and at its own rate most of the time (the median
        // command age within one period plus the plant's step).
        eprintln!(
            "real time ({}): NOT a real-time measurement: vecu itself was late in {plant_late_pct:.1} % \
             of its steps (the machine cannot pace 500 Hz); only the loose checks apply",
            environment()
        );
        let p50 = c["age_p50_s"].as_f64().unwrap();
        assert!(
            p50 <= 2.0 * STEP_S,
            "median command age {:.3} ms",
            p50 * 1e3
        );
    }
}

/// The actuator ECU's log (vecu's `truth.csv`) of a run in which chassisd is killed with
/// SIGKILL once it has been Active for a while; `None` when it never was (a machine that cannot
/// run the loop at its rate).
struct KillRun {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    killed: bool,
}

impl KillRun {
    fn col(&self, n: &str) -> usize {
        self.header.iter().position(|c| c == n).unwrap()
    }
    fn f(&self, r: usize, c: usize) -> f64 {
        self.rows[r][c].parse().unwrap()
    }
}

fn kill_run(name: &str, lockstep: bool) -> KillRun {
    let bus = Vcan::new(name);
    let (cfg, clock) = if lockstep {
        let c = daemon_config(
            &bus,
            "lockstep-vcan.toml",
            &[(
                "clock = \"can-sync\"",
                "clock = \"can-sync\"\nsync_timeout_ms = 2000",
            )],
        );
        (c, "lockstep")
    } else {
        (monotonic_config(&bus), "realtime")
    };
    // Continuous excitation (ISO 8608 class C), so the skyhook commands forces all along.
    let scenario = scenario_from(&bus, "faults_full_iso_c.toml", "duration_s = 2.0", 4.0);
    let mut daemon = spawn_daemon_with(&bus, &timing_bin("chassisd"), &cfg, "chassisd.log");
    let out = bus.dir.join("vecu");
    let mut vecu = vecu_command(&bus, &timing_bin("vecu"), clock, &scenario, &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Mid-run: Active for 0.5 s of the loop's ticks (250 at 500 Hz).
    let mut active_since = None;
    let mut killed = false;
    while vecu.try_wait().unwrap().is_none() {
        let st = daemon_status(&cfg);
        let ticks = st["ticks"].as_u64().unwrap_or(0);
        if st["mode"] == "Active" {
            let since = *active_since.get_or_insert(ticks);
            if ticks >= since + 250 {
                let k = Command::new("kill")
                    .args(["-KILL", &daemon.id().to_string()])
                    .status()
                    .unwrap();
                assert!(k.success());
                killed = true;
                break;
            }
        } else {
            active_since = None;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if !killed {
        let _ = daemon.kill();
    }
    let _ = daemon.wait();
    let v = vecu.wait_with_output().unwrap();
    assert!(
        v.status.success(),
        "vecu failed: {}",
        String::from_utf8_lossy(&v.stderr)
    );
    let text = std::fs::read_to_string(out.join("truth.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    KillRun {
        header,
        rows,
        killed,
    }
}

/// Checks a run with the kill: the actuators follow the daemon until its heartbeat stops and
/// are passive from the first step after the heartbeat timeout on, for good. `strict`: that
/// step is at most one nominal step after the timeout (else: one step vecu actually took).
fn assert_passive_after_kill(name: &str, k: &KillRun, strict: bool) {
    let (state, clock, last_hb, force) = (
        k.col("ecu_state"),
        k.col("ecu_clock_s"),
        k.col("ecu_last_heartbeat_s"),
        k.col("actuator_force_n_fl"),
    );
    let rows = &k.rows;
    // The last switch to PassiveHeartbeatLost (an emulated machine may stall the daemon for
    // longer than the timeout before the kill too: counted, and recovered from).
    let lost = rows
        .iter()
        .rposition(|r| r[state] != "PassiveHeartbeatLost")
        .expect("the actuator ECU never followed the daemon")
        + 1;
    assert!(
        lost < rows.len(),
        "{name}: the actuator ECU never noticed the lost heartbeat"
    );
    let earlier = rows[..lost]
        .windows(2)
        .filter(|w| w[0][state] != "PassiveHeartbeatLost" && w[1][state] == "PassiveHeartbeatLost")
        .count();
    let before = lost - 1;
    assert!(
        rows[before][state] == "Normal" || rows[before][state] == "PassiveInvalidCommand",
        "{name}: before the loss: {}",
        rows[before][state]
    );
    // It followed the daemon (forces applied) until the loss.
    assert!(
        (lost.saturating_sub(100)..lost).any(|r| k.f(r, force).abs() > 1.0),
        "{name}: no actuator force before the kill"
    );
    let gap = k.f(lost, clock) - k.f(lost, last_hb);
    let before_gap = k.f(before, clock) - k.f(before, last_hb);
    let interval = k.f(lost, clock) - k.f(before, clock);
    eprintln!(
        "{name} ({}): passive at t = {:.3} s, {:.3} ms after the last heartbeat (timeout {:.0} ms \
         + one step {:.0} ms); the step before {:.3} ms after it; that step took {:.3} ms; \
         {earlier} heartbeat losses before the kill",
        environment(),
        k.f(lost, 0),
        gap * 1e3,
        HEARTBEAT_TIMEOUT_S * 1e3,
        STEP_S * 1e3,
        before_gap * 1e3,
        interval * 1e3
    );
    // The first poll after the timeout went passive: the one before was within it...
    assert!(
        gap > HEARTBEAT_TIMEOUT_S && before_gap <= HEARTBEAT_TIMEOUT_S + 1e-9,
        "{name}: passive {:.3} ms after the last heartbeat, the step before {:.3} ms",
        gap * 1e3,
        before_gap * 1e3
    );
    // ...so the time to passive is the timeout plus at most one step.
    let step = if strict { STEP_S } else { interval.max(STEP_S) };
    assert!(
        gap <= HEARTBEAT_TIMEOUT_S + step + 1e-9,
        "{name}: passive only {:.3} ms after the last heartbeat",
        gap * 1e3
    );
    assert!(strict || environment() == "vm" || earlier == 0);
    // Passive for the rest of the run: zero force, and the heartbeat never came back.
    for r in &rows[lost..] {
        assert_eq!(r[state], "PassiveHeartbeatLost");
        assert!(
            r[force].parse::<f64>().unwrap().abs() < 1e-9,
            "{name}: force {} at t = {}",
            r[force],
            r[0]
        );
        assert_eq!(r[last_hb], rows[lost][last_hb]);
    }
}

#[test]
fn chassisd_killed_mid_run_in_lockstep_leaves_the_actuators_passive_within_the_timeout() {
    // Lockstep: the actuator ECU judges the heartbeat on the plant's clock, so the figure is
    // exact on any machine; vecu stops waiting for the dead daemon after three SYNCs.
    let k = kill_run("kill-lockstep", true);
    assert!(k.killed, "the daemon was never Active for 0.5 s");
    assert_passive_after_kill("SIGKILL in lockstep", &k, true);
}

#[test]
fn chassisd_killed_mid_run_in_real_time_leaves_the_actuators_passive_within_the_timeout() {
    let k = kill_run("kill-realtime", false);
    if !k.killed {
        // Only an emulated machine too slow for two 500 Hz processes gets here: the daemon's
        // inputs time out over and over and it never stays Active. What must hold even then:
        // no actuation without a valid heartbeat.
        assert_eq!(environment(), "vm", "the daemon was never Active for 0.5 s");
        let (hb, force) = (k.col("ecu_heartbeat_ok"), k.col("actuator_force_n_fl"));
        for (i, r) in k.rows.iter().enumerate() {
            if r[hb] == "0" {
                assert!(
                    k.f(i, force).abs() < 1e-9,
                    "force without heartbeat at {}",
                    r[0]
                );
            }
        }
        eprintln!(
            "SIGKILL in real time (vm): NOT measured: the emulated machine cannot run the loop at \
             500 Hz (the daemon never stayed Active for 0.5 s); checked only that no force was \
             applied without a valid heartbeat"
        );
        return;
    }
    // The step vecu took at the timeout is nominal natively; under emulation it may stall.
    assert_passive_after_kill("SIGKILL in real time", &k, environment() == "native");
}
