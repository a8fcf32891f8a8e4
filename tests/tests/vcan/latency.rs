//! Sensor → command latency over a real kernel vcan bus: chassisd with the PID suspension
//! law at 1 kHz (`configs/daemon/bench-pid-1khz.toml`, one tick per `PLANT_SYNC`), beside the
//! least any program can do, `can-echo` (answer a frame at once), measured by the same tool,
//! on the same bus, at the same priorities.
//!
//! The tool (a thread of this test, `SCHED_FIFO` above both programs, inside the bus's network
//! namespace) plays the plant every 1 ms on absolute deadlines: it sends `BODY_IMU` (E2E
//! protected, a 2 Hz heave acceleration) and then `PLANT_SYNC(k)`; the latency is the time
//! from just before the sensor frame is written to the reception of the answer: for chassisd
//! the `ACTUATOR_FORCE_CMD` of the tick that answered SYNC k (matched by the `SyncEcho` of the
//! heartbeat that follows it), for can-echo the echo of SYNC k (matched by its payload). A
//! step whose answer comes after the next deadline is counted as an overrun and the schedule
//! resumes at the next future deadline (no burst).
//!
//! The test asserts correctness only: every step answered, chassisd Active with the PID law
//! and forces that follow the motion, the latencies recorded. It never judges wall-clock
//! figures. With `CHASSIS_BENCH_OUT=<dir>` it writes `<dir>/vcan_latency.json` (p50/p99/max
//! of both and their ratio; `scripts/bench` puts it into docs/BENCHMARKS.md).
//! `CHASSIS_LATENCY_STEPS` sets the steps per program (default 3000), in
//! `CHASSIS_LATENCY_BLOCKS` alternating blocks (default 2: echo, chassisd, echo, chassisd), each
//! with a fresh process and 300 warm-up steps.

use std::fs::File;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use chassis_can::Message;
use chassis_can::e2e::E2eSender;
use chassis_can::messages::{self, ActuatorForceCmd, BodyImu, ChassisdStatus, Mode, PlantSync};
use chassis_tests::{Vcan, repo_root, timing_bin};
use socketcan::{CanFrame, EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};

/// Loop period of the bench, ns (1 kHz).
const PERIOD_NS: u64 = 1_000_000;
/// `SCHED_FIFO` priority of both programs (the bench configuration's loop priority).
const PROGRAM_PRIO: u32 = 50;
/// `SCHED_FIFO` priority of the measuring tool: above both, so it never waits behind them.
const TOOL_PRIO: i32 = 60;
/// The echo's answer ID (not in the DBC).
const ECHO_REPLY: u16 = 0x7f0;
/// Steps before the measured ones (chassisd arms after 50 ms of valid input).
const WARM_UP: u32 = 300;

fn steps() -> u32 {
    std::env::var("CHASSIS_LATENCY_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    #[allow(unsafe_code)]
    // SAFETY: clock_gettime writes the timespec we own.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &raw mut ts);
    }
    #[allow(clippy::cast_sign_loss)]
    let ns = ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
    ns
}

fn sleep_until(ns: u64) {
    #[allow(clippy::cast_possible_wrap)]
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        #[allow(unsafe_code)]
        // SAFETY: reads the timespec we own; no remaining time is asked for (absolute sleep).
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &raw const ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Which program answers, and how its answer is recognised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    Chassisd,
    Echo,
}

/// What one run of the tool saw.
#[derive(Debug, Default)]
struct Run {
    /// Latency of each measured step, ns.
    latencies_ns: Vec<u64>,
    /// Steps sent (warm-up included).
    sent: u32,
    /// Steps answered (warm-up included).
    answered: u32,
    /// Steps whose answer came after the next deadline.
    overruns: u32,
    /// Steps not answered within the timeout (step index).
    unanswered: Vec<u32>,
    /// Steps after the warm-up.
    measured: u32,
    /// chassisd: the mode and law of the heartbeats of the measured steps.
    active_steps: u32,
    pid_steps: u32,
    /// chassisd: force on FL per measured step, with the heave acceleration sent.
    forces: Vec<(f64, f64)>,
}

fn frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::new(StandardId::new(id).expect("11-bit ID"), data).expect("frame")
}

/// The measuring tool: plant steps against `target` on `socket`, first one every 10 ms until
/// the program answers (its socket is open), then `steps` at 1 kHz; one continuous sequence
/// of steps and E2E counters.
#[allow(clippy::too_many_lines)]
fn measure(socket: &socketcan::CanSocket, target: Target, steps: u32) -> Run {
    let mut imu_tx = E2eSender::new();
    let mut sync_tx = E2eSender::new();
    let mut run = Run::default();
    let mut probing = true;
    let probe_start = Instant::now();
    let mut m = 0u32;
    let mut next = now_ns() + PERIOD_NS;
    for k in 0.. {
        if !probing && m == steps {
            break;
        }
        assert!(
            !probing || probe_start.elapsed() < Duration::from_secs(30),
            "{target:?} never answered"
        );
        // Generous: an emulated VM on a busy host can stall for a long while.
        let timeout = Duration::from_millis(if probing { 20 } else { 5000 });
        sleep_until(next);
        #[allow(clippy::cast_precision_loss)]
        let t = f64::from(k) * 1e-3;
        let heave = 0.5 * (2.0 * std::f64::consts::PI * 2.0 * t).sin();
        let imu = imu_tx
            .encode(&BodyImu {
                heave_accel: heave,
                ..BodyImu::default()
            })
            .expect("BODY_IMU");
        let sync = sync_tx.encode(&PlantSync { step: k }).expect("PLANT_SYNC");
        let t0 = now_ns();
        socket
            .write_frame(&frame(messages::BODY_IMU.id, imu.as_slice()))
            .expect("send BODY_IMU");
        socket
            .write_frame(&frame(messages::PLANT_SYNC.id, sync.as_slice()))
            .expect("send PLANT_SYNC");
        if !probing {
            run.sent += 1;
        }
        let deadline = Instant::now() + timeout;
        let mut force: Option<(u64, ActuatorForceCmd)> = None;
        let answer = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break None;
            }
            socket.set_read_timeout(left).expect("read timeout");
            let Ok(CanFrame::Data(f)) = socket.read_frame() else {
                continue;
            };
            let t1 = now_ns();
            let id = u16::try_from(f.raw_id()).unwrap_or(u16::MAX);
            match target {
                Target::Echo if id == ECHO_REPLY && f.data() == sync.as_slice() => {
                    break Some((t1, None));
                }
                Target::Chassisd if id == messages::ACTUATOR_FORCE_CMD.id => {
                    force = ActuatorForceCmd::decode(f.data()).ok().map(|c| (t1, c));
                }
                Target::Chassisd if id == messages::CHASSISD_STATUS.id => {
                    let Ok(h) = ChassisdStatus::decode(f.data()) else {
                        continue;
                    };
                    #[allow(clippy::cast_possible_truncation)]
                    if h.sync_echo == k as u16
                        && let Some((tf, c)) = force.take()
                    {
                        break Some((tf, Some((h, c))));
                    }
                    // A late answer to an earlier step: not this one.
                    force = None;
                }
                _ => {}
            }
        };
        if probing {
            if answer.is_some() {
                probing = false;
                next = now_ns() + PERIOD_NS;
            } else {
                next = now_ns() + 10 * PERIOD_NS;
            }
            continue;
        }
        m += 1;
        if answer.is_none() {
            run.unanswered.push(k);
        }
        if let Some((t1, hb)) = answer {
            run.answered += 1;
            if m > WARM_UP {
                run.measured += 1;
                match hb {
                    // chassisd: only the ticks that ran the PID law in Active count (after a
                    // long stall of the plant it safe-stops and re-arms, as it should).
                    Some((h, c)) => {
                        if h.mode == Mode::Active {
                            run.active_steps += 1;
                            if h.susp_controller == messages::SuspController::Pid {
                                run.pid_steps += 1;
                                run.latencies_ns.push(t1.saturating_sub(t0));
                                run.forces.push((heave, c.force_fl));
                            }
                        }
                    }
                    None => run.latencies_ns.push(t1.saturating_sub(t0)),
                }
            }
        }
        next += PERIOD_NS;
        let end = now_ns();
        if end > next {
            let missed = (end - next) / PERIOD_NS + 1;
            run.overruns += 1;
            next += missed * PERIOD_NS;
        }
    }
    run
}

/// A process on the bus that only sleeps: its `/proc/PID/ns/net` is the bus's namespace.
struct NetnsAnchor(Child);

impl NetnsAnchor {
    fn new(bus: &Vcan) -> Self {
        let child = bus.command("sleep").arg("3600").spawn().expect("sleep");
        let comm = format!("/proc/{}/comm", child.id());
        let start = Instant::now();
        // `ip netns exec` enters the namespace and then execs the program.
        while std::fs::read_to_string(&comm).unwrap_or_default().trim() != "sleep" {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "sleep did not start"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        Self(child)
    }

    fn ns(&self) -> PathBuf {
        PathBuf::from(format!("/proc/{}/ns/net", self.0.id()))
    }
}

impl Drop for NetnsAnchor {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs the tool on a thread inside the bus's namespace at the tool's priority.
fn tool(ns: &Path, iface: &str, target: Target, steps: u32) -> Run {
    let ns = File::open(ns).expect("open the namespace");
    let iface = iface.to_string();
    std::thread::spawn(move || {
        #[allow(unsafe_code)]
        // SAFETY: setns on a namespace file descriptor we own; it changes only this thread's
        // network namespace, so the socket below is opened on the test's bus.
        let rc = unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(rc, 0, "setns: {}", std::io::Error::last_os_error());
        let param = libc::sched_param {
            sched_priority: TOOL_PRIO,
        };
        #[allow(unsafe_code)]
        // SAFETY: sched_setscheduler only reads `param`; pid 0 is this thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &raw const param) };
        assert_eq!(
            rc,
            0,
            "SCHED_FIFO for the tool: {}",
            std::io::Error::last_os_error()
        );
        let socket = socketcan::CanSocket::open(&iface).expect("open the bus");
        // Only the answers: the programs' IDs.
        let ids = [
            ECHO_REPLY,
            messages::ACTUATOR_FORCE_CMD.id,
            messages::CHASSISD_STATUS.id,
        ];
        let filters: Vec<socketcan::CanFilter> = ids
            .iter()
            .map(|&id| socketcan::CanFilter::new(u32::from(id), 0x7ff))
            .collect();
        socket.set_filters(&filters).expect("filters");
        measure(&socket, target, steps)
    })
    .join()
    .expect("tool thread")
}

/// The bench configuration on this bus: the shipped file with its interface and its relative
/// paths adapted, written to the test's directory.
fn bench_config(bus: &Vcan) -> PathBuf {
    let root = repo_root();
    let src = root.join("configs/daemon/bench-pid-1khz.toml");
    let text = std::fs::read_to_string(&src).expect("bench configuration");
    let text = text
        .replace(
            "interface = \"vcan0\"",
            &format!("interface = \"{}\"", bus.iface()),
        )
        .replace("\"../", &format!("\"{}/configs/", root.display()));
    let path = bus.dir.join("bench-pid-1khz.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("process did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[allow(clippy::cast_precision_loss)]
fn summary(lat: &[u64]) -> serde_json::Value {
    let mut v = lat.to_vec();
    v.sort_unstable();
    let q = |p: f64| {
        if v.is_empty() {
            return 0.0;
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v[rank - 1] as f64 / 1000.0
    };
    let mean = if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<u64>() as f64 / v.len() as f64 / 1000.0
    };
    serde_json::json!({
        "count": v.len(),
        "p50_us": q(0.50),
        "p99_us": q(0.99),
        "p999_us": q(0.999),
        "max_us": q(1.0),
        "mean_us": mean,
    })
}

fn machine() -> serde_json::Value {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let cpu = read("/proc/cpuinfo")
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .unwrap_or_default();
    let mem_mib = read("/proc/meminfo")
        .lines()
        .find(|l| l.starts_with("MemTotal:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<u64>().ok())
        .map_or(0, |kib| kib / 1024);
    serde_json::json!({
        "in_vm": std::env::var_os("CHASSIS_IN_VM").is_some(),
        "kernel": read("/proc/sys/kernel/osrelease").trim(),
        "cpu": cpu,
        "cpus": std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        "memory_mib": mem_mib,
    })
}

fn check_answered(name: &str, run: &Run, steps: u32) {
    eprintln!(
        "{name}: {} of {} steps answered (unanswered: {:?}), {} overruns, latencies {}",
        run.answered,
        run.sent,
        run.unanswered,
        run.overruns,
        summary(&run.latencies_ns)
    );
    assert_eq!(run.sent, steps);
    assert_eq!(
        run.answered, run.sent,
        "{name}: every step must be answered"
    );
    assert_eq!(run.measured, steps - WARM_UP);
    assert!(run.latencies_ns.iter().all(|&l| l > 0));
}

impl Run {
    /// Adds another block's figures.
    fn merge(&mut self, o: Self) {
        self.latencies_ns.extend(o.latencies_ns);
        self.sent += o.sent;
        self.answered += o.answered;
        self.overruns += o.overruns;
        self.unanswered.extend(o.unanswered);
        self.measured += o.measured;
        self.active_steps += o.active_steps;
        self.pid_steps += o.pid_steps;
        self.forces.extend(o.forces);
    }
}

fn run_echo(bus: &Vcan, anchor: &NetnsAnchor, steps: u32) -> Run {
    let mut echo = bus
        .command("chrt")
        .args(["-f", &PROGRAM_PRIO.to_string()])
        .arg(timing_bin("can-echo"))
        .args(["--iface", bus.iface()])
        .args(["--trigger", &format!("{:#x}", messages::PLANT_SYNC.id)])
        .args(["--reply", &format!("{ECHO_REPLY:#x}")])
        .stderr(Stdio::inherit())
        .spawn()
        .expect("can-echo");
    let run = tool(&anchor.ns(), bus.iface(), Target::Echo, steps);
    let _ = echo.kill();
    let _ = echo.wait();
    check_answered("can-echo", &run, steps);
    assert_eq!(run.latencies_ns.len(), run.measured as usize);
    run
}

fn run_chassisd(bus: &Vcan, anchor: &NetnsAnchor, config: &Path, block: u32, steps: u32) -> Run {
    let log = bus.dir.join(format!("chassisd-{block}.log"));
    let mut daemon = bus
        .command(timing_bin("chassisd"))
        .arg("run")
        .arg(config)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(File::create(&log).unwrap())
        .spawn()
        .expect("chassisd");
    let log_text = || std::fs::read_to_string(&log).unwrap_or_default();
    let run = tool(&anchor.ns(), bus.iface(), Target::Chassisd, steps);
    let _ = Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status();
    let code = wait_exit(&mut daemon, Duration::from_secs(20));
    assert!(code.success(), "chassisd exit {code}\n{}", log_text());
    if !run.unanswered.is_empty() {
        eprintln!("chassisd log:\n{}", log_text());
    }
    check_answered("chassisd (PID)", &run, steps);
    // Active most of the time (a plant stall longer than sync_timeout_ms is a safe stop and a
    // re-arm, which an emulated VM on a busy host can cause), and PID whenever Active.
    assert!(
        run.active_steps >= run.measured / 2,
        "Active in {} of {} measured steps\n{}",
        run.active_steps,
        run.measured,
        log_text()
    );
    assert_eq!(run.pid_steps, run.active_steps);
    assert_eq!(run.latencies_ns.len(), run.pid_steps as usize);
    run
}

/// Blocks of the comparison (`CHASSIS_LATENCY_BLOCKS`, default 2): echo, chassisd, echo,
/// chassisd, ..., so a drift of the host's load does not favour the program measured first.
fn blocks() -> u32 {
    std::env::var("CHASSIS_LATENCY_BLOCKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2)
        .max(1)
}

#[test]
fn pid_sensor_to_command_latency_beside_an_echo() {
    let blocks = blocks();
    let per_block = (steps() / blocks).max(WARM_UP + 100);
    let bus = Vcan::new("latency");
    let anchor = NetnsAnchor::new(&bus);
    let config = bench_config(&bus);
    // The bench configuration passes check-config (bus budget computed) on this bus.
    let check = bus
        .command(timing_bin("chassisd"))
        .arg("check-config")
        .arg(&config)
        .output()
        .unwrap();
    let plan = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "check-config: {}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(plan.contains("55.9 % of 1000000 bit/s"), "{plan}");

    // Alternating blocks: the baseline (can-echo at the programs' priority), then chassisd
    // with the PID law at 1 kHz.
    let mut echo_run = Run::default();
    let mut pid_run = Run::default();
    for b in 0..blocks {
        echo_run.merge(run_echo(&bus, &anchor, per_block));
        pid_run.merge(run_chassisd(&bus, &anchor, &config, b, per_block));
    }
    let steps = per_block * blocks;

    // chassisd's force follows the body motion: a 2 Hz heave acceleration a·sin(ωt) gives a
    // body velocity −(a/ω)·cos(ωt) (the leaky integrator's 0.3 Hz corner barely shifts it),
    // and the force opposes the velocity.
    let peak = pid_run
        .forces
        .iter()
        .map(|(_, f)| f.abs())
        .fold(0.0, f64::max);
    // Kp·a/ω = 3000 · 0.5/(4π) ≈ 119 N, plus the integral part.
    assert!(peak > 50.0 && peak < 3000.0, "peak force {peak} N");

    let e = summary(&echo_run.latencies_ns);
    let c = summary(&pid_run.latencies_ns);
    let ratio = c["p99_us"].as_f64().unwrap() / e["p99_us"].as_f64().unwrap().max(1e-9);
    eprintln!("sensor->command p50/p99/max: chassisd (PID, 1 kHz) {c}; can-echo {e}");
    eprintln!("p99 ratio chassisd / can-echo: {ratio:.2}");
    if let Some(dir) = std::env::var_os("CHASSIS_BENCH_OUT") {
        let dir = PathBuf::from(dir);
        let dir = if dir.is_absolute() {
            dir
        } else {
            repo_root().join(dir)
        };
        std::fs::create_dir_all(&dir).unwrap();
        let json = serde_json::json!({
            "rate_hz": 1_000_000_000 / PERIOD_NS,
            "steps": steps,
            "blocks": blocks,
            "warm_up_steps": WARM_UP,
            "program_priority": PROGRAM_PRIO,
            "tool_priority": TOOL_PRIO,
            "config": "configs/daemon/bench-pid-1khz.toml",
            "build": if timing_bin("chassisd")
                .starts_with(chassis_tests::target_dir().join("release"))
            {
                "release"
            } else {
                "debug"
            },
            "machine": machine(),
            "chassisd": {
                "latency": c,
                "overruns": pid_run.overruns,
                "active_steps": pid_run.active_steps,
                "measured_steps": pid_run.measured,
            },
            "echo": {
                "measured_steps": echo_run.measured,
                "latency": e,
                "overruns": echo_run.overruns,
            },
            "p99_ratio": ratio,
        });
        let path = dir.join("vcan_latency.json");
        std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap()).unwrap();
        eprintln!("wrote {}", path.display());
    }
}
