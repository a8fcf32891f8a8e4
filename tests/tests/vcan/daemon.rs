//! chassisd over a real kernel vcan bus, driven by the scripted `sensor-source`, captured with
//! `candump` (error frames included) and judged from the capture, the status socket and the
//! daemon's log:
//! - Standby until every required input is valid, then Active; commands at the loop rate;
//!   the heartbeat's counter increments by one per frame;
//! - bad-CRC frames with tempting values never change a command; a stopped sensor degrades
//!   within its timeout plus one period; an injected bus-off error frame is logged, makes a
//!   safe stop and is recovered; interface down is a safe stop, Active again when it is back;
//! - SIGTERM: the safe command set with a SafeStop heartbeat, exit 0;
//! - a catalogue of bad configurations: exit 78, one line naming the problem, nothing on the bus.
//!
//! Timing bounds are strict natively and looser inside the emulated VM; the measured figures
//! are printed either way. Part of the vcan batch (`main.rs`).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use chassis_can::Message;
use chassis_can::candump::parse_line;
use chassis_can::e2e::inspect;
use chassis_can::messages::{self, AbsCmd, ActuatorForceCmd, AirValveCmd, ChassisdStatus, Mode};
use chassis_tests::{Vcan, repo_root, workspace_bin};

const PROBE: &str = "7FF#";

fn in_vm() -> bool {
    std::env::var_os("CHASSIS_IN_VM").is_some()
}

fn wait_for(what: &str, limit: Duration, done: impl FnMut() -> bool) {
    wait_every(what, limit, Duration::from_millis(20), done);
}

fn wait_every(what: &str, limit: Duration, every: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}"
        );
        std::thread::sleep(every);
    }
}

/// The loop rate of these tests: 500 Hz natively; 100 Hz in the emulated VM, which cannot
/// run a 500 Hz loop beside a 1 kHz sensor source and candump (it reached about 250 Hz).
fn loop_rate() -> u32 {
    if in_vm() { 100 } else { 500 }
}

fn period_ms() -> f64 {
    1000.0 / f64::from(loop_rate())
}

/// A `candump -L` capture of data and error frames, kept through interface down/up.
struct Capture {
    child: Child,
    path: PathBuf,
}

/// A local scratch directory: inside the VM the repository is a slow 9p share, so
/// high-volume files (captures, tick records) and Unix sockets go to the guest's tmpfs.
fn local_dir(bus: &Vcan) -> PathBuf {
    let base = std::env::var_os("TMPDIR").map_or_else(std::env::temp_dir, PathBuf::from);
    let name = bus.dir.file_name().unwrap().to_owned();
    let dir = base.join("chassis-vcan").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The heavy tests run one at a time: two loops plus their sensor sources at once
/// would overload the emulated VM and test the VM instead of the daemon.
static HEAVY: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn heavy() -> std::sync::MutexGuard<'static, ()> {
    HEAVY
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Capture {
    fn start(bus: &Vcan, name: &str) -> Self {
        let path = local_dir(bus).join(name);
        let child = bus
            .command("stdbuf")
            .args(["-oL", "candump", "-D", "-L", "-r", "4194304"])
            .arg(format!("{},0:0,#FFFFFFFF", bus.iface()))
            .stdout(File::create(&path).unwrap())
            .stderr(Stdio::null())
            .spawn()
            .expect("candump (can-utils) must be installed: scripts/setup installs it");
        wait_for("candump to start", Duration::from_secs(30), || {
            let _ = bus.command("cansend").args([bus.iface(), PROBE]).status();
            std::fs::read_to_string(&path).is_ok_and(|t| t.contains(PROBE))
        });
        Self { child, path }
    }

    fn text(&self) -> String {
        std::fs::read_to_string(&self.path).unwrap_or_default()
    }

    fn stop(mut self) -> Vec<Frame> {
        std::thread::sleep(Duration::from_millis(200));
        let _ = self.child.kill();
        let _ = self.child.wait();
        frames(&self.text())
    }
}

#[derive(Debug, Clone)]
struct Frame {
    t: f64,
    id: u32,
    error: bool,
    data: Vec<u8>,
}

fn frames(text: &str) -> Vec<Frame> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.contains(PROBE))
        .filter_map(|l| parse_line(l).ok())
        .map(|f| Frame {
            t: f.time_s,
            id: f.id,
            error: f.error_frame,
            data: f.payload().to_vec(),
        })
        .collect()
}

fn is(f: &Frame, def: &chassis_can::MessageDef) -> bool {
    !f.error && f.id == u32::from(def.id)
}

fn hb(f: &Frame) -> ChassisdStatus {
    ChassisdStatus::decode(&f.data).expect("heartbeat decodes")
}

fn status_socket(bus: &Vcan) -> PathBuf {
    // Unix sockets need a local filesystem: the VM's TMPDIR is a guest tmpfs.
    local_dir(bus).join("status.sock")
}

/// Input timeout in cycle times (the per-tick inputs' cycle is the loop period).
const TIMEOUT_CYCLES: u32 = 5;

fn write_config(bus: &Vcan, name: &str, socket: &Path, extra: &str) -> PathBuf {
    let root = repo_root();
    let text = format!(
        r#"
[can]
interface = "{iface}"
bitrate = 1000000

[loop]
rate_hz = {rate}
clock = "monotonic"
[loop.realtime]
priority = 50

[vehicle]
file = "{root}/configs/vehicles/seed001_full.toml"

[suspension]
law = "skyhook"
skyhook_file = "{root}/configs/controllers/skyhook_active.toml"

[supervisor]
arm_ms = 100
safestop_hold_ms = 200
bus_off_recovery_ms = 300

[limits]
force_max_n = 3000.0
force_slew_n_per_ms = 500.0
stale_input_ms = 100.0

[timeouts]
cycles = {cycles}
max_age_ms = {max_age}

[telemetry]
status_socket = "{socket}"
record_file = "{dir}/ticks.csv"
{extra}
"#,
        iface = bus.iface(),
        root = root.display(),
        socket = socket.display(),
        dir = local_dir(bus).display(),
        rate = loop_rate(),
        cycles = TIMEOUT_CYCLES,
        max_age = if in_vm() { 60.0 } else { 30.0 },
    );
    let path = bus.dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn start_daemon(bus: &Vcan, config: &Path, log: &Path) -> Child {
    bus.command(workspace_bin("chassisd"))
        .arg("run")
        .arg(config)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(File::create(log).unwrap())
        .spawn()
        .expect("start chassisd")
}

fn terminate(child: &mut Child) -> std::process::ExitStatus {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "chassisd did not stop after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn status(socket: &Path) -> serde_json::Value {
    let out = Command::new(workspace_bin("chassisd"))
        .args(["status", "--json", "--socket"])
        .arg(socket)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "chassisd status failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("status JSON")
}

fn input<'a>(doc: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    doc["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["name"] == name)
        .unwrap()
}

/// Pairs each force command with the heartbeat sent after it in the same tick.
fn ticks(all: &[Frame]) -> Vec<(f64, ActuatorForceCmd, ChassisdStatus)> {
    let mut out = Vec::new();
    let mut pending: Option<(f64, ActuatorForceCmd)> = None;
    for f in all {
        if is(f, &messages::ACTUATOR_FORCE_CMD) {
            pending = Some((f.t, ActuatorForceCmd::decode(&f.data).unwrap()));
        } else if is(f, &messages::CHASSISD_STATUS) {
            if let Some((t, force)) = pending.take() {
                out.push((t, force, hb(f)));
            }
        }
    }
    out
}

fn check_shutdown_safe_set(all: &[Frame]) {
    let last = |def: &chassis_can::MessageDef| {
        all.iter()
            .rev()
            .find(|f| is(f, def))
            .unwrap_or_else(|| panic!("no {} sent", def.name))
    };
    let h = hb(last(&messages::CHASSISD_STATUS));
    assert_eq!(h.mode, Mode::SafeStop, "last heartbeat after SIGTERM");
    let f = ActuatorForceCmd::decode(&last(&messages::ACTUATOR_FORCE_CMD).data).unwrap();
    assert_eq!([f.force_fl, f.force_fr, f.force_rl, f.force_rr], [0.0; 4]);
    let v = AirValveCmd::decode(&last(&messages::AIR_VALVE_CMD).data).unwrap();
    assert_eq!([v.valve_fl, v.valve_fr, v.valve_rl, v.valve_rr], [0.0; 4]);
    let a = AbsCmd::decode(&last(&messages::ABS_CMD).data).unwrap();
    assert!(!(a.abs_active_fl || a.abs_active_fr || a.abs_active_rl || a.abs_active_rr));
}

#[test]
fn daemon_runs_the_loop_over_vcan_and_handles_faults() {
    let vm = in_vm();
    let _one_at_a_time = heavy();
    let bus = Vcan::new("daemon-loop");
    let capture = Capture::start(&bus, "raw.log");
    let socket = status_socket(&bus);
    let config = write_config(&bus, "chassisd.toml", &socket, "");
    let log = bus.dir.join("chassisd.log");
    let mut daemon = start_daemon(&bus, &config, &log);

    // Heartbeats in Standby before any sensor frame.
    wait_for("chassisd heartbeats", Duration::from_secs(30), || {
        frames(&capture.text())
            .iter()
            .filter(|f| is(f, &messages::CHASSISD_STATUS))
            .count()
            > 50
    });
    let sensors = bus
        .command(workspace_bin("sensor-source"))
        .args([
            "--iface",
            bus.iface(),
            "--duration",
            "11",
            "--heave-accel",
            "0.5",
        ])
        .args(["--fault", "bad-crc:BODY_IMU@3.0"])
        .args(["--fault", "bad-crc:BODY_IMU@3.4"])
        .args(["--fault", "bad-crc:BODY_IMU@3.8"])
        .args(["--fault", "stop:RIDE_HEIGHT@5.0-6.0"])
        .args(["--fault", "error-frame:bus-off@7.5"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let mid = status(&socket);
    let human = Command::new(workspace_bin("chassisd"))
        .args(["status", "--socket"])
        .arg(&socket)
        .output()
        .unwrap();
    let human = String::from_utf8_lossy(&human.stdout).to_string();
    let out = sensors.wait_with_output().unwrap();
    assert!(out.status.success(), "sensor-source failed");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let end = status(&socket);
    let code = terminate(&mut daemon);
    let all = capture.stop();
    let log_text = std::fs::read_to_string(&log).unwrap();
    eprintln!("sensor-source: {summary}");
    assert!(
        code.success(),
        "chassisd exit after SIGTERM: {code}\n{log_text}"
    );

    // How late this machine ran the loop (the daemon's own figures): in the emulated VM, on a
    // busy host, deadlines are missed and inputs time out for real; the bounds below that are
    // only promised natively are then derived from these figures.
    let late_ms = |doc: &serde_json::Value| {
        doc["wake_latency"]["max_us"].as_f64().unwrap_or(0.0) / 1e3
            + doc["compute_time"]["max_us"].as_f64().unwrap_or(0.0) / 1e3
    };
    let overran = mid["overruns"].as_u64().unwrap_or(0) > 0;
    eprintln!(
        "machine: {} deadlines missed by mid-run, loop late by up to {:.1} ms at the end{}",
        mid["overruns"],
        late_ms(&end),
        if vm { " (emulated VM)" } else { "" }
    );
    // Status endpoint in the middle of the run: Active — unless, in the VM, the loop itself
    // missed deadlines (then the inputs it judged late may have timed out for real).
    let mid_active = !(vm && overran && mid["mode"] != "Active");
    if !mid_active {
        eprintln!(
            "status mid-run not Active on an overrun VM loop: {}",
            mid["faults"]
        );
        assert!(
            mid["faults"]
                .as_array()
                .unwrap()
                .iter()
                .all(|f| f == "InputTimeout" || f == "Overrun"),
            "mid-run faults other than the slow machine's: {mid}"
        );
    } else {
        assert_eq!(mid["mode"], "Active", "status mid-run: {mid}");
        assert_eq!(input(&mid, "BODY_IMU")["valid"], true);
    }
    let mode_line = format!("mode {}", mid["mode"].as_str().unwrap_or("?"));
    assert!(mid_active || mode_line != "mode Active");
    for needle in [
        mode_line.as_str(),
        "BODY_IMU",
        "wake-up latency",
        "sensor->command",
    ] {
        assert!(
            human.contains(needle),
            "`chassisd status` lacks {needle}:\n{human}"
        );
    }
    eprintln!(
        "status mid-run: wake-up p50 {} us, p99 {} us, max {} us; compute p99 {} us; \
         sensor->command p99 {} us",
        mid["wake_latency"]["p50_us"],
        mid["wake_latency"]["p99_us"],
        mid["wake_latency"]["max_us"],
        mid["compute_time"]["p99_us"],
        mid["sensor_to_command"]["p99_us"]
    );

    let imu: Vec<&Frame> = all.iter().filter(|f| is(f, &messages::BODY_IMU)).collect();
    let t0 = imu.first().expect("sensor frames captured").t;
    let tk = ticks(&all);

    // Standby with outputs off until the sensors came; Active only after all were valid.
    let before: Vec<_> = tk.iter().filter(|(t, _, _)| *t < t0).collect();
    assert!(before.len() > 50);
    assert!(
        before
            .iter()
            .all(|(_, f, h)| h.mode == Mode::Standby && f.force_fl == 0.0)
    );
    let first_wheel = all
        .iter()
        .filter(|f| is(f, &messages::WHEEL_SPEED))
        .nth(2)
        .unwrap()
        .t;
    let first_active = tk
        .iter()
        .find(|(_, _, h)| h.mode == Mode::Active)
        .expect("never Active")
        .0;
    assert!(
        first_active >= first_wheel,
        "Active before the inputs were valid"
    );
    eprintln!(
        "Active {:.0} ms after the first sensor frame",
        (first_active - t0) * 1e3
    );

    // Commands at the loop rate over 10 s (kernel timestamps): natively one per period. In
    // the VM every deadline is either a tick (one command) or a deadline the daemon counted as
    // missed (the heartbeat's OverrunCount), never silently lost.
    let in_window: Vec<_> = tk
        .iter()
        .filter(|(t, _, _)| *t >= t0 && *t < t0 + 10.0)
        .collect();
    let n = in_window.len();
    let missed = u64::from(in_window.last().unwrap().2.overrun_count)
        - u64::from(in_window.first().unwrap().2.overrun_count);
    let expected = f64::from(loop_rate()) * 10.0;
    #[allow(clippy::cast_precision_loss)]
    let dev = (n as f64 - expected) / expected;
    #[allow(clippy::cast_precision_loss)]
    let accounted = (n as f64 + missed as f64 - expected) / expected;
    eprintln!(
        "ACTUATOR_FORCE_CMD frames in 10 s: {n} (expected {expected} at {} Hz, {:+.2} %), \
         {missed} deadlines counted as missed: ticks + missed {:+.2} %{}",
        loop_rate(),
        dev * 100.0,
        accounted * 100.0,
        if vm {
            ", inside the emulated VM"
        } else {
            ", native"
        }
    );
    if vm {
        assert!(
            accounted.abs() <= 0.02,
            "deadlines neither ticked nor counted: {:.2} %",
            accounted * 100.0
        );
    } else {
        assert!(
            dev.abs() <= 0.01,
            "command rate off by {:.2} %",
            dev * 100.0
        );
    }

    // Heartbeat: one counter step per frame, every CRC good.
    let e2e = messages::CHASSISD_STATUS.e2e.unwrap();
    eprintln!("daemon frame counters at the end: {}", end["frames"]);
    let counters: Vec<(f64, u8)> = all
        .iter()
        .filter(|f| is(f, &messages::CHASSISD_STATUS))
        .map(|f| {
            let (ok, _, _, c) = inspect(&e2e, &f.data);
            assert!(ok, "heartbeat CRC");
            (f.t, c)
        })
        .collect();
    for w in counters.windows(2) {
        assert_eq!(
            (w[0].1 + 1) % 16,
            w[1].1,
            "heartbeat counter must step by one (at {:.3} s)",
            w[1].0 - t0
        );
    }

    // Bad CRC with tempting values: seen on the bus, rejected, no command changed.
    let imu_e2e = messages::BODY_IMU.e2e.unwrap();
    let bad: Vec<f64> = imu
        .iter()
        .filter(|f| !inspect(&imu_e2e, &f.data).0)
        .map(|f| f.t)
        .collect();
    assert_eq!(bad.len(), 3, "corrupted frames on the bus");
    for &tb in &bad {
        let window: Vec<_> = tk
            .iter()
            .filter(|(t, _, _)| *t > tb - 0.05 && *t < tb + 0.2)
            .collect();
        assert!(
            window.len() >= 5,
            "{} ticks around the bad frame",
            window.len()
        );
        for w in window.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a.2.mode == Mode::Active && b.2.mode == Mode::Active {
                let d = (b.1.force_fl - a.1.force_fl).abs();
                assert!(
                    d <= 30.0,
                    "force changed by {d} N at {:.3} s (bad frame at {:.3} s)",
                    b.0 - t0,
                    tb - t0
                );
            }
        }
    }
    assert!(input(&end, "BODY_IMU")["crc_errors"].as_u64().unwrap() >= 3);
    // The law was running: a steady skyhook force against the constant heave acceleration.
    let active_force = tk
        .iter()
        .rev()
        .find(|(t, _, h)| h.mode == Mode::Active && *t < t0 + 4.9)
        .unwrap()
        .1
        .force_fl;
    eprintln!("skyhook force FL before 4.9 s: {active_force:.0} N");
    if vm && overran {
        // Missed deadlines and input timeouts restart the estimate: not yet at its steady
        // state. The law itself is checked tick by tick against the recording below.
        assert!(active_force < 0.0, "skyhook force {active_force} N");
    } else {
        assert!(active_force < -300.0, "skyhook force {active_force} N");
    }

    // RIDE_HEIGHT stopped at 5 s: Degraded (or SafeStop) within timeout + one period.
    let rh: Vec<f64> = all
        .iter()
        .filter(|f| is(f, &messages::RIDE_HEIGHT))
        .map(|f| f.t)
        .collect();
    let gap = rh
        .windows(2)
        .find(|w| w[1] - w[0] > 0.5)
        .expect("RIDE_HEIGHT gap");
    let degraded = tk
        .iter()
        .find(|(t, _, h)| *t > gap[0] && matches!(h.mode, Mode::Degraded | Mode::SafeStop))
        .expect("never degraded")
        .0;
    let timeout_ms = f64::from(TIMEOUT_CYCLES) * period_ms();
    // In the VM: plus how late the loop ran (its own worst wake-up and compute times).
    let slack_ms = if vm { late_ms(&end).max(60.0) } else { 1.5 };
    let bound_ms = timeout_ms + period_ms() + slack_ms;
    let took_ms = (degraded - gap[0]) * 1e3;
    eprintln!(
        "RIDE_HEIGHT stopped: Degraded after {took_ms:.1} ms (timeout {timeout_ms} ms + period \
         {} ms + {slack_ms:.1} ms{})",
        period_ms(),
        if vm {
            " the loop ran late in the VM"
        } else {
            ""
        }
    );
    assert!(took_ms <= bound_ms, "degraded after {took_ms:.1} ms");
    // Active again after RIDE_HEIGHT returned: natively within 1 s; in the VM before the
    // script's next event (the bus-off error frame, 1.5 s of script later).
    let err_t = all.iter().find(|f| f.error).map_or(f64::MAX, |f| f.t);
    let back_by = if vm { err_t } else { gap[1] + 1.0 };
    assert!(
        tk.iter()
            .any(|(t, _, h)| *t > gap[1] && *t < back_by && h.mode == Mode::Active),
        "Active again after RIDE_HEIGHT returned"
    );

    // Injected bus-off error frame: logged, safe stop, recovered.
    let err = all
        .iter()
        .find(|f| f.error)
        .expect("the error frame crossed vcan");
    let after: Vec<_> = tk.iter().filter(|(t, _, _)| *t > err.t).collect();
    let stop = after
        .iter()
        .find(|(_, _, h)| h.mode == Mode::SafeStop)
        .expect("no SafeStop after bus-off");
    assert!(stop.2.fault_bus_off);
    let bus_off_bound = if vm {
        (2.0 * period_ms() + late_ms(&end)).max(200.0) / 1e3
    } else {
        0.01
    };
    assert!(
        (stop.0 - err.t) < bus_off_bound,
        "SafeStop {:.1} ms after the bus-off frame (bound {:.1} ms)",
        (stop.0 - err.t) * 1e3,
        bus_off_bound * 1e3
    );
    assert!(
        after
            .iter()
            .any(|(t, _, h)| *t > stop.0 && h.mode == Mode::Active && h.fault_bus_off),
        "Active again after bus-off recovery, with the fault latched"
    );
    assert!(log_text.contains("CAN error frame"), "{log_text}");
    assert!(log_text.contains("bus off"), "{log_text}");
    assert!(log_text.contains("bus-off recovered"), "{log_text}");
    assert!(log_text.contains("READY=1"), "{log_text}");

    // SIGTERM: the safe set with a SafeStop heartbeat.
    check_shutdown_safe_set(&all);
    assert!(log_text.contains("safe command set sent"), "{log_text}");

    // The tick recording.
    let rec = std::fs::read_to_string(local_dir(&bus).join("ticks.csv")).unwrap();
    assert!(rec.starts_with("tick,"));
    let records = rec.lines().count() - 1;
    eprintln!("tick records: {records}");
    assert!(
        records > 8 * loop_rate() as usize,
        "{records} records for a run of over 10 s"
    );
    // The law was running, whatever the machine's timing: on every Active skyhook tick the
    // recorded force is the law applied to the recorded body-velocity estimate (alpha 1, no
    // groundhook: f = -c_sky * zs, front 3000 and rear 2500 N s/m, within the 3000 N limit).
    let header: Vec<&str> = rec.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).unwrap();
    let (c_mode, c_law) = (col("mode"), col("law"));
    let mut checked = 0;
    for line in rec.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f[c_mode] != "2" || f[c_law] != "2" {
            continue;
        }
        for (corner, c_sky) in [
            ("fl", 3000.0),
            ("fr", 3000.0),
            ("rl", 2500.0),
            ("rr", 2500.0),
        ] {
            let zs: f64 = f[col(&format!("zs_{corner}"))].parse().unwrap();
            let force: f64 = f[col(&format!("f_{corner}"))].parse().unwrap();
            let law = (-c_sky * zs).clamp(-3000.0, 3000.0);
            assert!(
                (force - law).abs() <= 1e-6 * law.abs().max(1.0),
                "tick {}: {corner} force {force} N, the law gives {law} N",
                f[0]
            );
        }
        checked += 1;
    }
    eprintln!("skyhook law checked on {checked} Active ticks of the recording");
    assert!(
        checked > 2 * loop_rate() as usize,
        "{checked} Active skyhook ticks"
    );
    let _ = std::fs::remove_dir_all(local_dir(&bus));
}

#[test]
fn daemon_safe_stops_on_interface_down_and_resumes_when_it_is_back() {
    let vm = in_vm();
    let _one_at_a_time = heavy();
    let bus = Vcan::new("daemon-link");
    let capture = Capture::start(&bus, "raw.log");
    let socket = status_socket(&bus);
    let config = write_config(
        &bus,
        "chassisd.toml",
        &socket,
        "[logging]\nformat = \"json\"\n",
    );
    let log = bus.dir.join("chassisd.log");
    let mut daemon = start_daemon(&bus, &config, &log);
    wait_for("chassisd heartbeats", Duration::from_secs(30), || {
        capture.text().contains(" 101#")
    });
    // The sensors send until the test has seen what it waits for (stopped below): no guess of
    // how long a busy machine takes to get there.
    let mut sensors = bus
        .command(workspace_bin("sensor-source"))
        .args(["--iface", bus.iface(), "--duration", "600"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let poll = Duration::from_millis(200);
    // Hang guards only: each wait ends on its condition.
    let limit = Duration::from_secs(if vm { 120 } else { 30 });
    wait_every("Active", limit, poll, || {
        status(&socket)["mode"] == "Active"
    });
    let ip = |state: &str| {
        let s = bus
            .command("ip")
            .args(["link", "set", "dev", bus.iface(), state])
            .status()
            .unwrap();
        assert!(s.success(), "ip link set {state}");
    };
    ip("down");
    let t_down = Instant::now();
    wait_every("SafeStop while the interface is down", limit, poll, || {
        status(&socket)["mode"] == "SafeStop"
    });
    // Down for at least 500 ms in all.
    std::thread::sleep(Duration::from_millis(500).saturating_sub(t_down.elapsed()));
    let down = status(&socket);
    ip("up");
    let t_up = Instant::now();
    let down_for = t_down.elapsed().as_secs_f64();
    wait_every("Active after the interface came back", limit, poll, || {
        status(&socket)["mode"] == "Active"
    });
    eprintln!(
        "interface up -> Active again in {:.0} ms (hold 200 ms + arming 100 ms)",
        t_up.elapsed().as_secs_f64() * 1e3
    );
    let _ = sensors.kill();
    let _ = sensors.wait();
    let code = terminate(&mut daemon);
    let all = capture.stop();
    let log_text = std::fs::read_to_string(&log).unwrap();
    assert!(code.success(), "exit {code}\n{log_text}");

    assert_eq!(down["mode"], "SafeStop", "while down: {down}");
    assert!(
        down["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "interface-down")
    );
    // On the bus: after the interface returned, SafeStop with the latched fault, then Active.
    let tk = ticks(&all);
    let first_down = tk
        .iter()
        .position(|(_, _, h)| h.fault_iface_down)
        .expect("heartbeat with FaultIfaceDown after up");
    assert_eq!(tk[first_down].2.mode, Mode::SafeStop);
    assert!(
        tk[first_down..]
            .iter()
            .any(|(_, _, h)| h.mode == Mode::Active && h.fault_iface_down)
    );
    // No frame from the daemon while the interface was down: the heartbeat has a gap.
    let hbt: Vec<f64> = all
        .iter()
        .filter(|f| is(f, &messages::CHASSISD_STATUS))
        .map(|f| f.t)
        .collect();
    let gap = hbt.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    eprintln!(
        "longest heartbeat gap {:.0} ms (interface down {:.0} ms)",
        gap * 1e3,
        down_for * 1e3
    );
    assert!(gap > 0.4, "heartbeat gap {gap}");
    if !vm {
        // Natively the daemon is back within a few periods of the interface.
        assert!(
            gap < down_for + 0.3,
            "heartbeat gap {gap} s, down {down_for} s"
        );
    }
    assert!(log_text.contains("is down"), "{log_text}");
    assert!(log_text.contains("is back up"), "{log_text}");
    // logging.format = "json": one JSON object per line.
    for line in log_text.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        assert!(v["fields"]["message"].is_string(), "{line}");
    }
    check_shutdown_safe_set(&all);
    let _ = std::fs::remove_dir_all(local_dir(&bus));
}

/// Each bad configuration: (name, file text or None for a missing file, text the error line
/// must contain).
fn catalogue(bus: &Vcan) -> Vec<(&'static str, Option<String>, &'static str)> {
    let root = repo_root();
    let good = format!(
        r#"[can]
interface = "{iface}"
bitrate = 1000000

[loop]
rate_hz = 500
clock = "monotonic"

[vehicle]
file = "{root}/configs/vehicles/seed001_full.toml"

[suspension]
law = "skyhook"
skyhook_file = "{root}/configs/controllers/skyhook_active.toml"

[limits]
force_max_n = 3000.0
force_slew_n_per_ms = 500.0
"#,
        iface = bus.iface(),
        root = root.display()
    );
    let sub = |from: &str, to: &str| -> Option<String> {
        assert!(good.contains(from), "{from}");
        Some(good.replacen(from, to, 1))
    };
    let add = |text: &str| Some(format!("{good}\n{text}\n"));
    vec![
        (
            "unknown key",
            add("[logging]\nlevle = \"info\""),
            "unknown field `levle`",
        ),
        (
            "unknown table",
            add("[bogus]\nx = 1"),
            "unknown field `bogus`",
        ),
        (
            "wrong type",
            sub("rate_hz = 500", "rate_hz = \"fast\""),
            "invalid type",
        ),
        (
            "rate too low",
            sub("rate_hz = 500", "rate_hz = 50"),
            "loop.rate_hz",
        ),
        (
            "rate too high",
            sub("rate_hz = 500", "rate_hz = 2000"),
            "loop.rate_hz",
        ),
        (
            "rate the bitrate cannot carry",
            sub("bitrate = 1000000", "bitrate = 500000"),
            "budget",
        ),
        (
            "1 kHz on 1 Mbit/s",
            sub("rate_hz = 500", "rate_hz = 1000"),
            "budget",
        ),
        (
            "bitrate out of range",
            sub("bitrate = 1000000", "bitrate = 2000000"),
            "can.bitrate",
        ),
        (
            "unknown clock",
            sub("clock = \"monotonic\"", "clock = \"wall\""),
            "unknown variant",
        ),
        (
            "missing key",
            sub("force_slew_n_per_ms = 500.0\n", ""),
            "missing field `force_slew_n_per_ms`",
        ),
        (
            "missing section",
            sub("[limits]", "[limitz]"),
            "unknown field `limitz`",
        ),
        (
            "unknown interface",
            sub(
                &format!("interface = \"{}\"", bus.iface()),
                "interface = \"vcan9\"",
            ),
            "can.interface",
        ),
        (
            "not a CAN interface",
            sub(
                &format!("interface = \"{}\"", bus.iface()),
                "interface = \"lo\"",
            ),
            "not CAN",
        ),
        (
            "force limit over the bus range",
            sub("force_max_n = 3000.0", "force_max_n = 9000.0"),
            "limits.force_max_n",
        ),
        (
            "negative slew",
            sub("force_slew_n_per_ms = 500.0", "force_slew_n_per_ms = -1.0"),
            "limits.force_slew_n_per_ms",
        ),
        (
            "out-of-range gain",
            sub(
                &format!(
                    "skyhook_file = \"{}/configs/controllers/skyhook_active.toml\"",
                    root.display()
                ),
                "[suspension.skyhook.front]\nc_sky_ns_per_m = -5.0\n[suspension.skyhook.rear]\nc_sky_ns_per_m = 1.0",
            ),
            "c_sky_ns_per_m",
        ),
        (
            "blend out of range",
            sub(
                &format!(
                    "skyhook_file = \"{}/configs/controllers/skyhook_active.toml\"",
                    root.display()
                ),
                "[suspension.skyhook.front]\nalpha = 1.5\n[suspension.skyhook.rear]\nalpha = 1.0",
            ),
            "alpha",
        ),
        (
            "missing vehicle file",
            sub("seed001_full.toml", "no_such_car.toml"),
            "vehicle.file",
        ),
        (
            "missing controller file",
            sub("skyhook_active.toml", "no_such_law.toml"),
            "skyhook_file",
        ),
        (
            "unknown law",
            sub("law = \"skyhook\"", "law = \"telepathy\""),
            "unknown variant",
        ),
        (
            "unknown required input",
            add("[supervisor]\nrequired = [\"BODY_IMU\", \"RIDE_HEIGHT\", \"GPS\"]"),
            "supervisor.required",
        ),
        (
            "priority out of range",
            add("[loop.realtime]\npriority = 120"),
            "loop.realtime.priority",
        ),
        (
            "timeout cycles zero",
            add("[timeouts]\ncycles = 0"),
            "timeouts.cycles",
        ),
        (
            "max delta counter too big",
            add("[timeouts]\nmax_delta_counter = 9"),
            "timeouts.max_delta_counter",
        ),
        (
            "bad log level",
            add("[logging]\nlevel = \"chatty=???\""),
            "logging.level",
        ),
        (
            "unknown log format",
            add("[logging]\nformat = \"xml\""),
            "unknown variant",
        ),
        (
            "ABS law without parameters",
            add("[abs]\nlaw = \"rule-based\""),
            "abs.params_file",
        ),
        ("TOML syntax", add("[loop\nrate_hz = 500"), ":"),
        ("missing file", None, "cannot read"),
    ]
}

#[test]
fn bad_configurations_exit_78_with_one_line_and_send_nothing() {
    let bus = Vcan::new("daemon-badcfg");
    let capture = Capture::start(&bus, "raw.log");
    let cases = catalogue(&bus);
    assert!(cases.len() >= 20);
    let bin = workspace_bin("chassisd");
    let mut report = Vec::new();
    for (k, (name, text, needle)) in cases.iter().enumerate() {
        let path = bus.dir.join(format!("bad-{k}.toml"));
        if let Some(t) = text {
            std::fs::write(&path, t).unwrap();
        }
        for cmd in ["run", "check-config"] {
            let out = bus.command(&bin).arg(cmd).arg(&path).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(78),
                "{name} ({cmd}): exit {:?}\n{err}",
                out.status.code()
            );
            let lines: Vec<&str> = err.lines().collect();
            assert_eq!(lines.len(), 1, "{name} ({cmd}): one line expected:\n{err}");
            assert!(
                lines[0].contains(needle),
                "{name} ({cmd}): {:?} does not name {needle:?}",
                lines[0]
            );
            assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
            if cmd == "run" {
                report.push(format!("  {name}: {}", lines[0]));
            }
        }
    }
    // The good base config passes (so every failure above is the edit's).
    let good = bus.dir.join("good.toml");
    let base = catalogue(&bus)[0]
        .1
        .clone()
        .unwrap()
        .replace("levle = \"info\"", "");
    std::fs::write(&good, base).unwrap();
    let out = bus
        .command(&bin)
        .arg("check-config")
        .arg(&good)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("bus load"));
    let all = capture.stop();
    assert!(all.is_empty(), "frames on the bus: {all:?}");
    eprintln!(
        "{} bad configurations, each exit 78 with one line, nothing sent:\n{}",
        cases.len(),
        report.join("\n")
    );
}

/// A second SIGTERM ends the process at once, even while the shutdown sequence is held up.
///
/// The hold-up is real: the tick recording goes to a FIFO whose reader never reads, so once
/// the pipe is full the recorder thread blocks in `write`, and after the first SIGTERM (safe
/// set sent, loop ended) the daemon waits for it forever. The second SIGTERM must still end
/// it, with status 130.
#[test]
fn second_signal_exits_at_once_while_the_shutdown_is_held_up() {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;

    let _one_at_a_time = heavy();
    let bus = Vcan::new("daemon-second-signal");
    let capture = Capture::start(&bus, "raw.log");
    let socket = status_socket(&bus);
    let config = write_config(&bus, "chassisd.toml", &socket, "");
    let fifo = local_dir(&bus).join("ticks.fifo");
    let _ = std::fs::remove_file(&fifo);
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success(), "mkfifo");
    // The reader end, opened first (non-blocking) and never read; the smallest pipe buffer.
    let reader = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(&fifo)
        .unwrap();
    #[allow(unsafe_code)]
    // SAFETY: fcntl on a file descriptor we own; F_SETPIPE_SZ takes an int.
    let _ = unsafe { libc::fcntl(reader.as_raw_fd(), libc::F_SETPIPE_SZ, 4096) };
    let text = std::fs::read_to_string(&config).unwrap();
    let csv = format!("record_file = \"{}/ticks.csv\"", local_dir(&bus).display());
    assert!(text.contains(&csv));
    let text = text.replace(&csv, &format!("record_file = \"{}\"", fifo.display()));
    std::fs::write(&config, text).unwrap();

    let log = bus.dir.join("chassisd.log");
    let mut daemon = start_daemon(&bus, &config, &log);
    let heartbeats = || {
        frames(&capture.text())
            .into_iter()
            .filter(|f| is(f, &messages::CHASSISD_STATUS))
            .collect::<Vec<_>>()
    };
    wait_for("chassisd heartbeats", Duration::from_secs(30), || {
        heartbeats().len() > 50
    });
    // About 2 s of tick records (more than the 4 KiB pipe and the writer's buffer).
    std::thread::sleep(Duration::from_secs(2));

    let kill = |child: &Child| {
        let ok = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
    };
    kill(&daemon);
    // The shutdown sequence ran (SafeStop heartbeat, then the loop stopped) ...
    wait_for("the SafeStop heartbeat", Duration::from_secs(20), || {
        heartbeats()
            .last()
            .is_some_and(|f| hb(f).mode == Mode::SafeStop)
    });
    let n = heartbeats().len();
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(heartbeats().len(), n, "the loop should have ended");
    // ... but the process is held up by its recorder.
    let log_text = || std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        daemon.try_wait().unwrap().is_none(),
        "chassisd was expected to be held up by the blocked recording; log:\n{}",
        log_text()
    );

    let sent = Instant::now();
    kill(&daemon);
    let status = loop {
        if let Some(s) = daemon.try_wait().unwrap() {
            break s;
        }
        if sent.elapsed() > Duration::from_secs(10) {
            let _ = daemon.kill();
            panic!(
                "a second SIGTERM did not end chassisd; log:\n{}",
                log_text()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = sent.elapsed();
    drop(reader);
    let all = capture.stop();
    eprintln!("second SIGTERM: exit {status} after {took:?}");
    assert_eq!(status.code(), Some(130), "log:\n{}", log_text());
    assert!(
        took < Duration::from_secs(if in_vm() { 3 } else { 1 }),
        "{took:?}"
    );
    assert!(log_text().contains("second signal: exiting at once"));
    // The first signal's safe set went out before.
    check_shutdown_safe_set(&all);
}

/// Every stop signal ends the daemon with the safe command set and exit 0 — also when the
/// status socket's directory did not exist at start (the daemon makes it, and the status is
/// served from it), and also when the signal comes before any input was valid.
#[test]
fn every_stop_signal_ends_with_the_safe_set_and_exit_0_even_without_the_status_directory() {
    let _one_at_a_time = heavy();
    for sig in ["TERM", "HUP", "QUIT", "INT"] {
        let bus = Vcan::new(&format!("daemon-sig-{}", sig.to_lowercase()));
        let capture = Capture::start(&bus, "raw.log");
        let missing = local_dir(&bus).join("no-such-dir");
        let _ = std::fs::remove_dir_all(&missing);
        let socket = missing.join("chassisd").join("status.sock");
        let config = write_config(&bus, "chassisd.toml", &socket, "");
        let log = bus.dir.join("chassisd.log");
        let mut daemon = start_daemon(&bus, &config, &log);
        let log_text = || std::fs::read_to_string(&log).unwrap_or_default();
        let heartbeats = || {
            frames(&capture.text())
                .into_iter()
                .filter(|f| is(f, &messages::CHASSISD_STATUS))
                .count()
        };
        wait_for("chassisd heartbeats", Duration::from_secs(30), || {
            heartbeats() > 20 || daemon.try_wait().unwrap().is_some()
        });
        assert!(
            daemon.try_wait().unwrap().is_none(),
            "SIG{sig}: chassisd ended at start; log:\n{}",
            log_text()
        );
        // No sensor sends: the daemon waits in Init, its status served from the new directory.
        wait_for("the status socket", Duration::from_secs(10), || {
            socket.exists()
        });
        let doc = status(&socket);
        assert!(doc["mode"].is_string(), "{doc}");
        let ok = Command::new("kill")
            .args([format!("-{sig}"), daemon.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        let start = Instant::now();
        let exit = loop {
            if let Some(s) = daemon.try_wait().unwrap() {
                break s;
            }
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "SIG{sig}: chassisd did not stop; log:\n{}",
                log_text()
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let all = capture.stop();
        assert_eq!(
            exit.code(),
            Some(0),
            "SIG{sig}: {exit}; log:\n{}",
            log_text()
        );
        check_shutdown_safe_set(&all);
        assert!(
            log_text().contains(&format!("SIG{sig}")),
            "the log names the signal:\n{}",
            log_text()
        );
        assert!(!socket.exists(), "the status socket is removed at the end");
        eprintln!("SIG{sig}: safe set sent, exit 0 (status directory made at start)");
        let _ = std::fs::remove_dir_all(local_dir(&bus));
    }
}
