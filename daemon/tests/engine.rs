//! The loop's logic with an in-memory transport and a hand-driven clock: modes, E2E
//! rejection, timeouts, interface loss, bus-off, overruns, the shutdown sequence.

mod common;

use chassis_can::e2e::inspect;
use chassis_can::messages::{self, Mode, SuspController};
use chassisd::clock::{Clock, ManualClock};
use chassisd::engine::{Engine, Sink, TickTiming};
use chassisd::io::{MemTransport, RxFrame, TransportError};
use chassisd::rt::{LoopIo, run_loop};
use chassisd::telemetry::{Event, Fault, Shared, TickRecord};
use common::{MS, Plant, config, config_on, forces, heartbeats};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(Default)]
struct Events(Vec<Event>);

impl Sink for Events {
    fn event(&mut self, e: Event) {
        self.0.push(e);
    }
    fn record(&mut self, _r: &TickRecord) {}
}

struct Rig {
    engine: Engine,
    t: MemTransport,
    clock: ManualClock,
    plant: Plant,
    ev: Events,
}

impl Rig {
    fn new(extra: &str) -> Self {
        Self::on("seed001_full.toml", extra)
    }

    fn on(vehicle: &str, extra: &str) -> Self {
        let cfg = config_on(vehicle, extra);
        Self {
            engine: Engine::new(&cfg).unwrap(),
            t: MemTransport::new(4096),
            clock: ManualClock::new(1_000 * MS),
            plant: Plant::default(),
            ev: Events::default(),
        }
    }

    /// One 2 ms tick; the plant's frames (when `sensors`) arrive 0.5 ms before it.
    fn tick(&mut self, sensors: bool) {
        self.clock.advance(2 * MS);
        let now = self.clock.now_ns();
        if sensors {
            self.plant.push_step(&mut self.t, now - MS / 2);
        }
        let timing = TickTiming {
            planned_ns: now,
            start_ns: now,
        };
        self.engine
            .tick(&mut self.t, &self.clock, timing, &mut self.ev);
    }

    fn run(&mut self, n: usize, sensors: bool) {
        for _ in 0..n {
            self.tick(sensors);
        }
    }
}

#[test]
fn standby_until_every_required_input_is_valid_then_active_with_a_counting_heartbeat() {
    let mut r = Rig::new("");
    r.run(20, false);
    assert_eq!(r.engine.mode(), Mode::Standby);
    // Only two of the three required inputs: still Standby.
    for _ in 0..20 {
        r.clock.advance(2 * MS);
        let now = r.clock.now_ns();
        let (a, b) = (r.plant.imu(now), r.plant.ride(now));
        r.t.push_rx(a);
        r.t.push_rx(b);
        r.engine.tick(
            &mut r.t,
            &r.clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut r.ev,
        );
    }
    assert_eq!(r.engine.mode(), Mode::Standby);
    r.run(3, true); // 3 good frames to become valid
    assert_eq!(r.engine.mode(), Mode::Standby, "arming time not yet over");
    r.run(6, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    assert_eq!(r.engine.law(), SuspController::Skyhook);

    // One heartbeat and one force command per tick; the heartbeat's counter increments by one.
    let hb: Vec<_> =
        r.t.tx
            .iter()
            .filter(|f| f.id == messages::CHASSISD_STATUS.id)
            .collect();
    assert_eq!(hb.len(), 49);
    assert_eq!(forces(&r.t).len(), 49);
    let e2e = messages::CHASSISD_STATUS.e2e.unwrap();
    for (k, f) in hb.iter().enumerate() {
        let (crc_ok, _, _, counter) = inspect(&e2e, &f.data[..8]);
        assert!(crc_ok);
        assert_eq!(usize::from(counter), k % 16);
    }
    let modes: Vec<Mode> = heartbeats(&r.t).iter().map(|h| h.mode).collect();
    assert_eq!(modes[0], Mode::Standby);
    assert_eq!(*modes.last().unwrap(), Mode::Active);
    // Commands are off (zero) until Active.
    assert!(
        heartbeats(&r.t)
            .iter()
            .zip(forces(&r.t))
            .all(|(h, f)| h.mode == Mode::Active || f.force_fl == 0.0)
    );
}

#[test]
fn a_frame_with_a_bad_crc_and_a_tempting_value_never_changes_a_command() {
    let mut r = Rig::new("");
    r.run(30, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    let before = *forces(&r.t).last().unwrap();
    // A body acceleration of 39 m/s² would swing the skyhook force by hundreds of newtons.
    for _ in 0..20 {
        r.clock.advance(2 * MS);
        let now = r.clock.now_ns();
        r.plant.heave_accel = 39.0;
        let mut bad = r.plant.imu(now);
        r.plant.heave_accel = 0.0;
        bad.data[0] ^= 0x5A; // break the CRC byte
        let (good_r, good_w) = (r.plant.ride(now), r.plant.wheel(now));
        r.t.push_rx(bad);
        r.t.push_rx(good_r);
        r.t.push_rx(good_w);
        r.engine.tick(
            &mut r.t,
            &r.clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut r.ev,
        );
        // Interleave good IMU frames: the bad ones between them invalidate nothing.
        let good = r.plant.imu(now);
        r.t.push_rx(good);
    }
    for f in forces(&r.t).iter().rev().take(20) {
        assert_eq!(
            f.force_fl, before.force_fl,
            "a corrupted value reached a command"
        );
        assert_eq!(f.force_rr, before.force_rr);
    }
    let snap = r.engine.snapshot();
    assert_eq!(
        snap.inputs[1].stats.crc_errors, 20,
        "the bad frames were seen"
    );
}

#[test]
fn a_sensor_that_stops_degrades_within_its_timeout_plus_one_period() {
    let mut r = Rig::new("");
    r.run(30, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    // Stop RIDE_HEIGHT only (timeout 3 cycles = 6 ms), keep the others.
    let stop = r.clock.now_ns() + 2 * MS;
    let mut degraded_at = None;
    for _ in 0..10 {
        r.clock.advance(2 * MS);
        let now = r.clock.now_ns();
        let (a, w) = (r.plant.imu(now), r.plant.wheel(now));
        r.t.push_rx(a);
        r.t.push_rx(w);
        r.engine.tick(
            &mut r.t,
            &r.clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut r.ev,
        );
        if r.engine.mode() == Mode::Degraded && degraded_at.is_none() {
            degraded_at = Some(now);
        }
    }
    let last_frame = stop - 2 * MS - MS / 2;
    let at = degraded_at.expect("never degraded");
    assert!(
        at - last_frame <= 6 * MS + 2 * MS,
        "degraded {} ms after the last frame",
        (at - last_frame) / MS
    );
    // Skyhook on the IMU alone keeps running; the fault is latched.
    assert_eq!(r.engine.law(), SuspController::Skyhook);
    assert!(r.engine.faults().has(Fault::InputTimeout));
    // IMU gone too: passive.
    r.run(0, false);
    for _ in 0..6 {
        r.clock.advance(2 * MS);
        let now = r.clock.now_ns();
        let w = r.plant.wheel(now);
        r.t.push_rx(w);
        r.engine.tick(
            &mut r.t,
            &r.clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut r.ev,
        );
    }
    assert_eq!(r.engine.mode(), Mode::Degraded);
    assert_eq!(r.engine.law(), SuspController::Passive);
    assert_eq!(r.engine.last_output().force_n, [0.0; 4]);
    // Everything back: Active again.
    r.run(10, true);
    assert_eq!(r.engine.mode(), Mode::Active);
}

#[test]
fn interface_down_is_a_safe_stop_and_active_again_when_it_returns() {
    let mut r = Rig::new("");
    r.run(30, true);
    r.t.fail_send = Some(TransportError::Down);
    r.run(3, true);
    assert_eq!(r.engine.mode(), Mode::SafeStop);
    assert!(r.engine.faults().has(Fault::IfaceDown));
    assert!(
        r.ev.0
            .iter()
            .any(|e| matches!(e, Event::Link { up: false, .. }))
    );
    r.t.fail_send = None;
    r.run(30, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    assert!(
        r.ev.0
            .iter()
            .any(|e| matches!(e, Event::Link { up: true, .. }))
    );
    let hb = heartbeats(&r.t);
    assert!(
        hb.last().unwrap().fault_iface_down,
        "latched in the heartbeat"
    );
}

#[test]
fn bus_off_error_frame_is_a_safe_stop_then_recovers() {
    let mut r = Rig::new("");
    r.run(30, true);
    let now = r.clock.now_ns();
    r.t.push_rx(RxFrame::error(libc::CAN_ERR_BUSOFF, [0; 8], now));
    r.run(1, true);
    assert_eq!(r.engine.mode(), Mode::SafeStop);
    assert!(r.ev.0.iter().any(|e| matches!(
        e,
        Event::ErrorFrame { bits, .. } if bits & libc::CAN_ERR_BUSOFF != 0
    )));
    // Error-passive from the controller-problem byte.
    let mut d = [0u8; 8];
    #[allow(clippy::cast_possible_truncation)]
    {
        d[1] = libc::CAN_ERR_CRTL_RX_PASSIVE as u8;
    }
    r.t.push_rx(RxFrame::error(libc::CAN_ERR_CRTL, d, now));
    r.run(60, true);
    assert!(r.engine.faults().has(Fault::BusOff));
    assert!(r.engine.faults().has(Fault::BusErrorPassive));
    assert!(
        r.ev.0
            .iter()
            .any(|e| matches!(e, Event::BusOffRecovered { .. }))
    );
    assert_eq!(r.engine.mode(), Mode::Active);
    assert!(heartbeats(&r.t).last().unwrap().fault_bus_off);
}

#[test]
fn overruns_are_counted_and_never_caught_up_with_a_burst() {
    let cfg = config("");
    let mut engine = Engine::new(&cfg).unwrap();
    let mut t = MemTransport::new(4096);
    let clock = ManualClock::new(1_000 * MS);
    // Every wake-up 5 ms late on a 2 ms period: each tick misses the next two deadlines.
    clock.set_lateness(5 * MS);
    let stop = Arc::new(AtomicBool::new(false));
    let shared = Arc::new(Shared::default());
    let mut io = LoopIo {
        sink: Events::default(),
        snapshots: None,
        snapshot_every: 10,
        shared: Arc::clone(&shared),
        stop: Arc::clone(&stop),
        sync_timeout_ns: 20 * MS,
    };
    // Run on a thread; stop it after a while of loop time.
    let c2 = clock.clone();
    let stopper = std::thread::spawn(move || {
        while c2.now_ns() < 1_200 * MS {
            std::thread::yield_now();
        }
        stop.store(true, std::sync::atomic::Ordering::Release);
    });
    run_loop(
        &mut engine,
        &mut t,
        &clock,
        chassisd::config::ClockMode::Monotonic,
        &mut io,
    );
    stopper.join().unwrap();
    let ticks = engine.ticks();
    let overruns = engine.overruns();
    assert!(ticks > 10);
    // Each tick consumed 3 periods (its own + 2 missed): no burst of catch-up ticks.
    assert!(
        overruns >= 2 * (ticks - 1) - 2,
        "{ticks} ticks, {overruns} overruns"
    );
    assert!(overruns <= 2 * ticks + 2);
    assert!(engine.faults().has(Fault::Overrun));
    let hb = heartbeats(&t);
    assert!(hb.last().unwrap().overrun_count > 0);
    assert_eq!(
        hb.last().unwrap().mode,
        Mode::SafeStop,
        "shutdown: safe stop"
    );
}

#[test]
fn shutdown_sends_the_safe_command_set_with_a_safestop_heartbeat() {
    let mut r = Rig::new("");
    r.run(30, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    r.engine.request_shutdown();
    let sent_before = r.t.tx.len();
    let mut n = 0;
    while !r.engine.finished() {
        r.tick(true);
        n += 1;
        assert!(n < 10);
    }
    let tail: Vec<_> = r.t.tx.iter().skip(sent_before).collect();
    for f in &tail {
        match f.id {
            id if id == messages::ACTUATOR_FORCE_CMD.id => {
                let m =
                    <messages::ActuatorForceCmd as chassis_can::Message>::decode(&f.data).unwrap();
                assert_eq!([m.force_fl, m.force_fr, m.force_rl, m.force_rr], [0.0; 4]);
            }
            id if id == messages::AIR_VALVE_CMD.id => {
                let m = <messages::AirValveCmd as chassis_can::Message>::decode(
                    &f.data[..usize::from(f.len)],
                )
                .unwrap();
                assert_eq!([m.valve_fl, m.valve_fr, m.valve_rl, m.valve_rr], [0.0; 4]);
            }
            id if id == messages::ABS_CMD.id => {
                let m = <messages::AbsCmd as chassis_can::Message>::decode(&f.data).unwrap();
                assert!(!m.abs_active_fl && !m.abs_active_fr && !m.abs_active_rl);
                assert!(!m.abs_active_rr);
            }
            id if id == messages::CHASSISD_STATUS.id => {
                let m =
                    <messages::ChassisdStatus as chassis_can::Message>::decode(&f.data).unwrap();
                assert_eq!(m.mode, Mode::SafeStop);
            }
            other => panic!("unexpected ID {other:#x}"),
        }
    }
    // Every output message is in the safe set, each shutdown tick.
    let ids: std::collections::BTreeSet<u16> = tail.iter().map(|f| f.id).collect();
    assert_eq!(ids.len(), 4);
    assert!(r.ev.0.iter().any(|e| matches!(e, Event::SafeSetSent)));
}

#[test]
fn lockstep_answers_each_sync_with_its_step_after_the_commands() {
    let text = common::BASE.replace("clock = \"monotonic\"", "clock = \"can-sync\"");
    let cfg = chassisd::Config::from_toml(&text, &common::source()).unwrap();
    let mut engine = Engine::new(&cfg).unwrap();
    let mut t = MemTransport::new(4096);
    let clock = ManualClock::new(1_000 * MS);
    let mut plant = Plant {
        step: 70_000,
        ..Plant::default()
    };
    let mut ev = Events::default();
    for _ in 0..40 {
        clock.advance(2 * MS);
        let now = clock.now_ns();
        plant.push_step(&mut t, now);
        let s = plant.sync(now);
        t.push_rx(s);
        let step = engine.drain(&mut t, now, &mut ev).expect("sync seen");
        engine.step(
            &mut t,
            &clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut ev,
        );
        let last = *t.tx.back().unwrap();
        assert_eq!(last.id, messages::CHASSISD_STATUS.id, "heartbeat last");
        let hb = <messages::ChassisdStatus as chassis_can::Message>::decode(&last.data).unwrap();
        #[allow(clippy::cast_possible_truncation)]
        let low = step as u16;
        assert_eq!(hb.sync_echo, low);
    }
    assert_eq!(engine.mode(), Mode::Active);
}

#[test]
fn a_sync_frame_between_sensor_frames_does_not_stop_the_drain_in_monotonic_mode() {
    let mut r = Rig::new("");
    for _ in 0..30 {
        r.clock.advance(2 * MS);
        let now = r.clock.now_ns();
        let (i, s, h, w) = (
            r.plant.imu(now),
            r.plant.sync(now),
            r.plant.ride(now),
            r.plant.wheel(now),
        );
        for f in [i, s, h, w] {
            r.t.push_rx(f);
        }
        r.engine.tick(
            &mut r.t,
            &r.clock,
            TickTiming {
                planned_ns: now,
                start_ns: now,
            },
            &mut r.ev,
        );
        assert!(r.t.rx.is_empty(), "frames left behind the SYNC");
    }
    assert_eq!(r.engine.mode(), Mode::Active);
    assert!(!r.engine.faults().has(Fault::InputTimeout));
}

/// A lockstep plant: sends the sensor frames of step k and SYNC(k), then waits for the
/// heartbeat echoing k before it integrates (2 ms of plant time) and sends step k + 1.
struct LockstepPlant {
    clock: ManualClock,
    plant: Plant,
    queue: std::collections::VecDeque<RxFrame>,
    waiting: bool,
    steps_left: u32,
    /// (echo, mode) of every heartbeat, and the IDs sent, in order.
    heartbeats: Vec<(u16, Mode, bool)>,
    sent_ids: Vec<u16>,
    last_sync_ns: u64,
    stop: Arc<AtomicBool>,
}

impl chassisd::io::Transport for LockstepPlant {
    fn recv(&mut self) -> Result<Option<RxFrame>, TransportError> {
        if self.queue.is_empty() && !self.waiting && self.steps_left > 0 {
            self.clock.advance(2 * MS);
            let now = self.clock.now_ns();
            let (a, b, c) = (
                self.plant.imu(now),
                self.plant.ride(now),
                self.plant.wheel(now),
            );
            let s = self.plant.sync(now);
            self.queue.extend([a, b, c, s]);
            self.last_sync_ns = now;
            self.waiting = true;
            self.steps_left -= 1;
        }
        Ok(self.queue.pop_front())
    }
    fn wait_readable(&mut self, timeout_ns: u64) -> Result<bool, TransportError> {
        if !self.queue.is_empty() || (!self.waiting && self.steps_left > 0) {
            return Ok(true);
        }
        self.clock.advance(timeout_ns);
        Ok(false)
    }
    fn send(&mut self, id: u16, data: &[u8]) -> Result<(), TransportError> {
        self.sent_ids.push(id);
        if id == messages::CHASSISD_STATUS.id {
            let h = <messages::ChassisdStatus as chassis_can::Message>::decode(data).unwrap();
            self.heartbeats
                .push((h.sync_echo, h.mode, h.fault_sync_lost));
            #[allow(clippy::cast_possible_truncation)]
            let current = (self.plant.step.wrapping_sub(1)) as u16;
            if self.waiting && h.sync_echo == current {
                self.waiting = false;
            }
            if h.fault_sync_lost && h.mode == Mode::SafeStop {
                self.stop.store(true, std::sync::atomic::Ordering::Release);
            }
        }
        Ok(())
    }
}

#[test]
fn can_sync_runs_one_tick_per_sync_answers_each_step_and_detects_sync_loss() {
    let text = common::BASE.replace("clock = \"monotonic\"", "clock = \"can-sync\"");
    let cfg = chassisd::Config::from_toml(&text, &common::source()).unwrap();
    let mut engine = Engine::new(&cfg).unwrap();
    let clock = ManualClock::new(1_000 * MS);
    let stop = Arc::new(AtomicBool::new(false));
    let mut plant = LockstepPlant {
        clock: clock.clone(),
        plant: Plant {
            step: 100,
            ..Plant::default()
        },
        queue: std::collections::VecDeque::new(),
        waiting: false,
        steps_left: 300,
        heartbeats: Vec::new(),
        sent_ids: Vec::new(),
        last_sync_ns: 0,
        stop: Arc::clone(&stop),
    };
    let mut io = LoopIo {
        sink: Events::default(),
        snapshots: None,
        snapshot_every: 10,
        shared: Arc::new(Shared::default()),
        stop: Arc::clone(&stop),
        sync_timeout_ns: cfg.timing.sync_timeout_ns,
    };
    run_loop(
        &mut engine,
        &mut plant,
        &clock,
        chassisd::config::ClockMode::CanSync,
        &mut io,
    );
    // Every step answered once, in order, by a heartbeat echoing it.
    let echoes: Vec<u16> = plant
        .heartbeats
        .iter()
        .filter(|(_, _, lost)| !lost)
        .map(|h| h.0)
        .collect();
    let steps: Vec<u16> = (100u16..400).collect();
    assert_eq!(echoes, steps, "one heartbeat per SYNC step");
    // The commands of a step go before its heartbeat.
    let first_hb = plant
        .sent_ids
        .iter()
        .position(|&id| id == messages::CHASSISD_STATUS.id)
        .unwrap();
    assert_eq!(plant.sent_ids[first_hb - 1], messages::ABS_CMD.id);
    assert!(
        plant.heartbeats.iter().any(|h| h.1 == Mode::Active),
        "Active in lockstep"
    );
    // Wake-up latency is measured from the SYNC frame's reception on the loop's clock (here
    // the tick starts at the instant the SYNC arrives), not from the plant-clock stamps the
    // frames carry for their E2E ages.
    let wake = engine.snapshot().wake.summary();
    assert!(wake.count >= 300, "one wake-up per tick: {wake:?}");
    assert!(wake.max_us < 1.0, "SYNC-triggered wake-up latency {wake:?}");
    // The plant stopped: sync lost, SafeStop after the sync timeout.
    assert!(engine.faults().has(Fault::SyncLost));
    let lost_at = clock.now_ns();
    assert!(lost_at - plant.last_sync_ns >= cfg.timing.sync_timeout_ns);
    assert_eq!(engine.mode(), Mode::SafeStop);
}

#[test]
fn abs_and_levelling_laws_from_the_controllers_crate_run_when_their_inputs_are_valid() {
    let mut r = Rig::on(
        "seed000_air_full.toml",
        "[abs]\nlaw = \"pid-slip\"\nparams_file = \"../controllers/abs_pid_seed000.toml\"\n\
         [air_valves]\nlaw = \"levelling\"\nparams_file = \"../controllers/air_levelling.toml\"\n",
    );
    // Ride height 2 cm low. Braking at 20 m/s with wheels at 50 rad/s × 0.3 m = 15 m/s:
    // slip 0.25 over the 0.2 target, so the ABS modulates below the demand, and levelling
    // holds (valves closed) while the driver brakes.
    r.plant.ride_height = -0.02;
    let mut sender = chassis_can::e2e::E2eSender::new();
    let mut run = |r: &mut Rig, demand_kpa: f64| {
        for _ in 0..60 {
            r.clock.advance(2 * MS);
            let now = r.clock.now_ns();
            r.plant.push_step(&mut r.t, now - MS / 2);
            let p = sender
                .encode(&messages::VehicleRef {
                    ref_speed: 20.0,
                    driver_brake_demand: demand_kpa,
                })
                .unwrap();
            r.t.push_rx(RxFrame::data(messages::VEHICLE_REF.id, p.as_slice(), now));
            let w = messages::WheelSpeed {
                wheel_speed_fl: 50.0,
                wheel_speed_fr: 50.0,
                wheel_speed_rl: 50.0,
                wheel_speed_rr: 50.0,
            };
            // Replace the plant's 60 rad/s wheel frame with a slipping one.
            r.t.rx
                .retain(|f| f.id != u32::from(messages::WHEEL_SPEED.id));
            let p = r.plant.senders[2].encode(&w).unwrap();
            r.t.push_rx(RxFrame::data(messages::WHEEL_SPEED.id, p.as_slice(), now));
            r.engine.tick(
                &mut r.t,
                &r.clock,
                TickTiming {
                    planned_ns: now,
                    start_ns: now,
                },
                &mut r.ev,
            );
        }
    };
    run(&mut r, 8000.0);
    assert_eq!(r.engine.mode(), Mode::Active);
    let out = *r.engine.last_output();
    assert_eq!(
        out.valve, [0.0; 4],
        "levelling holds while braking: {out:?}"
    );
    assert!(
        out.abs_modulating.iter().all(|m| *m),
        "ABS modulating: {out:?}"
    );
    assert!(
        out.abs_pressure_kpa.iter().all(|p| *p < 8000.0),
        "below the demand: {out:?}"
    );
    let abs =
        r.t.tx
            .iter()
            .rev()
            .find(|f| f.id == messages::ABS_CMD.id)
            .unwrap();
    let m = <messages::AbsCmd as chassis_can::Message>::decode(&abs.data).unwrap();
    assert!(m.abs_active_fl && m.pressure_cmd_fl < 8000.0);
    // Brake released: levelling fills the low corners.
    run(&mut r, 0.0);
    let out = *r.engine.last_output();
    assert!(
        out.valve.iter().all(|v| *v > 0.0),
        "levelling fills: {out:?}"
    );
    // The reference stops: ABS falls back to pass-through.
    for _ in 0..20 {
        r.tick(true);
    }
    assert_eq!(r.engine.last_output().abs_modulating, [false; 4]);
}

/// The PID suspension law in the loop: Active with the PID label, a force that opposes the
/// body's rising velocity and grows with it; passive (and restarted) when the IMU stops.
#[test]
fn pid_law_runs_in_the_loop_and_opposes_the_body_velocity() {
    let text = common::BASE.replace(
        "law = \"skyhook\"\nskyhook_file = \"../controllers/skyhook_active.toml\"",
        "law = \"pid\"\n[suspension.pid]\nkp = 3000.0\nki = 0.0",
    );
    let cfg = chassisd::Config::from_toml(&text, &common::source()).unwrap();
    let mut r = Rig {
        engine: Engine::new(&cfg).unwrap(),
        t: MemTransport::new(4096),
        clock: ManualClock::new(1_000 * MS),
        plant: Plant::default(),
        ev: Events::default(),
    };
    r.run(20, true);
    assert_eq!(r.engine.mode(), Mode::Active);
    assert_eq!(r.engine.law(), SuspController::Pid);
    // A constant upward heave acceleration: the (leaky) body velocity rises, the force is
    // −Kp·żs at every corner, growing in magnitude.
    r.plant.heave_accel = 1.0;
    r.t.tx.clear();
    r.run(100, true);
    let f: Vec<f64> = forces(&r.t).iter().map(|c| c.force_fl).collect();
    assert_eq!(f.len(), 100);
    assert!(f[10] < 0.0, "{:?}", &f[..12]);
    assert!(f.windows(2).skip(2).all(|w| w[1] <= w[0]), "{f:?}");
    // After 0.2 s of 1 m/s² the leaky integrator's body velocity is (1 − e^(−ω·t))/ω with
    // ω = 2π·0.3 Hz: 0.1666 m/s, so −Kp·żs ≈ −500 N (one tick of timing either way: ±5 N;
    // the DBC's force resolution is 2 N).
    let w = 2.0 * std::f64::consts::PI * 0.3;
    let expected = -3000.0 * (1.0 - (-w * 0.2).exp()) / w;
    let last = *f.last().unwrap();
    assert!((last - expected).abs() < 8.0, "{last} vs {expected}");
    let c = forces(&r.t).last().copied().unwrap();
    assert_eq!([c.force_fl, c.force_fr, c.force_rl], [c.force_rr; 3]);
}
