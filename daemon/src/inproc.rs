//! The daemon's own [`Engine`] in the closed loop with the plant, in one process: the lockstep
//! HIL run (DESIGN §5, `can-sync`) without a bus, frame for frame.
//!
//! Per plant step k, exactly as `vecu --clock lockstep` and `chassisd` in `can-sync` mode do it
//! over CAN:
//!
//! 1. the virtual ECU ([`plant::vecu::VirtualEcu`], the code `vecu` runs) samples the sensors
//!    due at step k, encodes them with E2E (CRC, rolling counter), adds `ACTUATOR_STATUS` on its
//!    cycle and `PLANT_SYNC(k)` last, and passes them through the scenario's bus faults;
//! 2. the frames go into an in-memory transport ([`MemTransport`]); the engine drains up to
//!    the SYNC (frames behind it stay queued for the next step) and judges every frame on the
//!    plant's clock, as in `can-sync` mode;
//! 3. the engine ticks: validity, supervisor, laws, safety gate, encode, send, record;
//! 4. the frames it sent go to the actuator ECU (E2E-checked, heartbeat-gated), whose commands
//!    act on the plant over the coming step; the plant advances.
//!
//! So the only difference from the run over vcan is that nothing is lost, reordered or delayed
//! by the operating system: the metrics must agree to rounding.
//!
//! A step whose SYNC the bus faults removed does not tick the engine (in `can-sync` it would
//! be waiting); after `loop.sync_timeout_ms` of plant time without SYNC the engine ticks with
//! sync lost, as the runner does on the wall clock.

use std::collections::VecDeque;

use chassis_can::messages::Mode;
use plant::scenario::{RunResult, Runner, Scenario};
use plant::vecu::{CommandFreshness, EcuConfig, OutFrame, VirtualEcu};

use crate::Error;
use crate::clock::ManualClock;
use crate::config::{ClockMode, Config};
use crate::engine::{Engine, Sink, TickTiming};
use crate::io::{MemTransport, RxFrame};
use crate::telemetry::{Event, Faults, TickRecord};

/// Options of an in-process run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Options {
    /// The actuator ECU's tuning (as `vecu --heartbeat-timeout-cycles`).
    pub ecu: EcuConfig,
    /// Run the plant physically passive (no actuator), as `vecu --passive`.
    pub passive_plant: bool,
}

/// What an in-process run yields.
#[derive(Debug)]
pub struct InprocRun {
    /// The plant's truth log and metrics.
    pub result: RunResult,
    /// The plant's truth log as `vecu` writes it (with the actuator ECU's columns).
    pub truth_csv: String,
    /// The daemon's tick recording, one per engine tick.
    pub records: Vec<TickRecord>,
    /// The daemon's events (mode changes, faults, validity), in order.
    pub events: Vec<Event>,
    /// Mode after the last step.
    pub mode: Mode,
    /// Faults latched during the run.
    pub faults: Faults,
    /// Engine ticks run.
    pub ticks: u64,
    /// Freshness of the force commands at the actuator ECU.
    pub commands: CommandFreshness,
}

#[derive(Debug, Default)]
struct Collect {
    records: Vec<TickRecord>,
    events: Vec<Event>,
}

impl Sink for Collect {
    fn event(&mut self, e: Event) {
        self.events.push(e);
    }
    fn record(&mut self, r: &TickRecord) {
        self.records.push(*r);
    }
}

/// Runs `scenario` with the daemon's engine configured by `config` (its clock is taken as
/// `can-sync` whatever the file says) in the closed loop. The controller name in the metrics
/// is `controller`.
///
/// # Errors
/// The engine's laws reject their parameters, the scenario cannot be simulated, or a sensor
/// value does not fit the DBC.
pub fn run(
    config: &Config,
    scenario: &Scenario,
    options: Options,
    controller: &str,
) -> Result<InprocRun, Error> {
    let mut cfg = config.clone();
    cfg.timing.clock = ClockMode::CanSync;
    let mut engine = Engine::new(&cfg)?;
    let period = engine.period_ns();
    let mut runner = Runner::new(scenario, options.passive_plant)?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let dt_ns = (runner.dt() * 1e9).round() as u64;
    let mut vecu = VirtualEcu::new(dt_ns, &scenario.file.bus_faults, options.ecu, true);
    let mut transport = MemTransport::new(4096);
    let clock = ManualClock::new(0);
    let mut sink = Collect::default();
    let mut out: Vec<OutFrame> = Vec::with_capacity(32);
    let mut sent: VecDeque<(u16, [u8; 8], usize)> = VecDeque::new();
    let mut last_sync_ns: Option<u64> = None;
    let mut last_tick_ns: Option<u64> = None;
    while !runner.done() {
        let k = runner.tick() as u64;
        let sim_ns = k * dt_ns;
        // A frame the engine sent after the previous poll (none: everything is delivered at
        // once) would be read at the start of the step, as vecu drains first.
        while let Some((id, data, len)) = sent.pop_front() {
            vecu.receive(u32::from(id), &data[..len], sim_ns);
        }
        out.clear();
        vecu.publish(&mut runner, sim_ns, &mut out)
            .map_err(|_| Error::Internal("a sensor frame does not fit the DBC"))?;
        for f in &out {
            transport.push_rx(RxFrame::data(f.id, f.payload.as_slice(), sim_ns));
        }
        // The loop's monotonic clock: the plant's, offset so no time is 0.
        let now = sim_ns + period;
        clock.set(now);
        let synced = engine.drain(&mut transport, now, &mut sink).is_some();
        let tick = if synced {
            last_sync_ns = Some(now);
            engine.set_sync_lost(false, &mut sink);
            true
        } else {
            // Waiting for SYNC: a tick only when the runner would stop waiting (sync timeout
            // once SYNC has been seen, the nominal period before).
            let since = if engine.sync_seen() {
                last_sync_ns
            } else {
                last_tick_ns
            };
            let limit = if engine.sync_seen() {
                cfg.timing.sync_timeout_ns
            } else {
                period
            };
            let due = since.is_none_or(|t| now.saturating_sub(t) >= limit);
            if due && engine.sync_seen() {
                engine.set_sync_lost(true, &mut sink);
            }
            due
        };
        if tick {
            let timing = TickTiming {
                planned_ns: now,
                start_ns: now,
            };
            engine.step(&mut transport, &clock, timing, &mut sink);
            last_tick_ns = Some(now);
        }
        // The command frames and the heartbeat reach the actuator ECU before it is polled
        // (vecu waits for the heartbeat that echoes step k).
        while let Some(f) = transport.tx.pop_front() {
            vecu.receive(u32::from(f.id), &f.data[..usize::from(f.len)], sim_ns);
        }
        vecu.actuate(&mut runner, sim_ns);
        runner.advance();
    }
    let truth_csv = vecu.truth_csv(runner.log());
    let commands = vecu.freshness();
    let result = runner.finish(controller)?;
    Ok(InprocRun {
        result,
        truth_csv,
        ticks: engine.ticks(),
        mode: engine.mode(),
        faults: engine.faults(),
        records: sink.records,
        events: sink.events,
        commands,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .to_path_buf()
    }

    fn config(extra: &str) -> Config {
        let path = root().join("configs/daemon/lockstep-vcan.toml");
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("check_interface = true", "check_interface = false");
        Config::from_toml(&format!("{text}\n{extra}"), &path).unwrap()
    }

    fn scenario(text: &str) -> Scenario {
        let dir = std::env::temp_dir().join(format!("chassisd-inproc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!(
            "{:x}.toml",
            text.len() * 31 + text.bytes().map(usize::from).sum::<usize>()
        ));
        std::fs::write(&p, text).unwrap();
        Scenario::load(&p).unwrap()
    }

    fn full_car(duration_s: f64, faults: &str) -> Scenario {
        let r = root();
        scenario(&format!(
            "name = \"t\"\nvehicle = \"{}\"\nroad = \"{}\"\nduration_s = {duration_s}\nseed = 3\n{faults}",
            r.join("configs/vehicles/seed001_full.toml").display(),
            r.join("configs/roads/iso8608_class_c.toml").display(),
        ))
    }

    #[test]
    fn the_engine_arms_then_drives_the_actuators_and_skyhook_lowers_the_body_acceleration() {
        let cfg = config("");
        let s = Scenario::load(root().join("configs/scenarios/seed001_full_bump.toml")).unwrap();
        let run = run(&cfg, &s, Options::default(), "skyhook").unwrap();
        assert_eq!(run.mode, Mode::Active);
        assert_eq!(run.ticks, 4000, "one engine tick per plant step");
        assert_eq!(run.faults, Faults::default(), "{:?}", run.faults.names());
        // Active after the arming time: 3 frames to become valid, then arm_ms = 100 ms.
        let first_active = run
            .records
            .iter()
            .position(|r| r.mode == Mode::Active as u8)
            .unwrap();
        assert!((50..=56).contains(&first_active), "{first_active}");
        // Each tick answers the SYNC of its own step.
        for (k, r) in run.records.iter().enumerate() {
            assert_eq!(r.sync_step as usize, k);
        }
        assert_eq!(run.commands.late, 0);
        let passive = plant::scenario::run(&s, &mut plant::scenario::Passive).unwrap();
        let (a, p) = (&run.result.metrics.ride, &passive.metrics.ride);
        assert!(a.peak_accel_mps2 < p.peak_accel_mps2);
        assert!(
            a.weighted_rms_mps2 < 0.95 * p.weighted_rms_mps2,
            "{} vs passive {}",
            a.weighted_rms_mps2,
            p.weighted_rms_mps2
        );
        assert!(run.truth_csv.lines().nth(1).unwrap().contains(",Init,"));
    }

    #[test]
    fn a_ride_height_corrupted_in_transit_never_reaches_the_mailbox() {
        let cfg = config("");
        let faults = "[[bus_faults]]\nkind = \"corrupt_crc\"\nmessage = \"RIDE_HEIGHT\"\nstart_s = 0.5\nend_s = 0.52\n";
        let run = run(&cfg, &full_car(1.0, faults), Options::default(), "skyhook").unwrap();
        assert!(run.faults.has(crate::telemetry::Fault::InputCrc));
        // The corrupted frames of steps 250..260: the mailbox holds the last good value.
        let held = run.records[249].ride_height_m;
        for r in &run.records[250..260] {
            assert_eq!(r.ride_height_m, held, "tick {}", r.tick);
        }
        // Corrupted frames in place of the genuine ones: the input times out (3 cycles of
        // 2 ms after the last accepted frame, step 249), so Degraded from step 253 on; the
        // rejected frames themselves invalidate nothing.
        let modes: Vec<u8> = run.records[245..265].iter().map(|r| r.mode).collect();
        for r in &run.records[245..253] {
            assert_eq!(r.mode, Mode::Active as u8, "tick {}: {modes:?}", r.tick);
        }
        for r in &run.records[253..262] {
            assert_eq!(r.mode, Mode::Degraded as u8, "tick {}: {modes:?}", r.tick);
        }
        assert_eq!(run.mode, Mode::Active, "recovered");
    }

    /// Non-genuine frames between the genuine ones (repeats, jumps, replays, bad CRCs, short
    /// frames, all with wild values) on every input the law reads: not one command differs
    /// from the clean run, and the daemon stays Active throughout.
    #[test]
    fn forged_and_replayed_frames_between_the_genuine_ones_change_no_command() {
        let cfg = config("");
        let clean = run(&cfg, &full_car(1.5, ""), Options::default(), "skyhook").unwrap();
        let mut faults = String::new();
        for m in ["BODY_IMU", "RIDE_HEIGHT", "WHEEL_SPEED", "PLANT_SYNC"] {
            faults += &format!(
                "[[bus_faults]]\nkind = \"inject\"\nmessage = \"{m}\"\nstart_s = 0.3\nend_s = 1.3\n"
            );
        }
        let dirty = run(&cfg, &full_car(1.5, &faults), Options::default(), "skyhook").unwrap();
        assert_eq!(clean.records.len(), dirty.records.len());
        for (a, b) in clean.records.iter().zip(&dirty.records) {
            assert_eq!(
                (
                    a.force_n,
                    a.mode,
                    a.valid_mask,
                    a.faults,
                    a.heave_accel,
                    a.ride_height_m
                ),
                (
                    b.force_n,
                    b.mode,
                    b.valid_mask,
                    b.faults,
                    b.heave_accel,
                    b.ride_height_m
                ),
                "tick {}",
                a.tick
            );
        }
        assert_eq!(clean.truth_csv, dirty.truth_csv);
        for r in &dirty.records[150..650] {
            assert_eq!(r.mode, Mode::Active as u8, "tick {}", r.tick);
        }
        assert_eq!(
            dirty.faults,
            Faults::default(),
            "{:?}",
            dirty.faults.names()
        );
    }

    #[test]
    fn a_silent_plant_is_sync_lost_then_the_loop_recovers_without_a_false_actuator_fault() {
        use crate::telemetry::Fault;
        let cfg = config("");
        let faults = "[[bus_faults]]\nkind = \"silent\"\nstart_s = 1.0\nend_s = 1.4\n";
        let run = run(&cfg, &full_car(2.0, faults), Options::default(), "skyhook").unwrap();
        let safestop = run
            .records
            .iter()
            .position(|r| r.mode == Mode::SafeStop as u8)
            .unwrap();
        assert_eq!(
            run.records[safestop].sync_step, 499,
            "the last SYNC before the silence"
        );
        assert!(run.faults.has(Fault::SyncLost) && run.faults.has(Fault::InputTimeout));
        // After SafeStop's hold the daemon engages again; the actuator ECU's status still showed
        // the fallback of the SafeStop for a cycle, which is not a fault of the engaged loop.
        assert_eq!(run.mode, Mode::Active);
        assert!(
            !run.faults.has(Fault::ActuatorFallback),
            "{:?}",
            run.faults.names()
        );
    }
}
