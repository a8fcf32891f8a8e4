//! The daemon around the loop: opens the bus, starts the real-time thread, and runs everything
//! that is not real time on tokio: signals, systemd notify and watchdog, the status socket,
//! log and recording draining, bus-off restarts. tokio never paces the loop.

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use chassis_can::messages::Mode;
use tokio::io::AsyncWriteExt;

use crate::Error;
use crate::clock::{Clock, MonotonicClock};
use crate::config::Config;
use crate::engine::Engine;
use crate::io::{SocketCanTransport, Transport};
use crate::rt::{LoopIo, RingSink, RtReport, apply_realtime, run_loop};
use crate::status::{StaticInfo, StatusDoc};
use crate::telemetry::{Event, Faults, Reason, Shared, Snapshot, TickRecord};

/// Asks a running daemon to stop (the safe command set, then exit). Clones share the request.
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
    signals: bool,
}

impl Shutdown {
    /// A handle that only [`Shutdown::trigger`] sets (for tests and embedding).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Also listens for SIGTERM and SIGINT: the first one triggers the shutdown, a second
    /// exits the process at once.
    #[must_use]
    pub fn with_signals() -> Self {
        Self {
            flag: Arc::default(),
            signals: true,
        }
    }

    /// Requests the shutdown sequence.
    pub fn trigger(&self) {
        self.flag.store(true, Ordering::Release);
    }

    /// True once requested.
    #[must_use]
    pub fn is_triggered(&self) -> bool {
        self.flag.load(Ordering::Acquire)
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Summary {
    /// Ticks run.
    pub ticks: u64,
    /// Deadline overruns.
    pub overruns: u64,
    /// Mode at the end (SafeStop after a shutdown).
    pub mode: Mode,
    /// Latched faults.
    pub faults: Faults,
}

/// Runs the daemon on the configured SocketCAN interface until `shutdown` is triggered;
/// returns after the safe command set went out.
///
/// # Errors
/// The interface cannot be opened, the loop thread cannot start, or the status socket cannot
/// be bound.
pub fn run(config: Config, shutdown: Shutdown) -> Result<Summary, Error> {
    let transport =
        SocketCanTransport::open(&config.can.interface).map_err(|source| Error::Can {
            interface: config.can.interface.clone(),
            source,
        })?;
    tracing::info!(
        interface = %config.can.interface,
        rate_hz = config.timing.rate_hz,
        clock = config.timing.clock.label(),
        "CAN socket open (kernel filters on the input IDs, error frames and receive timestamps on)"
    );
    run_with(config, transport, MonotonicClock, shutdown)
}

/// [`run`] with any transport and clock (the tests' in-memory transport, a manual clock).
///
/// # Errors
/// As [`run`].
#[allow(clippy::too_many_lines)]
pub fn run_with<T, C>(
    config: Config,
    transport: T,
    clock: C,
    shutdown: Shutdown,
) -> Result<Summary, Error>
where
    T: Transport + Send + 'static,
    C: Clock + 'static,
{
    let mut engine = Engine::new(&config)?;
    let (ev_tx, ev_rx) = rtrb::RingBuffer::<Event>::new(4096);
    let (snap_tx, snap_rx) = rtrb::RingBuffer::<Snapshot>::new(4);
    let (rec_tx, rec_rx) = match &config.telemetry.record_file {
        Some(_) => {
            let (p, c) = rtrb::RingBuffer::<TickRecord>::new(config.telemetry.record_capacity);
            (Some(p), Some(c))
        }
        None => (None, None),
    };
    let shared = Arc::new(Shared::default());
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let snapshot_every =
        ((f64::from(config.timing.rate_hz) / config.telemetry.snapshot_hz).round() as u64).max(1);
    let mut io = LoopIo {
        sink: RingSink::new(ev_tx, rec_tx),
        snapshots: Some(snap_tx),
        snapshot_every,
        shared: Arc::clone(&shared),
        stop: Arc::clone(&shutdown.flag),
        sync_timeout_ns: config.timing.sync_timeout_ns,
    };
    let rt_cfg = config.timing.realtime;
    let mode = config.timing.clock;
    let (report_tx, report_rx) = std::sync::mpsc::sync_channel::<RtReport>(1);
    let rt_thread = std::thread::Builder::new()
        .name("chassisd-rt".into())
        .spawn(move || {
            // Even if the loop panics, the supervising side must learn that it ended.
            struct Finished(Arc<Shared>);
            impl Drop for Finished {
                fn drop(&mut self) {
                    self.0.finished.store(true, Ordering::Release);
                }
            }
            let _finished = Finished(Arc::clone(&io.shared));
            let report = apply_realtime(&rt_cfg);
            let _ = report_tx.send(report);
            let mut transport = transport;
            run_loop(&mut engine, &mut transport, &clock, mode, &mut io);
            (
                engine.ticks(),
                engine.overruns(),
                engine.mode(),
                engine.faults(),
            )
        })
        .map_err(Error::Thread)?;
    let report = report_rx.recv().unwrap_or_default();
    let problems = report.problems();
    if problems.is_empty() {
        if rt_cfg.enabled {
            tracing::info!(
                priority = rt_cfg.priority,
                cpu = ?rt_cfg.cpu,
                mlockall = rt_cfg.lock_memory,
                "real-time loop thread: SCHED_FIFO granted"
            );
        }
    } else {
        tracing::warn!(
            "real-time set-up NOT fully granted, the loop runs anyway and its timing will \
             suffer: {} (run as root or give the service LimitRTPRIO/LimitMEMLOCK)",
            problems.join("; ")
        );
    }

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(Error::Runtime)?;
    let info = StaticInfo {
        interface: config.can.interface.clone(),
        rate_hz: config.timing.rate_hz,
        clock: config.timing.clock.label(),
        realtime_problems: problems,
    };
    let result = runtime.block_on(supervise(
        &config,
        info,
        shared,
        shutdown.clone(),
        ev_rx,
        snap_rx,
        rec_rx,
    ));
    let (ticks, overruns, mode, faults) = rt_thread
        .join()
        .map_err(|_| Error::Internal("the loop thread panicked"))?;
    result?;
    tracing::info!(ticks, overruns, mode = mode.label(), "stopped");
    Ok(Summary {
        ticks,
        overruns,
        mode,
        faults,
    })
}

#[allow(clippy::too_many_arguments)]
async fn supervise(
    config: &Config,
    info: StaticInfo,
    shared: Arc<Shared>,
    shutdown: Shutdown,
    mut events: rtrb::Consumer<Event>,
    mut snapshots: rtrb::Consumer<Snapshot>,
    records: Option<rtrb::Consumer<TickRecord>>,
) -> Result<(), Error> {
    let latest: Arc<Mutex<Option<Snapshot>>> = Arc::new(Mutex::new(None));

    if shutdown.signals {
        tokio::spawn(signals(shutdown.clone()));
    }
    let status_task = match &config.telemetry.status_socket {
        Some(path) => Some(tokio::spawn(status_server(
            path.clone(),
            Arc::clone(&latest),
            info,
        )?)),
        None => None,
    };
    let recorder = match (records, &config.telemetry.record_file) {
        (Some(c), Some(path)) => Some(start_recorder(c, path.clone(), Arc::clone(&shared))?),
        _ => None,
    };
    tokio::spawn(notify(Arc::clone(&shared)));

    let iface = config.can.interface.clone();
    let mut log = EventLog::default();
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    loop {
        tick.tick().await;
        while let Ok(e) = events.pop() {
            log.log(&e, &iface);
        }
        let mut last = None;
        while let Ok(s) = snapshots.pop() {
            last = Some(s);
        }
        if let Some(s) = last
            && let Ok(mut l) = latest.lock()
        {
            *l = Some(s);
        }
        if shared.finished.load(Ordering::Acquire) {
            break;
        }
    }
    while let Ok(e) = events.pop() {
        log.log(&e, &iface);
    }
    log.flush();
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    if let Some(h) = recorder {
        // Off the runtime thread: a recorder stuck on its file must not stall this runtime.
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    if let Some(t) = status_task {
        t.abort();
    }
    if let Some(p) = &config.telemetry.status_socket {
        let _ = std::fs::remove_file(p);
    }
    Ok(())
}

async fn signals(shutdown: Shutdown) {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        tracing::error!("cannot install the SIGTERM/SIGINT handlers");
        return;
    };
    let mut seen = 0;
    loop {
        let name = tokio::select! {
            _ = term.recv() => "SIGTERM",
            _ = int.recv() => "SIGINT",
        };
        seen += 1;
        if seen == 1 {
            // From now on the next SIGTERM/SIGINT ends the process from the signal handler
            // itself: the shutdown sequence may be held up (a stuck recording file, a full log
            // pipe) with this runtime blocked, and the second signal must still work.
            exit_on_next_signal();
            tracing::info!(signal = name, "stopping: sending the safe command set");
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
            shutdown.trigger();
        } else {
            // A second signal that reached this task before the handler was replaced.
            tracing::warn!(signal = name, "second signal: exiting at once");
            std::process::exit(SECOND_SIGNAL_EXIT);
        }
    }
}

/// Exit status after a second SIGTERM/SIGINT.
pub const SECOND_SIGNAL_EXIT: i32 = 130;

extern "C" fn exit_at_once(_signal: libc::c_int) {
    const MSG: &[u8] = b"chassisd: second signal: exiting at once\n";
    #[allow(unsafe_code)]
    // SAFETY: write(2) and _exit(2) are async-signal-safe; MSG is a static buffer.
    unsafe {
        let _ = libc::write(2, MSG.as_ptr().cast(), MSG.len());
        libc::_exit(SECOND_SIGNAL_EXIT);
    }
}

/// Replaces the SIGTERM and SIGINT handlers by one that exits at once.
fn exit_on_next_signal() {
    use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};
    let action = SigAction::new(
        SigHandler::Handler(exit_at_once),
        SaFlags::empty(),
        SigSet::empty(),
    );
    for sig in [Signal::SIGTERM, Signal::SIGINT] {
        #[allow(unsafe_code)]
        // SAFETY: the handler only calls async-signal-safe functions (see `exit_at_once`).
        if let Err(e) = unsafe { sigaction(sig, &action) } {
            tracing::warn!("cannot install the second-signal handler for {sig}: {e}");
        }
    }
}

/// `READY=1` once the socket is open and the required inputs have been valid; `WATCHDOG=1`
/// only while the loop's tick counter moves; `STATUS=` on mode changes.
async fn notify(shared: Arc<Shared>) {
    let watchdog = sd_notify::watchdog_enabled();
    let every = watchdog.map_or(Duration::from_millis(100), |w| {
        (w / 2).clamp(Duration::from_millis(10), Duration::from_millis(500))
    });
    let mut interval = tokio::time::interval(every);
    let mut ready = false;
    let mut last_ticks = 0u64;
    let mut last_mode = None;
    let mut stalled = false;
    loop {
        interval.tick().await;
        if shared.finished.load(Ordering::Acquire) {
            return;
        }
        let mode = shared.mode();
        if last_mode != Some(mode) {
            last_mode = Some(mode);
            let status = format!("STATUS=mode {}", mode.label());
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Custom(&status)]);
        }
        if !ready && shared.inputs_valid.load(Ordering::Acquire) {
            ready = true;
            tracing::info!("inputs valid: READY=1");
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        }
        if watchdog.is_some() {
            let ticks = shared.ticks.load(Ordering::Acquire);
            if ticks != last_ticks {
                last_ticks = ticks;
                if stalled {
                    tracing::info!("control loop running again: watchdog pings resumed");
                    stalled = false;
                }
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            } else if !stalled {
                stalled = true;
                tracing::error!("control loop stalled: watchdog pings withheld");
            }
        }
    }
}

fn status_server(
    path: PathBuf,
    latest: Arc<Mutex<Option<Snapshot>>>,
    info: StaticInfo,
) -> Result<impl std::future::Future<Output = ()>, Error> {
    let _ = std::fs::remove_file(&path);
    let listener = tokio::net::UnixListener::bind(&path).map_err(|source| Error::Status {
        path: path.clone(),
        source,
    })?;
    tracing::info!(path = %path.display(), "status endpoint listening");
    Ok(async move {
        loop {
            let Ok((mut stream, _)) = listener.accept().await else {
                continue;
            };
            let snap = latest.lock().ok().and_then(|l| *l);
            let body = match snap {
                Some(s) => serde_json::to_vec(&StatusDoc::new(&s, &info)).unwrap_or_default(),
                None => b"{}".to_vec(),
            };
            tokio::spawn(async move {
                let _ = stream.write_all(&body).await;
                let _ = stream.shutdown().await;
            });
        }
    })
}

fn start_recorder(
    mut records: rtrb::Consumer<TickRecord>,
    path: PathBuf,
    shared: Arc<Shared>,
) -> Result<std::thread::JoinHandle<()>, Error> {
    let file = std::fs::File::create(&path).map_err(|source| Error::Record {
        path: path.clone(),
        source,
    })?;
    tracing::info!(path = %path.display(), "recording ticks");
    std::thread::Builder::new()
        .name("chassisd-rec".into())
        .spawn(move || {
            let mut w = std::io::BufWriter::new(file);
            let _ = writeln!(w, "{}", TickRecord::CSV_HEADER);
            loop {
                let done = shared.finished.load(Ordering::Acquire);
                let mut n = 0;
                while let Ok(r) = records.pop() {
                    let _ = r.write_csv(&mut w);
                    n += 1;
                }
                if done {
                    break;
                }
                if n == 0 {
                    let _ = w.flush();
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            let _ = w.flush();
        })
        .map_err(Error::Thread)
}

/// Formats loop events into log lines (overruns and stale suppressions are summarised).
#[derive(Debug, Default)]
struct EventLog {
    overruns: u64,
    overrun_events: u64,
    last_overrun_log: Option<std::time::Instant>,
    stale: u64,
}

fn reason_text(r: Reason) -> String {
    match r {
        Reason::InputInvalid(i) => format!("{} invalid", i.def().name),
        other => format!("{other:?}"),
    }
}

impl EventLog {
    fn flush(&mut self) {
        if self.overrun_events > 0 {
            tracing::warn!(
                missed = self.overruns,
                events = self.overrun_events,
                "control loop overran its deadlines"
            );
            self.overruns = 0;
            self.overrun_events = 0;
        }
        if self.stale > 0 {
            tracing::warn!(ticks = self.stale, "commands suppressed: inputs stale");
            self.stale = 0;
        }
    }

    fn log(&mut self, e: &Event, iface: &str) {
        match *e {
            Event::Mode { from, to, reason } => {
                tracing::info!(
                    from = from.label(),
                    to = to.label(),
                    reason = %reason_text(reason),
                    "mode {} -> {}",
                    from.label(),
                    to.label()
                );
            }
            Event::Validity {
                input,
                valid,
                timed_out,
            } => {
                if valid {
                    tracing::info!(input = input.def().name, "input valid");
                } else {
                    tracing::warn!(
                        input = input.def().name,
                        timed_out,
                        "input invalid{}",
                        if timed_out { " (timed out)" } else { "" }
                    );
                }
            }
            Event::Fault(f) => tracing::warn!(fault = f.name(), "fault latched: {}", f.name()),
            Event::Law { from, to } => {
                tracing::info!(
                    from = from.label(),
                    to = to.label(),
                    "suspension law changed"
                );
            }
            Event::ErrorFrame { bits, data } => {
                let text = socketcan::CanErrorFrame::new_error(bits, &data).map_or_else(
                    |_| format!("error class {bits:#x}"),
                    |f| f.into_error().to_string(),
                );
                let busoff = bits & libc::CAN_ERR_BUSOFF != 0;
                tracing::warn!(
                    class = format!("{bits:#x}"),
                    data = format!("{data:02x?}"),
                    bus_off = busoff,
                    "CAN error frame: {text}"
                );
                if busoff {
                    restart_after_bus_off(iface.to_string());
                }
            }
            Event::Link { up, error } => {
                if up {
                    tracing::info!("CAN interface {iface} is back up");
                } else {
                    tracing::error!(
                        error = ?error,
                        "CAN interface {iface} is down: safe stop until it returns"
                    );
                }
            }
            Event::BusOffRecovered { restarted } => {
                tracing::info!(restarted, "bus-off recovered");
            }
            Event::Overrun { missed, .. } => {
                self.overruns += missed;
                self.overrun_events += 1;
                let now = std::time::Instant::now();
                if self
                    .last_overrun_log
                    .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
                {
                    self.last_overrun_log = Some(now);
                    self.flush();
                }
            }
            Event::SendFailed { id, error } => {
                tracing::warn!(id = format!("{id:#05x}"), %error, "send failed");
            }
            Event::StaleSuppressed => self.stale += 1,
            Event::SafeSetSent => tracing::info!(
                "safe command set sent: zero forces, valves closed, ABS pass-through, \
                 heartbeat SafeStop"
            ),
        }
    }
}

/// On bus-off, ask the kernel to restart the controller when it does not do so itself
/// (`restart-ms` 0). Runs off the loop, on a blocking thread.
fn restart_after_bus_off(iface: String) {
    tokio::task::spawn_blocking(move || {
        let Ok(can) = socketcan::CanInterface::open(&iface) else {
            return;
        };
        match can.restart_ms() {
            Ok(Some(ms)) if ms > 0 => {
                tracing::info!(restart_ms = ms, "the kernel restarts {iface} after bus-off");
            }
            _ => match can.restart() {
                Ok(()) => tracing::info!("restarted {iface} after bus-off"),
                Err(e) => tracing::warn!(
                    "cannot restart {iface} after bus-off ({e}); waiting for traffic to resume"
                ),
            },
        }
    });
}
