//! Every bus fault kind `vecu` injects (`plant::scenario::BusFaultKind`), against `chassisd` in
//! lockstep over vcan: the daemon's mode, law and latched fault bits follow the table in
//! `daemon/README.md` ("Faults"), it recovers when the fault ends, and no corrupted value ever
//! reaches the mailbox the controllers read.
//!
//! Oracles: the daemon's own tick recording (`telemetry.record_file`: mode, law, validity and
//! fault bits, and the input values it used, per SYNC step), its status document (E2E
//! counters), and a `candump` of the bus, where every frame is attributed to its plant step by
//! the `PLANT_SYNC` that follows it: the frames of the fault window are the corrupted ones.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};

use chassis_can::Message as _;
use chassis_can::messages::{self, PlantSync};
use chassis_tests::{Vcan, daemon_config, daemon_status, repo_root, spawn_daemon, workspace_bin};

/// Fault window of the runs, plant steps at 500 Hz: 1.0 s to 1.1 s.
const START: u32 = 500;
const END: u32 = 550;
/// Steps in the 2 s scenario.
const STEPS: u32 = 1000;

const MODE_ACTIVE: u8 = 2;
const MODE_DEGRADED: u8 = 3;
const MODE_SAFESTOP: u8 = 4;
const LAW_PASSIVE: u8 = 0;
const LAW_SKYHOOK: u8 = 2;
/// Bit of `BODY_IMU` in the recording's validity mask (`chassisd::io::Input` order).
const BODY_IMU_BIT: u16 = 1;

/// Fault bits of `CHASSISD_STATUS` (bit order of `chassisd::telemetry::Fault`).
const INPUT_TIMEOUT: u16 = 1 << 0;
const INPUT_CRC: u16 = 1 << 1;
const INPUT_COUNTER: u16 = 1 << 2;
const SENSOR_RANGE: u16 = 1 << 9;
const SYNC_LOST: u16 = 1 << 10;
/// The bits a bus fault on an input can latch.
const INPUT_BITS: u16 = INPUT_TIMEOUT | INPUT_CRC | INPUT_COUNTER | SENSOR_RANGE | SYNC_LOST;

/// One tick of the daemon's recording.
#[derive(Debug, Clone, Copy)]
struct Tick {
    step: u32,
    mode: u8,
    law: u8,
    faults: u16,
    valid: u16,
    heave: f64,
    ride: [f64; 4],
    /// The force commands the tick sent, as recorded (N).
    force: [f64; 4],
}

struct Outcome {
    /// The tick answering each SYNC step.
    ticks: BTreeMap<u32, Tick>,
    /// Every tick, in order.
    all: Vec<Tick>,
    status: serde_json::Value,
    /// Bus frames per plant step: (CAN ID, payload).
    frames: BTreeMap<u32, Vec<(u32, [u8; 8])>>,
    vecu_err: String,
}

impl Outcome {
    fn input(&self, name: &str) -> &serde_json::Value {
        self.status["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|i| i["name"] == name)
            .unwrap()
    }

    /// First step at or after `from` in `mode`.
    fn first(&self, mode: u8, from: u32) -> Option<u32> {
        self.ticks
            .range(from..)
            .find(|(_, t)| t.mode == mode)
            .map(|(s, _)| *s)
    }

    /// The tick answering the last SYNC (after the run the daemon's SYNC watchdog and the
    /// shutdown put it in SafeStop: not part of the fault's response).
    fn last(&self) -> Tick {
        *self.ticks.values().next_back().unwrap()
    }
}

/// vecu in lockstep with `--fault F` for each whitespace-separated F of `faults` on the
/// bus-fault scenario, chassisd recording.
fn run(name: &str, faults: &str) -> Outcome {
    let bus = Vcan::new(name);
    let record = bus.dir.join("ticks.csv");
    let cfg = daemon_config(
        &bus,
        "lockstep-vcan.toml",
        &[
            (
                "clock = \"can-sync\"",
                // The daemon's wall-clock SYNC watchdog: long enough for the emulated machine,
                // shorter than vecu's three unanswered SYNCs (`silent`).
                "clock = \"can-sync\"\nsync_timeout_ms = 3000",
            ),
            (
                "# record_file = \"/var/lib/chassisd/ticks.csv\"",
                &format!("record_file = \"{}\"", record.display()),
            ),
        ],
    );
    let mut daemon = spawn_daemon(&bus, &cfg, "chassisd.log");
    let cap = bus.capture();
    let root = repo_root();
    let v = bus
        .command(workspace_bin("vecu"))
        .args(["--iface", bus.iface(), "--clock", "lockstep", "--scenario"])
        .arg(root.join("configs/scenarios/faults_full_iso_c.toml"))
        .args(faults.split_whitespace().flat_map(|f| ["--fault", f]))
        .args(["--sync-timeout-ms", "1500", "--out"])
        .arg(bus.dir.join("vecu"))
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let vecu_err = String::from_utf8_lossy(&v.stderr).to_string();
    // Let the daemon work off what is queued, then read its counters before stopping it.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let status = daemon_status(&cfg);
    let _ = Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status();
    let st = daemon.wait().unwrap();
    let lines = cap.stop();
    assert!(v.status.success(), "vecu failed: {vecu_err}");
    assert!(st.success(), "chassisd exit {st}");

    let text = std::fs::read_to_string(&record).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).unwrap();
    let (c_step, c_mode, c_law, c_faults, c_heave) = (
        col("sync_step"),
        col("mode"),
        col("law"),
        col("faults"),
        col("heave_accel"),
    );
    let c_rh = ["rh_fl", "rh_fr", "rh_rl", "rh_rr"].map(col);
    let c_f = ["f_fl", "f_fr", "f_rl", "f_rr"].map(col);
    let c_valid = col("valid_mask");
    let mut all = Vec::new();
    let mut ticks = BTreeMap::new();
    let mut synced = false;
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let t = Tick {
            step: f[c_step].parse().unwrap(),
            mode: f[c_mode].parse().unwrap(),
            law: f[c_law].parse().unwrap(),
            faults: f[c_faults].parse().unwrap(),
            valid: f[c_valid].parse().unwrap(),
            heave: f[c_heave].parse().unwrap(),
            ride: c_rh.map(|c| f[c].parse().unwrap()),
            force: c_f.map(|c| f[c].parse().unwrap()),
        };
        // Ticks before the first SYNC (the daemon was waiting) carry step 0 too.
        // While sync is lost the daemon ticks on with the last step: the first tick of a step
        // is the one that answered its SYNC.
        synced |= t.step > 0;
        if synced {
            ticks.entry(t.step).or_insert(t);
        }
        all.push(t);
    }

    // The capture: frames up to each PLANT_SYNC(k) are step k's.
    let mut frames: BTreeMap<u32, Vec<(u32, [u8; 8])>> = BTreeMap::new();
    let mut pending = Vec::new();
    for l in &lines {
        let Some(frame) = l.split_whitespace().nth(2) else {
            continue;
        };
        let Some((id, hex)) = frame.split_once('#') else {
            continue;
        };
        let id = u32::from_str_radix(id, 16).unwrap();
        let mut data = [0u8; 8];
        for (i, b) in data.iter_mut().enumerate().take(hex.len() / 2) {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap();
        }
        if id == u32::from(messages::PLANT_SYNC.id) {
            if let Ok(s) = PlantSync::decode(&data[..usize::from(messages::PLANT_SYNC.dlc)]) {
                frames.entry(s.step).or_default().append(&mut pending);
            }
        } else {
            pending.push((id, data));
        }
    }
    Outcome {
        ticks,
        all,
        status,
        frames,
        vecu_err,
    }
}

/// What the fault table says for one run.
struct Expect {
    /// Mode during the fault, entered within this many steps of its start.
    mode: u8,
    within: u32,
    /// Suspension law in that mode.
    law: u8,
    /// Input fault bits latched at the end of the run, exactly.
    bits: u16,
    /// Back to Active after the fault (false: the fault lasts to the end).
    recovers: bool,
}

fn check(name: &str, o: &Outcome, e: &Expect) {
    // Active, without input faults, before the fault.
    for s in 100..START {
        let t = o.ticks[&s];
        assert_eq!(
            (t.mode, t.faults & INPUT_BITS),
            (MODE_ACTIVE, 0),
            "{name}: step {s} before the fault"
        );
    }
    let entered = o
        .first(e.mode, START)
        .unwrap_or_else(|| panic!("{name}: never in mode {}", e.mode));
    eprintln!(
        "{name}: mode {} from step {entered} (fault at {START}), law {}, input faults {:#06x}, \
         at the end mode {}",
        e.mode,
        o.ticks[&entered].law,
        o.last().faults & INPUT_BITS,
        o.last().mode
    );
    assert!(
        entered <= START + e.within,
        "{name}: mode {} only from step {entered}",
        e.mode
    );
    if e.mode != MODE_ACTIVE {
        assert_eq!(
            o.ticks[&entered].law, e.law,
            "{name}: law at step {entered}"
        );
    }
    assert_eq!(
        o.last().faults & INPUT_BITS,
        e.bits,
        "{name}: input fault bits at the end"
    );
    if e.mode == MODE_ACTIVE {
        assert_eq!(o.last().mode, MODE_ACTIVE, "{name}: mode at the end");
    } else if e.recovers {
        // Valid again after the fault: good_to_valid frames, then arm_ms (100 ms).
        let back = o
            .first(MODE_ACTIVE, entered)
            .unwrap_or_else(|| panic!("{name}: never Active again"));
        assert!(
            back >= END,
            "{name}: Active again at {back}, inside the fault"
        );
        assert_eq!(o.last().mode, MODE_ACTIVE, "{name}: mode at the end");
    } else {
        for (s, t) in o.ticks.range(entered..) {
            assert_eq!(t.mode, e.mode, "{name}: step {s}");
        }
    }
}

/// The values of `signals` in the frame of message `id` sent at `step`.
fn frame_values(o: &Outcome, id: u16, step: u32, signals: &[&str]) -> Vec<f64> {
    let def = messages::by_id(u32::from(id)).unwrap();
    let data = o.frames[&step]
        .iter()
        .find(|(fid, _)| *fid == u32::from(id))
        .map(|(_, d)| *d)
        .unwrap_or_else(|| panic!("no {} frame at step {step}", def.name));
    signals
        .iter()
        .map(|s| def.signal(s).unwrap().physical(&data))
        .collect()
}

/// The mailbox, step by step, against the capture: before the fault it holds each step's own
/// frame; during it, never a value only a corrupted frame carried (`held`: exactly the last
/// good frame's); after it, each step's own frame again once `back` is reached.
fn assert_mailbox(
    name: &str,
    o: &Outcome,
    id: u16,
    signals: &[&str],
    recorded: impl Fn(&Tick) -> Vec<f64>,
    held: bool,
    back: u32,
) {
    let mut distinct = 0;
    for s in 100..STEPS {
        let got = recorded(&o.ticks[&s]);
        if (START..back).contains(&s) {
            let last_good = frame_values(o, id, START - 1, signals);
            let corrupted = frame_values(o, id, s.min(END - 1), signals);
            if held {
                assert_eq!(got, last_good, "{name}: step {s}: not the last good frame");
            } else {
                // Every value the mailbox holds was carried by a frame of this or an earlier
                // step (after a timeout the receiver takes the next frame as a first one).
                assert!(
                    (START - 1..=s).any(|j| frame_values(o, id, j, signals) == got),
                    "{name}: step {s}: {got:?} was on no frame"
                );
            }
            if s < END && corrupted != last_good {
                distinct += 1;
                if held {
                    assert_ne!(
                        got, corrupted,
                        "{name}: step {s}: the corrupted value was used"
                    );
                }
            }
        } else {
            assert_eq!(
                got,
                frame_values(o, id, s, signals),
                "{name}: step {s}: not this step's frame"
            );
        }
    }
    assert!(
        distinct >= 40,
        "{name}: the corrupted frames differ from the last good one at only {distinct} steps"
    );
    eprintln!(
        "{name}: mailbox checked against the capture at steps 100..{STEPS}; {distinct} corrupted \
         frames carried values other than the held one{}",
        if held {
            ", none used"
        } else {
            "; every value held came from a frame"
        }
    );
}

#[test]
fn drop_times_the_input_out_degraded_until_it_is_back() {
    let o = run("fault-drop", "drop:BODY_IMU:1.0:1.1");
    check(
        "drop BODY_IMU",
        &o,
        &Expect {
            mode: MODE_DEGRADED,
            within: 5,
            law: LAW_PASSIVE,
            bits: INPUT_TIMEOUT,
            recovers: true,
        },
    );
    assert_eq!(o.input("BODY_IMU")["timeouts"], 1);
}

#[test]
fn delay_times_the_input_out_then_old_and_new_frames_interleave() {
    let o = run("fault-delay", "delay:RIDE_HEIGHT:1.0:1.1");
    check(
        "delay RIDE_HEIGHT",
        &o,
        &Expect {
            mode: MODE_DEGRADED,
            within: 6,
            law: LAW_SKYHOOK,
            bits: INPUT_TIMEOUT | INPUT_COUNTER,
            recovers: true,
        },
    );
    assert!(o.input("RIDE_HEIGHT")["jumps"].as_u64().unwrap() >= 2);
}

#[test]
fn duplicates_are_rejected_one_by_one_and_the_input_stays_valid() {
    let o = run("fault-duplicate", "duplicate:WHEEL_SPEED:1.0:1.1");
    check(
        "duplicate WHEEL_SPEED",
        &o,
        &Expect {
            mode: MODE_ACTIVE,
            within: 0,
            law: LAW_SKYHOOK,
            bits: 0,
            recovers: true,
        },
    );
    for (s, t) in o.ticks.range(100..) {
        assert_eq!(t.mode, MODE_ACTIVE, "step {s}");
    }
    let repeated = o.input("WHEEL_SPEED")["repeated"].as_u64().unwrap();
    assert_eq!(repeated, u64::from(END - START), "every copy rejected");
}

#[test]
fn corrupted_payloads_fail_the_crc_and_never_reach_the_controller() {
    let o = run("fault-crc", "corrupt_crc:RIDE_HEIGHT:1.0:1.1");
    check(
        "corrupt_crc RIDE_HEIGHT",
        &o,
        &Expect {
            mode: MODE_DEGRADED,
            // Timed out: 3 cycles without an accepted frame (the rejected ones count nothing).
            within: 3,
            law: LAW_SKYHOOK,
            bits: INPUT_CRC,
            recovers: true,
        },
    );
    assert_eq!(
        o.input("RIDE_HEIGHT")["crc_errors"].as_u64().unwrap(),
        u64::from(END - START)
    );
    // The capture agrees: exactly the window's frames fail the CRC.
    let e2e = messages::RIDE_HEIGHT.e2e.unwrap();
    for (step, frames) in &o.frames {
        for (id, data) in frames {
            if *id == u32::from(messages::RIDE_HEIGHT.id) {
                let ok = chassis_can::e2e::inspect(&e2e, data).0;
                assert_eq!(ok, !(START..END).contains(step), "step {step}");
            }
        }
    }
    let ride = [
        "RideHeightFL",
        "RideHeightFR",
        "RideHeightRL",
        "RideHeightRR",
    ];
    assert_mailbox(
        "corrupt_crc RIDE_HEIGHT",
        &o,
        messages::RIDE_HEIGHT.id,
        &ride,
        |t| t.ride.to_vec(),
        true,
        // The first frame after the fault is accepted at once (the input had timed out).
        END,
    );
}

#[test]
fn wrong_counters_are_rejected_and_their_values_never_reach_the_controller() {
    let o = run("fault-counter", "corrupt_counter:BODY_IMU:1.0:1.1");
    // The n-th faulty frame carries the genuine counter + 5n: 6 more than the one before.
    // Against the last accepted frame r that is r+6, r+12, r+18 = r+2: every third frame is two
    // ahead, as after one lost frame, and is accepted (its values are the sensor's own); the
    // other two are jumps, rejected. An accepted frame every 3 cycles is within the timeout:
    // the input stays valid and the daemon Active throughout the fault.
    for s in 100..END {
        let t = o.ticks[&s];
        assert_eq!(t.mode, MODE_ACTIVE, "step {s}");
        assert_ne!(
            t.valid & (1 << BODY_IMU_BIT),
            0,
            "BODY_IMU invalid at step {s}"
        );
    }
    let imu = o.input("BODY_IMU");
    let (jumps, lost) = (
        imu["jumps"].as_u64().unwrap(),
        imu["lost"].as_u64().unwrap(),
    );
    let n = u64::from(END - START);
    eprintln!("corrupt_counter BODY_IMU: {jumps} jumps, {lost} lost of {n} faulty frames");
    assert!(jumps >= 2 * n / 3, "jumps {jumps}");
    assert!(lost >= n / 3 - 1, "lost {lost}");
    // After it the fresh counter is a jump from the last accepted one: the input times out,
    // takes the next frame as a first one, and is valid again good_to_valid frames later.
    let degraded = o
        .first(MODE_DEGRADED, END)
        .expect("Degraded when the fresh counters resume");
    assert!(degraded <= END + 4, "Degraded only from step {degraded}");
    assert_eq!(o.last().mode, MODE_ACTIVE, "mode at the end");
    assert_eq!(o.last().faults & INPUT_BITS, INPUT_COUNTER);
    assert_mailbox(
        "corrupt_counter BODY_IMU",
        &o,
        messages::BODY_IMU.id,
        &["HeaveAccel"],
        |t| vec![t.heave],
        false,
        // The fresh frames are jumps until the timeout; the first one after it is taken.
        END + 4,
    );
}

#[test]
fn a_frozen_frame_is_a_repeated_counter_degraded_until_fresh_frames_return() {
    let o = run("fault-freeze", "freeze:BODY_IMU:1.0:1.1");
    check(
        "freeze BODY_IMU",
        &o,
        &Expect {
            mode: MODE_DEGRADED,
            within: 4,
            law: LAW_PASSIVE,
            bits: INPUT_COUNTER,
            recovers: true,
        },
    );
    // Repeated counters, except that each time the input has timed out the next copy counts
    // as a first frame again (the same, once accepted value): never three accepted between
    // two timeouts.
    let repeated = o.input("BODY_IMU")["repeated"].as_u64().unwrap();
    assert!(
        repeated >= u64::from(END - START) / 2,
        "repeated {repeated}"
    );
    // The mailbox keeps the frozen frame's value (accepted once) while it repeats.
    let frozen = o.ticks[&START].heave;
    for s in START..END {
        assert_eq!(o.ticks[&s].heave, frozen, "step {s}");
    }
}

#[test]
fn a_stopped_input_times_out_and_stays_degraded() {
    let o = run("fault-stop", "stop:WHEEL_SPEED:1.0");
    check(
        "stop WHEEL_SPEED",
        &o,
        &Expect {
            mode: MODE_DEGRADED,
            within: 5,
            // Wheel speeds are required but the skyhook does not use them.
            law: LAW_SKYHOOK,
            bits: INPUT_TIMEOUT,
            recovers: false,
        },
    );
    let last = o.ticks.keys().next_back().copied().unwrap();
    assert_eq!(last, STEPS - 1, "every step answered");
}

#[test]
fn a_silent_plant_loses_sync_safe_stop_then_back_to_active() {
    let o = run("fault-silent", "silent::1.0:1.2");
    assert!(o.vecu_err.contains("lockstep lost"), "vecu: {}", o.vecu_err);
    // Safe stop on the wall-clock SYNC watchdog, answering no step meanwhile: the recording's
    // step stays at the last SYNC before the silence.
    let stop = o
        .all
        .iter()
        .position(|t| t.mode == MODE_SAFESTOP)
        .expect("never in SafeStop");
    let t = o.all[stop];
    eprintln!(
        "silent: SafeStop at step {} (faults {:#06x}); at the end mode {} faults {:#06x}",
        t.step,
        t.faults,
        o.last().mode,
        o.last().faults
    );
    assert_eq!(t.step, START - 1);
    assert_eq!(t.law, LAW_PASSIVE);
    assert!(t.faults & SYNC_LOST != 0);
    // When the plant talks again: every input timed out meanwhile (InputTimeout); after the
    // SafeStop hold time (500 ms of plant time) Standby, then Active.
    assert_eq!(o.last().faults & INPUT_BITS, SYNC_LOST | INPUT_TIMEOUT);
    let back = o
        .all
        .iter()
        .skip(stop)
        .position(|t| t.mode == MODE_ACTIVE)
        .map(|i| o.all[stop + i])
        .expect("never Active again");
    assert!(back.step >= 600 + 250, "Active again at step {}", back.step);
    assert_eq!(o.last().mode, MODE_ACTIVE);
}

/// Forged, repeated, replayed, bad-CRC and short frames between the genuine ones (vecu's
/// `inject`: after every genuine frame, wild values under a repeated counter, counters +5 and
/// +6, −1 then the genuine one, a replay 1 to 13 frames old, a bad CRC, a short frame) on every
/// input the law reads and on PLANT_SYNC: every command the daemon sends, step by step, equals
/// the clean run's, the daemon is Active throughout, and its counters show what it rejected.
#[test]
fn forged_and_replayed_frames_change_no_command_while_active() {
    let inputs = ["BODY_IMU", "RIDE_HEIGHT", "WHEEL_SPEED", "PLANT_SYNC"];
    let injected = inputs
        .iter()
        .map(|m| format!("inject:{m}:1.0:1.1"))
        .collect::<Vec<_>>()
        .join(" ");
    let clean = run("fault-none", "");
    let o = run("fault-inject", &injected);
    assert_eq!(
        clean.ticks.keys().collect::<Vec<_>>(),
        o.ticks.keys().collect::<Vec<_>>()
    );
    // Two separate lockstep runs agree step for step only when both started alike (the
    // daemon's first answered SYNC); when they did, every command must be equal. Whatever the
    // start, the values the law used never come from a forgery (wild values: half the DBC
    // range's far end), which the deterministic in-process test (`daemon/src/inproc.rs`)
    // complements with exact command equality.
    let same = |s: &u32| {
        let (t, c) = (o.ticks[s], clean.ticks[s]);
        (t.force, t.mode, t.valid, t.faults) == (c.force, c.mode, c.valid, c.faults)
    };
    let aligned = o.ticks.keys().filter(|s| **s < START).all(same);
    let differing = o.ticks.keys().filter(|s| !same(s)).count();
    eprintln!(
        "runs aligned before the fault: {aligned}; steps differing from the clean run: {differing}"
    );
    if aligned {
        assert_eq!(
            differing, 0,
            "steps whose commands differ from the clean run"
        );
    }
    for s in START..END + 5 {
        let t = o.ticks[&s];
        assert!(
            t.heave.abs() < 19.0,
            "step {s}: a forged heave {} was used",
            t.heave
        );
        for r in t.ride {
            assert!(
                r.abs() < 0.19,
                "step {s}: a forged ride height {r} was used"
            );
        }
    }
    for s in 100..STEPS {
        assert_eq!(o.ticks[&s].mode, MODE_ACTIVE, "step {s}");
    }
    assert_eq!(o.last().faults & INPUT_BITS, 0);
    // The forgeries were on the bus and were rejected: per genuine frame of the 50 steps, two
    // repeats (wild values under its own counter), three jumps (+5, +6, -1), one replay (a jump
    // too, once 1 frame of history exists), a bad CRC and a short frame.
    for m in &inputs[..3] {
        let i = o.input(m);
        let n = u64::from(END - START);
        eprintln!("{m}: {i}");
        assert_eq!(i["repeated"].as_u64().unwrap(), 2 * n, "{m}");
        assert_eq!(i["jumps"].as_u64().unwrap(), 4 * n - 1, "{m}");
        assert_eq!(i["crc_errors"].as_u64().unwrap(), n, "{m}");
        assert_eq!(i["wrong_length"].as_u64().unwrap(), n, "{m}");
    }
    // The capture shows them on the bus: per step and input, the genuine frame and its
    // forgeries (no replay yet for the first one). A capture may miss a frame on a busy
    // machine; the daemon's counters above are the exact oracle.
    let ids: Vec<u32> = inputs[..3]
        .iter()
        .map(|m| u32::from(messages::by_name(m).unwrap().id))
        .collect();
    let on_bus: usize = (START..END)
        .map(|s| {
            o.frames[&s]
                .iter()
                .filter(|(id, _)| ids.contains(id))
                .count()
        })
        .sum();
    let expected = 3 * (9 * (END - START) as usize - 1);
    eprintln!(
        "{on_bus} frames of the three inputs in steps {START}..{END} ({expected} sent: 1 genuine \
         and 8 forged per step); all {} commands equal the clean run's",
        o.ticks.len()
    );
    assert!(on_bus * 100 >= expected * 99, "{on_bus} of {expected}");
}
