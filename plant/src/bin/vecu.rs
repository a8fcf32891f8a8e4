//! `vecu`: the virtual vehicle on a SocketCAN interface.
//!
//! Simulates a scenario's vehicle and road, publishes the sensor frames of `chassis.dbc` at
//! their cycle times (E2E protected), consumes the daemon's commands through the actuator ECU
//! (which checks E2E and falls back to passive on heartbeat loss), and at the end writes the
//! true-state log and its metrics — computed on truth, not on quantised sensors.
//!
//! Clocks: `realtime` paces each plant step on absolute deadlines of the monotonic clock;
//! `lockstep` publishes step k's sensor frames, then PLANT_SYNC(k), waits for the heartbeat
//! whose SyncEcho is k (the commands of step k come before it), then integrates.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use chassis_can::messages::FallbackState;
use clap::{Parser, ValueEnum};
use plant::scenario::{BusFault, BusFaultKind, Runner, Scenario};
use plant::vecu::{CommandFreshness, EcuConfig, OutFrame, VirtualEcu};
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame as _, Socket, StandardId};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Clock {
    /// Plant steps on absolute deadlines of the monotonic clock.
    Realtime,
    /// One plant step per answered PLANT_SYNC.
    Lockstep,
}

#[derive(Parser, Debug)]
#[command(
    name = "vecu",
    version,
    about = "Virtual vehicle ECU on a SocketCAN interface"
)]
struct Args {
    /// Scenario file (configs/scenarios/*.toml).
    #[arg(long)]
    scenario: PathBuf,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    iface: String,
    /// Clock source.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: Clock,
    /// Output folder for truth.csv (with the actuator ECU state per step), actuator.csv,
    /// metrics.json, summary.json and faults.log.
    #[arg(long, default_value = "out/vecu")]
    out: PathBuf,
    /// Extra bus fault, `KIND:MESSAGE:START_S[:END_S]` (KIND as in scenario files; MESSAGE
    /// empty for `silent`). Repeatable.
    #[arg(long = "fault")]
    faults: Vec<String>,
    /// Heartbeat timeout in CHASSISD_STATUS cycle times before the actuators go passive.
    #[arg(long, default_value_t = 5)]
    heartbeat_timeout_cycles: u32,
    /// Lockstep: how long to wait for the daemon's answer to one SYNC, ms.
    #[arg(long, default_value_t = 500)]
    sync_timeout_ms: u64,
    /// Run the plant physically passive (no actuator), ignoring commands.
    #[arg(long)]
    passive: bool,
}

fn parse_fault(s: &str) -> anyhow::Result<BusFault> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() < 3 {
        bail!("--fault {s:?}: expected KIND:MESSAGE:START_S[:END_S]");
    }
    let kind: BusFaultKind = serde_json::from_value(serde_json::Value::String(parts[0].into()))
        .with_context(|| format!("--fault {s:?}: unknown kind {:?}", parts[0]))?;
    let message = (!parts[1].is_empty()).then(|| parts[1].to_string());
    if kind != BusFaultKind::Silent
        && message
            .as_deref()
            .and_then(chassis_can::messages::by_name)
            .is_none()
    {
        bail!(
            "--fault {s:?}: {:?} is not a message of chassis.dbc",
            parts[1]
        );
    }
    let start_s: f64 = parts[2]
        .parse()
        .with_context(|| format!("--fault {s:?}: bad START_S"))?;
    let end_s = parts
        .get(3)
        .map(|e| e.parse::<f64>())
        .transpose()
        .with_context(|| format!("--fault {s:?}: bad END_S"))?;
    Ok(BusFault {
        kind,
        message,
        start_s,
        end_s,
        delay_s: (kind == BusFaultKind::Delay).then_some(0.02),
    })
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vecu: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

struct Bus {
    socket: CanSocket,
    t0: Instant,
}

impl Bus {
    fn now_ns(&self) -> u64 {
        #[allow(clippy::cast_possible_truncation)]
        let ns = self.t0.elapsed().as_nanos() as u64;
        ns
    }

    fn send(&self, f: &OutFrame) -> anyhow::Result<()> {
        let id = StandardId::new(f.id).context("11-bit id")?;
        let frame = CanFrame::new(id, f.payload.as_slice()).context("frame")?;
        self.socket
            .write_frame_insist(&frame)
            .context("sending on the CAN interface")
    }
}

/// What `summary.json` reports about a run.
#[derive(serde::Serialize)]
struct RunSummary {
    clock: &'static str,
    steps: usize,
    complete: bool,
    wall_s: f64,
    steps_per_s: f64,
    /// Real time: steps that started more than one period late.
    late_steps: u64,
    /// Lockstep: SYNCs the daemon did not answer in time.
    unanswered_syncs: u64,
    /// Freshness of the daemon's force commands per step.
    commands: CommandFreshness,
    /// Plant time of the first step the actuators were passive after having followed the
    /// daemon (heartbeat lost), s.
    heartbeat_lost_at_s: Option<f64>,
    faults: Vec<String>,
}

#[allow(clippy::too_many_lines)]
fn real_main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut scenario = Scenario::load(&args.scenario)?;
    for f in &args.faults {
        scenario.file.bus_faults.push(parse_fault(f)?);
    }
    let socket = CanSocket::open(&args.iface)
        .with_context(|| format!("cannot open CAN interface {:?}", args.iface))?;
    socket
        .set_nonblocking(true)
        .context("non-blocking socket")?;
    let bus = Bus {
        socket,
        t0: Instant::now(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;

    let mut runner = Runner::new(&scenario, args.passive)?;
    let dt = runner.dt();
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let dt_ns = (dt * 1e9).round() as u64;
    let lockstep = args.clock == Clock::Lockstep;
    let mut vecu = VirtualEcu::new(
        dt_ns,
        &scenario.file.bus_faults,
        EcuConfig {
            heartbeat_timeout_cycles: args.heartbeat_timeout_cycles,
            ..EcuConfig::default()
        },
        lockstep,
    );
    let mut out: Vec<OutFrame> = Vec::with_capacity(32);
    let mut late = 0u64;
    let mut slip = Duration::ZERO;
    let mut sync_misses = 0u32;
    let mut unanswered = 0u64;
    let mut lockstep_lost = false;
    eprintln!(
        "vecu: {} on {} ({:?} clock), {} steps of {:.1} ms",
        scenario.file.name,
        args.iface,
        args.clock,
        runner.ticks(),
        dt * 1e3
    );
    let started = Instant::now();
    while !runner.done() && !stop.load(Ordering::Relaxed) {
        let k = runner.tick() as u64;
        // Time base of the E2E checks: the monotonic clock in real time, simulated time in
        // lockstep (so a slow machine never looks like a lost heartbeat).
        let sim_ns = k * dt_ns;
        if !lockstep || lockstep_lost {
            // Absolute deadlines; a step more than one period late is counted and the schedule
            // slips to now instead of bursting frames to catch up.
            let deadline = Duration::from_nanos(k * dt_ns) + slip;
            let now = bus.t0.elapsed();
            if now < deadline {
                std::thread::sleep(deadline - now);
            } else if now > deadline + Duration::from_nanos(dt_ns) {
                late += 1;
                slip += now - deadline;
            }
        }
        let clock_ns = |bus: &Bus| if lockstep { sim_ns } else { bus.now_ns() };
        drain(&bus, &mut vecu, clock_ns(&bus));
        out.clear();
        vecu.publish(&mut runner, clock_ns(&bus), &mut out)?;
        for f in &out {
            bus.send(f)?;
        }
        if lockstep && !lockstep_lost {
            #[allow(clippy::cast_possible_truncation)]
            let want = k as u16;
            let deadline = Instant::now() + Duration::from_millis(args.sync_timeout_ms);
            loop {
                drain(&bus, &mut vecu, sim_ns);
                if vecu.ecu().sync_echo() == Some(want) {
                    sync_misses = 0;
                    break;
                }
                if Instant::now() >= deadline {
                    sync_misses += 1;
                    unanswered += 1;
                    eprintln!(
                        "vecu: step {k}: no answer to SYNC within {} ms",
                        args.sync_timeout_ms
                    );
                    if sync_misses >= 3 {
                        eprintln!(
                            "vecu: lockstep lost: the daemon is not answering; running on in real time"
                        );
                        lockstep_lost = true;
                        slip = bus
                            .t0
                            .elapsed()
                            .saturating_sub(Duration::from_nanos(k * dt_ns));
                    }
                    break;
                }
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        vecu.actuate(&mut runner, clock_ns(&bus));
        runner.advance();
    }
    let wall_s = started.elapsed().as_secs_f64();
    let ran = runner.tick();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join("truth.csv"), vecu.truth_csv(runner.log()))?;
    let mut actuator_log =
        String::from("t_s,fallback_state,heartbeat_ok,accepted_force,force_fl_n\n");
    for (k, e) in vecu.log().iter().enumerate() {
        #[allow(clippy::cast_precision_loss)]
        let t_s = k as f64 * dt;
        actuator_log.push_str(&format!(
            "{t_s},{},{},{},{}\n",
            e.state.label(),
            u8::from(e.heartbeat_ok),
            u8::from(e.accepted_force),
            e.force_fl_n
        ));
    }
    std::fs::write(args.out.join("actuator.csv"), actuator_log)?;
    let mut flog = std::fs::File::create(args.out.join("faults.log"))?;
    for (t, line) in &vecu.injector().log {
        writeln!(flog, "{t:.3} {line}")?;
        eprintln!("vecu: t={t:.3} s {line}");
    }
    let complete = runner.done();
    let mut followed = false;
    let mut lost_at = None;
    for (k, e) in vecu.log().iter().enumerate() {
        followed |= e.state == FallbackState::Normal || e.heartbeat_ok;
        if followed && e.state == FallbackState::PassiveHeartbeatLost {
            #[allow(clippy::cast_precision_loss)]
            let t = k as f64 * dt;
            lost_at = Some(t);
            break;
        }
    }
    let commands = vecu.freshness();
    #[allow(clippy::cast_precision_loss)]
    let summary = RunSummary {
        clock: if lockstep { "lockstep" } else { "realtime" },
        steps: ran,
        complete,
        wall_s,
        steps_per_s: ran as f64 / wall_s.max(1e-9),
        late_steps: late,
        unanswered_syncs: unanswered,
        commands,
        heartbeat_lost_at_s: lost_at,
        faults: vecu
            .injector()
            .log
            .iter()
            .map(|(t, l)| format!("{t:.3} {l}"))
            .collect(),
    };
    std::fs::write(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    if complete {
        let r = runner.finish("over CAN")?;
        std::fs::write(
            args.out.join("metrics.json"),
            serde_json::to_string_pretty(&r.metrics)?,
        )?;
    }
    eprintln!(
        "vecu: {ran} steps{} in {wall_s:.2} s, {late} steps late by more than one period; \
         force commands older than one period in {} of {} steps ({:.3} %, age p99 {:.3} ms, \
         max {:.3} ms); wrote {}",
        if complete { "" } else { " (stopped early)" },
        commands.late,
        commands.steps,
        commands.late_fraction * 100.0,
        commands.age_p99_s * 1e3,
        commands.age_max_s * 1e3,
        args.out.display()
    );
    Ok(())
}

/// Reads every pending frame into the actuator ECU.
fn drain(bus: &Bus, vecu: &mut VirtualEcu, now_ns: u64) {
    loop {
        match bus.socket.read_frame() {
            Ok(frame) => {
                if frame.is_error_frame() {
                    continue;
                }
                let id = frame.raw_id() & 0x1FFF_FFFF;
                vecu.receive(id, frame.data(), now_ns);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
            Err(e) => {
                eprintln!("vecu: CAN read error: {e}");
                break;
            }
        }
    }
}
