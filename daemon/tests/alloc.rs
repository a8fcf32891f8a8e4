//! Zero heap allocations per tick in steady state: a counting global allocator around the
//! whole tick path (drain, E2E, mailbox, estimator, skyhook or PID, gate, encode, send, event
//! and record rings, status snapshot), with an in-memory transport.
//!
//! One test in this binary, so no other test thread allocates while it counts.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use chassis_can::messages::Mode;
use chassisd::clock::{Clock, ManualClock};
use chassisd::engine::{Engine, TickTiming};
use chassisd::io::MemTransport;
use chassisd::rt::RingSink;
use chassisd::telemetry::{Event, TickRecord};
use common::{MS, Plant, config_on};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the test's own thread is counted (libtest's main thread may allocate meanwhile).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(std::cell::Cell::get) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_ticks_do_not_allocate() {
    // Every law stateful and running: skyhook, PID slip ABS (braking on a slipping wheel),
    // levelling.
    let cfg = config_on(
        "seed000_air_full.toml",
        "[telemetry]\nrecord_capacity = 1024\n\
         [abs]\nlaw = \"pid-slip\"\nparams_file = \"../controllers/abs_pid_seed000.toml\"\n\
         [air_valves]\nlaw = \"levelling\"\nparams_file = \"../controllers/air_levelling.toml\"\n",
    );
    let mut vref = chassis_can::e2e::E2eSender::new();
    let mut engine = Engine::new(&cfg).unwrap();
    let mut t = MemTransport::new(1024);
    let clock = ManualClock::new(1_000 * MS);
    let mut plant = Plant::default();
    let (ev_tx, mut ev_rx) = rtrb::RingBuffer::<Event>::new(256);
    let (rec_tx, mut rec_rx) = rtrb::RingBuffer::<TickRecord>::new(1024);
    let mut sink = RingSink::new(ev_tx, Some(rec_tx));
    let (mut snap_tx, mut snap_rx) = rtrb::RingBuffer::new(4);

    let mut run = |n: usize, engine: &mut Engine| {
        for k in 0..n {
            clock.advance(2 * MS);
            let now = clock.now_ns();
            // A moving body, so the estimator and the law do real work.
            #[allow(clippy::cast_precision_loss)]
            let phase = k as f64 * 0.05;
            plant.heave_accel = 2.0 * phase.sin();
            plant.ride_height = 0.01 * phase.cos();
            plant.push_step(&mut t, now - MS / 2);
            if let Ok(p) = vref.encode(&chassis_can::messages::VehicleRef {
                ref_speed: 21.0,
                driver_brake_demand: 6000.0,
            }) {
                t.push_rx(chassisd::io::RxFrame::data(
                    chassis_can::messages::VEHICLE_REF.id,
                    p.as_slice(),
                    now,
                ));
            }
            engine.tick(
                &mut t,
                &clock,
                TickTiming {
                    planned_ns: now,
                    start_ns: now,
                },
                &mut sink,
            );
            if k % 25 == 0 && !snap_tx.is_full() {
                let _ = snap_tx.push(engine.snapshot());
            }
            // The consumers (off the loop in the daemon) keep the rings from filling.
            while ev_rx.pop().is_ok() {}
            while rec_rx.pop().is_ok() {}
            while snap_rx.pop().is_ok() {}
        }
    };

    run(500, &mut engine);
    assert_eq!(engine.mode(), Mode::Active, "warm-up reaches Active");
    let before = ALLOCS.load(Ordering::SeqCst);
    COUNTED.with(|c| c.set(true));
    run(20_000, &mut engine);
    COUNTED.with(|c| c.set(false));
    let allocs = ALLOCS.load(Ordering::SeqCst) - before;
    assert_eq!(engine.mode(), Mode::Active);
    let out = engine.last_output();
    assert!(out.force_n.iter().any(|f| *f != 0.0), "skyhook running");
    assert!(
        out.abs_modulating.iter().all(|m| *m),
        "ABS modulating: {out:?}"
    );
    eprintln!("20000 ticks in Active: {allocs} heap allocations");
    assert_eq!(allocs, 0, "heap allocations in steady state");

    // The PID suspension law (state per corner inside the law).
    let text = common::BASE.replace(
        "law = \"skyhook\"\nskyhook_file = \"../controllers/skyhook_active.toml\"",
        "law = \"pid\"\n[suspension.pid]\nkp = 3000.0\nki = 2000.0\nkd = 0.05\n\
         derivative_filter_s = 0.004",
    );
    let pid = chassisd::Config::from_toml(&text, &common::source()).unwrap();
    let mut engine = Engine::new(&pid).unwrap();
    run(500, &mut engine);
    assert_eq!(engine.mode(), Mode::Active);
    assert_eq!(
        engine.law(),
        chassis_can::messages::SuspController::Pid,
        "PID running"
    );
    let before = ALLOCS.load(Ordering::SeqCst);
    COUNTED.with(|c| c.set(true));
    run(20_000, &mut engine);
    COUNTED.with(|c| c.set(false));
    let allocs = ALLOCS.load(Ordering::SeqCst) - before;
    assert!(engine.last_output().force_n.iter().any(|f| *f != 0.0));
    eprintln!("20000 ticks in Active with the PID law: {allocs} heap allocations");
    assert_eq!(allocs, 0, "heap allocations in steady state (PID)");
}
