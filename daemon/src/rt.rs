//! The real-time side: thread set-up (`SCHED_FIFO`, `mlockall`, CPU affinity) and the two
//! runners that pace [`Engine`] ticks: absolute deadlines on a [`Clock`] (`monotonic`), or one
//! tick per `PLANT_SYNC` frame (`can-sync`).
//!
//! Overruns are counted and the missed deadlines skipped: the loop never catches up with a
//! burst of ticks. Nothing here allocates, locks or logs once the loop runs; it talks to the
//! rest of the daemon through [`rtrb`] rings and the atomics of [`Shared`].

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::clock::Clock;
use crate::config::{ClockMode, RealtimeConfig};
use crate::engine::{Engine, Sink, TickTiming};
use crate::io::Transport;
use crate::telemetry::{Event, Shared, Snapshot, TickRecord};

/// The loop's sink: events and tick records into preallocated rings.
#[derive(Debug)]
pub struct RingSink {
    events: rtrb::Producer<Event>,
    records: Option<rtrb::Producer<TickRecord>>,
    /// Events dropped because the log side lagged.
    pub events_dropped: u64,
    /// Records dropped because the recorder lagged.
    pub records_dropped: u64,
}

impl RingSink {
    /// A sink over these producers.
    #[must_use]
    pub const fn new(
        events: rtrb::Producer<Event>,
        records: Option<rtrb::Producer<TickRecord>>,
    ) -> Self {
        Self {
            events,
            records,
            events_dropped: 0,
            records_dropped: 0,
        }
    }
}

impl Sink for RingSink {
    fn event(&mut self, e: Event) {
        if self.events.push(e).is_err() {
            self.events_dropped += 1;
        }
    }

    fn record(&mut self, r: &TickRecord) {
        if let Some(p) = &mut self.records
            && p.push(*r).is_err()
        {
            self.records_dropped += 1;
        }
    }
}

/// What the runner needs besides the engine and the transport.
#[derive(Debug)]
pub struct LoopIo<S: Sink> {
    /// Events and records.
    pub sink: S,
    /// Status snapshots, every `snapshot_every` ticks.
    pub snapshots: Option<rtrb::Producer<Snapshot>>,
    /// Ticks between snapshots.
    pub snapshot_every: u64,
    /// Atomics shared with the non-real-time side.
    pub shared: Arc<Shared>,
    /// Set to ask for the shutdown sequence.
    pub stop: Arc<AtomicBool>,
    /// `can-sync`: no SYNC for this long is sync lost, ns.
    pub sync_timeout_ns: u64,
}

fn publish<S: Sink>(engine: &Engine, io: &mut LoopIo<S>, now: u64, force: bool) {
    io.shared.ticks.store(engine.ticks(), Ordering::Release);
    io.shared.last_tick_ns.store(now, Ordering::Release);
    io.shared.mode.store(engine.mode() as u8, Ordering::Relaxed);
    if engine.required_valid() {
        io.shared.inputs_valid.store(true, Ordering::Release);
    }
    if (force || engine.ticks().is_multiple_of(io.snapshot_every.max(1)))
        && let Some(p) = &mut io.snapshots
        && !p.is_full()
    {
        let _ = p.push(engine.snapshot());
    }
}

/// Runs the loop until the shutdown sequence is complete.
pub fn run_loop<T: Transport, C: Clock, S: Sink>(
    engine: &mut Engine,
    transport: &mut T,
    clock: &C,
    mode: ClockMode,
    io: &mut LoopIo<S>,
) {
    match mode {
        ClockMode::Monotonic => run_monotonic(engine, transport, clock, io),
        ClockMode::CanSync => run_can_sync(engine, transport, clock, io),
    }
    let now = clock.now_ns();
    publish(engine, io, now, true);
    io.shared.finished.store(true, Ordering::Release);
}

/// Fixed rate with absolute deadlines.
pub fn run_monotonic<T: Transport, C: Clock, S: Sink>(
    engine: &mut Engine,
    transport: &mut T,
    clock: &C,
    io: &mut LoopIo<S>,
) {
    let period = engine.period_ns();
    let mut next = clock.now_ns() + period;
    loop {
        if io.stop.load(Ordering::Acquire) {
            engine.request_shutdown();
        }
        clock.sleep_until(next);
        let start = clock.now_ns();
        engine.tick(
            transport,
            clock,
            TickTiming {
                planned_ns: next,
                start_ns: start,
            },
            &mut io.sink,
        );
        publish(engine, io, start, false);
        if engine.finished() {
            return;
        }
        let end = clock.now_ns();
        next += period;
        if end > next {
            // Missed one or more deadlines: count them and start again at the next one in the
            // future, without a burst of catch-up ticks.
            let missed = (end - next) / period + 1;
            engine.add_overruns(missed, end - next, &mut io.sink);
            next += missed * period;
        }
    }
}

/// One tick per valid `PLANT_SYNC`; at the nominal period while no SYNC has been seen yet or
/// while sync is lost (so the heartbeat goes on).
pub fn run_can_sync<T: Transport, C: Clock, S: Sink>(
    engine: &mut Engine,
    transport: &mut T,
    clock: &C,
    io: &mut LoopIo<S>,
) {
    let period = engine.period_ns();
    let mut last_tick = clock.now_ns();
    let mut last_sync = last_tick;
    loop {
        if io.stop.load(Ordering::Acquire) {
            engine.request_shutdown();
        }
        let mut planned = None;
        if !engine.finished() && io.stop.load(Ordering::Acquire) {
            // Shutdown: do not wait for the plant.
            clock.sleep_until(last_tick + period);
        } else {
            loop {
                let now = clock.now_ns();
                if engine.drain(transport, now, &mut io.sink).is_some() {
                    planned = Some(engine.last_sync_rx_ns().unwrap_or(now));
                    break;
                }
                let deadline = if engine.sync_seen() && !engine.sync_is_lost() {
                    last_sync + io.sync_timeout_ns
                } else {
                    last_tick + period
                };
                if now >= deadline || io.stop.load(Ordering::Acquire) {
                    break;
                }
                // Wait for the next frame, but not past the deadline.
                let _ = transport.wait_readable(deadline - now);
            }
        }
        let start = clock.now_ns();
        match planned {
            Some(_) => {
                last_sync = start;
                engine.set_sync_lost(false, &mut io.sink);
            }
            None if engine.sync_seen() => engine.set_sync_lost(true, &mut io.sink),
            None => {}
        }
        let timing = TickTiming {
            planned_ns: planned.unwrap_or(start).min(start),
            start_ns: start,
        };
        // The drain that found the SYNC has filled the mailbox with this step's frames.
        engine.step(transport, clock, timing, &mut io.sink);
        last_tick = start;
        publish(engine, io, start, false);
        if engine.finished() {
            return;
        }
    }
}

/// What the real-time set-up achieved (reported once by the non-real-time side).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    /// `SCHED_FIFO` at this priority, or why not.
    pub fifo: Option<Result<u8, String>>,
    /// `mlockall`, or why not.
    pub mlock: Option<Result<(), String>>,
    /// CPU pinning, or why not.
    pub affinity: Option<Result<usize, String>>,
    /// `/dev/cpu_dma_latency` held at 0 µs, or why not.
    pub dma_latency: Option<Result<(), String>>,
}

impl RtReport {
    /// The problems, for one warning; empty when everything asked for worked.
    #[must_use]
    pub fn problems(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(Err(e)) = &self.fifo {
            v.push(format!("SCHED_FIFO: {e}"));
        }
        if let Some(Err(e)) = &self.mlock {
            v.push(format!("mlockall: {e}"));
        }
        if let Some(Err(e)) = &self.affinity {
            v.push(format!("CPU affinity: {e}"));
        }
        if let Some(Err(e)) = &self.dma_latency {
            v.push(format!("/dev/cpu_dma_latency: {e}"));
        }
        v
    }
}

/// Holds `/dev/cpu_dma_latency` at 0 µs for the life of the process: the kernel's PM QoS
/// then keeps the CPUs out of the deep idle states whose exit latency a timer wake-up would
/// pay (cyclictest does the same while it measures). The request lasts while the file stays
/// open, so the file is kept in a static.
fn hold_cpu_dma_latency() -> Result<(), String> {
    use std::io::Write as _;
    static HELD: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();
    if HELD.get().is_some() {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .map_err(|e| e.to_string())?;
    f.write_all(&0i32.to_ne_bytes())
        .map_err(|e| e.to_string())?;
    let _ = HELD.set(f);
    Ok(())
}

/// Pre-faults `STACK_PREFAULT` bytes of the calling thread's stack (below this frame), so
/// the loop's deepest calls never take a page fault, even without `mlockall`.
const STACK_PREFAULT: usize = 256 * 1024;

#[inline(never)]
fn prefault_stack() {
    let mut stack = [0u8; STACK_PREFAULT];
    // Volatile writes, one per page: the pages are really touched, not optimised away.
    for i in (0..STACK_PREFAULT).step_by(4096) {
        #[allow(unsafe_code)]
        // SAFETY: `i` is in bounds of the local array; a volatile write to our own memory.
        unsafe {
            std::ptr::write_volatile(stack.as_mut_ptr().add(i), 1);
        }
    }
    std::hint::black_box(&mut stack);
}

/// Applies the real-time settings to the calling thread.
#[must_use]
pub fn apply_realtime(cfg: &RealtimeConfig) -> RtReport {
    let mut r = RtReport::default();
    if !cfg.enabled {
        return r;
    }
    if cfg.lock_memory {
        use nix::sys::mman::{MlockAllFlags, mlockall};
        r.mlock = Some(
            mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE)
                .map_err(|e| e.desc().to_string()),
        );
    }
    prefault_stack();
    if cfg.cpu_dma_latency {
        r.dma_latency = Some(hold_cpu_dma_latency());
    }
    // 1 ns timer slack: without SCHED_FIFO (refused) the default 50 µs slack would let the
    // kernel defer each wake-up; SCHED_FIFO threads have no slack anyway.
    #[allow(unsafe_code)]
    // SAFETY: prctl(PR_SET_TIMERSLACK) takes an integer argument and touches no memory.
    let _ = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    if let Some(cpu) = cfg.cpu {
        use nix::sched::{CpuSet, sched_setaffinity};
        use nix::unistd::Pid;
        let mut set = CpuSet::new();
        r.affinity = Some(
            set.set(cpu)
                .and_then(|()| sched_setaffinity(Pid::from_raw(0), &set))
                .map(|()| cpu)
                .map_err(|e| e.desc().to_string()),
        );
    }
    let param = libc::sched_param {
        sched_priority: i32::from(cfg.priority),
    };
    #[allow(unsafe_code)]
    // SAFETY: `sched_setscheduler` only reads `param`, a fully initialised local; pid 0 is the
    // calling thread. It has no other effect on memory.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &raw const param) };
    r.fifo = Some(if rc == 0 {
        Ok(cfg.priority)
    } else {
        Err(std::io::Error::last_os_error().to_string())
    });
    r
}
